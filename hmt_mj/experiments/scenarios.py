"""The paper's experiments and the project's first runs, as named scenarios.

A scenario wires a controller from ``controllers/`` into :func:`hmt_mj.sim.loop.simulate` with the
bench set points of one experiment, and computes the experiment's metrics from the result. Some
scenarios run more than one variant (with and without the hysteresis compensator): their outcome
holds every run by label, and a metrics table row per run.

``hmt-mj scenarios`` lists them; ``hmt-mj run NAME`` runs one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hmt_mj.analysis.identify import identify_mpi
from hmt_mj.analysis.metrics import events, run_metrics
from hmt_mj.controllers.preload import PreloadTcu
from hmt_mj.controllers.shift import LaunchTcu, SubShiftTest
from hmt_mj.controllers.stroke import (
    OpenLoopStroke,
    StrokeControl,
    StrokeTracking,
    pi_gains_from_servo,
)
from hmt_mj.errors import InputError
from hmt_mj.params import Params
from hmt_mj.physics.hysteresis import MPIModel, mpi_from_params, nccp, rms
from hmt_mj.physics.kinematics import speed_ratio, stroke_for_speed, sync_stroke
from hmt_mj.sim.loop import InitialState
from hmt_mj.sim.result import RunResult
from hmt_mj.sim.rig import run_rig
from hmt_mj.units import RPM_TO_RAD_S

TCU_PERIOD_S = 0.01
"""Stroke-control TCU period, s: the bench's 10 ms (the bench runs' u_stroke is a 10 ms ZOH;
PHYSICS.md §3.3 proposes 10 ms for the controller)."""

OPEN = [0, 0, 0, 0, 0, 0]
"""All clutches open (the stroke tests: HSU unloaded)."""


@dataclass(frozen=True, kw_only=True)
class Outcome:
    """What a scenario produced: its runs by label and a metrics row per run."""

    runs: dict[str, RunResult]
    metrics: dict[str, dict[str, Any]]
    notes: list[str] = field(default_factory=list)

    def shift_table(self) -> list[dict[str, Any]]:
        """One row per shift of every run (the shift-quality table), empty if none shifted."""
        rows = []
        for label, r in self.runs.items():
            tcu = r.meta.get("tcu_events", r.meta.get("events", []))
            if not any(e.get("kind") == "shift_command" for e in tcu):
                continue
            holds = [e.get("t_stroke_hold_s") for e in tcu
                     if e.get("kind") == "shift_command" and "t_stroke_hold_s" in e]
            for k, row in enumerate(run_metrics(r).table()):
                rows.append({"run": label, **row,
                             "t_stroke_hold_s": holds[k] if k < len(holds) else None})
        return rows


@dataclass(frozen=True, kw_only=True)
class Scenario:
    """A named experiment."""

    name: str
    description: str
    reference: str
    run: Callable[[Params], Outcome]


INTERRUPTION_FRACTION = 0.3
"""A shift whose output torque falls below this fraction of the load is flagged on the
timeline as a violation (the launch requirement of issue 4)."""


def annotate(r: RunResult) -> RunResult:
    """The run with its shift events and metric violations in ``meta``, for the timeline.

    Events: the metrics' kiss, release and lock-up next to the TCU's own decisions.
    """
    tcu = [e for e in r.meta.get("events", []) if e.get("kind") in ("stroke_hold_end",)]
    if not any(k.startswith("cmd_cl") for k in r.names):
        return r
    try:
        rm = run_metrics(r)
    except Exception:  # noqa: BLE001 - a run without shifts has no shift timeline
        return r
    evs = sorted(events(r, metrics=rm) + tcu, key=lambda e: e["t_s"])
    viol = []
    for m in rm.shifts:
        if m.min_torque_ratio < INTERRUPTION_FRACTION:
            viol.append({"t_s": m.t_torque_min_s, "metric": "min_torque_ratio",
                         "text": f"{m.shift.label}: output torque {m.torque_min_nm:.0f} N·m = "
                                 f"{100 * m.min_torque_ratio:.0f} % of the load (< "
                                 f"{100 * INTERRUPTION_FRACTION:.0f} %)"})
    return RunResult(r.signals, {**r.meta, "events": evs, "violations": viol,
                                 "tcu_events": list(r.meta.get("events", []))})


def _tri(t: np.ndarray | float, period_s: float, lo: float, hi: float) -> Any:
    """Triangle wave from ``lo`` up to ``hi`` and back, one period ``period_s``, starting at lo."""
    ph = np.mod(np.asarray(t, dtype=float), period_s) / period_s
    return lo + (hi - lo) * (1.0 - np.abs(2.0 * ph - 1.0))


def hysteresis_ramp_command(t: Any, amplitudes: tuple[float, ...] = (1.0, 0.8, 0.6, 0.4),
                            period_s: float = 40.0) -> Any:
    """The paper's Fig 6 test command: ramps 0 → A → 0 with A decreasing each period."""
    t = np.asarray(t, dtype=float)
    k = np.minimum((t // period_s).astype(int), len(amplitudes) - 1)
    amp = np.asarray(amplitudes)[k]
    return amp * _tri(t, period_s, 0.0, 1.0)


def servo_of(p: Params) -> tuple[float, float]:
    """The TCU's servo model (ω_n, ζ), from the parameter set it was calibrated with."""
    return (p.swash.servo_wn_rad_s, p.swash.servo_zeta)


def servo_lag_s(p: Params) -> float:
    """Ramp-following lag of the swash-plate servo, 2ζ/ω_n, s (the TCU's lag feedforward)."""
    return 2.0 * p.swash.servo_zeta / p.swash.servo_wn_rad_s


def stroke_control(p: Params, istroke0: float, *, compensated: bool = True,
                   mpi: MPIModel | None = None) -> StrokeControl:
    """The project's stroke controller for rig ``p``.

    Servo-derived PI (see :mod:`hmt_mj.controllers.stroke`), servo-lag feedforward, and the inverse
    of ``mpi`` (default: the rig's own hysteresis model) unless ``compensated`` is false.
    """
    kp, ki = _stroke_pi(p)
    inv = (mpi or mpi_from_params(p.swash)) if compensated else None
    return StrokeControl(inv, kp, ki, TCU_PERIOD_S, istroke0=istroke0, lag_s=servo_lag_s(p),
                         servo=servo_of(p))


def _stroke_pi(p: Params) -> tuple[float, float]:
    return pi_gains_from_servo(p.swash.servo_wn_rad_s, p.swash.servo_zeta)


def stroke_run(p: Params, name: str, reference: Callable[[float], float], duration_s: float,
               *, compensated: bool, mpi: MPIModel | None = None) -> RunResult:
    """A stroke-tracking run following ``reference``: HSU unloaded, 2000 r/min, clutches open."""
    ctl = stroke_control(p, reference(0.0), compensated=compensated, mpi=mpi)
    tcu = StrokeTracking(reference, ctl, OPEN)
    return run_rig(p, tcu, duration_s=duration_s,
                    initial=InitialState(range=0, direction=0, istroke=reference(0.0)),
                    w_in_rad_s=2000.0 * RPM_TO_RAD_S, tq_load_nm=0.0, name=name,
                    meta={"compensated": compensated, "ctrl_states": tcu.STATES})


def _tracking_metrics(r: RunResult, t0: float = 0.0) -> dict[str, Any]:
    m = r.time_s >= t0
    e = r["istroke"][m] - r["istroke_cmd"][m]
    return {"rms_error": rms(e), "max_abs_error": float(np.max(np.abs(e))),
            "nccp": nccp(r["istroke_cmd"][m], r["istroke"][m]),
            "wall_time_s": r.meta["wall_time_s"]}


# ---------------------------------------------------------------------------------------------
# Issue 2: the first HMT run
# ---------------------------------------------------------------------------------------------

def _range1_ramp(p: Params) -> Outcome:
    """Input 1600 r/min in range 1, stroke ramp 0.87 → 1–2 sync point, 120 N·m."""
    s_sync = sync_stroke(p, 1, 2)
    s0, t_ramp0, t_ramp1, dur = 0.87, 1.0, 9.0, 10.0

    def ref(t: float) -> float:
        x = min(max((t - t_ramp0) / (t_ramp1 - t_ramp0), 0.0), 1.0)
        return s0 + (s_sync - s0) * x

    ctl = stroke_control(p, s0)
    tcu = StrokeTracking(ref, ctl, [1, 0, 0, 0, 1, 0])
    w_in = 1600.0 * RPM_TO_RAD_S
    r = run_rig(p, tcu, duration_s=dur, initial=InitialState(range=1, direction=1,
                 istroke=s0), w_in_rad_s=w_in, tq_load_nm=120.0, name="range1-ramp",
                 meta={"ctrl_states": tcu.STATES})
    end = r.time_s >= dur - 0.5
    sr_model = float(np.mean(r["w_vehicle_rad_s"][end] / p.vehicle.final_drive_ratio
                             / r["w_in_rad_s"][end]))
    s_end = float(np.mean(r["istroke"][end]))
    sr_ideal = float(speed_ratio(p, s_end, 1))
    ramp = (r.time_s > t_ramp0 + 0.5) & (r.time_s < t_ramp1)
    metrics = {
        "final_speed_kmh": float(np.mean(r["v_vehicle_kmh"][end])),
        "final_istroke": s_end,
        "sync_istroke": s_sync,
        "speed_ratio_model": sr_model,
        "speed_ratio_ideal": sr_ideal,
        "speed_loss_pct": 100.0 * (1.0 - sr_model / sr_ideal),
        "tq_out_ramp_mean_nm": float(np.mean(r["tq_out_nm"][ramp])),
        "p_hsu_ramp_mean_bar": float(np.mean(r["p_hsu_pa"][ramp])) * 1e-5,
        "stroke_rms_error": rms(r["istroke"] - r["istroke_cmd"]),
        "wall_time_s": r.meta["wall_time_s"],
        "real_time_factor": dur / r.meta["wall_time_s"],
    }
    return Outcome(runs={"range1-ramp": r}, metrics={"range1-ramp": metrics})


# ---------------------------------------------------------------------------------------------
# Issue 3: the stroke-control experiments (paper Figs 6–11)
# ---------------------------------------------------------------------------------------------

def _hyst_ramp(p: Params) -> Outcome:
    """Open loop, the Fig 6 ramps (A = 1, 0.8, 0.6, 0.4; T = 40 s), 150 s, HSU unloaded."""
    tcu = OpenLoopStroke(lambda t: float(hysteresis_ramp_command(t)), OPEN, TCU_PERIOD_S)
    r = run_rig(p, tcu, duration_s=150.0, initial=InitialState(range=0, direction=0),
                 w_in_rad_s=2000.0 * RPM_TO_RAD_S, tq_load_nm=0.0, name="hyst-ramp-40s",
                 meta={"ctrl_states": tcu.STATES})
    u, y = r["u_stroke"], r["istroke"]
    ident = identify_mpi(u, y, time_s=r.time_s)
    first = r.time_s < 20.0
    moving = first & (y > 0.005)
    dead_band = float(u[moving][0]) if np.any(moving) else math.nan
    # branch gap at u = 0.5 in the first period: falling minus rising branch
    rise = (r.time_s < 20.0)
    fall = (r.time_s > 20.0) & (r.time_s < 40.0)
    y_up = float(np.interp(0.5, u[rise], y[rise]))
    y_dn = float(np.interp(0.5, u[fall][::-1], y[fall][::-1]))
    metrics = {"dead_band": dead_band, "branch_gap_at_0p5": y_dn - y_up,
               "max_istroke": float(np.max(y)),
               "identified_nccp": ident.nccp, "identified_rms": ident.rms_error,
               "identified_max_error": ident.max_error,
               "wall_time_s": r.meta["wall_time_s"]}
    return Outcome(runs={"hyst-ramp-40s": r}, metrics={"hyst-ramp-40s": metrics})


def _stroke_ramp_40(p: Params) -> Outcome:
    """Compensated tracking of the Fig 6 ramp sequence as a stroke reference (Fig 8)."""
    ref = lambda t: float(hysteresis_ramp_command(t))  # noqa: E731
    r = stroke_run(p, "stroke-ramp-40s", ref, 150.0, compensated=True)
    return Outcome(runs={"compensated": r}, metrics={"compensated": _tracking_metrics(r)})


def step_reference(t: float) -> float:
    """Fig 10 reference: 0 until 2 s, then toggling between 0.5 and 0 every 3 s."""
    if t < 2.0:
        return 0.0
    return 0.5 if int((t - 2.0) // 3.0) % 2 == 0 else 0.0


def plateau_metrics(r: RunResult, *, level: float = 0.016, tol: float = 0.008) -> dict[str, Any]:
    """Stroke behaviour after each step down to 0: the stroke held near ``level``.

    For each 0.5 → 0 step, the time the stroke stays within ``tol`` of ``level`` (the
    uncompensated plate sticks in the dead band, the paper's 0.016 for about 1 s), and the
    overshoot/undershoot of each step.
    """
    t, y, c = r.time_s, r["istroke"], r["istroke_cmd"]
    downs = np.flatnonzero((c[1:] == 0.0) & (c[:-1] == 0.5)) + 1
    ups = np.flatnonzero((c[1:] == 0.5) & (c[:-1] == 0.0)) + 1
    held, settle_err = [], []
    for i in downs:
        j = np.searchsorted(t, t[i] + 2.9)
        seg = slice(i, j)
        near = np.abs(y[seg] - level) < tol
        held.append(float(np.sum(near)) * (t[1] - t[0]))
        settle_err.append(float(np.max(np.abs(y[j - 500:j] - c[j - 1]))))
    over = [float(np.max(y[i:np.searchsorted(t, t[i] + 2.9)]) - 0.5) for i in ups]
    for i in ups:
        j = np.searchsorted(t, t[i] + 2.9)
        settle_err.append(float(np.max(np.abs(y[j - 500:j] - c[j - 1]))))
    return {"plateau_s_after_down_steps": held,
            "mean_plateau_s": float(np.mean(held)) if held else math.nan,
            "overshoot_up_steps": over,
            "max_error_last_0p5s_of_each_step": float(np.max(settle_err)) if settle_err
            else math.nan}


def _stroke_steps(p: Params) -> Outcome:
    """Steps 0 ↔ 0.5 with and without the compensator (Fig 10), 20 s."""
    runs, metrics = {}, {}
    for label, comp in (("without", False), ("with", True)):
        r = stroke_run(p, f"stroke-steps-{label}", step_reference, 20.0, compensated=comp)
        runs[label] = r
        metrics[label] = {**_tracking_metrics(r, 2.0), **plateau_metrics(r)}
    return Outcome(runs=runs, metrics=metrics)


def reversal_error(r: RunResult, *, window_s: float = 0.5) -> dict[str, float]:
    """RMS stroke error near the ±1 reversals of the 10 s ramp against the rest of the run."""
    t, c = r.time_s, r["istroke_cmd"]
    e = r["istroke"] - c
    near = np.zeros_like(t, dtype=bool)
    for k in np.flatnonzero(np.abs(np.abs(c) - 1.0) < 1e-9):
        near |= np.abs(t - t[k]) < window_s
    return {"rms_error_near_reversals": rms(e[near]) if np.any(near) else math.nan,
            "rms_error_elsewhere": rms(e[~near])}


def _stroke_ramp_10(p: Params) -> Outcome:
    """Triangle −1..1, period 10 s, with and without the compensator (Fig 11), 30 s."""
    runs, metrics = {}, {}
    ref = lambda t: float(_tri(t + 2.5, 10.0, -1.0, 1.0))  # noqa: E731  starts at 0, rising
    for label, comp in (("without", False), ("with", True)):
        r = stroke_run(p, f"stroke-ramp-10s-{label}", ref, 30.0, compensated=comp)
        runs[label] = r
        metrics[label] = {**_tracking_metrics(r), **reversal_error(r)}
    return Outcome(runs=runs, metrics=metrics)


# ---------------------------------------------------------------------------------------------
# Issue 4: the sub-shift experiments (paper Figs 13–16)
# ---------------------------------------------------------------------------------------------

SHIFT_T0_S = 0.5
"""Shift command time of the sub-shift tests, s (as in the bench runs)."""


def shift_summary(r: RunResult) -> dict[str, Any]:
    """Flat shift-quality metrics of every shift in a run (keys ``'1→2 dip_depth'`` ...)."""
    rm = run_metrics(r)
    out: dict[str, Any] = {"n_shifts": len(rm.shifts)}
    for sm in rm.shifts:
        d = sm.to_dict()
        lab = sm.shift.label
        for key in ("t_cmd_s", "load_nm", "torque_before_nm", "torque_min_nm", "min_torque_ratio",
                    "dip_depth", "interruption_time_s", "torque_peak_nm", "shock",
                    "peak_to_peak_nm", "peak_jerk_m_s3", "slip_energy_on_j",
                    "slip_energy_off_j", "shift_duration_s", "t_kiss_s",
                    "oncoming_slip_at_engagement_rad_s", "stroke_error_at_command"):
            v = d.get(key, d.get("shift", {}).get(key))
            out[f"{lab} {key}"] = v
        out[f"{lab} off_delay_s"] = sm.shift.off_delay_s
    holds = [e for e in r.meta.get("tcu_events", r.meta.get("events", []))
             if e.get("kind") == "shift_command" and "t_delay_s" in e]
    for e in holds:
        lab = (f"{e.get('from_range', '')}->{e.get('to_range', '')}" if "from_range" in e
               else "shift")
        out[f"{lab} t_stroke_hold_s"] = e.get("t_stroke_hold_s")
        out[f"{lab} t_delay_computed_s"] = e.get("t_delay_s")
    out["wall_time_s"] = r.meta["wall_time_s"]
    return out


def run_subshift(p: Params, name: str = "subshift", load_nm: float = 100.0,
                 delay: str | float = "balance", tcu_params: Params | None = None) -> RunResult:
    """One 1→2 sub-shift test: stroke held at the 1–2 sync point, command at 0.5 s, 2.5 s.

    ``delay`` is ``"balance"`` (torque balance), ``"none"`` or a fixed off-going delay in s.
    ``tcu_params`` is what the TCU was calibrated on (default: the rig ``p`` itself); a TCU
    calibrated on a nominal rig shifts a rig that deviates from it.
    """
    pt = p if tcu_params is None else tcu_params
    s_sync = sync_stroke(pt, 1, 2)
    ctl = stroke_control(pt, s_sync)
    tcu = SubShiftTest(pt, ctl, s_sync, 1, 2, SHIFT_T0_S, delay=delay)
    return run_rig(p, tcu, duration_s=2.5, initial=InitialState(range=1, direction=1,
                    istroke=s_sync), w_in_rad_s=1600.0 * RPM_TO_RAD_S, tq_load_nm=load_nm,
                    name=name)


def _subshift_scenario(name: str, load_nm: float, delay: str | float) -> Callable[[Params],
                                                                                  Outcome]:
    def run(p: Params) -> Outcome:
        r = run_subshift(p, name, load_nm, delay)
        return Outcome(runs={name: r}, metrics={name: shift_summary(r)})
    return run


def launch_tcu(p: Params, *, leakage_correction: bool = False, delay: str | float = "balance",
               start_range: int = 1, start_istroke: float | None = None,
               max_range: int = 4, preload: bool = False, **elements: bool) -> LaunchTcu:
    """The launch TCU with the paper's stroke control (inverse-MPI feedforward + PI).

    ``preload``: the pre-loading TCU (:class:`hmt_mj.controllers.preload.PreloadTcu`, always
    leakage-corrected) instead of the paper's; ``elements`` switch its elements
    (``arrival=False`` ...).
    """
    if elements and not preload:
        raise TypeError(f"launch_tcu: {', '.join(elements)} switch elements of the pre-loading "
                        "TCU; pass preload=True")
    s0 = 0.87 if start_istroke is None else start_istroke
    ctl = stroke_control(p, s0)
    if preload:
        return PreloadTcu(p, ctl, start_range=start_range, delay=delay, max_range=max_range,
                          **elements)
    return LaunchTcu(p, ctl, start_range=start_range, delay=delay,
                     leakage_correction=leakage_correction, max_range=max_range)


TCUS: dict[str, dict[str, bool]] = {"paper": {}, "leakage-corrected": {"leakage_correction": True},
                                    "preload": {"preload": True}}
"""The TCUs the launch and the downshift run, side by side: the paper's, the paper's with the
leakage-corrected synchronous stroke (docs/modelling.md), the pre-loading one
(``controllers/preload.py``, docs/preload.md)."""


LAUNCH_LOAD_NM = 120.0
"""The launch's load torque at the HMT output, N·m (paper Fig 16's test)."""
LAUNCH_DURATION_S = 20.0
"""The launch's simulated time, s: the 15 s ramp to 15 km/h and 5 s at that speed."""


def launch_run(p: Params, name: str = "launch-15kph", *, load_nm: float = LAUNCH_LOAD_NM,
               duration_s: float = LAUNCH_DURATION_S, tcu_params: Params | None = None,
               **kw: Any) -> RunResult:
    """The paper's launch (Fig 16) with :func:`launch_tcu` (other keyword arguments go to it).

    ``tcu_params`` is what the TCU was calibrated on (default: the rig ``p`` itself), as in
    :func:`run_subshift`; ``load_nm`` and ``duration_s`` vary the test (a Monte Carlo over
    the load, or a launch cut short after its sub-shifts).
    """
    tcu = launch_tcu(p if tcu_params is None else tcu_params, **kw)
    return run_rig(p, tcu, duration_s=duration_s, initial=InitialState(range=1, direction=1,
                    istroke=0.87), w_in_rad_s=1600.0 * RPM_TO_RAD_S, tq_load_nm=load_nm,
                    v_target_kmh=lambda t: np.minimum(t / 15.0, 1.0) * 15.0, name=name,
                    meta={"target": "0 -> 15 km/h in 15 s"})


def _launch(p: Params) -> Outcome:
    """Full launch: 1600 r/min, 120 N·m, 0 -> 15 km/h in 15 s, automatic 1->2, 2->3 (Fig 16)."""
    runs, metrics = {}, {}
    for label, kw in TCUS.items():
        r = launch_run(p, f"launch-15kph-{label}", **kw)
        m = shift_summary(r)
        end = r.time_s >= 18.0
        m["final_speed_kmh"] = float(np.mean(r["v_vehicle_kmh"][end]))
        m["final_range"] = int(r["range"][-1])
        accel = (r.time_s > 2.0) & (r.time_s < 7.0)
        m["tq_out_accel_mean_nm"] = float(np.mean(r["tq_out_nm"][accel]))
        m["tq_out_const_speed_mean_nm"] = float(np.mean(r["tq_out_nm"][end]))
        runs[label], metrics[label] = r, m
    return Outcome(runs=runs, metrics=metrics)


def _downshift(p: Params) -> Outcome:
    """Deceleration 12 -> 2 km/h over 10 s from range 3 with 120 N·m: 3->2 and 2->1."""
    s3 = float(np.clip(stroke_for_speed(p, 12.0, 3, 1600.0 * RPM_TO_RAD_S), -1.0, 1.0))
    runs, metrics = {}, {}
    for label, kw in TCUS.items():
        tcu = launch_tcu(p, start_range=3, start_istroke=s3, max_range=3, **kw)
        r = run_rig(p, tcu, duration_s=14.0, initial=InitialState(range=3, direction=1,
                     istroke=s3), w_in_rad_s=1600.0 * RPM_TO_RAD_S, tq_load_nm=120.0,
                     v_target_kmh=lambda t: 12.0 - 10.0 * np.clip((t - 1.0) / 10.0, 0.0, 1.0),
                     name=f"downshift-321-{label}")
        m = shift_summary(r)
        m["final_speed_kmh"] = float(np.mean(r["v_vehicle_kmh"][r.time_s > 13.0]))
        m["final_range"] = int(r["range"][-1])
        runs[label], metrics[label] = r, m
    return Outcome(runs=runs, metrics=metrics)



SCENARIOS: dict[str, Scenario] = {
    s.name: s
    for s in (
        Scenario(name="range1-ramp", description="input 1600 r/min in range 1, stroke ramp "
                 "0.87 -> 1-2 sync point (-0.72), 120 N·m load", reference="issue 2",
                 run=_range1_ramp),
        Scenario(name="hyst-ramp-40s", description="open-loop valve ramps 0->A->0, A = 1, 0.8, "
                 "0.6, 0.4, T = 40 s, 150 s, HSU unloaded; identifies the MPI model",
                 reference="paper Fig 6", run=_hyst_ramp),
        Scenario(name="stroke-ramp-40s", description="compensated stroke control on the Fig 6 "
                 "ramp sequence, 150 s", reference="paper Fig 8", run=_stroke_ramp_40),
        Scenario(name="stroke-steps", description="stroke steps 0 <-> 0.5 with and without the "
                 "compensator, 20 s", reference="paper Fig 10", run=_stroke_steps),
        Scenario(name="stroke-ramp-10s", description="stroke triangle -1..1, period 10 s, with "
                 "and without the compensator, 30 s", reference="paper Fig 11",
                 run=_stroke_ramp_10),
        Scenario(name="subshift-12-nodelay", description="1->2 at stroke -0.72, 100 N·m, both "
                 "valves switched together", reference="paper Fig 14",
                 run=_subshift_scenario("subshift-12-nodelay", 100.0, "none")),
        Scenario(name="subshift-12-100nm", description="1->2 at stroke -0.72, 100 N·m, "
                 "off-going delayed by the torque balance", reference="paper Fig 15",
                 run=_subshift_scenario("subshift-12-100nm", 100.0, "balance")),
        Scenario(name="subshift-12-300nm", description="1->2 at stroke -0.72, 300 N·m, "
                 "off-going delayed by the torque balance", reference="paper Fig 15",
                 run=_subshift_scenario("subshift-12-300nm", 300.0, "balance")),
        Scenario(name="launch-15kph", description="launch 0 -> 15 km/h in 15 s, 1600 r/min, "
                 "120 N·m, automatic 1->2 and 2->3 (paper TCU, with the leakage-corrected "
                 "synchronous stroke, and the pre-loading TCU)", reference="paper Fig 16",
                 run=_launch),
        Scenario(name="downshift-321", description="deceleration 12 -> 2 km/h, 1600 r/min, "
                 "120 N·m, automatic 3->2 and 2->1 (the three TCUs)",
                 reference="project (the paper shows upshifts only)", run=_downshift),
    )
}


def get(name: str) -> Scenario:
    """The scenario called ``name``."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise InputError(f"scenario: unknown scenario {name!r}; known: "
                         f"{', '.join(SCENARIOS)}") from None
