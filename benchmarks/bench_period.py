"""The Python cost of one plant period beyond ``mj_step``, per timestep and per effect (issue 13).

    python benchmarks/bench_period.py [--reps 5] [--dt 1e-3 5e-4] [--no-effects] [--no-replay]

Everything is measured in this process, interleaved. The machine is shared: another process
taking the core adds milliseconds to whatever was running, so wall times of whole runs are
noisy. The per-period numbers therefore come from time stamps around every ``mj_step`` call
(``mujoco.mj_step`` wrapped by :class:`StepTimer`), with the samples longer than
:data:`OUTLIER_S` (preempted) left out. For each timestep ``dt``:

* **bare**: ``mj_step(m, d, nstep=k)`` with frozen controls on the launch model in range 1
  (CL1 and FOR holding, 120 N·m load), per period;
* **in-loop mj_step**: the launch (20 s, paper TCU, no effects), mean duration of its
  ``mj_step`` calls: MuJoCo's time in exactly the steps the loop takes (more solver
  iterations than frozen stepping: the capacities and the stroke change every period);
* **beyond mj_step**: the mean gap between the end of one ``mj_step`` call and the start of
  the next, less the wrapper's own overhead (:func:`wrapper_overhead_s`): the loop's Python
  work per period, the controller's share included; plus, listed separately, the loop's ends
  (the record stacked into arrays after the last step) per period;
* **walls**: the launch loop's wall time (``meta["wall_time_s"]``) and the whole
  ``simulate`` call (build, steady state, loop, result), unwrapped.

Each effect of :mod:`hmt_mj.plant.effects` is then switched on alone with its defaults; its
**extra cost** per period is its mean gap less the nominal one (same repetition), and the
change of MuJoCo's own time per step is listed separately (an effect that adds a spring or a
damper makes ``mj_step`` dearer, not Python; a different trajectory changes it too).

Last, the 2.65 s sub-shift replay (``hmt-mj replay ../shared/bench/subshift-12-100nm``:
``replay`` plus ``compare``) is timed the same way, if the shared bench data is found, with the
plate played through its hysteresis (the default) and on the measured stroke
(``--measured-stroke``, ``sim.replay_stroke_cutoff_hz`` = 2 Hz), interleaved; their ratio is
printed.

Targets (issue 13): beyond mj_step <= 6 µs per period with the controller and no effects;
launch <= 0.2 s wall; replay <= 30 ms.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from typing import Any

import mujoco

from hmt_mj.diagnosis.replay import MEASURED_STROKE_CUTOFF_HZ, compare, replay
from hmt_mj.experiments.scenarios import launch_run
from hmt_mj.io.measurement import UnknownColumnWarning, load_run
from hmt_mj.params import Params
from hmt_mj.plant.effects import Effect, effect_class
from hmt_mj.plant.effects import names as effect_names
from hmt_mj.plant.effects.swash_rate_limit import RateLimitedSwash
from hmt_mj.plant.model import build_model
from hmt_mj.plant.swash import SwashPlate
from hmt_mj.resources import shared_dir
from hmt_mj.units import RPM_TO_RAD_S

LAUNCH_S = 20.0
TARGET_BEYOND_US = 6.0


OUTLIER_S = 200e-6
"""A step or a gap between steps longer than this was preempted (the machine is shared: another
process took the core); such samples are left out of the trimmed means."""


class StepTimer:
    """Wraps ``mujoco.mj_step`` while active and time-stamps every call.

    ``steps`` are the durations of the calls, ``gaps`` the times between the end of one call and
    the start of the next: the loop's Python work of one period plus the wrapper's own call
    overhead (:func:`wrapper_overhead_s`).
    """

    def __init__(self) -> None:
        self.marks: list[float] = []
        self._orig = mujoco.mj_step

    def __enter__(self) -> StepTimer:
        orig, pc, marks = self._orig, time.perf_counter, self.marks

        def timed(m: Any, d: Any, nstep: int = 1) -> None:
            t0 = pc()
            orig(m, d, nstep)
            marks.append(t0)
            marks.append(pc())

        self._timed = timed
        mujoco.mj_step = timed
        return self

    def __exit__(self, *exc: object) -> None:
        mujoco.mj_step = self._orig

    @property
    def total(self) -> float:
        """Time spent inside mj_step, s."""
        mk = self.marks
        return sum(mk[1::2]) - sum(mk[0::2])

    def trimmed(self) -> tuple[float, float, float]:
        """(mean step s, mean gap s, share of samples left out) without preempted samples."""
        mk = self.marks
        steps = [b - a for a, b in zip(mk[0::2], mk[1::2], strict=True)]
        gaps = [b - a for a, b in zip(mk[1:-1:2], mk[2::2], strict=True)]
        ks = [x for x in steps if x < OUTLIER_S]
        kg = [x for x in gaps if x < OUTLIER_S]
        out = 1.0 - (len(ks) + len(kg)) / (len(steps) + len(gaps))
        return sum(ks) / len(ks), sum(kg) / len(kg), out


def wrapper_overhead_s(n: int = 20000) -> float:
    """What the wrapper adds to a gap: its call, two clock reads, two appends (median, s)."""
    pc, marks = time.perf_counter, []

    def nothing(m: Any, d: Any, nstep: int = 1) -> None:
        return None

    def timed(m: Any, d: Any, nstep: int = 1) -> None:
        t0 = pc()
        nothing(m, d, nstep)
        marks.append(t0)
        marks.append(pc())

    for _ in range(n):
        timed(None, None, 1)
    gaps = sorted(b - a for a, b in zip(marks[1:-1:2], marks[2::2], strict=True))
    return gaps[len(gaps) // 2]


class HookTimer:
    """Times, while active, the per-period code of one effect: its hooks (``before_plant``,
    ``before_step``, ``after_step``, ``measure``) and, for an effect that wraps the swash plate,
    the wrapper's ``step`` less the plate's own.

    ``per_period_s()`` is the trimmed mean over the calls of each hook, summed over the hooks
    (a hook runs once per period), less the wrapper's overhead per call; ``measure`` (once per
    run, after it) is reported per period of the run.
    """

    HOOKS = ("before_plant", "before_step", "after_step")

    def __init__(self, name: str) -> None:
        self.cls = effect_class(name)
        self.base = Effect
        self.calls: dict[str, list[float]] = {}
        self._saved: list[tuple[type, str, Any]] = []

    def _wrap(self, owner: type, attr: str, key: str) -> None:
        orig = owner.__dict__[attr]
        pc, xs = time.perf_counter, self.calls.setdefault(key, [])

        def timed(*a: Any) -> Any:
            t0 = pc()
            out = orig(*a)
            xs.append(pc() - t0)
            return out

        self._saved.append((owner, attr, orig))
        setattr(owner, attr, timed)

    def __enter__(self) -> HookTimer:
        for h in (*self.HOOKS, "measure"):
            if getattr(self.cls, h) is not getattr(self.base, h):
                self._wrap(self.cls, h, h)
        if self.cls.name == "swash_rate_limit":
            self._wrap(RateLimitedSwash, "step", "wrapper")
            self._wrap(SwashPlate, "step", "plate")
        return self

    def __exit__(self, *exc: object) -> None:
        for owner, attr, orig in reversed(self._saved):
            setattr(owner, attr, orig)

    def per_period_s(self, n: int, over_s: float) -> tuple[float, float]:
        """(hooks and wrapper per period, ``measure`` per period), s."""

        def mean(xs: list[float]) -> float:
            kept = [x for x in xs if x < OUTLIER_S]
            return sum(kept) / len(kept) if kept else 0.0

        per = 0.0
        for key, xs in self.calls.items():
            if key in self.HOOKS:
                per += mean(xs) - over_s
        if "wrapper" in self.calls:
            # the plate's own step (with its timer) runs inside the wrapper's
            per += mean(self.calls["wrapper"]) - mean(self.calls["plate"]) - 2 * over_s
        measure = sum(self.calls.get("measure", [])) / n
        return per, measure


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


def launch(p: Params) -> dict[str, float]:
    """The launch, unwrapped then wrapped; per period in µs and run walls in s."""
    t0, c0 = time.perf_counter(), time.thread_time()
    r = launch_run(p, "launch-15kph-paper")
    total, cpu = time.perf_counter() - t0, time.thread_time() - c0
    with StepTimer() as st:
        r2 = launch_run(p, "launch-15kph-paper")
    n = len(r.time_s) - 1
    step, gap, out = st.trimmed()
    # the loop's wall time outside the stepping span: the first period's work before its step,
    # the last period's and stacking the record into arrays
    ends = r2.meta["wall_time_s"] - (st.marks[-1] - st.marks[0])
    return {"loop_s": r.meta["wall_time_s"], "total_s": total, "cpu_s": cpu,
            "step_us": step * 1e6,
            "gap_us": gap * 1e6, "steps_total_s": st.total, "out": out, "n": n,
            "wall_beyond_us": (r.meta["wall_time_s"] - st.total) / n * 1e6,
            "ends_us": ends / n * 1e6}


def replay_once(p: Params, run: Any) -> dict[str, float]:
    """The sub-shift replay as ``hmt-mj replay`` times it (replay + compare), and its loop."""
    t0, c0 = time.perf_counter(), time.thread_time()
    res = replay(run, p)
    compare(run, res)
    total, cpu = time.perf_counter() - t0, time.thread_time() - c0
    with StepTimer() as st:
        replay(run, p)
    step, gap, _ = st.trimmed()
    return {"total_s": total, "cpu_s": cpu, "loop_s": res.meta["wall_time_s"],
            "steps_total_s": st.total, "step_us": step * 1e6, "gap_us": gap * 1e6,
            "n": len(st.marks) // 2}


def med(xs: list[float]) -> float:
    return statistics.median(xs)


def _fmt(xs: list[float], f: str = ".2f") -> str:
    return f"{med(xs):{f}} (min {min(xs):{f}})"


def measure_dt(dt: float, reps: int, effects: list[str], run: Any) -> None:
    p = Params().replace({"sim": {"dt_s": dt}})
    k = round(p.sim.plant_dt_s / dt)
    configs: dict[str, Params] = {"nominal": p}
    for e in effects:
        configs[e] = p.replace({"effects": {e: {"enabled": True}}})
    launch(p)  # warm-up (imports, caches)
    over = wrapper_overhead_s() * 1e6
    res: dict[str, list[dict[str, float]]] = {c: [] for c in configs}
    bares: list[float] = []
    reps_replay: list[dict[str, float]] = []
    reps_measured: list[dict[str, float]] = []
    p_measured = p.replace({"sim": {"replay_stroke_cutoff_hz": MEASURED_STROKE_CUTOFF_HZ}})
    failed: dict[str, str] = {}
    n = 0
    for _ in range(reps):
        for name, pc in configs.items():
            if name in failed:
                continue
            try:
                r = launch(pc)
            except Exception as exc:  # an effect that cannot run the launch: say so
                failed[name] = f"{type(exc).__name__}: {exc}"
                continue
            n = int(r["n"])
            if name == "nominal":
                bares.append(bare(p, n) / n * 1e6)
            else:
                with HookTimer(name) as ht:
                    launch_run(pc, "launch-15kph-paper")
                own, meas = ht.per_period_s(n, over * 1e-6)
                r["own_us"], r["measure_us"] = own * 1e6, meas * 1e6
            res[name].append(r)
        if run is not None:
            reps_replay.append(replay_once(p, run))
            reps_measured.append(replay_once(p_measured, run))

    def col(name: str, key: str) -> list[float]:
        return [r[key] for r in res[name]]

    nom = res["nominal"]
    beyond = [r["gap_us"] - over for r in nom]
    # the loop's wall time without preemptions: steps, gaps (less the timer) and ends
    loop_clean = [(r["step_us"] + r["gap_us"] - over + r["ends_us"]) * n * 1e-6 for r in nom]
    print(f"\n== dt = {dt:g} s: {k} step(s) per {p.sim.plant_dt_s * 1e3:g} ms period, "
          f"{n} periods, {reps} interleaved repetitions: median (min)")
    print(f"bare mj_step, frozen, range 1   : {_fmt(bares)} µs/period")
    print(f"in-loop mj_step, the same steps : {_fmt(col('nominal', 'step_us'))} µs/period "
          f"(trimmed mean of the calls)")
    print(f"BEYOND mj_step, per period      : {_fmt(beyond)} µs  (trimmed mean of the gaps "
          f"between steps less the timer's {over:.2f} µs; target <= {TARGET_BEYOND_US:g})")
    print(f"  + the loop's ends (stacking the record), per period: "
          f"{_fmt(col('nominal', 'ends_us'))} µs")
    print(f"  wall-based: (loop − Σ steps)/n: {_fmt(col('nominal', 'wall_beyond_us'))} µs "
          f"(includes preemptions and the ends)")
    print(f"launch loop wall                : {_fmt(col('nominal', 'loop_s'), '.3f')} s "
          f"(target <= 0.2 s); Σ mj_step in it {_fmt(col('nominal', 'steps_total_s'), '.3f')} s")
    print(f"launch loop, preemptions removed: {_fmt(loop_clean, '.3f')} s "
          f"(n × (step + beyond) + ends)")
    print(f"launch simulate() total         : {_fmt(col('nominal', 'total_s'), '.3f')} s wall, "
          f"{_fmt(col('nominal', 'cpu_s'), '.3f')} s CPU (build, steady state, loop, result)")
    if len(configs) > 1:
        print("effect alone (defaults): its own code per period (hooks, wrapper; µs) | after "
              "the run (measure, per period) | loop gaps beyond nominal (noisier) | mj_step "
              "change per step (µs)")
    for name in configs:
        if name == "nominal":
            continue
        if name in failed:
            print(f"  {name:24s} failed: {failed[name]}")
            continue
        extra = [r["gap_us"] - q["gap_us"] for r, q in zip(res[name], nom, strict=True)]
        dstep = [(r["step_us"] - q["step_us"]) / k for r, q in zip(res[name], nom, strict=True)]
        own, meas = col(name, "own_us"), col(name, "measure_us")
        print(f"  {name:22s} {_fmt(own)} | {med(meas):.2f} | {med(extra):+.2f} "
              f"[{', '.join(f'{x:+.2f}' for x in extra)}] | {med(dstep):+.2f}")
    if run is not None:
        rr = reps_replay
        print(f"sub-shift replay ({run.name}, {int(rr[0]['n'])} periods): replay+compare "
              f"{_fmt([r['total_s'] * 1e3 for r in rr], '.1f')} ms wall, "
              f"{_fmt([r['cpu_s'] * 1e3 for r in rr], '.1f')} ms CPU (target <= 30 ms)")
        print(f"  loop {_fmt([r['loop_s'] * 1e3 for r in rr], '.1f')} ms wall; mj_step "
              f"{_fmt([r['step_us'] for r in rr])} µs/period, beyond mj_step "
              f"{_fmt([r['gap_us'] - over for r in rr])} µs/period (TCU playback at 1 kHz)")
        rm = reps_measured
        ratio = [m["cpu_s"] / v["cpu_s"] for m, v in zip(rm, rr, strict=True)]
        print(f"  on the measured stroke: replay+compare "
              f"{_fmt([r['cpu_s'] * 1e3 for r in rm], '.1f')} ms CPU, beyond mj_step "
              f"{_fmt([r['gap_us'] - over for r in rm])} µs/period; CPU ratio to the valve "
              f"replay {_fmt(ratio, '.3f')} (same repetition)")


def _bench_run() -> Any:
    shared = shared_dir()
    path = shared / "bench" / "subshift-12-100nm.csv" if shared is not None else None
    if path is None or not path.is_file():
        return None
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
