"""Time the MPI identification of a synthetic 150 s record at 1 kHz (target: 5 s).

Run as ``python benchmarks/bench_identify.py``.
"""

from __future__ import annotations

import time

import numpy as np

from hmt_mj.analysis.identify import identify_mpi, ramp_test_input
from hmt_mj.physics.hysteresis import MPIModel, mpi_from_params

TARGET_S = 5.0  # the task's budget for identifying a 150 s, 1 kHz record
NOISE = 0.002  # PHYSICS.md §2.5: sensor noise of the synthetic bench data


def _step_us(model: MPIModel, n: int = 100_000) -> tuple[float, float]:
    """Mean µs per streaming step of the forward model and of its inverse."""
    u = (0.8 * np.sin(np.linspace(0.0, 60.0, n))).tolist()
    out = []
    for s in (model.stream(), model.inverse().stream()):
        t0 = time.perf_counter()
        for x in u:
            s.step(x)
        out.append((time.perf_counter() - t0) / n * 1e6)
    return out[0], out[1]


def main() -> None:
    rng = np.random.default_rng(0)
    t, u = ramp_test_input((1.0, 0.8, 0.6, 0.4), period_s=40.0, duration_s=150.0, dt_s=1e-3)
    y = mpi_from_params()(u) + rng.normal(0.0, NOISE, u.size)
    times = []
    for _ in range(3):
        t0 = time.perf_counter()
        res = identify_mpi(u, y, time_s=t)
        times.append(time.perf_counter() - t0)
    best = min(times)
    print(f"samples: {res.n_samples} (fit on {res.n_fit_samples})")
    print(f"NCCP {res.nccp:.6f}  RMS {res.rms_error:.5f}  max {res.max_error:.5f}")
    print(f"wall time: best {best:.3f} s, runs {', '.join(f'{x:.3f}' for x in times)} s")
    print(f"ratio to the {TARGET_S:.0f} s target: {best / TARGET_S:.3f}")
    fwd, inv = _step_us(res.model)
    print(f"streaming step ({len(res.model.r)} plays): forward {fwd:.2f} µs, inverse {inv:.2f} µs")


if __name__ == "__main__":
    main()
