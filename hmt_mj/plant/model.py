"""Build the MuJoCo model of the HMT rig from ``mjcf/hmt.xml`` and a parameter set.

The XML owns the topology, names and visuals. :func:`build_spec` sets every number that
:mod:`hmt_mj.params` owns and adds the couplings:

* **fixed gear pairs** as joint equalities ``q_1 = i·q_2`` (input→S1, input→pump, motor→ring,
  carrier→odd shaft, S2→even shaft, HMT output→vehicle);
* **the compound planetary** as two fixed tendons held at zero length by tendon equalities
  (the Willis relations of PHYSICS.md §1.3): ``z_S1·q_S1 + z_R·q_R − (z_S1+z_R)·q_C = 0`` and
  ``q·q_S1 + (1−q)·q_C − q_S2 = 0``;
* **the clutches** CL1–CL4 (clutch shaft to sub-shift output through the range gear) and
  FOR/REV (sub-shift output to HMT output, REV through an idler), added with
  :func:`hmt_mj.plant.clutch.add_clutch`;
* **the mechanical losses** (:mod:`hmt_mj.plant.losses`): joint damping for the viscous drags,
  friction losses on the pump, motor, input, sub-shift output and HMT output joints and on
  three planetary mesh tendons for the load-dependent losses;
* **the hydrostatic unit** as a "flow" tendon ``L = c_p·q_pump − c_m·q_motor − x_leak`` (in cm³)
  with stiffness β/V: its spring force is the pressure difference ΔP, which loads the pump with
  −istroke·D_p·ΔP and drives the motor with D_m·ΔP. The leak joint's damping 1/C_L makes its
  speed the leakage flow C_L·ΔP. The pump coefficient c_p = istroke·D_p is rewritten at run time
  by :class:`HsuCoupling`, which also re-anchors the spring so that a stroke change does not
  jump the pressure (MUJOCO_NOTES.md: a changing ratio must not add di/dt·q).

Constraint settings: every equality uses ``solref = (k·dt, 1)`` with k =
``SimParams.constraint_tc_steps`` (2, MuJoCo's floor) and ``solimp = (0.9999, 0.9999, 0.001)``;
``tests/model/test_constraints.py`` measures the errors this leaves.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from hmt_mj.params import Params
from hmt_mj.physics.topology import CLUTCHES, SHAFTS, clutch_ratio
from hmt_mj.plant.clutch import add_clutch, clutch_tendon_name
from hmt_mj.plant.effects import from_params
from hmt_mj.plant.losses import add_losses
from hmt_mj.resources import mjcf_path

VOLUME_SCALE_M3: float = 1.0e-6
"""The HSU tendon's length unit: 1 cm³. Its force is then the pressure difference in MPa."""

_INERTIA_FIELD = {
    "input": "input_kgm2", "sun1": "sun1_kgm2", "pump": "pump_kgm2", "motor": "motor_kgm2",
    "ring": "ring_kgm2", "carrier": "carrier_kgm2", "sun2": "sun2_kgm2",
    "odd_shaft": "odd_shaft_kgm2", "even_shaft": "even_shaft_kgm2",
    "subshift_out": "subshift_out_kgm2", "hmt_out": "hmt_out_kgm2",
}

LEAK_TIME_CONSTANT_STEPS = 1.0
"""The leak joint's mass is chosen so that its velocity settles in this many timesteps:
effectively massless (the leak flow follows ΔP instantly) but well conditioned."""



