"""Clutch hydraulics against the paper's timing model (PHYSICS.md §1.6, §3.1; issue 4.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmt_mj.params import Params
from hmt_mj.plant.hydraulics import ClutchHydraulics

P = Params()
DT = 1e-3
W_PUMP = 167.55  # input speed, rad/s (1600 r/min)


def run(cmd_of_t, engaged, t_end=1.0, params=P):
    h = ClutchHydraulics(params.clutch, params.supply, 2, DT)
    h.set_engaged(engaged)
    out = []
    for k in range(int(round(t_end / DT))):
        t = k * DT
        h.command(t, cmd_of_t(t))
        h.step(t + DT, W_PUMP)
        out.append((t + DT, h.p[0], h.cap[0], h.p[1], h.cap[1], h.p_line))
    return np.array(out)


def test_oncoming_no_torque_before_kiss_then_rise():
    a = run(lambda t: [0, 1] if t >= 0.1 else [0, 0], [0, 0])
    t, p, cap = a[:, 0], a[:, 3], a[:, 4]
    t_kiss = 0.1 + P.clutch.td_on_s + P.clutch.fill_time_s  # paper td_on + fill = t_S
    assert np.all(p[t < 0.1 + P.clutch.td_on_s - 1e-9] == 0.0)  # valve dead time 0.07 s
    assert np.all(cap[t < t_kiss - 2 * DT] == 0.0)  # no torque before the kissing point
    assert cap[np.searchsorted(t, t_kiss + 2 * DT)] > 0.0
    # from the kiss, the valve-side pressure rises towards the line pressure with a_eng (50 ms)
    # and the piston's follows it through the ring lag: two first-order lags in series (one,
    # 1 - e^-1 at t = a_eng, with the default ring_time_s = 0)
    t1, t2 = P.clutch.a_eng_s, P.clutch.ring_time_s
    i = np.searchsorted(t, t_kiss + t1)
    p_line = a[i, 5]
    frac = (p[i] - P.clutch.kiss_pressure_pa) / (p_line - P.clutch.kiss_pressure_pa)
    want = (1.0 - math.exp(-1.0) if t2 == 0.0 else
            1.0 - (t1 * math.exp(-1.0) - t2 * math.exp(-t1 / t2)) / (t1 - t2))
    assert frac == pytest.approx(want, abs=0.02)


def test_ring_lag_rounds_the_rise_at_the_kiss():
    # with a ring lag the piston's pressure starts with zero slope (two lags in series)
    p2 = P.replace({"clutch": {"ring_time_s": 0.015}})
    a0 = run(lambda t: [0, 1] if t >= 0.1 else [0, 0], [0, 0])
    a1 = run(lambda t: [0, 1] if t >= 0.1 else [0, 0], [0, 0], params=p2)
    # the kiss: the first sample above the kissing pressure (it falls inside a 1 ms period)
    k = int(np.argmax(a0[:, 3] > P.clutch.kiss_pressure_pa + 1.0))
    i = k + 5
    rise0 = a0[i, 3] - P.clutch.kiss_pressure_pa
    rise1 = a1[i, 3] - P.clutch.kiss_pressure_pa
    # 5 ms after the kiss (less up to one period): one lag gives 1 - e^(-5/50) = 9.5 % of the
    # step, two lags (50 ms, 15 ms) 1 - (50 e^(-0.1) - 15 e^(-1/3))/35 = 1.5 %
    step = a0[i, 5] - P.clutch.kiss_pressure_pa
    assert rise0 / step == pytest.approx(1.0 - math.exp(-0.1), abs=0.02)
    assert rise1 / step == pytest.approx(
        1.0 - (0.05 * math.exp(-0.1) - 0.015 * math.exp(-1.0 / 3.0)) / 0.035, abs=0.01)
    assert rise1 < 0.3 * rise0


def test_offgoing_dump_is_exponential_72p8ms():
    a = run(lambda t: [0, 0] if t >= 0.1 else [1, 0], [1, 0])
    t, p, cap = a[:, 0], a[:, 1], a[:, 2]
    t_dump = 0.1 + P.clutch.td_off_s  # paper: td_off 0.02 s
    assert np.all(np.abs(p[t <= t_dump] / p[0] - 1.0) < 0.02)  # held at line pressure
    i0, i1 = np.searchsorted(t, t_dump + 0.01), np.searchsorted(t, t_dump + 0.11)
    tau = (t[i1] - t[i0]) / math.log(p[i0] / p[i1])
    assert tau == pytest.approx(0.0728, rel=1e-3)  # PHYSICS.md §1.6: a_dis = 72.8 ms
    assert cap[-1] < 1e-3 * P.clutch.torque_per_pa * 20e5  # the pack opened


def test_line_pressure_is_20_bar():
    a = run(lambda t: [1, 0], [1, 0], t_end=0.2)
    # paper: line pressure 20 bar (relief valve a little above its setting at full pump flow)
    assert a[-1, 5] == pytest.approx(20e5, rel=0.02)


def test_capacity_law():
    # PHYSICS.md eq. 22 with the proposed pack: N·mu·R_eff·A·P = 1.7 kN·m at 20 bar
    a = run(lambda t: [1, 0], [1, 0], t_end=0.05)
    # on the net clamp pressure (PHYSICS.md §3.3): P − P_kiss
    assert a[-1, 2] == pytest.approx(P.clutch.torque_per_pa * (a[-1, 1]
                                                               - P.clutch.kiss_pressure_pa))
