"""Benchmark: diagnose one sub-shift bench run against the whole effect library.

Target (issue 6, item 9): at most 180 s of wall time on the project machine, candidates in
parallel (2 workers). Run on demand::

    python benchmarks/bench_diagnose.py [RUN.json] [--workers N]

Prints the wall time, the per-candidate fit times and whether the target holds.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from hmt_mj.resources import shared_dir

TARGET_S = 180.0


def main() -> int:
    """Run the benchmark; exit status 1 if the target is missed."""
    from hmt_mj.diagnosis.diagnose import diagnose
    from hmt_mj.io.measurement import load_run
    from hmt_mj.plant.effects import names

    shared = shared_dir() or Path("shared")
    ap = argparse.ArgumentParser()
    ap.add_argument("run", nargs="?", default=str(shared / "bench" / "subshift-12-100nm.json"))
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    run = load_run(args.run)
    print(f"diagnosing {run.name} against {len(names())} effects: {', '.join(names())}; "
          f"{args.workers} workers, {os.cpu_count()} CPUs")
    t0 = time.perf_counter()
    d = diagnose(run, workers=args.workers, progress=lambda s: print("  " + s))
    wall = time.perf_counter() - t0
    for c in d.ranking:
        print(f"  {c.name:22s} fit {c.wall_s:6.1f} s, {c.n_sims:3d} replays, "
              f"gain_cv {100 * c.gain_cv:6.1f} %")
    print(f"accepted: {d.accepted}")
    ok = wall <= TARGET_S
    print(f"wall time {wall:.1f} s (target {TARGET_S:.0f} s): {'OK' if ok else 'MISSED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
