"""Load time of the largest bench run (150 s at 1 kHz, 8.7 MB CSV); run on demand.

    python benchmarks/bench_measurement.py [PATH]
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from hmt_mj.io.measurement import load_run

path = Path(sys.argv[1]) if len(sys.argv) > 1 else (
    Path(__file__).resolve().parents[1].parent / "shared" / "bench" / "hyst-ramp-40s.csv")
times = []
for _ in range(5):
    t0 = time.perf_counter()
    run = load_run(path)
    times.append(time.perf_counter() - t0)
print(f"{path.name}: {len(run)} rows; load time best {min(times):.3f} s, "
      f"median {sorted(times)[2]:.3f} s (target < 1 s: ratio {min(times) / 1.0:.2f})")
