"""Open-loop replay of a measured bench run through the model, and the per-channel error.

A replay feeds the run's *inputs* (``role == "input"`` in :data:`hmt_mj.io.measurement.CHANNELS`)
to the model from the run's declared initial state:

* ``w_in_rad_s`` is the input shaft's measured speed, which the bench's traction motor held
  with its speed loop. The model's drive is that loop (:class:`hmt_mj.params.DriveParams`: PI,
  with the rotor's inertia on the motor side of the input-torque sensor). Its set point is the
  measured speed low-pass filtered at :data:`SET_POINT_CUTOFF_HZ` (zero-phase 2nd-order
  Butterworth): what the bench was asked to hold. The dips and recoveries at each shift are
  left for the model's loop to make from the model's own load, so the replayed input speed and
  input torque are both outputs of the model, and at a lock-up (where the whole drivetrain is
  geared to the input shaft and the output torque follows the input's acceleration) the model's
  acceleration comes from its loads, not from differentiating a noisy speed. With a
  proportional loop alone (``drive.integral_gain_nm_rad`` = 0) the set point is instead the
  measured speed plus the droop the measured input torque needs, ``w_set = w_meas +
  tq_in_meas/k_v``, both filtered at :data:`W_IN_CUTOFF_HZ`. ``tq_load_nm`` is the
  dynamometer's load torque set point. Both are linearly interpolated onto the plant grid;
* ``u_stroke`` (the swash-plate valve command the bench TCU actually sent) and the on/off valve
  commands ``cmd_cl1`` … ``cmd_rev`` are played back by :class:`ReplayTcu` with a zero-order
  hold at the run's sample times. With ``sim.replay_stroke_cutoff_hz`` > 0 the plate is the
  measured one instead: the measured ``istroke``, low-pass filtered at that cutoff
  (zero-phase 2nd-order Butterworth), is the HSU's stroke
  (:class:`hmt_mj.plant.swash.PrescribedStroke`), and ``u_stroke`` drives nothing. The
  open-loop plate drifts from the bench's by up to 1.3e-3 of stroke over a sub-shift run, and
  the leakage coefficient reads that drift (docs/diagnosis.md); the measured plate removes it,
  at the price of the plate's own effects (``swash_rate_limit``), which it cannot show;
* the rig's declared ``vehicle_inertia_kgm2`` and ``line_pressure_bar`` replace the parameter
  set's (:func:`rig_params`).

The model's outputs are then resampled (linear interpolation) onto the run's time base and
compared with the measured *outputs* channel by channel (:func:`compare`):

* ``rms``: root mean square of the residual ``r = measured - model``, in the channel's SI unit;
* ``nrms``: ``rms`` divided by the channel's *span*, the 0.5–99.5 percentile range of the
  measured signal, floored at the channel's noise scale (:data:`SPAN_FLOOR`: 0.5 bar, 5 N·m,
  5 r/min, 0.01 stroke) so that a channel that stays flat (an open clutch) is not divided by
  its sensor noise;
* ``nccp``: :func:`hmt_mj.physics.hysteresis.nccp` of measured and model (1 is a perfect match;
  gain-sensitive);
* ``max``: the largest absolute residual, SI.
"""

from __future__ import annotations

import bisect
import dataclasses
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from hmt_mj.errors import InputError
from hmt_mj.interface import CLUTCH_NAMES, Command, Observation, valve_on
from hmt_mj.io.measurement import CHANNELS, MeasuredRun, output_si_name
from hmt_mj.params import Params
from hmt_mj.physics.hysteresis import nccp, rms
from hmt_mj.sim.loop import InitialState
from hmt_mj.sim.result import RunResult
from hmt_mj.sim.rig import run_rig
from hmt_mj.units import BAR_TO_PA, RPM_TO_RAD_S, display_of_si_unit

__all__ = [
    "FIT_CHANNELS",
    "OUTPUT_CHANNELS",
    "REPLAYED_INPUTS",
    "SPAN_FLOOR",
    "ChannelError",
    "ReplayTcu",
    "compare",
    "initial_state",
    "rig_params",
    "replay",
    "replay_params",
    "resample",
    "smooth_speed",
]

