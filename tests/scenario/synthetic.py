"""Synthetic "measured" runs for the replay and diagnosis tests.

A run is simulated with the closed-loop TCU of a bench experiment, optionally with one effect
switched on that the nominal model lacks and with a few per-cent deviations of declared
parameters, and then turned into a :class:`~hmt_mj.io.measurement.MeasuredRun`: the bench inputs
(input speed as measured, load set point, the stroke-valve and clutch-valve commands the TCU
sent) and the sensor outputs, with white sensor noise.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from hmt_mj.io.measurement import InitialState as RunInitial
from hmt_mj.io.measurement import MeasuredRun, Rig, RunDescription
from hmt_mj.params import Params
from hmt_mj.sim.result import RunResult
from hmt_mj.units import BAR_TO_PA, RPM_TO_RAD_S

NOISE: dict[str, float] = {
    "istroke": 1e-3,
    "p_": 0.05 * BAR_TO_PA,
    "tq_": 0.5,
    "w_": 0.5 * RPM_TO_RAD_S,
}
"""Standard deviation of the white sensor noise, by channel prefix (SI)."""

DEVIATIONS: dict[str, dict[str, float]] = {
    "clutch": {"mu": 1.03, "fill_time_s": 0.98, "a_dis_s": 1.04},
    "hsu": {"leakage_m3_s_pa": 1.03},
}
"""Factors applied to declared parameters in the "measured" rig (a few per cent)."""

INPUTS = ("w_in_rad_s", "tq_load_nm", "u_stroke", "istroke_cmd", "cmd_cl1", "cmd_cl2",
          "cmd_cl3", "cmd_cl4", "cmd_for", "cmd_rev")
OUTPUTS = ("istroke", "p_cl1_pa", "p_cl2_pa", "p_cl3_pa", "p_cl4_pa", "p_for_pa", "p_rev_pa",
           "p_line_pa", "p_hsu_pa", "tq_out_nm", "w_out_rad_s", "tq_in_nm", "w_motor_rad_s")


def at_replay_step(p: Params) -> Params:
    """``p`` simulated at the replay timestep ``sim.replay_dt_s`` (and the replay's noslip
    setting).

    A "measured" rig steps MuJoCo as finely as the replays that are compared with it, so that
    the only difference between the rig and the model is the one a test puts there (an effect,
    a parameter deviation, noise). At 1.25e-4 s against a 2.5e-4 s replay, the discretisation
    alone adds 0.7 N·m RMS to the output torque of a 100 N·m sub-shift (2.0 → 2.7 N·m, against
    the 0.5 N·m noise); what the replay step costs against a real plant is measured on the
    independent bench (docs/timestep.md).
    """
    return p.replace({"sim": {"dt_s": p.sim.replay_dt_s,
                              "noslip_iterations": p.sim.replay_noslip_iterations}})


def deviated(p: Params, factors: Mapping[str, Mapping[str, float]] = DEVIATIONS) -> Params:
    """``p`` with its declared parameters multiplied by ``factors``, at the replay step
    (:func:`at_replay_step`)."""
    over = {sec: {k: getattr(getattr(p, sec), k) * f for k, f in vals.items()}
            for sec, vals in factors.items()}
    return at_replay_step(p.replace(over))


def _noise(name: str) -> float:
    for prefix, s in NOISE.items():
        if name.startswith(prefix):
            return s
    return 0.0


def to_measured(r: RunResult, name: str, *, seed: int = 0, t_start_s: float = 0.0,
                t_end_s: float | None = None,
                extra: Callable[[dict[str, np.ndarray]], None] | None = None) -> MeasuredRun:
    """A :class:`MeasuredRun` from a simulated result: inputs as sent, outputs with noise.

    ``extra`` may change the true output signals (SI) before the noise is added (a disturbance
    outside the library).
    """
    rng = np.random.default_rng(seed)
    t = np.asarray(r.time_s)
    n = t.size if t_end_s is None else int(np.searchsorted(t, t_end_s, "right"))
    i0 = int(np.searchsorted(t, t_start_s - 1e-9, "left"))
    sl = slice(i0, n)
    n = n - i0
    sig: dict[str, np.ndarray] = {"time_s": np.round(t[sl], 6)}
    for c in INPUTS:
        if c in r:
            v = np.asarray(r[c][sl], dtype=float)
            if c == "istroke_cmd" and not np.all(np.isfinite(v)):
                continue
            sig[c] = v
    sig["w_in_rad_s"] = np.asarray(r["w_in_rad_s"][sl]) + rng.normal(0.0, _noise("w_"), n)
    true = {c: np.asarray(r[c][sl], dtype=float).copy() for c in OUTPUTS if c in r}
    if extra is not None:
        extra(true)
    for c, v in true.items():
        sig[c] = v + rng.normal(0.0, _noise(c), n)
    ini = r.meta["initial"]
    desc = RunDescription(
        experiment=name, sample_rate_hz=1000.0, description=f"synthetic {name}",
        rig=Rig(vehicle_inertia_kgm2=Params().vehicle.inertia_at_output_kgm2,
                line_pressure_pa=20.0 * BAR_TO_PA),
        initial=RunInitial(range=ini["range"],
                           direction={1: "forward", -1: "reverse", 0: "neutral"}[
                               ini["direction"]],
                           istroke=ini["istroke"]))
    return MeasuredRun(name=name, description=desc, channels=sig)


def subshift_truth(effect: str | None = None, values: Mapping[str, Any] | None = None,
                   *, load_nm: float = 100.0) -> Params:
    """The "measured" rig: deviated declared parameters plus ``effect`` with ``values``."""
    p = deviated(Params())
    if effect is not None:
        p = p.replace({"effects": {effect: {"enabled": True, **(values or {})}}})
    return p


def subshift_run(effect: str | None = None, values: Mapping[str, Any] | None = None, *,
                 load_nm: float = 100.0, seed: int = 0, t_start_s: float = 0.3,
                 t_end_s: float = 1.4,
                 extra: Callable[[dict[str, np.ndarray]], None] | None = None,
                 name: str | None = None) -> MeasuredRun:
    """A synthetic 1→2 sub-shift run (shift command at 0.5 s), cut at ``t_end_s``."""
    from hmt_mj.experiments.scenarios import run_subshift

    p = subshift_truth(effect, values, load_nm=load_nm)
    r = run_subshift(p, name or "synthetic", load_nm=load_nm)
    return to_measured(r, name or f"synthetic-{effect or 'none'}", seed=seed,
                       t_start_s=t_start_s, t_end_s=t_end_s, extra=extra)


def stroke_steps_run(effect: str | None = None, values: Mapping[str, Any] | None = None, *,
                     seed: int = 0, duration_s: float = 1.3, t_start_s: float = 0.3,
                     name: str | None = None) -> MeasuredRun:
    """A synthetic closed-loop stroke-step run (0 → 0.5 at 0.5 s, back at 2 s)."""
    from hmt_mj.experiments.scenarios import stroke_run

    p = subshift_truth(effect, values)

    def ref(t: float) -> float:
        return 0.5 if 0.5 <= t < 2.0 else 0.0

    r = stroke_run(p, name or "stroke-steps", ref, duration_s, compensated=True)
    return to_measured(r, name or f"stroke-steps-{effect or 'none'}", seed=seed,
                       t_start_s=t_start_s)