def build_spec(p: Params) -> mujoco.MjSpec:
    """Parse ``mjcf/hmt.xml`` and set every parameter and coupling from ``p``."""
    spec = mujoco.MjSpec.from_file(mjcf_path("hmt.xml"))
    dt = p.sim.dt_s
    spec.option.timestep = dt
    spec.option.noslip_iterations = p.sim.noslip_iterations
    solref = [p.sim.constraint_tc_steps * dt, 1.0]
    imp = p.sim.constraint_impedance
    solimp = [imp, imp, 0.001, 0.5, 2.0]

    for shaft, fname in _INERTIA_FIELD.items():
        j = getattr(p.inertia, fname)
        if shaft == "input":  # the traction motor's rotor turns with the input shaft
            j += p.drive.rotor_inertia_kgm2
        body = spec.body(shaft)
        body.mass = 1.0
        body.inertia = [j, j, j]
    veh = p.vehicle.inertia_at_output_kgm2
    spec.body("vehicle").mass = 1.0
    spec.body("vehicle").inertia = [veh, veh, veh]

    g, h = p.gears, p.hsu
    # Fixed gear pairs: joint1 = ratio * joint2.
    for j1, j2, ratio in (
        ("sun1", "input", 1.0),
        ("pump", "input", g.i_ep),
        ("ring", "motor", g.i_mr),
        ("odd_shaft", "carrier", 1.0),
        ("even_shaft", "sun2", 1.0),
        ("vehicle", "hmt_out", 1.0),
    ):
        spec.add_equality(type=mujoco.mjtEq.mjEQ_JOINT, name=f"gear_{j1}", name1=j1, name2=j2,
                          data=[0.0, ratio, 0.0, 0.0, 0.0] + [0.0] * 7,
                          solref=solref, solimp=solimp)

    # Compound planetary: two Willis relations as zero-length fixed tendons (normalised so the
    # largest coefficient is 1: the residual is then a speed in rad/s of that member).
    zs, zr = float(g.z_s1), float(g.z_r)
    willis1 = spec.add_tendon(name="willis_ring")
    for joint, coef in (("sun1", zs / (zs + zr)), ("ring", zr / (zs + zr)), ("carrier", -1.0)):
        willis1.wrap_joint(joint, coef)
    willis2 = spec.add_tendon(name="willis_sun2")
    for joint, coef in (("sun1", g.q), ("carrier", 1.0 - g.q), ("sun2", -1.0)):
        willis2.wrap_joint(joint, coef)
    for tname in ("willis_ring", "willis_sun2"):
        spec.add_equality(type=mujoco.mjtEq.mjEQ_TENDON, name=tname, name1=tname,
                          data=[0.0] * 12, solref=solref, solimp=solimp)

    for name in CLUTCHES:
        ja, jb, ratio = clutch_ratio(p, name)
        add_clutch(spec, name, ja, jb, ratio, timestep=dt)

    # Hydrostatic unit: flow tendon in cm³, spring β/V (MPa per cm³), leak joint damping 1/C_L.
    cm = h.disp_motor_m3_rad / VOLUME_SCALE_M3
    k_mpa_cm3 = h.bulk_modulus_pa / h.line_volume_m3 * VOLUME_SCALE_M3 * 1e-6
    flow = spec.add_tendon(name="hsu_flow", stiffness=[k_mpa_cm3, 0.0, 0.0],
                           springlength=[0.0, 0.0])
    flow.wrap_joint("pump", 0.0)  # istroke·cp, written at run time
    flow.wrap_joint("motor", -cm)
    leak = spec.joint("hsu_leak")
    if h.leakage_m3_s_pa > 0.0:
        flow.wrap_joint("hsu_leak", -1.0)
        b = 1.0 / (h.leakage_m3_s_pa / VOLUME_SCALE_M3 * 1e6)  # MPa·s/cm³
        leak.damping = [b, 0.0, 0.0]
        spec.body("hsu_leak").mass = b * LEAK_TIME_CONSTANT_STEPS * dt
    else:
        spec.body("hsu_leak").mass = 1.0

    drive = spec.actuator("drive")
    kv = p.drive.speed_gain_nm_s_rad
    drive.gainprm = [kv] + [0.0] * 9
    drive.biasprm = [0.0, 0.0, -kv] + [0.0] * 7
    drive.forcerange = [-p.drive.torque_limit_nm, p.drive.torque_limit_nm]
    add_losses(spec, p)  # after the clutches: the mesh tendons follow the clutch tendons
    for effect in from_params(p.effects):
        effect.build(spec, p)
    return spec


@dataclass(frozen=True, kw_only=True)
class Ids:
    """Indices into a compiled model: addresses of joints, tendons, actuators, equalities."""

    dof: dict[str, int]
    qpos: dict[str, int]
    clutch_tendon: tuple[int, ...]
    hsu_tendon: int
    hsu_pump_wrap: int
    leak_dof: int
    drive: int
    dyno: int
    equality: dict[str, int]


@dataclass(frozen=True, kw_only=True)
class HmtModel:
    """A compiled HMT model with its parameters and indices."""

    params: Params
    model: mujoco.MjModel
    ids: Ids

    @property
    def hsu_stiffness_mpa_cm3(self) -> float:
        """Stiffness of the HSU flow tendon: ΔP in MPa per cm³ of compressed volume."""
        return float(self.model.tendon_stiffness[self.ids.hsu_tendon])


