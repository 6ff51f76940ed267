"""Step throughput of the HMT model: bare ``mj_step`` against the full loop, in one run.

    python benchmarks/bench_step.py

Prints, measured back to back in this process (ratios are what count on a shared machine):

* bare ``mj_step`` steps/s on the HMT model (controls frozen; the C limit);
* the full loop (plant hydraulics, swash plate, controller at 1 kHz, recording) in steps/s and
  its ratio to bare (issue 2 target: >= 0.8);
* the wall time of a 20 s run at the default timestep (issue 2 target: <= 2 s);
* the launch scenario (20 s simulated, controllers and hydraulics included) and its ratio to
  bare ``mj_step`` of the same number of steps (issue 4 target: <= 3 s of wall time).
"""

from __future__ import annotations

import time

import mujoco
import numpy as np

from hmt_mj.controllers.stroke import StrokeTracking
from hmt_mj.experiments.scenarios import launch_run, stroke_control
from hmt_mj.params import Params
from hmt_mj.plant.model import build_model
from hmt_mj.sim.loop import InitialState, simulate
from hmt_mj.units import RPM_TO_RAD_S


def bare_steps_per_s(n_steps: int = 200_000) -> float:
    """Bare mj_step on the HMT model in range 1 with a load (the C limit)."""
    hm = build_model(Params())
    m, d = hm.model, mujoco.MjData(hm.model)
    m.tendon_frictionloss[list(hm.ids.clutch_tendon)] = [1700, 0, 0, 0, 1700, 0]
    m.wrap_prm[hm.ids.hsu_pump_wrap] = -0.5 * hm.params.hsu.disp_pump_max_m3_rad * 1e6
    d.ctrl[hm.ids.drive] = 1600 * RPM_TO_RAD_S
    d.ctrl[hm.ids.dyno] = 100.0
    mujoco.mj_step(m, d, nstep=2000)
    t0 = time.perf_counter()
    mujoco.mj_step(m, d, nstep=n_steps)
    return n_steps / (time.perf_counter() - t0)


def full_loop(duration_s: float = 20.0) -> tuple[float, float]:
    """The full loop with a 1 kHz stroke-tracking controller: (steps/s, wall s)."""
    p = Params()
    hm = build_model(p)
    ctl = stroke_control(p, 0.87)
    ctl.period_s = p.sim.plant_dt_s  # the controller at 1 kHz
    tcu = StrokeTracking(lambda t: 0.87 - 0.08 * t, ctl, [1, 0, 0, 0, 1, 0])
    r = simulate(hm, tcu, duration_s=duration_s, initial=InitialState(range=1, direction=1,
                 istroke=0.87), w_in_rad_s=1600 * RPM_TO_RAD_S, tq_load_nm=120.0)
    wall = r.meta["wall_time_s"]
    return duration_s / p.sim.dt_s / wall, wall


def main() -> None:
    """Run the benchmark and print the ratios."""
    p = Params()
    # paired, interleaved measurements: this machine is shared and noisy, a ratio of two
    # measurements taken seconds apart is what can be compared
    bares, loops, walls = [], [], []
    for _ in range(5):
        bares.append(bare_steps_per_s())
        sps, wall = full_loop()
        loops.append(sps)
        walls.append(wall)
    ratios = [lo / b for lo, b in zip(loops, bares, strict=True)]
    bare = float(np.median(bares))
    loop_sps, wall_20 = float(np.median(loops)), float(np.median(walls))
    print(f"paired full-loop/bare ratios: {', '.join(f'{r:.3f}' for r in ratios)}")
    launch = launch_run(p, "launch-15kph-bench")
    launch_wall = launch.meta["wall_time_s"]
    n_launch = 20.0 / p.sim.dt_s
    print(f"timestep {p.sim.dt_s:g} s, controller at {1 / p.sim.plant_dt_s:.0f} Hz")
    print(f"bare mj_step           : {bare:10.0f} steps/s  ({bare * p.sim.dt_s:.1f} x real time)")
    print(f"full loop (1 kHz TCU)  : {loop_sps:10.0f} steps/s  ratio to bare "
          f"{float(np.median(ratios)):.3f} (median of pairs; target >= 0.8)")
    print(f"20 s run, full loop    : {wall_20:6.2f} s wall  (target <= 2 s; ratio "
          f"{wall_20 / 2.0:.2f})")
    print(f"launch-15kph (20 s)    : {launch_wall:6.2f} s wall  (target <= 3 s; ratio "
          f"{launch_wall / 3.0:.2f}); bare mj_step of the same steps {n_launch / bare:.2f} s, "
          f"ratio {launch_wall / (n_launch / bare):.2f}")


if __name__ == "__main__":
    main()
