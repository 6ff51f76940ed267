"""Shift-quality metrics of a run: torque dip, interruption, shock, jerk, slip energy, timing.

Every metric is a plain function of a :class:`~hmt_mj.sim.result.RunResult`; thresholds are keyword
arguments with stated defaults, and results come back as frozen dataclasses with named fields
(never tuples), each with ``to_dict()`` for JSON. This follows python-control's ``step_info``
(STYLE.md §1).

Conventions used throughout
---------------------------
* Range ``k`` is engaged by clutch ``CLk``; a sub-shift is detected from the valve commands
  ``cmd_cl1`` … ``cmd_cl4`` (:func:`find_shifts`).
* The *command time* ``t_cmd`` is the on-coming clutch's 0→1 valve edge (``t0`` of PHYSICS.md
  §1.6). The *shift window* is ``t_cmd <= t <= t_cmd + window_after_s``; the *before window* is
  ``t_cmd - window_before_s <= t <= t_cmd``. Both use the samples inside them (no extrapolation).
* "Load" is the dynamometer set point ``tq_load_nm`` at the same instant; every ratio to the load
  (``shock``, ``min_torque_ratio``) uses the load at the instant of the extremum. The metrics
  assume drive (positive) torque and load.
* Event times (kiss, lock-up, release) are sample times: the first sample that satisfies the
  condition, so they are exact to one sample period (1 ms at 1 kHz).
* Clutch signals ``cap_clK_nm``, ``tq_clK_nm`` and ``slip_clK_rad_s`` are on the clutch's shaft
  side (PHYSICS.md §1.6, ``hmt_mj.sim.loop``).

Required and optional signals
-----------------------------
``time_s``, ``tq_out_nm`` and ``tq_load_nm`` are required by :func:`shift_metrics`, and
``cmd_cl1`` … ``cmd_cl4`` by :func:`find_shifts`; a missing one raises
:class:`~hmt_mj.errors.InputError` naming it. The clutch signals, ``istroke``/``istroke_cmd``
and the vehicle speed are optional, so that measured bench runs (which have no capacity or slip
channel) can be scored too: a metric whose signal is absent is NaN, and
:attr:`ShiftMetrics.missing_signals` lists what was absent.

References
----------
PHYSICS.md §1.6 (clutch torque, timing model, torque balance) and §3.1 (the paper's numbers);
doi 10.1177/1687814016676943.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy import signal as sps

from hmt_mj.errors import InputError, check_finite, check_nonneg, check_positive
from hmt_mj.interface import valve_on
from hmt_mj.params import VehicleParams
from hmt_mj.sim.result import RunResult
from hmt_mj.units import KMH_TO_M_S

__all__ = [
    "RunMetrics",
    "ShiftMetrics",
    "ShiftWindow",
    "events",
    "find_shifts",
    "run_metrics",
    "shift_metrics",
]

RANGES: tuple[int, ...] = (1, 2, 3, 4)
"""Sub-shift ranges; range ``k`` is engaged by clutch ``CLk``."""

_REQUIRED = ("time_s", "tq_out_nm", "tq_load_nm")


# --------------------------------------------------------------------------------------------
# Shift detection
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ShiftWindow:
    """One sub-shift found in the valve commands.

    Attributes
    ----------
    t_cmd_s : float
        On-coming clutch command (its valve's 0→1 edge), s. This is ``t0`` of PHYSICS.md §1.6.
    t_off_cmd_s : float
        Off-going clutch command (its valve's 1→0 edge), s; ``>= t_cmd_s`` unless the shift was
        found with a negative ``min_off_delay_s``.
    from_range, to_range : int
        Range before and after the shift (1–4); the off-going clutch is ``CL{from_range}``, the
        on-coming one ``CL{to_range}``.
    kind : {"up", "down"}
        ``"up"`` if ``to_range > from_range``.
    """

    t_cmd_s: float
    t_off_cmd_s: float
    from_range: int
    to_range: int
    kind: Literal["up", "down"]

    def __post_init__(self) -> None:
        for name in ("from_range", "to_range"):
            if getattr(self, name) not in RANGES:
                raise InputError(f"ShiftWindow: {name}: must be 1, 2, 3 or 4, got "
                                 f"{getattr(self, name)!r}")
        if self.from_range == self.to_range:
            raise InputError(f"ShiftWindow: to_range: must differ from from_range "
                             f"({self.from_range})")
        expected = "up" if self.to_range > self.from_range else "down"
        if self.kind != expected:
            raise InputError(f"ShiftWindow: kind: {self.from_range}->{self.to_range} is "
                             f"{expected!r}, got {self.kind!r}")
        for name in ("t_cmd_s", "t_off_cmd_s"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"ShiftWindow: {name}: must be finite, got "
                                 f"{getattr(self, name)!r}")

    @property
    def off_delay_s(self) -> float:
        """Off-going command minus on-coming command, s (the paper's ``t_delay``)."""
        return self.t_off_cmd_s - self.t_cmd_s

    @property
    def oncoming(self) -> str:
        """Lower-case name of the on-coming clutch (``"cl2"``), as in the signal names."""
        return f"cl{self.to_range}"

    @property
    def offgoing(self) -> str:
        """Lower-case name of the off-going clutch (``"cl1"``), as in the signal names."""
        return f"cl{self.from_range}"

    @property
    def label(self) -> str:
        """Short label, e.g. ``"1→2"``."""
        return f"{self.from_range}→{self.to_range}"

    def to_dict(self) -> dict[str, Any]:
        """Fields plus ``off_delay_s``, JSON-ready."""
        d = _jsonable(dataclasses.asdict(self))
        d["off_delay_s"] = _json_float(self.off_delay_s)
        return d


def find_shifts(
    result: RunResult, *, min_off_delay_s: float = 0.0, max_off_delay_s: float = 0.5
) -> tuple[ShiftWindow, ...]:
    """Detect the sub-shifts of a run from the range-clutch valve commands.

    A command is "on" when ``cmd_clK >= 0.5``. A rising edge (first "on" sample after an "off"
    sample) of clutch ``CLj`` at ``t_on`` is a shift to range ``j`` if some *other* clutch
    ``CLi`` has a falling edge at ``t_off`` with
    ``min_off_delay_s <= t_off - t_on <= max_off_delay_s``; the earliest such falling edge not
    yet paired with an earlier shift is taken, giving a shift ``i → j``. Edges that pair with
    nothing (the first engagement, a clutch opened to neutral) are not shifts. Edge times are
    sample times.

    Parameters
    ----------
    result
        Run with ``time_s`` and ``cmd_cl1`` … ``cmd_cl4``.
    min_off_delay_s
        Earliest off-going edge relative to the on-coming edge, s. Default 0 (same sample or
        later); a negative value accepts underlapped shifts whose off-going valve opens first.
    max_off_delay_s
        Latest off-going edge relative to the on-coming edge, s. Default 0.5 s, above the
        paper's 0.11–0.19 s ``t_delay`` (PHYSICS.md §3.1).

    Returns
    -------
    tuple of ShiftWindow
        In order of ``t_cmd_s``.

    Raises
    ------
    InputError
        A command signal is missing, or the delay bounds are not finite or out of order.
    """
    check_finite("find_shifts", min_off_delay_s=min_off_delay_s, max_off_delay_s=max_off_delay_s)
    if max_off_delay_s < min_off_delay_s:
        raise InputError(f"find_shifts: max_off_delay_s: must be >= min_off_delay_s "
                         f"({min_off_delay_s}), got {max_off_delay_s!r}")
    _require(result, "find_shifts", ("time_s", *(f"cmd_cl{k}" for k in RANGES)))
    t = np.asarray(result.time_s, dtype=float)
    tol = 1e-9 + 1e-6 * (float(np.median(np.diff(t))) if len(t) > 1 else 0.0)
    rising: list[tuple[float, int]] = []
    falling: list[tuple[float, int]] = []
    for k in RANGES:
        on = valve_on(result[f"cmd_cl{k}"])
        d = np.diff(on.astype(np.int8))
        rising += [(float(t[i + 1]), k) for i in np.flatnonzero(d > 0)]
        falling += [(float(t[i + 1]), k) for i in np.flatnonzero(d < 0)]
    rising.sort()
    falling.sort()
    used = [False] * len(falling)
    shifts: list[ShiftWindow] = []
    for t_on, k_on in rising:
        for n, (t_off, k_off) in enumerate(falling):
            if used[n] or k_off == k_on:
                continue
            dt = t_off - t_on
            if min_off_delay_s - tol <= dt <= max_off_delay_s + tol:
                used[n] = True
                shifts.append(ShiftWindow(t_cmd_s=t_on, t_off_cmd_s=t_off, from_range=k_off,
                                          to_range=k_on,
                                          kind="up" if k_on > k_off else "down"))
                break
    return tuple(shifts)


# --------------------------------------------------------------------------------------------
# Per-shift metrics
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ShiftMetrics:
    """Shift-quality metrics of one sub-shift; see :func:`shift_metrics` for each definition.

    Times ``t_*_s`` are absolute run times, s; durations are relative to ``shift.t_cmd_s``.
    A metric that cannot be computed (signal absent, event not reached in the window, zero
    reference) is NaN.
    """

    shift: ShiftWindow
    load_nm: float
    torque_before_nm: float
    torque_min_nm: float
    t_torque_min_s: float
    min_torque_ratio: float
    dip_depth: float
    interruption_time_s: float
    torque_peak_nm: float
    t_torque_peak_s: float
    shock: float
    peak_over_load_nm: float
    peak_to_peak_nm: float
    peak_jerk_m_s3: float
    t_peak_jerk_s: float
    slip_energy_on_j: float
    slip_energy_off_j: float
    t_kiss_s: float
    t_lockup_s: float
    shift_duration_s: float
    t_off_release_s: float
    t_off_unload_s: float
    oncoming_slip_at_command_rad_s: float
    oncoming_slip_at_engagement_rad_s: float
    stroke_error_at_command: float
    missing_signals: tuple[str, ...] = ()

    @property
    def slip_energy_j(self) -> dict[str, float]:
        """Slip energy by clutch name, ``{"cl2": on-coming, "cl1": off-going}``, J."""
        return {self.shift.oncoming: self.slip_energy_on_j,
                self.shift.offgoing: self.slip_energy_off_j}

    def to_dict(self) -> dict[str, Any]:
        """All fields (``shift`` nested), NaN as ``None``, JSON-ready."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["shift"] = self.shift.to_dict()
        d["missing_signals"] = list(self.missing_signals)
        return _jsonable(d)


def shift_metrics(
    result: RunResult,
    shift: ShiftWindow,
    *,
    window_before_s: float = 0.2,
    window_after_s: float = 1.0,
    interruption_fraction: float = 0.2,
    jerk_filter_hz: float = 10.0,
    lock_slip_rad_s: float = 0.5,
    lock_hold_s: float = 0.02,
    kiss_capacity_nm: float = 0.0,
    release_capacity_nm: float = 1.0,
    release_torque_nm: float = 1.0,
) -> ShiftMetrics:
    r"""Shift-quality metrics of one sub-shift.

    Windows: the *before window* is ``[t_cmd - window_before_s, t_cmd]``, the *shift window*
    ``[t_cmd, t_cmd + window_after_s]`` (clipped to the record, not cut at a following shift),
    both closed, with ``t_cmd = shift.t_cmd_s``. ``T`` is ``tq_out_nm``, ``L`` is
    ``tq_load_nm``.

    Definitions of the fields of the result:

    * ``load_nm``: mean of ``L`` over the shift window, N·m (for reporting).
    * ``torque_before_nm``: mean of ``T`` over the before window, N·m.
    * ``torque_min_nm``, ``t_torque_min_s``: minimum of ``T`` over the shift window and the
      (first) sample time where it occurs.
    * ``min_torque_ratio`` = ``torque_min_nm / L(t_torque_min_s)``; this is what "the output
      torque stays above X % of the load" checks compare with X/100.
    * ``dip_depth`` = ``1 - torque_min_nm / torque_before_nm`` (NaN if ``torque_before_nm <=
      0``).
    * ``interruption_time_s``: total time in the shift window during which ``T < f·L`` with
      ``f = interruption_fraction``; ``T - f·L`` is linearly interpolated between samples, so a
      piecewise-linear trace gives its exact time below the threshold.
    * ``torque_peak_nm``, ``t_torque_peak_s``: maximum of ``T`` over the shift window.
    * ``shock`` = ``torque_peak_nm / L(t_torque_peak_s)`` (the shock ratio, 1 = no overshoot
      of the load) and ``peak_over_load_nm`` = ``torque_peak_nm - L(t_torque_peak_s)``.
    * ``peak_to_peak_nm`` = ``torque_peak_nm - torque_min_nm``.
    * ``peak_jerk_m_s3``, ``t_peak_jerk_s``: largest ``|j|`` over the shift window, where the
      vehicle speed ``v`` in m/s (``v_vehicle_kmh``/3.6; else ``w_vehicle_rad_s`` or
      ``w_out_rad_s`` times ``tire_radius_m / final_drive_ratio`` of ``meta["params"]
      ["vehicle"]`` or the defaults) is filtered by a zero-phase 2nd-order Butterworth low-pass
      with cut-off ``jerk_filter_hz`` (``scipy.signal.butter(2, fc, fs=1/dt)`` applied with
      ``filtfilt``, i.e. forward and backward: a 4th-order magnitude response
      ``1/(1 + (f/fc)^4)`` with no phase lag), and then differentiated twice by the central
      difference ``j_k = (v_{k+1} - 2 v_k + v_{k-1}) / dt^2``. The filter runs over the shift
      window padded by ``max(0.5 s, 10/jerk_filter_hz)`` on both sides (where the record has
      it) so its start-up transient stays out of the window. The sampling must be uniform. A
      zero-phase filter with unit DC gain leaves the second derivative of a cubic unchanged;
      on a jerk step it overshoots by 3.4 %.
    * ``slip_energy_on_j``, ``slip_energy_off_j``: ``∫ |tq_clK · slip_clK| dt`` over the shift
      window (trapezoidal rule) for the on-coming and the off-going clutch, J (frame-free:
      both signals are referred to the sub-shift output). Also as the dict
      :attr:`ShiftMetrics.slip_energy_j`.
    * ``t_kiss_s``: first sample at or after ``t_cmd`` (up to the end of the shift window) with
      on-coming capacity ``cap_clK_nm > kiss_capacity_nm`` (the kissing point S of PHYSICS.md
      §1.6).
    * ``t_lockup_s``: first sample at or after ``t_kiss_s`` (up to the end of the shift window)
      from which ``|slip|`` of the on-coming clutch stays ``< lock_slip_rad_s`` for at least
      ``lock_hold_s`` (the hold may run past the window, not past the record). Slip is not
      lock-up before the kiss: a synchronous shift has near-zero slip at the command.
    * ``shift_duration_s`` = ``t_lockup_s - t_cmd``.
    * ``t_off_release_s``: first sample at or after ``shift.t_off_cmd_s`` (up to the end of the
      shift window) with off-going capacity ``cap_clK_nm <= release_capacity_nm``.
    * ``t_off_unload_s``: first sample at or after ``t_cmd`` (up to the end of the shift window)
      from which the off-going transmitted torque ``|tq_clK_nm|`` stays
      ``<= release_torque_nm`` for ``lock_hold_s`` (the torque hand-over is complete).
    * ``oncoming_slip_at_command_rad_s``, ``oncoming_slip_at_engagement_rad_s``: on-coming
      ``slip_clK_rad_s`` (signed, referred to the sub-shift output, where PHYSICS.md §4 quotes
      slips) at ``t_cmd`` and at ``t_kiss_s``.
    * ``stroke_error_at_command`` = ``istroke - istroke_cmd`` at ``t_cmd`` (NaN if
      ``istroke_cmd`` is NaN there).
    * ``missing_signals``: the optional signals that were absent.

    Parameters
    ----------
    result
        The run. Requires ``time_s``, ``tq_out_nm``, ``tq_load_nm``; uses, if present,
        ``cap_clK_nm``, ``tq_clK_nm``, ``slip_clK_rad_s`` of both clutches, ``istroke``,
        ``istroke_cmd`` and a vehicle speed.
    shift
        The shift, usually from :func:`find_shifts`.
    window_before_s
        Length of the before window, s; > 0. Default 0.2 s.
    window_after_s
        Length of the shift window, s; > 0. Default 1.0 s.
    interruption_fraction
        Fraction of the load below which the output torque counts as interrupted; in (0, 1].
        Default 0.2.
    jerk_filter_hz
        Cut-off of the jerk low-pass, Hz; in (0, Nyquist). Default 10 Hz: it passes the ≈ 5 Hz
        range-3 drive-line mode and attenuates the ≈ 15 Hz range-2 one (PHYSICS.md §5 item 8);
        raise it to see that ringing.
    lock_slip_rad_s
        Slip below which the on-coming clutch counts as locked, rad/s; > 0. Default 0.5 rad/s
        (4.8 r/min), about 5 % of the 10.5 rad/s CL2-shaft slip that a 0.05 stroke error gives
        at the 1→2 shift (27 r/min at the sub-shift output, PHYSICS.md §4, times 3.697).
    lock_hold_s
        How long the slip (for ``t_off_unload_s``: the torque) must stay under its threshold,
        s; >= 0. Default 0.02 s.
    kiss_capacity_nm
        Capacity above which the on-coming clutch has kissed, N·m; >= 0. Default 0.
    release_capacity_nm
        Capacity at or below which the off-going clutch counts as released, N·m; >= 0.
        Default 1 N·m (the exponential of PHYSICS.md eq. (24) never reaches 0).
    release_torque_nm
        Transmitted torque at or below which the off-going clutch counts as unloaded, N·m;
        >= 0. Default 1 N·m.

    Returns
    -------
    ShiftMetrics

    Raises
    ------
    InputError
        A required signal is missing or not finite in the windows, a threshold is out of range
        (the message names the argument), the command time is outside the record, or the
        sampling is not uniform.
    """
    where = "shift_metrics"
    check_positive(where, window_before_s=window_before_s, window_after_s=window_after_s,
                    lock_slip_rad_s=lock_slip_rad_s, jerk_filter_hz=jerk_filter_hz)
    check_nonneg(where, lock_hold_s=lock_hold_s, kiss_capacity_nm=kiss_capacity_nm,
                  release_capacity_nm=release_capacity_nm, release_torque_nm=release_torque_nm)
    check_finite(where, interruption_fraction=interruption_fraction)
    if not 0.0 < interruption_fraction <= 1.0:
        raise InputError(f"{where}: interruption_fraction: must be in (0, 1], got "
                         f"{interruption_fraction!r}")
    if not isinstance(shift, ShiftWindow):
        raise InputError(f"{where}: shift: expected a ShiftWindow, got {type(shift).__name__}")
    _require(result, where, _REQUIRED)
    t = np.asarray(result.time_s, dtype=float)
    if len(t) < 3:
        raise InputError(f"{where}: time_s: need at least 3 samples, got {len(t)}")
    dt = _uniform_dt(t, where)
    nyq = 0.5 / dt
    if jerk_filter_hz >= nyq:
        raise InputError(f"{where}: jerk_filter_hz: must be below the Nyquist frequency "
                         f"{nyq:g} Hz, got {jerk_filter_hz!r}")
    t_cmd = shift.t_cmd_s
    eps = 1e-6 * dt
    if not t[0] + dt - eps <= t_cmd <= t[-1] + eps:
        raise InputError(f"{where}: shift: t_cmd_s = {t_cmd!r} s is outside the record "
                         f"(needs a sample before it; record {t[0]!r} … {t[-1]!r} s)")
    i_cmd = int(np.searchsorted(t, t_cmd - eps, "left"))
    i_b0 = int(np.searchsorted(t, t_cmd - window_before_s - eps, "left"))
    i_end = int(np.searchsorted(t, t_cmd + window_after_s + eps, "right")) - 1
    win = slice(i_cmd, i_end + 1)
    tq = np.asarray(result["tq_out_nm"], dtype=float)
    load = np.asarray(result["tq_load_nm"], dtype=float)
    for name, arr in (("tq_out_nm", tq), ("tq_load_nm", load)):
        if not np.all(np.isfinite(arr[i_b0:i_end + 1])):
            raise InputError(f"{where}: {name}: not finite inside the shift's windows")
    missing: list[str] = []

    # -- torque ------------------------------------------------------------------------------
    tw, tqw, ldw = t[win], tq[win], load[win]
    torque_before = float(np.mean(tq[i_b0:i_cmd + 1]))
    k_min, k_max = int(np.argmin(tqw)), int(np.argmax(tqw))
    t_min, t_max = float(tw[k_min]), float(tw[k_max])
    tq_min, tq_max = float(tqw[k_min]), float(tqw[k_max])
    l_at_min, l_at_max = float(ldw[k_min]), float(ldw[k_max])
    interruption = _time_below(tw, tqw - interruption_fraction * ldw)

    # -- jerk --------------------------------------------------------------------------------
    v, v_name = _vehicle_speed_m_s(result)
    if v is None:
        missing.append("v_vehicle_kmh")
        peak_jerk = t_jerk = math.nan
    else:
        peak_jerk, t_jerk = _peak_jerk(t, v, i_cmd, i_end, dt, jerk_filter_hz, where, v_name)

    # -- clutches ----------------------------------------------------------------------------
    on, off = shift.oncoming, shift.offgoing

    def sig(name: str) -> np.ndarray | None:
        if name in result:
            return np.asarray(result[name], dtype=float)
        missing.append(name)
        return None

    cap_on, tq_on, slip_on = sig(f"cap_{on}_nm"), sig(f"tq_{on}_nm"), sig(f"slip_{on}_rad_s")
    cap_off, tq_off, slip_off = (sig(f"cap_{off}_nm"), sig(f"tq_{off}_nm"),
                                 sig(f"slip_{off}_rad_s"))
    e_on = _slip_energy(tw, tq_on, slip_on, win)
    e_off = _slip_energy(tw, tq_off, slip_off, win)

    i_kiss = None if cap_on is None else _first(cap_on > kiss_capacity_nm, i_cmd, i_end)
    t_kiss = math.nan if i_kiss is None else float(t[i_kiss])
    i_lock = None
    if i_kiss is not None and slip_on is not None:
        i_lock = _first_sustained(t, np.abs(slip_on) < lock_slip_rad_s, i_kiss, i_end,
                                  lock_hold_s)
    t_lock = math.nan if i_lock is None else float(t[i_lock])
    i_rel = None
    if cap_off is not None:
        i_off_cmd = int(np.searchsorted(t, shift.t_off_cmd_s - eps, "left"))
        i_rel = _first(cap_off <= release_capacity_nm, i_off_cmd, i_end)
    t_rel = math.nan if i_rel is None else float(t[i_rel])
    i_unl = None
    if tq_off is not None:
        i_unl = _first_sustained(t, np.abs(tq_off) <= release_torque_nm, i_cmd, i_end,
                                 lock_hold_s)
    t_unl = math.nan if i_unl is None else float(t[i_unl])
    slip_cmd = math.nan if slip_on is None else float(slip_on[i_cmd])
    slip_kiss = math.nan if (slip_on is None or i_kiss is None) else float(slip_on[i_kiss])

    # -- stroke ------------------------------------------------------------------------------
    ist, ist_cmd = sig("istroke"), sig("istroke_cmd")
    stroke_err = (math.nan if ist is None or ist_cmd is None
                  else float(ist[i_cmd] - ist_cmd[i_cmd]))

    return ShiftMetrics(
        shift=shift,
        load_nm=float(np.mean(ldw)),
        torque_before_nm=torque_before,
        torque_min_nm=tq_min,
        t_torque_min_s=t_min,
        min_torque_ratio=_ratio(tq_min, l_at_min),
        dip_depth=1.0 - tq_min / torque_before if torque_before > 0 else math.nan,
        interruption_time_s=interruption,
        torque_peak_nm=tq_max,
        t_torque_peak_s=t_max,
        shock=_ratio(tq_max, l_at_max),
        peak_over_load_nm=tq_max - l_at_max,
        peak_to_peak_nm=tq_max - tq_min,
        peak_jerk_m_s3=peak_jerk,
        t_peak_jerk_s=t_jerk,
        slip_energy_on_j=e_on,
        slip_energy_off_j=e_off,
        t_kiss_s=t_kiss,
        t_lockup_s=t_lock,
        shift_duration_s=t_lock - t_cmd,
        t_off_release_s=t_rel,
        t_off_unload_s=t_unl,
        oncoming_slip_at_command_rad_s=slip_cmd,
        oncoming_slip_at_engagement_rad_s=slip_kiss,
        stroke_error_at_command=stroke_err,
        missing_signals=tuple(dict.fromkeys(missing)),
    )


# --------------------------------------------------------------------------------------------
# Whole run
# --------------------------------------------------------------------------------------------

_TABLE_FIELDS: tuple[str, ...] = (
    "min_torque_ratio", "dip_depth", "interruption_time_s", "shock", "peak_to_peak_nm",
    "peak_jerk_m_s3", "shift_duration_s", "slip_energy_on_j", "slip_energy_off_j",
    "stroke_error_at_command",
)


@dataclass(frozen=True, kw_only=True)
class RunMetrics:
    """Metrics of every sub-shift of a run.

    Attributes
    ----------
    shifts : tuple of ShiftMetrics
        One per shift of :func:`find_shifts`, in time order.
    scenario : str or None
        ``meta["scenario"]`` of the run, if any.
    """

    shifts: tuple[ShiftMetrics, ...]
    scenario: str | None = None

    @property
    def min_torque_ratio(self) -> float:
        """Smallest ``min_torque_ratio`` over the shifts (NaN without shifts)."""
        return _nanagg(np.nanmin, [s.min_torque_ratio for s in self.shifts])

    @property
    def max_shock(self) -> float:
        """Largest ``shock`` over the shifts (NaN without shifts)."""
        return _nanagg(np.nanmax, [s.shock for s in self.shifts])

    @property
    def max_interruption_time_s(self) -> float:
        """Longest ``interruption_time_s`` over the shifts, s (NaN without shifts)."""
        return _nanagg(np.nanmax, [s.interruption_time_s for s in self.shifts])

    @property
    def max_peak_jerk_m_s3(self) -> float:
        """Largest ``peak_jerk_m_s3`` over the shifts, m/s³ (NaN without shifts)."""
        return _nanagg(np.nanmax, [s.peak_jerk_m_s3 for s in self.shifts])

    def table(self) -> list[dict[str, Any]]:
        """One row per shift for printing.

        Keys: ``shift`` (``"1→2"``), ``kind``, ``t_cmd_s``, ``off_delay_s`` and the fields
        ``min_torque_ratio``, ``dip_depth``, ``interruption_time_s``, ``shock``,
        ``peak_to_peak_nm``, ``peak_jerk_m_s3``, ``shift_duration_s``, ``slip_energy_on_j``,
        ``slip_energy_off_j``, ``stroke_error_at_command`` (SI values, NaN kept).
        """
        rows = []
        for s in self.shifts:
            row: dict[str, Any] = {"shift": s.shift.label, "kind": s.shift.kind,
                                   "t_cmd_s": s.shift.t_cmd_s,
                                   "off_delay_s": s.shift.off_delay_s}
            row.update({k: getattr(s, k) for k in _TABLE_FIELDS})
            rows.append(row)
        return rows

    def to_dict(self) -> dict[str, Any]:
        """``{"scenario", "summary": {...}, "shifts": [...]}``, NaN as ``None``, JSON-ready."""
        return _jsonable({
            "scenario": self.scenario,
            "summary": {"n_shifts": len(self.shifts),
                        "min_torque_ratio": self.min_torque_ratio,
                        "max_shock": self.max_shock,
                        "max_interruption_time_s": self.max_interruption_time_s,
                        "max_peak_jerk_m_s3": self.max_peak_jerk_m_s3},
            "shifts": [s.to_dict() for s in self.shifts],
        })


def run_metrics(
    result: RunResult,
    *,
    min_off_delay_s: float = 0.0,
    max_off_delay_s: float = 0.5,
    **kw: Any,
) -> RunMetrics:
    """Find the shifts of a run and compute :func:`shift_metrics` for each.

    Parameters
    ----------
    result
        The run.
    min_off_delay_s, max_off_delay_s
        Passed to :func:`find_shifts`.
    **kw
        Thresholds passed to :func:`shift_metrics` (an unknown keyword raises ``TypeError``).

    Returns
    -------
    RunMetrics
    """
    shifts = find_shifts(result, min_off_delay_s=min_off_delay_s,
                         max_off_delay_s=max_off_delay_s)
    scenario = result.meta.get("scenario") if isinstance(result.meta, Mapping) else None
    return RunMetrics(shifts=tuple(shift_metrics(result, s, **kw) for s in shifts),
                      scenario=None if scenario is None else str(scenario))


def events(result: RunResult, *, metrics: RunMetrics | None = None,
           **kw: Any) -> list[dict[str, Any]]:
    """Timeline events of every shift, for a Rerun timeline or a plot.

    Per shift, in this order and skipping events that did not happen (NaN time):
    ``"shift_command"`` (on-coming command), ``"off_command"`` (off-going command), ``"kiss"``
    (``t_kiss_s``), ``"off_release"`` (``t_off_release_s``) and ``"lockup"``
    (``t_lockup_s``). The list is sorted by time (stable).

    Parameters
    ----------
    result
        The run.
    metrics
        Already computed :func:`run_metrics` of ``result``; computed with ``**kw`` if omitted.
    **kw
        Passed to :func:`run_metrics` when ``metrics`` is omitted.

    Returns
    -------
    list of dict
        ``{"t_s": float, "kind": str, "text": str}``.
    """
    if metrics is None:
        metrics = run_metrics(result, **kw)
    elif kw:
        raise InputError(f"events: {', '.join(kw)}: not used when metrics is given")
    out: list[dict[str, Any]] = []
    for m in metrics.shifts:
        s = m.shift
        on, off, lab = s.oncoming.upper(), s.offgoing.upper(), f"{s.label} {s.kind}"
        items = (
            (s.t_cmd_s, "shift_command", f"{lab}: {on} commanded on"),
            (s.t_off_cmd_s, "off_command",
             f"{lab}: {off} commanded off ({1e3 * s.off_delay_s:.0f} ms after)"),
            (m.t_kiss_s, "kiss", f"{lab}: {on} kissing point "
                                 f"(slip {m.oncoming_slip_at_engagement_rad_s:.2f} rad/s)"),
            (m.t_off_release_s, "off_release", f"{lab}: {off} released"),
            (m.t_lockup_s, "lockup", f"{lab}: {on} locked up "
                                     f"({1e3 * m.shift_duration_s:.0f} ms after command)"),
        )
        out += [{"t_s": float(ts), "kind": k, "text": txt} for ts, k, txt in items
                if math.isfinite(ts)]
    out.sort(key=lambda e: e["t_s"])
    return out



# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------


def _require(result: RunResult, where: str, names: tuple[str, ...]) -> None:
    if not isinstance(result, RunResult):
        raise InputError(f"{where}: result: expected a RunResult, got {type(result).__name__}")
    for name in names:
        if name not in result:
            raise InputError(f"{where}: signal {name!r} is required but missing")



def _uniform_dt(t: np.ndarray, where: str) -> float:
    d = np.diff(t)
    dt = float(np.median(d))
    if not dt > 0 or np.max(np.abs(d - dt)) > 1e-6 * dt + 1e-12:
        raise InputError(f"{where}: time_s: must be uniformly sampled and increasing")
    return dt


def _ratio(num: float, den: float) -> float:
    return num / den if den != 0 else math.nan


def _first(mask: np.ndarray, i0: int, i1: int) -> int | None:
    """Index of the first True of ``mask[i0..i1]`` (inclusive), or None."""
    hit = np.flatnonzero(mask[i0:i1 + 1])
    return int(i0 + hit[0]) if len(hit) else None


def _first_sustained(t: np.ndarray, mask: np.ndarray, i0: int, i1: int,
                     hold_s: float) -> int | None:
    """First index j in [i0, i1] with mask True on all samples of [t_j, t_j + hold_s]."""
    m = mask.astype(np.int8)
    # run boundaries of True stretches in the whole record
    edges = np.diff(np.concatenate(([0], m, [0])))
    starts, ends = np.flatnonzero(edges > 0), np.flatnonzero(edges < 0) - 1
    tol = 1e-9 * max(1.0, abs(float(t[-1])))
    for s, e in zip(starts, ends, strict=True):
        if e < i0:
            continue
        s = max(int(s), i0)
        if s > i1:
            break
        if t[e] - t[s] >= hold_s - tol:
            return s
    return None


def _time_below(t: np.ndarray, d: np.ndarray) -> float:
    """Time during which the linear interpolant of ``d`` is negative."""
    if len(t) < 2:
        return 0.0
    d0, d1, h = d[:-1], d[1:], np.diff(t)
    both = (d0 < 0) & (d1 < 0)
    cross = (d0 < 0) != (d1 < 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        f_cross = np.where(d0 < 0, d0 / (d0 - d1), d1 / (d1 - d0))
    frac = np.where(both, 1.0, np.where(cross, f_cross, 0.0))
    return float(np.sum(frac * h))


def _slip_energy(tw: np.ndarray, tq: np.ndarray | None, slip: np.ndarray | None,
                 win: slice) -> float:
    if tq is None or slip is None:
        return math.nan
    p = np.abs(tq[win] * slip[win])
    return float(np.sum(0.5 * (p[1:] + p[:-1]) * np.diff(tw))) if len(tw) > 1 else 0.0


def _meta_param(result: RunResult, section: str, name: str, default: float) -> float:
    try:
        value = result.meta["params"][section][name]
        if isinstance(value, Mapping):
            value = value["value"]
        return float(value)
    except (KeyError, TypeError, ValueError):
        return default


def _vehicle_speed_m_s(result: RunResult) -> tuple[np.ndarray | None, str]:
    if "v_vehicle_kmh" in result:
        return np.asarray(result["v_vehicle_kmh"], dtype=float) * KMH_TO_M_S, "v_vehicle_kmh"
    veh = VehicleParams()
    k = (_meta_param(result, "vehicle", "tire_radius_m", veh.tire_radius_m)
         / _meta_param(result, "vehicle", "final_drive_ratio", veh.final_drive_ratio))
    for name in ("w_vehicle_rad_s", "w_out_rad_s"):
        if name in result:
            return np.asarray(result[name], dtype=float) * k, name
    return None, ""


def _peak_jerk(t: np.ndarray, v: np.ndarray, i_cmd: int, i_end: int, dt: float, fc_hz: float,
               where: str, v_name: str) -> tuple[float, float]:
    pad = int(math.ceil(max(0.5, 10.0 / fc_hz) / dt))
    j0, j1 = max(0, i_cmd - pad), min(len(t) - 1, i_end + pad)
    seg = v[j0:j1 + 1]
    if not np.all(np.isfinite(seg)):
        raise InputError(f"{where}: {v_name}: not finite around the shift")
    b, a = sps.butter(2, fc_hz, fs=1.0 / dt)
    if len(seg) <= 3 * max(len(a), len(b)):
        return math.nan, math.nan
    vf = sps.filtfilt(b, a, seg)
    jerk = np.full(len(seg), np.nan)
    jerk[1:-1] = (vf[2:] - 2.0 * vf[1:-1] + vf[:-2]) / dt**2
    w = jerk[i_cmd - j0:i_end - j0 + 1]
    if not np.any(np.isfinite(w)):
        return math.nan, math.nan
    k = int(np.nanargmax(np.abs(w)))
    return float(abs(w[k])), float(t[i_cmd + k])


def _nanagg(fn: Any, values: list[float]) -> float:
    arr = np.asarray(values, dtype=float)
    if arr.size == 0 or np.all(np.isnan(arr)):
        return math.nan
    return float(fn(arr))


def _json_float(v: float) -> float | None:
    return None if not math.isfinite(v) else float(v)


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, bool | int | str) or obj is None:
        return obj
    if isinstance(obj, float | np.floating):
        return _json_float(float(obj))
    if isinstance(obj, np.integer):
        return int(obj)
    return obj