SETTLE_S = 0.15
"""Pre-roll of a replay, s. The model's computed initial steady state ignores the effects'
state (a pressure-dependent leakage, a wound-up compliance, the line-sag supply), so it starts
slightly off the measured steady state and its start-up transient (≈ 0.1 s) would enter the
residual; during the pre-roll it settles on the run's first set points."""


W_IN_CUTOFF_HZ = 25.0
"""Cut-off of the zero-phase low-pass applied to the measured input speed and torque when the
drive is a proportional speed loop alone (``drive.integral_gain_nm_rad`` = 0), Hz."""

SET_POINT_CUTOFF_HZ = 1.0
"""Cut-off of the zero-phase low-pass that turns the measured input speed into the PI speed
loop's set point, Hz: it keeps what the bench's operator or TCU asked for (the bench runs hold
a constant speed) and leaves out the dips and recoveries that the drive's own loop makes at each
shift (≈ 60 ms), which the replay's loop must make itself."""

MEASURED_STROKE_CUTOFF_HZ = 2.0
"""The cut-off a replay on the measured stroke uses unless told otherwise
(``sim.replay_stroke_cutoff_hz``; ``hmt-mj diagnose --measured-stroke``), Hz: the sub-shift
runs hold the stroke through the shift, and 2 Hz leaves 1.3e-4 of the stroke sensor's 0.002
noise (INDEX.md), below the open-loop plate's drift (up to 1.3e-3, docs/diagnosis.md)."""

VALVE_CHANNELS: tuple[str, ...] = tuple(f"cmd_{c.lower()}" for c in CLUTCH_NAMES)
"""Valve command channels in :data:`hmt_mj.interface.CLUTCH_NAMES` order."""

OUTPUT_CHANNELS: tuple[str, ...] = tuple(s.si_name for s in CHANNELS if s.role == "output")
"""The measured channels a replay compares with (SI names)."""

REPLAYED_INPUTS: tuple[str, ...] = ("w_in_rad_s",)
"""Input channels whose replayed value is the model's own, so that a calibration may fit them:
the drive's PI loop holds a set point made from the measured input speed low-passed at
:data:`SET_POINT_CUTOFF_HZ`, and the dips and recoveries at each shift are the model's. Fitted,
they identify the bench's speed loop (docs/diagnosis.md, "The bench's speed loop"). Not in a
replay's default comparison (:func:`compare`): only where a user names them."""

FIT_CHANNELS: tuple[str, ...] = OUTPUT_CHANNELS + REPLAYED_INPUTS
"""Every channel a calibration or a diagnosis can fit, in the order their tables use."""

_REPLAYED_SPECS = tuple(s for s in CHANNELS if s.si_name in REPLAYED_INPUTS)
_REPLAYED_BY_NAME: Mapping[str, str] = {
    n: s.si_name for s in _REPLAYED_SPECS for n in (s.column, s.si_name)}


def fit_si_name(name: str, label: str) -> str:
    """Return the SI name of ``name``, a measured output or a replayed input (file column or SI).

    Anything else is refused with a message that starts with ``label``.
    """
    if name in _REPLAYED_BY_NAME:
        return _REPLAYED_BY_NAME[name]
    try:
        return output_si_name(name, label)
    except InputError as exc:
        cols = ", ".join(s.column for s in _REPLAYED_SPECS)
        raise InputError(f"{exc}; of the inputs, {cols} can be fitted too (the replay's speed "
                         "loop makes it the model's own)") from None

SPAN_FLOOR: Mapping[str, float] = {
    "istroke": 0.01,
    "p_": 0.5 * BAR_TO_PA,
    "tq_": 5.0,
    "w_": 5.0 * RPM_TO_RAD_S,
}
"""Smallest span used to normalise a channel's RMS error, by name prefix (SI units)."""


def span_floor(channel: str) -> float:
    """The smallest span of ``channel`` that counts as a signal (its sensor resolution), SI."""
    for prefix, v in SPAN_FLOOR.items():
        if channel.startswith(prefix):
            return v
    return 1e-12


