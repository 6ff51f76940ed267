"""Every soft constraint's error, measured on a dynamic run and bounded (issue 2).

Bounds: gear-ratio and Willis errors < 1e-6 relative, locked-clutch creep < 1e-4 rad/s at the
default timestep. The run is the range-1 stroke ramp at 1600 r/min with 120 N·m: the vehicle
accelerates, so every coupling carries a changing torque.
"""

from __future__ import annotations

import numpy as np
import pytest

from hmt_mj.controllers.stroke import OpenLoopStroke
from hmt_mj.experiments.scenarios import SCENARIOS
from hmt_mj.params import Params
from hmt_mj.sim.loop import InitialState
from hmt_mj.sim.rig import run_rig

P = Params()


@pytest.fixture(scope="module")
def ramp():
    return SCENARIOS["range1-ramp"].run(P).runs["range1-ramp"]


def rel_err(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(a)))


@pytest.mark.parametrize(
    ("driven", "driver", "ratio"),
    [("w_pump_rad_s", "w_in_rad_s", P.gears.i_ep), ("w_sun1_rad_s", "w_in_rad_s", 1.0),
     ("w_ring_rad_s", "w_motor_rad_s", P.gears.i_mr),
     ("w_odd_shaft_rad_s", "w_carrier_rad_s", 1.0), ("w_even_shaft_rad_s", "w_sun2_rad_s", 1.0),
     ("w_vehicle_rad_s", "w_out_rad_s", 1.0)],
)
def test_gear_ratio_error(ramp, driven, driver, ratio):
    assert rel_err(ramp[driven], ratio * ramp[driver]) < 1e-6  # issue 2 bound


def test_willis_residuals(ramp):
    g = P.gears
    ws, wr, wc, w2 = (ramp[k] for k in ("w_sun1_rad_s", "w_ring_rad_s", "w_carrier_rad_s",
                                         "w_sun2_rad_s"))
    r1 = (g.z_s1 * ws + g.z_r * wr) / (g.z_s1 + g.z_r) - wc
    r2 = g.q * ws + (1 - g.q) * wc - w2
    scale = np.max(np.abs(ws))
    assert np.max(np.abs(r1)) / scale < 1e-6  # issue 2 bound
    assert np.max(np.abs(r2)) / scale < 1e-6


def test_locked_clutch_creep(ramp):
    # CL1 and FOR are engaged and locked throughout; issue 2 bound 1e-4 rad/s
    assert np.max(np.abs(ramp["slip_cl1_rad_s"])) < 1e-4
    assert np.max(np.abs(ramp["slip_for_rad_s"])) < 1e-4


def test_locked_clutch_creep_at_high_load():
    # 400 N·m at the output: the noslip pass keeps creep far below the bound
    tcu = OpenLoopStroke(lambda t: -0.70, [1, 0, 0, 0, 1, 0], 0.01)
    r = run_rig(P, tcu, duration_s=1.0, initial=InitialState(range=1, direction=1,
                 istroke=-0.6), w_in_rad_s=167.55, tq_load_nm=400.0)
    assert np.max(np.abs(r["slip_cl1_rad_s"])) < 1e-4


def test_slipping_clutch_transmits_its_capacity():
    # a slipping clutch transmits exactly its capacity (N·μ·R·A·P), opposing the slip: start in
    # range 1 at the 1-2 point, then command CL2 while CL1 stays on with the stroke moved off
    # sync, so CL2 slips against CL1 (a tie-up limited by the capacities).
    tcu = OpenLoopStroke(lambda t: -0.3, [1, 1, 0, 0, 1, 0], 0.01)
    r = run_rig(P, tcu, duration_s=0.8, initial=InitialState(range=1, direction=1,
                 istroke=-0.3), w_in_rad_s=167.55, tq_load_nm=100.0)
    n_slipping = 0
    for cl in ("cl1", "cl2"):
        slipping = (np.abs(r[f"slip_{cl}_rad_s"]) > 0.05) & (r[f"cap_{cl}_nm"] > 10.0)
        n_slipping += np.count_nonzero(slipping)
        tq, cap = r[f"tq_{cl}_nm"][slipping], r[f"cap_{cl}_nm"][slipping]
        np.testing.assert_allclose(np.abs(tq), cap, rtol=1e-6)
        assert np.all(tq * r[f"slip_{cl}_rad_s"][slipping] < 0)
    assert n_slipping > 100  # the tie-up really slips a clutch for a while
