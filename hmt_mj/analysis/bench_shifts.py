"""Shift quality from the channels a bench measures, for measured and replayed runs alike.

A bench has no clutch-capacity or clutch-slip sensor (``../shared/MEASUREMENT_FORMAT.md``): it
measures the clutch pressures, the stroke, the HSU pressure and the input and output speeds.
:func:`shift_metrics` needs capacity (the kiss, the off-going release) and slip (the lock-up)
for its timing fields, so here they are estimated from the measured channels with the declared
physics, and the *same* estimate is applied to the measured run and to the model's replay of
it. A comparison of the two then compares like with like (the model's internal slip would be
exact where the bench's estimate is noisy and biased).

* **Capacity** of clutch k: the declared capacity law on its measured pressure,
  ``T_cap = torque_per_pa·(p − p_kiss)`` (PHYSICS.md §1.6, :meth:`~hmt_mj.params.ClutchParams.
  capacity_nm`). The kiss is where it exceeds the capacity of ``kiss_margin_pa`` over the kiss
  pressure: the fill's spring plateau ends just below ``p_kiss``, and a clutch-pressure sensor's
  noise (0.05 bar on the independent bench) would cross ``p_kiss`` itself before the piston
  touches; at the clamp's 0.3–0.4 bar/ms a 0.5 bar margin is 1–2 ms late, on both sides alike.
* **Slip** of range clutch k, referred to the sub-shift output: the measured sub-shift output
  speed (``w_out`` through the engaged direction clutch, FOR +1, REV −1) minus the speed the
  clutch's shaft gives through its range gear (:func:`~hmt_mj.physics.kinematics.shaft_speeds`
  from the input speed and the stroke, the motor slowed by the leakage at the measured HSU
  pressure, :func:`~hmt_mj.physics.kinematics.leakage_motor_slip`, and by the flow that
  compresses the line while that pressure changes, ``(V/β)·dΔP/dt``), averaged over a centred
  ``slip_smooth_s`` window (the stroke's 0.002 noise alone is ±0.3 rad/s at the 1→2 shift, the
  lock-up threshold's order). On the model's own sub-shifts (100 and 300 N·m, with and without
  the off-going delay) the estimate finds the model's lock-up to the sample and its kiss 1 ms
  late (``tests/unit/test_bench_shifts.py``); without the compression term the lock-up of the
  300 N·m shift without delay came 24 ms late.

:func:`shift_agreement` scores a replay against its run shift by shift with the tolerances of
:data:`TOLERANCES`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hmt_mj.analysis.metrics import ShiftMetrics, find_shifts, shift_metrics
from hmt_mj.errors import InputError
from hmt_mj.interface import valve_on
from hmt_mj.io.measurement import MeasuredRun
from hmt_mj.params import Params
from hmt_mj.physics.kinematics import leakage_motor_slip, shaft_speeds
from hmt_mj.sim.result import RunResult
from hmt_mj.units import BAR_TO_PA

__all__ = [
    "TOLERANCES",
    "ShiftAgreement",
    "bench_shift_metrics",
    "bench_signals",
    "replayed_signals",
    "shift_agreement",
]

TOLERANCES: Mapping[str, float] = {"min_torque_ratio": 0.05, "shift_duration_s": 0.010,
                                   "peak_to_peak_rel": 0.15}
"""How closely a replay must reproduce a measured shift before a TCU is claimed on the model
(issue 14 point 5): minimum output-torque ratio within 0.05 (absolute), shift duration (command
to the on-coming clutch's lock-up) within 10 ms, output-torque peak-to-peak within 15 %."""

KISS_MARGIN_PA = 0.5 * BAR_TO_PA
"""Pressure over the kiss pressure at which a bench clutch counts as kissed (module docstring):
ten times the 0.05 bar noise of a clutch-pressure sensor of the independent bench's class."""

SLIP_SMOOTH_S = 0.010
"""Centred moving-mean window of the estimated slip, s (11 samples at 1 kHz)."""

NEEDED = ("time_s", "w_in_rad_s", "istroke", "p_hsu_pa", "w_out_rad_s", "tq_out_nm",
          "tq_load_nm", "cmd_cl1", "cmd_cl2", "cmd_cl3", "cmd_cl4")
"""Channels the estimate and the metrics read (``p_clK_pa`` of the shifting clutches too)."""


def _moving_mean(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving mean over ``n`` samples (odd), the ends over the samples that exist."""
    if n <= 1:
        return x
    k = np.ones(n)
    num = np.convolve(x, k, mode="same")
    den = np.convolve(np.ones_like(x), k, mode="same")
    return num / den


def bench_signals(sig: Mapping[str, Any], p: Params, *, where: str = "bench_signals",
                  slip_smooth_s: float = SLIP_SMOOTH_S) -> dict[str, np.ndarray]:
    """``sig`` with ``cap_clK_nm`` and ``slip_clK_rad_s`` (K = 1–4) estimated from bench channels.

    Parameters
    ----------
    sig
        Signals by name (SI): :data:`NEEDED` and the clutch pressures ``p_clK_pa``; the
        direction from ``cmd_for`` / ``cmd_rev`` (forward when absent).
    p
        The declared physics (capacity law, gears, displacements, leakage).
    where
        Name for error messages (the run).
    slip_smooth_s
        Moving-mean window of the slip estimate, s.

    Raises
    ------
    InputError
        A needed channel is missing (named).
    """
    missing = [c for c in NEEDED if c not in sig]
    if missing:
        raise InputError(f"{where}: shift quality from bench channels needs {missing}")
    out = {k: np.asarray(v, dtype=float) for k, v in sig.items()}
    t = out["time_s"]
    dt = float(np.median(np.diff(t))) if t.size > 1 else 1e-3
    n = max(1, 2 * round(0.5 * slip_smooth_s / dt) + 1)
    fwd = valve_on(out["cmd_for"]) if "cmd_for" in out else np.ones(t.size, dtype=bool)
    rev = valve_on(out["cmd_rev"]) if "cmd_rev" in out else np.zeros(t.size, dtype=bool)
    direction = np.where(rev & ~fwd, -1.0, 1.0)
    w_sub = direction * out["w_out_rad_s"]
    # the motor speed the pump's flow leaves: less the leakage and the flow that compresses
    # the line, (V/β)·dΔP/dt (PHYSICS.md §1.1 eq. (3)), the derivative over the same window
    dp = _moving_mean(out["p_hsu_pa"], n)
    h = p.hsu
    compress = h.line_volume_m3 / h.bulk_modulus_pa * np.gradient(dp, t) / h.disp_motor_m3_rad
    motor_slip = leakage_motor_slip(p, out["p_hsu_pa"]) + compress
    for k in (1, 2, 3, 4):
        side = shaft_speeds(p, out["w_in_rad_s"], out["istroke"], k,
                            motor_slip_rad_s=motor_slip).subshift_out
        out[f"slip_cl{k}_rad_s"] = _moving_mean(w_sub - np.asarray(side, dtype=float), n)
        pc = f"p_cl{k}_pa"
        if pc in out:
            out[f"cap_cl{k}_nm"] = np.asarray(p.clutch.capacity_nm(out[pc]), dtype=float)
    return out


def bench_shift_metrics(sig: Mapping[str, Any], p: Params, *, where: str = "bench",
                        kiss_margin_pa: float = KISS_MARGIN_PA,
                        **kw: Any) -> list[ShiftMetrics]:
    """Shift metrics of every sub-shift in ``sig``, from bench channels (:func:`bench_signals`).

    ``kw`` go to :func:`~hmt_mj.analysis.metrics.shift_metrics`; the kiss threshold is the
    capacity of ``kiss_margin_pa`` over the kiss pressure.
    """
    s = bench_signals(sig, p, where=where)
    v = p.vehicle  # the jerk's vehicle speed from w_out
    res = RunResult(s, {"params": {"vehicle": {"tire_radius_m": v.tire_radius_m,
                                               "final_drive_ratio": v.final_drive_ratio}}})
    kiss = float(p.clutch.torque_per_pa * kiss_margin_pa)
    return [shift_metrics(res, w, kiss_capacity_nm=kiss, **kw) for w in find_shifts(res)]


@dataclass(frozen=True, kw_only=True)
class ShiftAgreement:
    """One shift, measured and replayed, scored against :data:`TOLERANCES`.

    Attributes
    ----------
    label : str
        ``"1->2 at 7.690 s"``.
    measured, replayed : ShiftMetrics
        The same estimate applied to both (:func:`bench_shift_metrics`).
    differences : dict
        replayed − measured: ``min_torque_ratio`` (absolute), ``shift_duration_s`` (s),
        ``peak_to_peak_rel`` (relative to the measured one).
    failures : tuple of str
        The tolerances missed, as sentences (empty: the shift agrees).
    """

    label: str
    measured: ShiftMetrics
    replayed: ShiftMetrics
    differences: dict[str, float]
    failures: tuple[str, ...]

    @property
    def ok(self) -> bool:
        """Whether every tolerance holds."""
        return not self.failures

    def row(self) -> dict[str, Any]:
        """A table row: measured, replayed and their difference for each scored metric."""
        m, r, d = self.measured, self.replayed, self.differences
        return {"shift": self.label,
                "min_ratio_meas": m.min_torque_ratio, "min_ratio_model": r.min_torque_ratio,
                "duration_meas_s": m.shift_duration_s, "duration_model_s": r.shift_duration_s,
                "p2p_meas_nm": m.peak_to_peak_nm, "p2p_model_nm": r.peak_to_peak_nm,
                "p2p_diff": d["peak_to_peak_rel"], "agrees": self.ok}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: the row, the differences, the failures and both metric sets."""
        return {**self.row(), "differences": dict(self.differences),
                "failures": list(self.failures), "measured": self.measured.to_dict(),
                "replayed": self.replayed.to_dict()}


def replayed_signals(run: MeasuredRun, replayed: RunResult) -> dict[str, np.ndarray]:
    """The run's channels with every output the model produces replaced by the model's.

    Inputs (valve commands, load set point, input speed) stay the bench's: the metrics then
    see the same shift windows and loads on both sides.
    """
    sig = {c: np.asarray(run[c], dtype=float) for c in run.channels}
    for c in run.outputs:
        if c in replayed.signals:
            sig[c] = np.asarray(replayed[c], dtype=float)
    return sig


def shift_agreement(run: MeasuredRun, replayed: RunResult, p: Params,
                    tolerances: Mapping[str, float] = TOLERANCES) -> list[ShiftAgreement]:
    """Score the replay of ``run`` shift by shift against the measured shift quality.

    Parameters
    ----------
    run
        The measured run.
    replayed
        The model's replay of it on the run's time base (:func:`hmt_mj.diagnosis.replay.
        replay`).
    p
        The declared physics of the estimate (the replay's parameters).
    tolerances
        As :data:`TOLERANCES`.

    Raises
    ------
    InputError
        A channel the estimate needs is missing, or the two sides do not find the same shifts.
    """
    meas = bench_shift_metrics({c: run[c] for c in run.channels}, p, where=run.name)
    model = bench_shift_metrics(replayed_signals(run, replayed), p, where=f"replay of {run.name}")
    if [m.shift for m in meas] != [m.shift for m in model]:
        raise InputError(f"{run.name}: the replay's shifts differ from the run's")
    out = []
    for m, r in zip(meas, model, strict=True):
        d = {"min_torque_ratio": r.min_torque_ratio - m.min_torque_ratio,
             "shift_duration_s": r.shift_duration_s - m.shift_duration_s,
             "peak_to_peak_rel": (r.peak_to_peak_nm / m.peak_to_peak_nm - 1.0
                                  if m.peak_to_peak_nm > 0 else math.nan)}
        fail = []
        for key, what, unit, scale in (
                ("min_torque_ratio", "minimum torque ratio", "", 1.0),
                ("shift_duration_s", "shift duration", " ms", 1e3),
                ("peak_to_peak_rel", "output-torque peak-to-peak", " %", 100.0)):
            tol = tolerances[key]
            if not abs(d[key]) <= tol:  # NaN fails: an event one side never reached
                fail.append(f"{what}: model − measured {scale * d[key]:+.3g}{unit} "
                            f"(tolerance ±{scale * tol:.3g}{unit})")
        s = m.shift
        out.append(ShiftAgreement(label=f"{s.from_range}->{s.to_range} at {s.t_cmd_s:.3f} s",
                                  measured=m, replayed=r, differences=d,
                                  failures=tuple(fail)))
    return out