class ReplayTcu:
    """A controller that plays back a run's stroke-valve and clutch-valve commands.

    Zero-order hold at the run's sample times: at time ``t`` it commands the last sample with
    ``time_s <= t``. A missing valve column holds the valve state of the initial state; a
    missing ``u_stroke`` holds ``u0``.

    Parameters
    ----------
    run : MeasuredRun
        The run whose input columns are played back.
    period_s : float
        Call period, s (the plant period, so that every sample is seen).
    initial_valves : sequence of int
        Valve states (CL1–CL4, FOR, REV) used for missing valve columns.
    u0 : float
        Stroke-valve command used when the run has no ``u_stroke`` column.
    """

    STATES: dict[int, str] = {0: "replay"}

    def __init__(self, run: MeasuredRun, *, period_s: float = 1e-3,
                 initial_valves: Sequence[int] = (0, 0, 0, 0, 0, 0), u0: float = 0.0) -> None:
        self.period_s = float(period_s)
        self._t = [float(x) for x in run.time_s]
        n = len(self._t)
        self._u = ([float(x) for x in run["u_stroke"]] if run.has("u_stroke")
                   else [float(u0)] * n)
        self._istroke_cmd = ([float(x) for x in run["istroke_cmd"]] if run.has("istroke_cmd")
                             else [math.nan] * n)
        cols = []
        for k, name in enumerate(VALVE_CHANNELS):
            if run.has(name):
                cols.append(np.asarray(run[name]).round().astype(int))
            else:
                cols.append(np.full(n, int(initial_valves[k]), dtype=int))
        # one list per run of equal valve rows, and its range (the highest range valve on): the
        # playback hands a new valve list to the plant only where the valves change
        self._valves: list[list[int]] = []
        self._range: list[int] = []
        for row in np.column_stack(cols).tolist():
            if not self._valves or row != self._valves[-1]:
                rng = 0
                for k in range(4):
                    if row[k]:
                        rng = k + 1
                self._valves.append(row)
                self._range.append(rng)
            else:
                self._valves.append(self._valves[-1])
                self._range.append(self._range[-1])
        self.events: list[dict[str, Any]] = []
        self.reset()

    def reset(self) -> None:
        """Nothing to reset: the playback is a pure function of time."""
        self._cmd = Command()
        self._row: list[int] | None = None
        self._i = 0

    def step(self, t_s: float, obs: Observation) -> Command:
        """Return the run's commands at ``t_s`` (ZOH)."""
        # the sample at t_s: the last with t <= t_s (calls go forward: look from the last one)
        t, i, x = self._t, self._i, t_s + 1e-9
        if t[i] <= x and (i + 1 == len(t) or t[i + 1] > x):
            pass
        elif i + 2 < len(t) and t[i + 1] <= x < t[i + 2]:
            i += 1
        else:
            i = max(bisect.bisect_right(t, x) - 1, 0)
        self._i = i
        c = self._cmd
        c.u_stroke = self._u[i]
        c.istroke_cmd = self._istroke_cmd[i]
        row = self._valves[i]
        if row is not self._row:
            self._row = row
            c.valves = list(row)
            c.range = self._range[i]
        return c


def initial_state(run: MeasuredRun) -> InitialState:
    """The simulation's :class:`hmt_mj.sim.loop.InitialState` from the run's declared one.

    A missing ``initial.istroke`` falls back to the first measured ``istroke`` sample (or 0); a
    missing range or direction to the first valve commands.
    """
    ini = run.description.initial
    rng = ini.range
    if rng is None:
        rng = 0
        for k in range(4):
            name = VALVE_CHANNELS[k]
            if run.has(name) and valve_on(run[name][0]):
                rng = k + 1
    if ini.direction is not None:
        direction = {"forward": 1, "reverse": -1, "neutral": 0}[ini.direction]
    elif run.has("cmd_for") and valve_on(run["cmd_for"][0]):
        direction = 1
    elif run.has("cmd_rev") and valve_on(run["cmd_rev"][0]):
        direction = -1
    else:
        direction = 0
    if ini.istroke is not None:
        s0 = float(ini.istroke)
    elif run.has("istroke"):
        s0 = float(np.clip(run["istroke"][0], -1.0, 1.0))
    else:
        s0 = 0.0
    # the plate's hysteresis memory: consistent with the first command and the initial stroke
    # (the bench's history is unknown; a monotone approach from 0 with the recorded command
    # started the bench's -0.72 stroke 0.0025 off, which a calibration absorbed in C_L)
    u0 = float(np.clip(run["u_stroke"][0], -1.0, 1.0)) if run.has("u_stroke") else None
    return InitialState(range=int(rng), direction=direction, istroke=s0, u_stroke=u0)


