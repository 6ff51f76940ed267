"""Time recording a 20 s, 1 kHz result with ~60 signals to a .rrd, against a simulation wall time.

The project target: recording adds at most 10 % to a 20 s run's simulation time (about 1 s of
simulation wall time, so at most 0.1 s of recording). Run as::

    python benchmarks/bench_record.py [--sim-wall-s 1.0] [--duration-s 20]

The one-off imports (``import rerun`` and the modules ``rerun.blueprint`` loads on first use,
~0.5 s together, once per process) are reported separately from the per-run cost.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from hmt_mj.sim.result import RunResult

TARGET_RATIO = 0.10


def synthetic_result(duration_s: float = 20.0, rate_hz: float = 1000.0) -> RunResult:
    """A result shaped like the simulator's: 13 speeds, 6 clutches × 5 channels, and the rest."""
    rng = np.random.default_rng(0)
    n = int(round(duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    sig: dict[str, np.ndarray] = {"time_s": t}

    def wave() -> np.ndarray:
        return np.sin(rng.uniform(0.1, 3.0) * t) + rng.normal(0.0, 1e-3, n)

    for s in ("in", "sun1", "pump", "motor", "ring", "carrier", "sun2", "odd_shaft",
              "even_shaft", "subshift_out", "out", "vehicle", "in_target"):
        sig[f"w_{s}_rad_s"] = 100.0 * wave()
    for name in ("istroke", "u_stroke", "istroke_cmd", "p_hsu_pa", "p_line_pa", "tq_out_nm",
                 "tq_in_nm", "tq_load_nm", "v_vehicle_kmh"):
        sig[name] = wave()
    sig["ctrl_state"] = np.floor(t / 4.0) % 3
    for cl in ("cl1", "cl2", "cl3", "cl4", "for", "rev"):
        sig[f"p_{cl}_pa"] = 2e6 * wave()
        sig[f"cap_{cl}_nm"] = 1000.0 * wave()
        sig[f"tq_{cl}_nm"] = 100.0 * wave()
        sig[f"cmd_{cl}"] = (wave() > 0).astype(float)
        sig[f"slip_{cl}_rad_s"] = wave()
    for i in range(60 - len(sig) + 1):
        sig[f"extra_{i}"] = wave()
    events = [{"t_s": float(x), "kind": "shift_command", "text": "sub-shift"}
              for x in np.arange(1.0, duration_s, 2.0)]
    return RunResult(sig, {"scenario": "bench", "events": events})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-wall-s", type=float, default=1.0,
                    help="simulation wall time of the run to compare with, s (default 1.0)")
    ap.add_argument("--duration-s", type=float, default=20.0, help="simulated time, s")
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()

    r = synthetic_result(args.duration_s)
    n_sig = len(r.names) - 1
    from hmt_mj.io.recording import default_blueprint, record_run

    t0 = time.perf_counter()
    import rerun  # noqa: F401

    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    default_blueprint(synthetic_result(0.01))  # rerun.blueprint imports ~300 modules lazily
    t_bp_import = time.perf_counter() - t0

    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(args.repeat + 1):
            path = Path(tmp) / f"run{i}.rrd"
            t0 = time.perf_counter()
            record_run(r, path)  # includes writing the file and its footer
            times.append(time.perf_counter() - t0)
            size = path.stat().st_size
    cold, steady = times[0], min(times[1:])
    ratio = steady / args.sim_wall_s
    print(f"result: {args.duration_s:g} s at 1 kHz, {n_sig} signals, {len(r.time_s)} samples; "
          f".rrd {size / 1e6:.1f} MB")
    once = t_import + t_bp_import
    print(f"once per process: import rerun {t_import:.3f} s + blueprint modules "
          f"{t_bp_import:.3f} s = {once:.3f} s")
    print(f"first recording in the process:  {cold:.3f} s")
    print(f"recording (best of {args.repeat}):        {steady:.3f} s")
    print(f"ratio to {args.sim_wall_s:g} s of simulation wall time: {ratio:.3f} "
          f"(target <= {TARGET_RATIO:.2f}: {'met' if ratio <= TARGET_RATIO else 'NOT met'}); "
          f"with the once-per-process imports: {(steady + once) / args.sim_wall_s:.3f}")


if __name__ == "__main__":
    main()
