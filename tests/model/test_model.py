"""The compiled MuJoCo model: it builds from the package, matches the parameter set, runs clean."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hmt_mj.errors import InputError, SimulationError
from hmt_mj.interface import Command
from hmt_mj.params import Params
from hmt_mj.physics.topology import CLUTCHES, SHAFTS
from hmt_mj.plant.model import build_model
from hmt_mj.resources import mjcf_path
from hmt_mj.sim.loop import InitialState, check_warnings, simulate

P = Params()


def test_xml_opens_on_its_own():
    m = mujoco.MjModel.from_xml_path(mjcf_path("hmt.xml"))
    assert m.njnt == len(SHAFTS) + 1  # + the HSU leak joint


def test_names_exist_and_params_in_sync():
    hm = build_model(P)
    m = hm.model
    for s in SHAFTS:
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, s) >= 0
    # inertias (about the hinge axis x) come from the parameter set
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "carrier")
    assert m.body_inertia[bid, 0] == pytest.approx(P.inertia.carrier_kgm2)
    bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "vehicle")
    assert m.body_inertia[bid, 0] == pytest.approx(P.vehicle.inertia_at_output_kgm2)
    # gear ratios are the equalities' polynomial coefficient
    eq = hm.ids.equality["gear_pump"]
    assert m.eq_data[eq, 1] == pytest.approx(P.gears.i_ep)
    eq = hm.ids.equality["gear_ring"]
    assert m.eq_data[eq, 1] == pytest.approx(P.gears.i_mr)
    assert m.opt.timestep == P.sim.dt_s
    # the HSU spring is beta/V in MPa per cm³
    assert hm.hsu_stiffness_mpa_cm3 == pytest.approx(
        P.hsu.bulk_modulus_pa / P.hsu.line_volume_m3 * 1e-12)
    assert len(hm.ids.clutch_tendon) == len(CLUTCHES)


class RandomTcu:
    """Seeded random valve and stroke commands (menagerie's model test, for a drivetrain)."""

    period_s = 0.01

    def __init__(self, seed):
        self.seed = seed
        self.reset()

    def reset(self):
        self.rng = np.random.default_rng(self.seed)
        self.cmd = Command(0.0, [1, 0, 0, 0, 1, 0])

    def step(self, t, obs):
        self.cmd.u_stroke = float(np.clip(self.cmd.u_stroke + self.rng.normal(0, 0.05), -1, 1))
        if self.rng.random() < 0.02:
            k = int(self.rng.integers(0, 4))
            self.cmd.valves[:4] = [1 if i == k else 0 for i in range(4)]
        return self.cmd


def run_random(seed):
    return simulate(build_model(P), RandomTcu(seed), duration_s=1.0,
                    initial=InitialState(range=1, direction=1, istroke=0.5),
                    w_in_rad_s=167.55, tq_load_nm=lambda t: 100 + 50 * np.sin(3 * t))


def test_random_control_runs_without_warning_and_is_deterministic():
    a, b = run_random(7), run_random(7)
    for name in a.names:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    for name in a.names:
        if name not in ("istroke_cmd", "v_target_kmh"):  # NaN: no stroke or speed target
            assert np.all(np.isfinite(a[name])), name
    c = run_random(8)
    assert not np.array_equal(a["istroke"], c["istroke"])


def test_mujoco_warning_is_an_error():
    hm = build_model(P)
    d = mujoco.MjData(hm.model)
    d.qvel[0] = np.nan  # MuJoCo resets and only warns
    mujoco.mj_step(hm.model, d)
    with pytest.raises(SimulationError, match="BADQVEL"):
        check_warnings(d)


class Hold:
    """Holds the stroke at -0.7 in range 1, forward, at 1 kHz."""

    period_s = 0.001

    def reset(self):
        pass

    def step(self, t, obs):
        return Command(-0.7, [1, 0, 0, 0, 1, 0])


def _unstable_run():
    # a 0.01 L HSU line at dt = 1 ms: the hydraulic spring is far too stiff for the step, MuJoCo
    # resets the state and only warns
    p = P.replace({"sim": {"dt_s": 1e-3, "plant_dt_s": 1e-3}, "hsu": {"line_volume_m3": 1e-8}})
    simulate(build_model(p), Hold(), duration_s=2.0,
             initial=InitialState(range=1, direction=1, istroke=-0.7),
             w_in_rad_s=167.55, tq_load_nm=300.0)


def test_unstable_run_raises():
    # hmt-mj must raise instead of returning a result when MuJoCo reset the run
    with pytest.raises(SimulationError, match="BADQACC"):
        _unstable_run()


def test_garbage_collector_is_on_again_after_a_run_that_raised():
    # Bug (issue 10): simulate paused the collector and re-enabled it only on success, so every
    # run that raised (a MuJoCo reset) left it off for the rest of the process.
    import gc

    assert gc.isenabled()
    with pytest.raises(SimulationError):
        _unstable_run()
    assert gc.isenabled(), "the garbage collector was left off by a run that raised"


def test_controller_period_must_be_whole_multiple():
    class Odd:
        period_s = 0.0015

        def reset(self):
            pass

        def step(self, t, obs):
            return Command()

    with pytest.raises(InputError, match="period_s"):
        simulate(build_model(P), Odd(), duration_s=0.1, initial=InitialState(),
                 w_in_rad_s=100.0, tq_load_nm=0.0)
