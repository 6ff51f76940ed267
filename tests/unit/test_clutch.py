"""Fast tests of the clutch element (hmt_mj.plant.clutch) on a two-inertia rig."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from hmt_mj.errors import InputError
from hmt_mj.plant.clutch import (
    CLUTCH_SOLIMP_FRICTION,
    ClutchBank,
    add_clutch,
    clutch_tendon_name,
)

RIG = """
<mujoco>
  <compiler inertiafromgeom="false"/>
  <option timestep="{dt}" gravity="0 0 0" integrator="implicitfast"/>
  <worldbody>
    <body name="a"><inertial pos="0 0 0" mass="1" diaginertia="{ja} {ja} {ja}"/>
      <joint name="a" type="hinge" axis="0 0 1"/><geom size=".01" contype="0" conaffinity="0"/>
    </body>
    <body name="b" pos=".1 0 0"><inertial pos="0 0 0" mass="1" diaginertia="{jb} {jb} {jb}"/>
      <joint name="b" type="hinge" axis="0 0 1"/><geom size=".01" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator><motor name="tau" joint="a" ctrllimited="false"/></actuator>
</mujoco>
"""


def make_rig(
    *, dt: float = 1e-3, ja: float = 1.0, jb: float = 1.0, ratio: float = 1.0, peak: float = 1.0
) -> tuple[mujoco.MjModel, mujoco.MjData, ClutchBank]:
    spec = mujoco.MjSpec.from_string(RIG.format(dt=dt, ja=ja, jb=jb))
    add_clutch(spec, "c", "a", "b", ratio=ratio)
    model = spec.compile()
    data = mujoco.MjData(model)
    return model, data, ClutchBank(model, data, ["c"], peak=peak)


def run(model, data, bank, cap: float, tau: float, n: int) -> None:
    data.ctrl[0] = tau
    for _ in range(n):
        bank.set_capacity([cap])
        mujoco.mj_step(model, data)
    bank.observe()


def test_add_clutch_builds_the_tendon() -> None:
    model, _, bank = make_rig(dt=1e-4, ratio=2.5)
    t = model.tendon(clutch_tendon_name("c")).id
    assert bank.names == ("c",)
    assert bank.tendon_ids.tolist() == [t]
    adr = model.tendon_adr[t]
    assert model.wrap_prm[adr : adr + 2].tolist() == [1.0, -2.5]
    assert model.tendon_solref_fri[t].tolist() == pytest.approx([2e-4, 1.0])
    assert model.tendon_solimp_fri[t].tolist() == pytest.approx(list(CLUTCH_SOLIMP_FRICTION))
    assert model.tendon_frictionloss[t] == 0.0


@pytest.mark.parametrize("ratio", [1.0, 2.0, -0.5])
@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_slipping_transmits_exactly_the_capacity(ratio: float, direction: float) -> None:
    model, data, bank = make_rig(ja=1.0, jb=2.0, ratio=ratio)
    data.qvel[:] = [10.0 * direction, 0.0]
    cap = 5.0
    for _ in range(50):
        w0 = data.qvel.copy()
        bank.set_capacity([cap])
        mujoco.mj_step(model, data)
        bank.observe()
        slip, torque, locked = bank.state(0)
        # opposes the slip, magnitude exactly the capacity
        assert torque == pytest.approx(-math.copysign(cap, slip), rel=1e-9)
        assert not locked
        # joint a gets +T, joint b gets -ratio*T (inertias 1 and 2 kg·m²)
        dw = (data.qvel - w0) / model.opt.timestep
        assert dw[0] == pytest.approx(torque / 1.0, rel=1e-9)
        assert dw[1] == pytest.approx(-ratio * torque / 2.0, rel=1e-9)
    assert bank.slip_speed[0] == pytest.approx(data.qvel[0] - ratio * data.qvel[1])


@pytest.mark.parametrize("ratio", [1.0, 3.0, -1.0])
def test_locked_creep_and_torque(ratio: float) -> None:
    ja, jb, tau = 1.0, 3.0, 4.0
    model, data, bank = make_rig(dt=1e-3, ja=ja, jb=jb, ratio=ratio)
    # required clutch torque on a so that w_a = ratio*w_b: T = -(tau/ja)/(1/ja + ratio²/jb)
    t_req = -(tau / ja) / (1.0 / ja + ratio**2 / jb)
    creep = 0.0
    data.ctrl[0] = tau
    for _ in range(1000):
        bank.set_capacity([20.0])
        mujoco.mj_step(model, data)
        bank.observe()
        creep = max(creep, abs(bank.state(0)[0]))
    slip, torque, locked = bank.state(0)
    assert locked
    assert creep < 1e-4  # brief: locked creep < 1e-4 rad/s at dt = 1e-3
    assert torque == pytest.approx(t_req, abs=0.01)  # brief: within 0.01 N·m of the required
    # the pair accelerates as one body
    assert data.qvel[0] == pytest.approx(ratio * data.qvel[1], abs=1e-4)


def test_capacity_raised_from_zero_at_run_time() -> None:
    model, data, bank = make_rig(ja=1.0, jb=1.0)
    data.qvel[:] = [10.0, 0.0]
    run(model, data, bank, cap=0.0, tau=0.0, n=100)
    assert data.qvel.tolist() == [10.0, 0.0]  # free: nothing transmitted
    assert bank.torque[0] == 0.0 and not bank.locked[0]
    run(model, data, bank, cap=20.0, tau=0.0, n=10)
    assert bank.torque[0] == pytest.approx(-20.0) and not bank.locked[0]
    run(model, data, bank, cap=20.0, tau=0.0, n=500)
    assert bank.locked[0]
    # momentum is conserved: both end at 5 rad/s
    assert data.qvel.tolist() == pytest.approx([5.0, 5.0], abs=1e-6)


def test_breakaway_holds_105_percent_and_breaks_at_115_percent() -> None:
    sliding = 10.0
    for factor, breaks in ((1.05, False), (1.15, True)):
        model, data, bank = make_rig(dt=1e-3, ja=1.0, jb=1.0, peak=1.1)
        tau = 2.0 * factor * sliding  # equal inertias: the clutch must carry tau/2
        assert bank.locked.tolist() == [False]
        data.ctrl[0] = tau
        slips, torques, locks = [], [], []
        for _ in range(500):
            bank.set_capacity([sliding])
            mujoco.mj_step(model, data)
            bank.observe()
            s, f, lk = bank.state(0)
            slips.append(s)
            torques.append(f)
            locks.append(lk)
        if not breaks:
            assert all(locks)
            assert max(abs(s) for s in slips) < 1e-4
            assert torques[-1] == pytest.approx(-factor * sliding, abs=0.01)
        else:
            assert not any(locks[2:])
            assert slips[-1] > 0.1
            # once slipping, the clutch transmits the sliding torque, not the static one
            assert torques[-1] == pytest.approx(-sliding, rel=1e-9)
            assert bank.capacity[0] == pytest.approx(sliding)
    # without a break-away factor 1.05x sliding torque makes it slip
    model, data, bank = make_rig(dt=1e-3, peak=1.0)
    run(model, data, bank, cap=sliding, tau=2.1 * sliding, n=100)
    assert not bank.locked[0] and bank.slip_speed[0] > 0.01


def test_slip_through_zero_locks_and_peak_is_applied() -> None:
    # b is driven faster than a while they slip; when the slip would reverse the clutch sticks
    model, data, bank = make_rig(ja=1.0, jb=1.0, peak=1.1)
    data.qvel[:] = [0.0, 1.0]
    run(model, data, bank, cap=10.0, tau=0.0, n=1)
    assert not bank.locked[0]
    run(model, data, bank, cap=10.0, tau=0.0, n=200)
    assert bank.locked[0]
    assert bank.capacity[0] == pytest.approx(11.0)
    assert data.qvel.tolist() == pytest.approx([0.5, 0.5], abs=1e-6)



def test_input_errors() -> None:
    spec = mujoco.MjSpec.from_string(RIG.format(dt=1e-3, ja=1, jb=1))
    with pytest.raises(InputError, match="no joint named 'x'"):
        add_clutch(spec, "c", "a", "x")
    with pytest.raises(InputError, match="ratio"):
        add_clutch(spec, "c", "a", "b", ratio=0.0)
    with pytest.raises(InputError, match="both"):
        add_clutch(spec, "c", "a", "a")
    add_clutch(spec, "c", "a", "b")
    with pytest.raises(InputError, match="already exists"):
        add_clutch(spec, "c", "a", "b")
    model = spec.compile()
    data = mujoco.MjData(model)
    with pytest.raises(InputError, match="no tendon named 'clutch_zz'"):
        ClutchBank(model, data, ["zz"])
    with pytest.raises(InputError, match="peak"):
        ClutchBank(model, data, ["c"], peak=0.9)
    bank = ClutchBank(model, data, ["c"])
    with pytest.raises(InputError, match="not finite"):
        bank.set_capacity([float("nan")])
    with pytest.raises(InputError, match="need 1 values"):
        bank.set_capacity([1.0, 2.0])
    # negative capacity means free
    bank.set_capacity(np.array([-3.0]))
    assert bank.capacity.tolist() == [0.0]
    # clutches built for dt = 1e-3 are too soft at dt = 1e-4
    model.opt.timestep = 1e-4
    with pytest.raises(InputError, match="larger than 2\\*timestep"):
        ClutchBank(model, data, ["c"])