def rig_params(run: MeasuredRun, params: Params) -> Params:
    """``params`` with the rig's declared vehicle inertia and line pressure applied.

    The vehicle inertia is matched by scaling ``vehicle.mass_kg`` (the other vehicle values
    set the speed conversion and are left alone). The rig emulates its declared inertia times
    ``vehicle.rig_inertia_scale`` (1 unless a calibration declares the rig's tolerance).
    """
    rig = run.description.rig
    over: dict[str, dict[str, Any]] = {}
    if rig.vehicle_inertia_kgm2 is not None:
        v = params.vehicle
        j = v.inertia_at_output_kgm2
        target = rig.vehicle_inertia_kgm2 * v.rig_inertia_scale
        if abs(j - target) > 1e-6 * j:
            mass = (target * v.final_drive_ratio**2 - v.wheel_inertia_kgm2) / (
                v.tire_radius_m**2)
            over["vehicle"] = {"mass_kg": mass}
    if rig.line_pressure_pa is not None and abs(
            params.supply.line_pressure_pa - rig.line_pressure_pa) > 1.0:
        over["supply"] = {"line_pressure_pa": rig.line_pressure_pa}
    return params.replace(over, origin=f"run {run.name!r}: rig") if over else params


def resample(result: RunResult, t_s: np.ndarray) -> RunResult:
    """Every signal of ``result`` linearly interpolated onto the time base ``t_s`` (s)."""
    t = result.time_s
    sig = {"time_s": np.asarray(t_s, dtype=float).copy()}
    for k, v in result.signals.items():
        if k != "time_s":
            sig[k] = np.interp(t_s, t, np.asarray(v, dtype=float))
    return RunResult(sig, dict(result.meta))


MIN_REPLAY_SAMPLES = 16
"""Fewest samples a run must have to be replayed (15 plant periods at the bench's 1 kHz).

:func:`smooth_speed` returns the measured input speed *unfiltered* below 16 samples (its
zero-phase 2nd-order Butterworth pads 9 samples at each end, which must lie inside the run).
A shorter run would drive the model's speed loop with raw sensor noise as its set point, so its
residual would measure that noise, not the model."""


def replay_params(params: Params) -> Params:
    """``params`` as a replay steps them: ``sim.replay_dt_s``, ``replay_noslip_iterations``.

    A replay is judged by its residual against a bench, whose noise and model error are far
    above the discretisation error of the replay step (docs/timestep.md); the closed-loop runs
    whose shift metrics are compared at 0.5 % keep the finer ``sim.dt_s``.

    Raises
    ------
    InputError
        If ``sim.replay_dt_s`` does not divide the plant period ``sim.plant_dt_s``.
    """
    s = params.sim
    if s.replay_dt_s == s.dt_s and s.replay_noslip_iterations == s.noslip_iterations:
        return params
    n = s.plant_dt_s / s.replay_dt_s
    if abs(n - round(n)) > 1e-9 * n:
        raise InputError(f"sim.replay_dt_s: {s.replay_dt_s} s does not divide the plant period "
                         f"sim.plant_dt_s = {s.plant_dt_s} s (a replay steps MuJoCo a whole "
                         "number of times per plant period)")
    return params.replace({"sim": {"dt_s": s.replay_dt_s,
                                   "noslip_iterations": s.replay_noslip_iterations}},
                          origin="sim.replay_dt_s")


