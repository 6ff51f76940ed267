"""Steady-state operating points of the MuJoCo model, for checking it against the kinematics.

Each point holds the stroke still with a range engaged, runs the rig from its steady initial
state for ``settle_s`` and averages the last ``average_s`` of the run.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hmt_mj.controllers.stroke import OpenLoopStroke
from hmt_mj.params import Params
from hmt_mj.physics.hysteresis import mpi_from_params
from hmt_mj.physics.kinematics import operating_span
from hmt_mj.sim.loop import InitialState
from hmt_mj.sim.rig import run_rig
from hmt_mj.units import RPM_TO_RAD_S


def steady_point(p: Params, rng: int, istroke: float, *, w_in_rad_s: float = 1600 * RPM_TO_RAD_S,
                 tq_load_nm: float = 100.0, settle_s: float = 1.0,
                 average_s: float = 0.5) -> dict[str, Any]:
    """Run the model at a fixed stroke in range ``rng`` and return its mean operating point."""
    valves = [0] * 6
    valves[rng - 1] = 1
    valves[4] = 1
    u_hold = mpi_from_params(p.swash).rest_state(istroke)[0]  # the plate rests at istroke
    tcu = OpenLoopStroke(lambda t: u_hold, valves, p.sim.plant_dt_s)
    r = run_rig(p, tcu, duration_s=settle_s + average_s,
                 initial=InitialState(range=rng, direction=1, istroke=istroke),
                 w_in_rad_s=w_in_rad_s, tq_load_nm=tq_load_nm, name="steady")
    last = r.time_s >= settle_s
    w_in = float(np.mean(r["w_in_rad_s"][last]))
    w_veh = float(np.mean(r["w_vehicle_rad_s"][last]))
    return {"range": rng, "istroke": float(np.mean(r["istroke"][last])),
            "speed_ratio": w_veh / p.vehicle.final_drive_ratio / w_in,
            "w_in_rad_s": w_in, "w_motor_rad_s": float(np.mean(r["w_motor_rad_s"][last])),
            "p_hsu_pa": float(np.mean(r["p_hsu_pa"][last])),
            "tq_out_nm": float(np.mean(r["tq_out_nm"][last]))}


def steady_state_points(p: Params, n_per_range: int = 4, **kw: Any) -> list[dict[str, Any]]:
    """Steady-state points spread over each range's operating span."""
    pts = []
    for k in (1, 2, 3, 4):
        lo, hi = operating_span(p, k)
        for s in np.linspace(lo + 0.05, hi - 0.05, n_per_range):
            pts.append(steady_point(p, k, float(s), **kw))
    return pts
