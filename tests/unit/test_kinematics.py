"""The analytic speed-ratio lines (PHYSICS.md §1.3, §4) against the paper's numbers."""

from __future__ import annotations

import numpy as np
import pytest

from hmt_mj.params import Params
from hmt_mj.physics.kinematics import (
    shaft_speeds,
    speed_ratio,
    sync_points,
    sync_stroke,
    zero_stroke_even,
    zero_stroke_odd,
)

P = Params()


def test_zero_wheel_speed_at_0p87_in_range_1():
    # paper (PHYSICS.md §3.1): wheel speed zero at istroke 0.87 in gear 1
    assert zero_stroke_odd(P) == pytest.approx(0.87, abs=1e-9)
    assert speed_ratio(P, 0.87, 1) == pytest.approx(0.0, abs=1e-12)
    assert speed_ratio(P, 0.87, 3) == pytest.approx(0.0, abs=1e-12)  # every odd line


def test_even_lines_share_their_zero():
    # PHYSICS.md §1.3: s0_S2 = s0_C·(1 − (1+a)q/((q−1)a)) = −4.35 for the proposed gears
    s0 = zero_stroke_even(P)
    assert s0 == pytest.approx(-4.35, abs=1e-9)
    assert speed_ratio(P, s0, 2) == pytest.approx(0.0, abs=1e-12)
    assert speed_ratio(P, s0, 4) == pytest.approx(0.0, abs=1e-12)


def test_sync_points_match_the_paper():
    # paper: 1-2 sync at istroke -0.72 with SR 0.0171; 2-3 at istroke 0.03
    # (issue 2: stroke within 0.005, SR within 1 %)
    s12 = sync_stroke(P, 1, 2)
    assert s12 == pytest.approx(-0.72, abs=0.005)
    assert speed_ratio(P, s12, 1) == pytest.approx(0.0171, rel=0.01)
    assert sync_stroke(P, 2, 3) == pytest.approx(0.03, abs=0.005)
    # PHYSICS.md §4: same step on both shafts puts 3-4 at -0.72 again
    assert sync_stroke(P, 3, 4) == pytest.approx(-0.72, abs=0.005)


def test_lines_continuous_at_sync_points():
    for sp in sync_points(P):
        assert speed_ratio(P, sp.istroke, sp.lower) == pytest.approx(
            speed_ratio(P, sp.istroke, sp.upper), rel=1e-12)


def test_range3_span_ratio_is_gear_independent():
    # PHYSICS.md §4: span ratio of range 3 is (0.87+0.72)/(0.87-0.03) = 1.893 whatever the gears
    s12, s23 = sync_stroke(P, 1, 2), sync_stroke(P, 2, 3)
    ratio = speed_ratio(P, s12, 3) / speed_ratio(P, s23, 3)
    assert ratio == pytest.approx((0.87 - s12) / (0.87 - s23), rel=1e-12)
    assert ratio == pytest.approx(1.893, abs=0.01)


def test_direction_in_range_1():
    # paper: in gear 1 the speed rises as istroke decreases
    s = np.linspace(0.87, -0.72, 20)
    assert np.all(np.diff(speed_ratio(P, s, 1)) > 0)


def test_physics_table_values():
    # PHYSICS.md §4 table, istroke -0.50: SR1 0.01473, SR2 0.01814, SR3 0.03365, SR4 0.04142
    for k, sr in zip((1, 2, 3, 4), (0.01473, 0.01814, 0.03365, 0.04142), strict=True):
        assert speed_ratio(P, -0.5, k) == pytest.approx(sr, abs=2e-5)


def test_lever_speeds_willis():
    sp = shaft_speeds(P, 100.0, 0.3, 1)
    g = P.gears
    assert g.z_s1 * sp.sun1 + g.z_r * sp.ring == pytest.approx((g.z_s1 + g.z_r) * sp.carrier)
    assert sp.sun2 == pytest.approx(sp.carrier + g.q * (sp.sun1 - sp.carrier))
