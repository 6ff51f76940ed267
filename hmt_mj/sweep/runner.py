"""One run of a sweep, as a worker executes it: its parameter set, its target, its row.

A run's row holds ``run_id``, its parameter values, its metrics (float; NaN when the run
failed), ``wall_time_s`` (the run function's wall time in the worker, s), ``status``
(``"ok"``/``"error"``) and ``error`` (``"Type: message"``, empty when ok). The MuJoCo model is
built inside the worker; nothing here is shared between runs.
"""

from __future__ import annotations

import math
import signal
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from hmt_mj.controllers.shift import ShiftTiming
from hmt_mj.experiments.scenarios import SCENARIOS, TCUS, launch_run, run_subshift, shift_summary
from hmt_mj.params import Params, with_paths
from hmt_mj.physics.timing import plant_balance_delay
from hmt_mj.sim.result import RunResult
from hmt_mj.sweep.spec import LAUNCH, LAUNCH_SHIFTS, SUBSHIFT, TARGETS, WALL_CLOCK, RunTask

__all__ = ["STATUS_ERROR", "STATUS_OK", "build_params", "run_task", "warm_worker"]

STATUS_OK, STATUS_ERROR = "ok", "error"
"""The ``status`` of a row."""


def build_params(values: Mapping[str, Any], origin: str) -> Params:
    """The default parameter set with ``values`` (parameter paths → SI values) applied.

    :func:`hmt_mj.params.with_paths`: an ``effects.NAME.key`` value switches that effect on.
    """
    return with_paths(Params(), values, origin=origin)


def _subshift(p: Params, p_tcu: Params, load_nm: float, delay: str | float) -> RunResult:
    """The 1→2 sub-shift test with the TCU calibrated on ``p_tcu`` (``run_subshift`` if same)."""
    return run_subshift(p, "subshift", load_nm=load_nm, delay=delay,
                        tcu_params=None if p_tcu is p else p_tcu)


def _launch_metrics(r: RunResult) -> dict[str, Any]:
    """The launch target's metrics (``LAUNCH_METRICS``) of one launch run."""
    out = shift_summary(r)
    missing = [s for s in LAUNCH_SHIFTS if f"{s} min_torque_ratio" not in out]
    if missing:
        raise RuntimeError(f"the launch made no {' and no '.join(missing)} sub-shift "
                           f"(final range {int(r['range'][-1])}, "
                           f"{float(r['v_vehicle_kmh'][-1]):.2f} km/h at the end)")
    out["worst min_torque_ratio"] = min(out[f"{s} min_torque_ratio"] for s in LAUNCH_SHIFTS)
    out["worst peak_to_peak_nm"] = max(out[f"{s} peak_to_peak_nm"] for s in LAUNCH_SHIFTS)
    out["worst peak_jerk_m_s3"] = max(out[f"{s} peak_jerk_m_s3"] for s in LAUNCH_SHIFTS)
    last = r.time_s >= r.time_s[-1] - 1.0
    out["final_speed_kmh"] = float(np.mean(r["v_vehicle_kmh"][last]))
    out["final_range"] = int(r["range"][-1])
    return out


def _target_metrics(task: RunTask) -> dict[str, Any]:
    params = {p: v for p, v in task.values.items() if not p.startswith("scenario.")}
    p = build_params(params, f"run {task.run_id}")
    if task.target in TARGETS:
        kw = {k: task.values.get(f"scenario.{k}", d)
              for k, d in TARGETS[task.target].kwargs.items()}
        if kw["tcu"] == "nominal" and task.random_paths:
            # the TCU knows the nominal rig: the parameter set without the run's draws
            p_tcu = build_params({k: v for k, v in params.items()
                                  if k not in task.random_paths}, f"run {task.run_id}")
        else:
            p_tcu = p
    if task.target == SUBSHIFT.name:
        r = _subshift(p, p_tcu, kw["load_nm"], kw["delay"])
        out = shift_summary(r)
        out["balance_delay_s"] = ShiftTiming.from_params(p_tcu).t_delay_s(kw["load_nm"])
        out["plant_balance_delay_s"] = plant_balance_delay(p, kw["load_nm"])
        return out
    if task.target == LAUNCH.name:
        r = launch_run(p, f"launch-{task.run_id}", load_nm=kw["load_nm"],
                       duration_s=kw["duration_s"], tcu_params=None if p_tcu is p else p_tcu,
                       delay=kw["delay"], **TCUS[kw["controller"]])
        return _launch_metrics(r)
    outcome = SCENARIOS[task.target].run(p)
    out = {}
    for label, m in outcome.metrics.items():
        for k, v in m.items():
            out[f"{label}/{k}"] = v
            if len(outcome.metrics) == 1:
                out[k] = v
    return out


def _as_float(name: str, v: Any) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool | int | float | np.integer | np.floating | np.bool_):
        return float(v)
    raise TypeError(f"metric {name!r} is not a number ({type(v).__name__} {v!r})")


def run_task(task: RunTask) -> dict[str, Any]:
    """Execute one run: build its parameter set, run the target, extract its metrics.

    This is what a worker executes; the MuJoCo model is built inside it. Any exception becomes
    a row with ``status = "error"`` and ``error = "Type: message"`` (metrics NaN).

    Returns
    -------
    dict
        The run's row: ``run_id``, its parameter values, its metrics, ``wall_time_s``,
        ``status`` and ``error``.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {"run_id": task.run_id, **task.values}
    try:
        got = _target_metrics(task)
        mets = {}
        for m in task.metrics:
            if m not in got:
                avail = [k for k in got if k.split("/")[-1] not in WALL_CLOCK]
                raise KeyError(f"the run produced no metric {m!r}; it produced: "
                               f"{', '.join(avail)}")
            mets[m] = _as_float(m, got[m])
        row.update(mets)
        status, err = STATUS_OK, ""
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the sweep goes on
        row.update({m: math.nan for m in task.metrics})
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        status, err = STATUS_ERROR, f"{type(exc).__name__}: {msg}"
    row["wall_time_s"] = time.perf_counter() - t0
    row["status"] = status
    row["error"] = err
    return row


def init_local_worker() -> None:
    """Initialiser of a local pool's worker: leave Ctrl-C to the main process, then warm up."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm_worker()


def warm_worker() -> None:
    """Make sure the simulation stack is imported in this worker (a run's wall time is the run's).

    The stack is imported at the top of this module, so a worker that unpickles this function
    (or :func:`run_task`) has it; calling this in each worker before the first run (the local
    pool's initialiser, Dask's ``client.run``) moves that import out of the first run.
    """
