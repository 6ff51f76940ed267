"""The MuJoCo model at steady state against the analytic kinematics (issue 2).

* in every range, the model's speed ratio matches the analytic line (with the leakage slip of
  PHYSICS.md §1.1 eq. 3 at the model's own pressure) within 0.5 %;
* the speed lost to HSU leakage equals its analytic value C_L·ΔP/D_m within 5 %.
"""

from __future__ import annotations

import numpy as np
import pytest

from hmt_mj.experiments.steady import steady_point
from hmt_mj.params import Params
from hmt_mj.physics.kinematics import leakage_motor_slip, operating_span, shaft_speeds, speed_ratio
from hmt_mj.plant.losses import lossless

P = Params()


@pytest.mark.parametrize("rng", [1, 2, 3, 4])
def test_steady_state_on_the_speed_ratio_line(rng):
    lo, hi = operating_span(P, rng)
    for s in (lo + 0.1, 0.5 * (lo + hi), hi - 0.1):
        pt = steady_point(P, rng, s, tq_load_nm=150.0)
        slip = leakage_motor_slip(P, pt["p_hsu_pa"])
        sp = shaft_speeds(P, pt["w_in_rad_s"], pt["istroke"], rng, 1, slip)
        sr_line = float(sp.vehicle) / P.vehicle.final_drive_ratio / pt["w_in_rad_s"]
        assert pt["speed_ratio"] == pytest.approx(sr_line, rel=0.005)  # issue 2: 0.5 %
        assert pt["tq_out_nm"] == pytest.approx(150.0, rel=1e-3)  # steady: output = load


@pytest.mark.parametrize("rng", [1, 3])
def test_leakage_speed_loss_matches_analytic(rng):
    lo, hi = operating_span(P, rng)
    s = 0.5 * (lo + hi)
    pt = steady_point(P, rng, s, tq_load_nm=300.0)
    no_leak = P.replace({"hsu": {"leakage_m3_s_pa": 0.0}})
    pt0 = steady_point(no_leak, rng, s, tq_load_nm=300.0)
    # speed lost at the motor, from the model (same stroke, same input speed), rad/s
    loss_model = pt0["w_motor_rad_s"] * pt["w_in_rad_s"] / pt0["w_in_rad_s"] - pt["w_motor_rad_s"]
    loss_analytic = float(leakage_motor_slip(P, pt["p_hsu_pa"]))
    assert abs(loss_analytic) > 1.0  # the effect is there to measure (about 2 r/min/100 bar)
    assert loss_model == pytest.approx(loss_analytic, rel=0.05)  # issue 2: 5 %
    # and the ideal line is the one without leakage
    assert pt0["speed_ratio"] == pytest.approx(float(speed_ratio(P, pt0["istroke"], rng)),
                                               rel=0.005)
    assert np.sign(pt["p_hsu_pa"]) != 0


@pytest.mark.parametrize("rng", [1, 2, 3, 4])
def test_hsu_pressure_statics(rng):
    # lever statics (PHYSICS.md §1.2): the HSU pressure per output torque, with its sign swap
    # at every sub-shift (§5 item 5), against the MuJoCo model's steady state
    from hmt_mj.physics.kinematics import hsu_pressure_per_output_torque

    # the lever statics are the ideal lever's: checked on the model without its mechanical
    # losses (hmt_mj.plant.losses; with them the pressure moves by the HSU and mesh efficiencies)
    lo, hi = operating_span(P, rng)
    pt = steady_point(lossless(P), rng, 0.5 * (lo + hi), tq_load_nm=100.0)
    assert pt["p_hsu_pa"] == pytest.approx(100.0 * hsu_pressure_per_output_torque(P, rng),
                                           rel=0.02)
