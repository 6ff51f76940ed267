"""Time a sweep of 200 sub-shift runs with 1 and with 2 local workers (issue 7).

Targets, on the 2-core project machine:

* **speed-up** = wall(1 worker) / wall(2 workers) >= 1.8;
* **per-run overhead ratio** <= 0.05, where for a sweep with ``w`` workers

      overhead ratio = (wall − Σ run_s / w) / (Σ run_s / w)

  with ``wall`` the sweep's wall time from the call to ``run_sweep`` to the Parquet table written
  (pool start-up, worker imports, dispatch, the journal, the final table, the tail where fewer
  than ``w`` runs are left) and ``run_s`` each run's own wall time as measured in the worker
  (parameter set, MuJoCo model, simulation, metrics). ``Σ run_s / w`` is the wall time ``w``
  perfectly used workers would need: the ratio is what the sweep machinery adds per run,
  as a fraction of the run. With ``--baseline`` the same runs are also executed in this process
  without the machinery, and ``wall(1 worker) / Σ baseline − 1`` is printed too (it includes the
  worker's start-up and imports, which the per-run wall times do not).

Run as::

    python benchmarks/bench_sweep.py [--runs 200] [--baseline]

Other processes on the machine (a test run) distort the numbers; run it on an idle machine.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from hmt_mj import sweep

TARGET_SPEEDUP = 1.8
TARGET_OVERHEAD = 0.05


def spec(n: int) -> sweep.SweepSpec:
    """``n`` 1→2 sub-shift runs with the torque-balance delay, loads evenly 50–500 N·m."""
    return sweep.parse_spec({
        "sweep": {"name": "bench", "scenario": "subshift",
                  "metrics": ["1→2 min_torque_ratio", "1→2 shock", "balance_delay_s"]},
        "grid": {"scenario": {"load_nm": {"start": 50.0, "stop": 500.0, "num": n}}},
    }, origin="bench")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=200, help="number of runs (default 200)")
    ap.add_argument("--baseline", action="store_true",
                    help="also run the same runs in this process without the sweep machinery")
    args = ap.parse_args()
    s = spec(args.runs)
    res: dict[int, sweep.SweepReport] = {}
    with tempfile.TemporaryDirectory() as d:
        for w in (1, 2):
            rep = sweep.run_sweep(s, Path(d) / f"w{w}.parquet", workers=w, progress=True)
            assert rep.complete and rep.n_error == 0, rep
            res[w] = rep
            ideal = rep.run_time_s / w
            print(f"{w} worker(s): wall {rep.wall_s:.2f} s, Σ run {rep.run_time_s:.2f} s "
                  f"(mean {rep.run_time_s / rep.n_ran:.3f} s/run), ideal {ideal:.2f} s, "
                  f"overhead ratio {(rep.wall_s - ideal) / ideal:.4f}")
    speedup = res[1].wall_s / res[2].wall_s
    ov = {w: (r.wall_s - r.run_time_s / w) / (r.run_time_s / w) for w, r in res.items()}
    print(f"speed-up 1 -> 2 workers: {speedup:.3f} (target >= {TARGET_SPEEDUP})")
    print(f"per-run overhead ratio: 1 worker {ov[1]:.4f}, 2 workers {ov[2]:.4f} "
          f"(target <= {TARGET_OVERHEAD})")
    print(f"per-run slow-down of a run with 2 workers busy: "
          f"{res[2].run_time_s / res[1].run_time_s - 1:+.3f}")
    if args.baseline:
        sweep.warm_worker()
        t0 = time.perf_counter()
        for t in s.tasks():
            sweep.run_task(t)
        base = time.perf_counter() - t0
        print(f"in-process baseline: {base:.2f} s; 1-worker sweep / baseline - 1 = "
              f"{res[1].wall_s / base - 1:.4f}")
    ok = speedup >= TARGET_SPEEDUP and max(ov.values()) <= TARGET_OVERHEAD
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
