"""The Python cost of one plant period beyond ``mj_step``, per timestep and per effect (issue 13).

    python benchmarks/bench_period.py [--reps 5] [--dt 1e-3 5e-4] [--no-effects] [--no-replay]

Everything is measured in this process, interleaved (the machine is shared and noisy: compare
numbers of the same run only). For each timestep ``dt``:

* **bare**: ``mj_step(m, d, nstep=k)`` with frozen controls on the launch model in range 1
  (CL1 and FOR holding, 120 N·m load), for as many periods and steps as the launch has;
* **in-loop mj_step**: the launch (20 s, paper TCU, no effects) with ``mujoco.mj_step``
  wrapped by a timer: the time MuJoCo spends in exactly the steps the loop takes;
* **loop**: the same launch unwrapped, the loop's wall time (``meta["wall_time_s"]``: from the
  first period to the stacked record; the build, the steady state and the result's assembly
  are outside it) and the whole ``simulate`` call.

The **cost beyond mj_step** of one period is ``(loop − in-loop mj_step) / periods``; ``loop −
bare`` is printed too (it also holds the difference between the launch's own steps and frozen
ones: shifts add constraint rows). Each effect of :mod:`hmt_mj.effects` is then switched on
alone with its defaults; its **extra cost** per period is its (loop − in-loop mj_step) less the
nominal one, and the change of MuJoCo's own time (an effect that adds a spring or a damper
makes ``mj_step`` dearer, not Python) is listed separately.

Last, the 2.65 s sub-shift replay (``hmt-mj replay /work/shared/bench/subshift-12-100nm``:
``replay`` plus ``compare``) is timed the same way, if the shared bench data is found.

Targets (issue 13): beyond mj_step <= 6 µs per period with the controller and no effects;
launch <= 0.2 s wall; replay <= 30 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path
from typing import Any

import mujoco

from hmt_mj.effects import names as effect_names
from hmt_mj.model import build_model
from hmt_mj.params import Params
from hmt_mj.scenarios import _launch_run
from hmt_mj.units import RPM_TO_RAD_S

LAUNCH_S = 20.0
TARGET_BEYOND_US = 6.0


class StepTimer:
    """Wraps ``mujoco.mj_step`` while active and sums the time spent inside it."""

    def __init__(self) -> None:
        self.total = 0.0
        self.calls = 0
        self._orig = mujoco.mj_step

    def __enter__(self) -> StepTimer:
        orig, pc = self._orig, time.perf_counter

        def timed(m: Any, d: Any, nstep: int = 1) -> None:
            t0 = pc()
            orig(m, d, nstep)
            self.total += pc() - t0
            self.calls += 1

        mujoco.mj_step = timed
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.mj_step = self._orig


def bare(p: Params, n_periods: int) -> float:
    """Bare ``mj_step(nstep=k)`` on the launch model in range 1, controls frozen: wall s."""
    hm = build_model(p)
    m, d = hm.model, mujoco.MjData(hm.model)
    cap = p.clutch.torque_per_pa * p.supply.line_pressure_pa
    m.tendon_frictionloss[list(hm.ids.clutch_tendon)] = [cap, 0, 0, 0, cap, 0]
    m.wrap_prm[hm.ids.hsu_pump_wrap] = 0.87 * p.hsu.disp_pump_max_m3_rad * 1e6
    d.ctrl[hm.ids.drive] = 1600 * RPM_TO_RAD_S
    d.ctrl[hm.ids.dyno] = 120.0
    k = round(p.sim.plant_dt_s / p.sim.dt_s)
    step = mujoco.mj_step
    step(m, d, 200 * k)
    t0 = time.perf_counter()
    for _ in range(n_periods):
        step(m, d, k)
    return time.perf_counter() - t0


def launch(p: Params, timed: bool) -> tuple[float, float, float, int]:
    """The launch: (loop wall s, simulate() wall s, in-loop mj_step s or nan, periods)."""
    t0 = time.perf_counter()
    if timed:
        with StepTimer() as st:
            r = _launch_run(p, "launch-15kph-paper")
        step_s = st.total
    else:
        r = _launch_run(p, "launch-15kph-paper")
        step_s = float("nan")
    total = time.perf_counter() - t0
    return r.meta["wall_time_s"], total, step_s, len(r.time_s) - 1


def replay_once(p: Params, run: Any) -> tuple[float, float]:
    """The sub-shift replay as ``hmt-mj replay`` times it: (replay + compare s, loop wall s)."""
    from hmt_mj.replay import compare, replay

    t0 = time.perf_counter()
    res = replay(run, p)
    compare(run, res)
    return time.perf_counter() - t0, res.meta["wall_time_s"]


def med(xs: list[float]) -> float:
    return statistics.median(xs)


def measure_dt(dt: float, reps: int, effects: list[str], run: Any) -> None:
    p = Params().replace({"sim": {"dt_s": dt}})
    k = round(p.sim.plant_dt_s / dt)
    configs: dict[str, Params] = {"nominal": p}
    for e in effects:
        configs[e] = p.replace({"effects": {e: {"enabled": True}}})
    launch(p, False)  # warm-up (imports, caches)
    res: dict[str, dict[str, list[float]]] = {c: {"loop": [], "total": [], "step": [],
                                                  "bare": []} for c in configs}
    rep_res: dict[str, list[float]] = {"total": [], "loop": [], "step": []}
    failed: dict[str, str] = {}
    n_per = 0
    for _ in range(reps):
        for name, pc in configs.items():
            if name in failed:
                continue
            try:
                loop, total, _, n_per = launch(pc, False)
                _, _, step_s, _ = launch(pc, True)
            except Exception as exc:  # an effect that cannot run the launch: say so
                failed[name] = f"{type(exc).__name__}: {exc}"
                continue
            r = res[name]
            r["loop"].append(loop)
            r["total"].append(total)
            r["step"].append(step_s)
            r["bare"].append(bare(p, n_per))
        if run is not None:
            tot, loop = replay_once(p, run)
            with StepTimer() as st:
                replay_once(p, run)
            rep_res["total"].append(tot)
            rep_res["loop"].append(loop)
            rep_res["step"].append(st.total)
    us = 1e6 / n_per
    nom = res["nominal"]
    beyond = [(lo - st) * us for lo, st in zip(nom["loop"], nom["step"], strict=True)]
    beyond_bare = [(lo - b) * us for lo, b in zip(nom["loop"], nom["bare"], strict=True)]
    print(f"\n== dt = {dt:g} s: {k} step(s) per {p.sim.plant_dt_s * 1e3:g} ms period, "
          f"{n_per} periods, {reps} interleaved repetitions (medians; per-rep in brackets)")
    print(f"bare mj_step (frozen, range 1) : {med(nom['bare']):.3f} s  "
          f"{med(nom['bare']) * us:6.2f} µs/period")
    print(f"in-loop mj_step (same steps)   : {med(nom['step']):.3f} s  "
          f"{med(nom['step']) * us:6.2f} µs/period")
    print(f"launch loop wall               : {med(nom['loop']):.3f} s  "
          f"{med(nom['loop']) * us:6.2f} µs/period  (target <= 0.2 s)")
    print(f"launch simulate() total        : {med(nom['total']):.3f} s")
    print(f"beyond mj_step (loop − in-loop): {med(beyond):6.2f} µs/period "
          f"[{', '.join(f'{b:.2f}' for b in beyond)}]  (target <= {TARGET_BEYOND_US:g})")
    print(f"beyond bare    (loop − bare)   : {med(beyond_bare):6.2f} µs/period "
          f"[{', '.join(f'{b:.2f}' for b in beyond_bare)}]")
    if len(configs) > 1:
        print("effect (alone, defaults)   Python µs/period beyond nominal   mj_step µs/period "
              "change   loop s")
    for name, r in res.items():
        if name == "nominal":
            continue
        if name in failed:
            print(f"  {name:24s} failed: {failed[name]}")
            continue
        extra = [((lo - st) - (nlo - nst)) * us for lo, st, nlo, nst in
                 zip(r["loop"], r["step"], nom["loop"], nom["step"], strict=True)]
        dstep = [(st - nst) * us for st, nst in zip(r["step"], nom["step"], strict=True)]
        print(f"  {name:24s} {med(extra):+8.2f} [{', '.join(f'{x:+.2f}' for x in extra)}]"
              f"   {med(dstep):+8.2f}   {med(r['loop']):.3f}")
    if run is not None:
        print(f"sub-shift replay ({run.name}): replay+compare {med(rep_res['total']) * 1e3:.1f} ms"
              f" (target <= 30 ms), loop {med(rep_res['loop']) * 1e3:.1f} ms, in-loop mj_step "
              f"{med(rep_res['step']) * 1e3:.1f} ms")


def _bench_run() -> Any:
    shared = Path(os.environ.get("HMT_MJ_SHARED", Path(__file__).resolve().parents[1].parent
                                 / "shared"))
    path = shared / "bench" / "subshift-12-100nm.csv"
    if not path.is_file():
        path = Path("/work/shared/bench/subshift-12-100nm.csv")
    if not path.is_file():
        return None
    import warnings

    from hmt_mj.measurement import UnknownColumnWarning, load_run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UnknownColumnWarning)
        return load_run(path)


def main(argv: list[str] | None = None) -> None:
    """Run the benchmark and print per-period costs."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--dt", type=float, nargs="+", default=[1e-3, 5e-4])
    ap.add_argument("--no-effects", action="store_true")
    ap.add_argument("--no-replay", action="store_true")
    ap.add_argument("--effects", nargs="*", help="only these effects")
    args = ap.parse_args(argv)
    effects = [] if args.no_effects else (args.effects or effect_names())
    run = None if args.no_replay else _bench_run()
    for dt in args.dt:
        measure_dt(dt, args.reps, effects, run)


if __name__ == "__main__":
    main()
