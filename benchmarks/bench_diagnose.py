"""Benchmark: diagnose sub-shift bench runs against the whole effect library.

Targets: one run at most 60 s, three runs together at most 120 s of wall time on the project
machine (issue 12 point 5; 2 CPUs, 2 workers). Run on demand::

    python benchmarks/bench_diagnose.py [RUN.json ...] [--workers N]

Default: ``shared/bench/subshift-12-100nm`` alone, then the three sub-shift runs of
``shared/bench-cases/none`` together (nothing to accept: one step), then those of
``shared/bench-cases/line_sag+clutch_drag`` (two effects: three steps and the masking check).
Prints the wall time, the replays each stage cost
(nominal, baseline, screen, full fits, final), every candidate's screen and fit, and whether
the target holds (exit status 1 if not).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from hmt_mj.resources import shared_dir

TARGET_S = {1: 60.0, 3: 120.0}
"""Wall-time targets by the number of runs diagnosed together, s (issue 12 point 5)."""


def bench(paths: list[str], workers: int) -> bool:
    """Diagnose ``paths`` together; print the costs; return whether the target holds."""
    from hmt_mj.diagnosis.diagnose import diagnose
    from hmt_mj.diagnosis.replay import replay
    from hmt_mj.io.measurement import load_run
    from hmt_mj.plant.effects import names

    runs = [load_run(p) for p in paths]
    # the machine's speed now: one replay of the first run, median of 3 (this machine drifts
    # by ±20 % within an hour; the ratio below is what compares across runs)
    replay(runs[0])
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        replay(runs[0])
        times.append(time.perf_counter() - t0)
    t_rep = sorted(times)[1]
    print(f"diagnosing {', '.join(r.name for r in runs)} against {len(names())} effects; "
          f"{workers} workers, {os.cpu_count()} CPUs; one replay of {runs[0].name} takes "
          f"{1e3 * t_rep:.0f} ms here now")
    t0 = time.perf_counter()
    d = diagnose(runs, workers=workers,
                 progress=lambda s: print(f"  {time.perf_counter() - t0:6.1f} s  {s}"))
    wall = time.perf_counter() - t0
    for c in d.ranking:
        sc = c.screen
        fit = (f"fit {c.wall_s:5.1f} s, {c.n_sims:3d} replays, gain_cv {100 * c.gain_cv:6.1f} %"
               if c.fitted else "not fitted")
        print(f"  {c.name:22s} screen {100 * sc.get('gain', float('nan')):7.1f} % "
              f"({sc.get('n_sims', 0):2d} replays) | {fit}")
    print(f"  replays per stage: {d.replays} (total {sum(d.replays.values())})")
    print(f"accepted, in order: {', '.join(d.accepted) or 'none'}; replays {d.replays}")
    target = TARGET_S.get(len(runs), 40.0 * len(runs))
    ok = wall <= target
    print(f"wall time {wall:.1f} s (target {target:.0f} s): {'OK' if ok else 'MISSED'}; "
          f"{wall / t_rep:.0f} times the single replay")
    return ok


def main() -> int:
    """Run the benchmark; exit status 1 if a target is missed."""
    shared = shared_dir() or Path("shared")
    ap = argparse.ArgumentParser()
    ap.add_argument("runs", nargs="*")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    if args.runs:
        sets = [args.runs]
    else:
        cases = shared / "bench-cases"
        sets = [[str(shared / "bench" / "subshift-12-100nm.json")]] + [
            [str(cases / case / f"subshift-12-{n}.json") for n in ("nodelay", "100nm", "300nm")]
            for case in ("none", "line_sag+clutch_drag")]
    ok = [bench(s, args.workers) for s in sets]
    return 0 if all(ok) else 1


if __name__ == "__main__":
    sys.exit(main())