def replay(run: MeasuredRun, params: Params | None = None, *, hm: Any = None,
           apply_rig: bool = True, name: str | None = None,
           settle_s: float = SETTLE_S) -> RunResult:
    """Feed a run's inputs open-loop to the model; return its outputs on the run's time base.

    Parameters
    ----------
    run : MeasuredRun
        The measured run (its inputs and declared initial state are used).
    params : Params, optional
        The model's parameters (default: the nominal set). Effects switched on in it apply.
        MuJoCo steps at ``sim.replay_dt_s`` (:func:`replay_params`), not ``sim.dt_s``.
    hm : HmtModel, optional
        A compiled model of exactly these parameters at the replay timestep (saves the build;
        must not be shared by concurrent runs).
    apply_rig : bool
        Whether to apply the rig's declared values (:func:`rig_params`).
    name : str, optional
        Scenario name of the result (default ``replay:<run name>``).
    settle_s : float
        Pre-roll before the run's first sample with every input held at its first value
        (default :data:`SETTLE_S`); dropped from the result.

    Returns
    -------
    RunResult
        The model's signals resampled onto ``run.time_s`` (s); ``meta["replay_of"]`` names the
        run.

    Raises
    ------
    InputError
        If the run has no ``w_in_rad_s`` or ``tq_load_nm`` input, or too few samples.
    SimulationError
        If MuJoCo warned or reset.
    """
    if not isinstance(run, MeasuredRun):
        raise InputError(f"replay: run must be a MeasuredRun, got {type(run).__name__}")
    for need in ("w_in_rad_s", "tq_load_nm"):
        if not run.has(need):
            raise InputError(f"replay: run {run.name!r}: input channel {need!r} is missing; a "
                             "replay needs the bench's speed and load set points")
    if len(run) < MIN_REPLAY_SAMPLES:
        raise InputError(f"replay: run {run.name!r}: {len(run)} samples, too short for a replay; "
                         f"at least MIN_REPLAY_SAMPLES = {MIN_REPLAY_SAMPLES} are needed "
                         "(smooth_speed cannot low-pass filter a shorter input speed, and the "
                         "model's speed loop would replay its sensor noise)")
    p = replay_params(params if params is not None else Params())
    if apply_rig:
        p = rig_params(run, p)
    init = initial_state(run)
    plant_dt = p.sim.plant_dt_s
    t_run = np.asarray(run.time_s, dtype=float)
    t0 = float(t_run[0])
    duration = float(t_run[-1] - t0)
    n_pre = max(round(settle_s / plant_dt), 0)
    n = round(duration / plant_dt) + 1 + n_pre
    t0_sim = t0 - n_pre * plant_dt
    grid = t0_sim + np.arange(n) * plant_dt  # np.interp holds the first sample before t0
    if not p.drive.droops:  # PI: the set point only (module docstring)
        w_set = smooth_speed(np.asarray(run["w_in_rad_s"]), run.sample_rate_hz,
                             SET_POINT_CUTOFF_HZ)
    else:
        w_set = smooth_speed(np.asarray(run["w_in_rad_s"]), run.sample_rate_hz)
        if run.has("tq_in_nm"):  # the droop the measured torque needs
            w_set = w_set + smooth_speed(np.asarray(run["tq_in_nm"]), run.sample_rate_hz) / (
                p.drive.speed_gain_nm_s_rad)
    w_in = np.interp(grid, t_run, w_set)
    tq_load = np.interp(grid, t_run, run["tq_load_nm"])
    stroke = None
    cutoff = p.sim.replay_stroke_cutoff_hz
    if cutoff > 0.0:  # the measured plate (SimParams.replay_stroke_cutoff_hz)
        if not run.has("istroke"):
            raise InputError(f"replay: run {run.name!r}: sim.replay_stroke_cutoff_hz = "
                             f"{cutoff:g} Hz replays the measured stroke, but the run has no "
                             "'istroke' channel")
        s_meas = smooth_speed(np.asarray(run["istroke"], dtype=float), run.sample_rate_hz,
                              cutoff)
        stroke = np.interp(grid, t_run, s_meas)  # PrescribedStroke clips to the end stops
        init = dataclasses.replace(init, istroke=float(stroke[0]))
    tcu = ReplayTcu(run, period_s=plant_dt, initial_valves=init.engaged(), u0=0.0)
    # The run's time base may not start at 0: the controller sees run time.
    shifted = _Shifted(tcu, t0_sim) if t0_sim != 0.0 else tcu
    r = run_rig(p, shifted, duration_s=(n - 1) * plant_dt, initial=init, w_in_rad_s=w_in,
                tq_load_nm=tq_load, istroke=stroke, name=name or f"replay:{run.name}",
                meta={"replay_of": run.name}, model=hm)
    sig = dict(r.signals)
    sig["time_s"] = np.asarray(r.time_s) + t0_sim
    return resample(RunResult(sig, r.meta), t_run)