def build_model(p: Params | None = None) -> HmtModel:
    """Compile the HMT model for parameter set ``p`` (default: the default rig)."""
    p = p or Params()
    spec = build_spec(p)
    model = spec.compile()
    obj = mujoco.mjtObj

    def jid(name: str) -> int:
        return mujoco.mj_name2id(model, obj.mjOBJ_JOINT, name)

    dof = {n: int(model.jnt_dofadr[jid(n)]) for n in SHAFTS}
    qpos = {n: int(model.jnt_qposadr[jid(n)]) for n in SHAFTS}
    tid = {model.tendon(i).name: i for i in range(model.ntendon)}
    hsu = tid["hsu_flow"]
    ids = Ids(
        dof=dof, qpos=qpos,
        clutch_tendon=tuple(tid[clutch_tendon_name(c)] for c in CLUTCHES),
        hsu_tendon=hsu,
        hsu_pump_wrap=int(model.tendon_adr[hsu]),
        leak_dof=int(model.jnt_dofadr[jid("hsu_leak")]),
        drive=mujoco.mj_name2id(model, obj.mjOBJ_ACTUATOR, "drive"),
        dyno=mujoco.mj_name2id(model, obj.mjOBJ_ACTUATOR, "dyno"),
        equality={model.eq(i).name: i for i in range(model.neq)},
    )
    return HmtModel(params=p, model=model, ids=ids)


class HsuCoupling:
    """Run-time stroke of the HSU: writes the pump coefficient and keeps ΔP continuous.

    The flow tendon's length is ``istroke·c_p·q_pump − c_m·q_motor − x_leak``. Changing the
    stroke from s to s' changes the length by ``(s'−s)·c_p·q_pump`` although no oil moved, so the
    spring's rest length is moved by the same amount.
    """

    __slots__ = ("_m", "_wrap", "_cp", "_q_pump", "_ten", "stroke", "_data", "_qpos", "_len",
                 "_ls", "_k", "_wrap_prm")

    def __init__(self, hm: HmtModel, data: mujoco.MjData, istroke: float = 0.0) -> None:
        self._m = hm.model
        self._wrap = hm.ids.hsu_pump_wrap
        self._cp = hm.params.hsu.disp_pump_max_m3_rad / VOLUME_SCALE_M3
        self._q_pump = hm.ids.qpos["pump"]
        self._ten = hm.ids.hsu_tendon
        # memoryviews of the arrays read and written every plant period (fetching an array
        # from MjModel/MjData costs more than the arithmetic, and a memoryview's items are plain
        # floats); the data's are refreshed if another MjData is passed
        self._ls = memoryview(self._m.tendon_lengthspring[self._ten])
        self._k = memoryview(self._m.tendon_stiffness)
        self._wrap_prm = memoryview(self._m.wrap_prm)
        self._data = None
        self.stroke = 0.0
        self._m.wrap_prm[self._wrap] = 0.0
        self.set_stroke(data, istroke)

    def _views(self, data: mujoco.MjData) -> None:
        self._data = data
        self._qpos = memoryview(data.qpos)
        self._len = memoryview(data.ten_length)

    def set_stroke(self, data: mujoco.MjData, istroke: float) -> None:
        """Set the stroke (dimensionless, clipped to [-1, 1])."""
        s = -1.0 if istroke < -1.0 else (1.0 if istroke > 1.0 else istroke)
        ds = s - self.stroke
        if ds != 0.0:
            if data is not self._data:
                self._views(data)
            shift = ds * self._cp * self._qpos[self._q_pump]
            ls = self._ls
            ls[0] += shift
            ls[1] += shift
            self._wrap_prm[self._wrap] = s * self._cp
            self.stroke = s

    def set_pressure(self, data: mujoco.MjData, dp_pa: float) -> None:
        """Set the pressure difference by moving the spring's rest length (for initial states)."""
        k = float(self._m.tendon_stiffness[self._ten])
        mujoco.mj_tendon(self._m, data)
        length = float(data.ten_length[self._ten])
        rest = length - dp_pa * 1e-6 / k
        self._m.tendon_lengthspring[self._ten] = (rest, rest)

    def pressure_pa(self, data: mujoco.MjData) -> float:
        """Pressure difference ΔP in Pa (positive: the pump delivers on port A at + stroke)."""
        if data is not self._data:
            self._views(data)
        ten = self._ten
        return (self._len[ten] - self._ls[0]) * self._k[ten] * 1e6


def speeds_to_qvel(hm: HmtModel, speeds: object) -> np.ndarray:
    """A qvel vector from a :class:`~hmt_mj.physics.kinematics.ShaftSpeeds` (leak speed 0)."""
    qvel = np.zeros(hm.model.nv)
    for name, adr in hm.ids.dof.items():
        qvel[adr] = float(getattr(speeds, name))
    return qvel