def smooth_speed(w: np.ndarray, fs_hz: float, cutoff_hz: float = W_IN_CUTOFF_HZ) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass of a measured input signal.

    The input speed (the set point of the model's speed loop), the input torque that sets a
    proportional loop's droop, and the stroke of a replay on the measured plate
    (``sim.replay_stroke_cutoff_hz``).
    """
    from scipy import signal

    if cutoff_hz <= 0 or cutoff_hz >= 0.5 * fs_hz or w.size < MIN_REPLAY_SAMPLES:
        return w
    b, a = signal.butter(2, cutoff_hz / (0.5 * fs_hz))
    return signal.filtfilt(b, a, w, padtype="constant" if w.size < 30 else "odd",
                           padlen=min(3 * max(len(a), len(b)), w.size - 1))


class _Shifted:
    """Wraps a controller so that it sees ``t + t0``."""

    def __init__(self, inner: ReplayTcu, t0: float) -> None:
        self.inner, self.t0, self.period_s = inner, t0, inner.period_s
        self.STATES, self.events = inner.STATES, inner.events

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t_s: float, obs: Observation) -> Command:
        return self.inner.step(t_s + self.t0, obs)


@dataclass(frozen=True, kw_only=True)
class ChannelError:
    """The error of one channel of a replay (residual ``r = measured - model``).

    Attributes
    ----------
    channel : str
        SI channel name.
    unit : str
        SI unit of ``rms`` and ``max``.
    rms : float
        RMS of the residual, SI.
    nrms : float
        ``rms`` / span (see the module docstring), dimensionless.
    nccp : float
        Normalised cross-correlation power of measured and model (NaN if both are zero).
    max : float
        Largest absolute residual, SI.
    span : float
        The normalising span, SI.
    n : int
        Number of samples compared.
    """

    channel: str
    unit: str
    rms: float
    nrms: float
    nccp: float
    max: float
    span: float
    n: int

    def to_dict(self) -> dict[str, Any]:
        """Plain dict (JSON-ready)."""
        return asdict(self)


_UNIT = {s.si_name: s.si_unit for s in CHANNELS}


def channel_span(channel: str, measured: np.ndarray) -> float:
    """The normalising span of a channel: 0.5–99.5 % range of ``measured``, floored (SI)."""
    lo, hi = np.percentile(measured, [0.5, 99.5])
    return max(float(hi - lo), span_floor(channel))


def compare(run: MeasuredRun, result: RunResult, channels: Iterable[str] | None = None,
            *, mask: np.ndarray | None = None) -> list[ChannelError]:
    """Per-channel error of a model result against a measured run.

    Parameters
    ----------
    run : MeasuredRun
        The measurement.
    result : RunResult
        The model, on ``run.time_s`` (as :func:`replay` returns it).
    channels : iterable of str, optional
        SI channel names (default: every output channel both carry, :data:`OUTPUT_CHANNELS`).
    mask : ndarray of bool, optional
        Only these samples are compared.

    Returns
    -------
    list of ChannelError
    """
    if len(result.time_s) != len(run) or not np.allclose(result.time_s, run.time_s):
        raise InputError(f"compare: result is not on run {run.name!r}'s time base; use "
                         "replay() or resample()")
    names = list(channels) if channels is not None else [
        c for c in OUTPUT_CHANNELS if run.has(c) and c in result]
    out = []
    for c in names:
        if not run.has(c):
            raise InputError(f"compare: run {run.name!r} has no channel {c!r}")
        y = np.asarray(run[c], dtype=float)
        m = np.asarray(result[c], dtype=float)
        if mask is not None:
            y, m = y[mask], m[mask]
        r = y - m
        span = channel_span(c, y)
        e = rms(r)
        try:
            nc = nccp(y, m)
        except InputError:
            nc = math.nan
        out.append(ChannelError(channel=c, unit=_UNIT.get(c, "?"), rms=e, nrms=e / span,
                                nccp=nc, max=float(np.max(np.abs(r))), span=span, n=len(r)))
    return out


def error_rows(errors: Sequence[ChannelError]) -> list[dict[str, Any]]:
    """Table rows (for :func:`hmt_mj.cli.output.print_table`), pressures in bar, speeds in r/min."""
    rows = []
    for e in errors:
        f, u = display_of_si_unit(e.unit)
        rows.append({"channel": e.channel, "unit": u, "rms": e.rms * f, "nrms": e.nrms,
                     "nccp": e.nccp, "max": e.max * f})
    return rows
