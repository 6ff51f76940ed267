"""Mechanical losses of the nominal model, and where each lives in MuJoCo.

Declared physics (PHYSICS.md eqs (1)–(5), §5 item 6), always on; the parameters are
:class:`hmt_mj.params.LossParams` (``[losses]``). No Python runs per MuJoCo step: the
viscous drags are joint damping (integrated implicitly by ``implicitfast``), and every
load-dependent loss is a MuJoCo *friction loss* whose size :class:`MechanicalLosses` writes
once per plant period from the load the element transmitted, the way the clutches' capacities
are written. A friction loss always opposes its joint's (or tendon's) motion, so it can only
take power out, never put it in; its power is ``f·|v|``.

============================  ===========================================  ====================
loss                          size written each plant period               MuJoCo element
============================  ===========================================  ====================
HSU pump η_pm (eq. 2) +       pumping: ``|T_h|·(1/η_pm − 1)``; motoring:   ``frictionloss`` of
input→pump gear η_ep (eq. 1)  ``|T_h|·(1 − η_pm)``, ``T_h = s·D_p·ΔP``;    joint ``pump``
                              then the gear on the shaft torque, by the
                              same rule
HSU motor η_mm (eq. 4) +      motoring: ``|T_h|·(1 − η_mm)``; pumping:     ``frictionloss`` of
motor→ring gear η_mR          ``|T_h|·(1/η_mm − 1)``, ``T_h = D_m·ΔP``;    joint ``motor``
                              then the gear
planetary meshes S1–P1, R–P1, ``(1 − η)·|T_member|``, ``T_member`` from    ``frictionloss`` of
S2–P2                         the Willis equalities' forces; on the        tendons ``mesh_*``
                              member's speed relative to the carrier       (``q_member − q_C``)
range gears CL1–CL4           ``Σ_k |T_CLk|·(1/η − 1)`` (the clutch        ``frictionloss`` of
                              drives the output) or ``(1 − η)`` (coast)    joint ``subshift_out``
FOR / REV gears               the same on ``|T_FOR|`` (one mesh) and       ``frictionloss`` of
                              ``|T_REV|`` (two meshes, η²)                 joint ``hmt_out``
charge pump on the input      ``D_cp·p_line/η_cp``                         ``frictionloss`` of
                                                                           joint ``input``
viscous drag                  constant ``c·ω``                             ``damping`` of every
                                                                           shaft joint
============================  ===========================================  ====================

The direction of power flow is decided from the sign of ``T_h·ω`` at the start of the period:
a unit whose shaft gives power to the oil pumps, one that takes power from it motors. The HSU
therefore pumps in one half of each range and motors in the other (its pressure swaps side at
every sub-shift, PHYSICS.md §5 item 5), and the loss factor follows.

Each friction loss is floored at :data:`FLOOR_NM` so that MuJoCo always creates its
constraint row: the rows then never move, and :class:`hmt_mj.plant.clutch.FastClutches` finds the
clutches' rows after the loss rows of the joints.

:func:`loss_signals` turns a run's recorded friction losses and speeds into loss powers
(``p_loss_*_w``), including the HSU leakage (``C_L·ΔP²``) and clutch slip, so that a power
balance can be checked: drive power = output power + the sum of the losses + the change of
kinetic and hydraulic energy.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from typing import Any

import mujoco
import numpy as np

from hmt_mj.params import Params
from hmt_mj.physics.topology import SIGNAL_NAME

FLOOR_NM: float = 1e-6
"""Smallest friction loss written (N·m): keeps every loss's constraint row in place."""

LOSS_JOINTS: tuple[str, ...] = ("input", "pump", "motor", "subshift_out", "hmt_out")
"""Joints that carry a load-dependent friction loss, in the order of :attr:`MechanicalLosses.f`."""

MESH_TENDONS: tuple[tuple[str, str], ...] = (
    ("mesh_s1p1", "sun1"), ("mesh_rp1", "ring"), ("mesh_s2p2", "sun2"))
"""Planetary mesh tendons ``q_member − q_carrier`` and their member."""

LOSS_NAMES: tuple[str, ...] = ("charge_pump", "pump", "motor", "range_gears", "direction_gears",
                               *(t for t, _ in MESH_TENDONS))
"""Names of the written friction losses, in the order of :attr:`MechanicalLosses.f`."""

_SOLIMP = [0.9999, 0.9999, 0.001, 0.5, 2.0]


def drag_coefficients(p: Params) -> dict[str, float]:
    """Viscous drag coefficient of every shaft joint, N·m·s/rad.

    The vehicle has none (the dynamometer emulates it); sun S1 is on the input shaft, so its
    drag is in the input's.
    """
    lp = p.losses
    c = {"input": lp.drag_input_nm_s_rad, "sun1": 0.0, "pump": lp.drag_pump_nm_s_rad,
         "motor": lp.drag_motor_nm_s_rad}
    for s in ("ring", "carrier", "sun2", "odd_shaft", "even_shaft", "subshift_out", "hmt_out"):
        c[s] = lp.drag_gear_shaft_nm_s_rad
    return c


def add_losses(spec: mujoco.MjSpec, p: Params) -> None:
    """Put the losses into the spec: joint damping, friction-loss rows, planetary mesh tendons.

    Call after the clutches have been added (the mesh tendons then come after the clutch
    tendons, so the clutches' friction rows stay where :class:`~hmt_mj.plant.clutch.FastClutches`
    expects them).
    """
    dt = spec.option.timestep
    solref = [2.0 * dt, 1.0]
    for shaft, c in drag_coefficients(p).items():
        spec.joint(shaft).damping = [c, 0.0, 0.0]
    for name in LOSS_JOINTS:
        j = spec.joint(name)
        j.frictionloss = FLOOR_NM
        j.solref_friction = solref
        j.solimp_friction = _SOLIMP
    for tname, member in MESH_TENDONS:
        t = spec.add_tendon(name=tname, frictionloss=FLOOR_NM, solref_friction=solref,
                            solimp_friction=_SOLIMP)
        t.wrap_joint(member, 1.0)
        t.wrap_joint("carrier", -1.0)


def _factor(eta: float, driven: bool) -> float:
    """Loss per unit of the torque on the element's own side.

    ``1/η − 1`` when that side is driven (the power arrives from the other side), ``1 − η``
    when it drives.
    """
    return 1.0 / eta - 1.0 if driven else 1.0 - eta


class MechanicalLosses:
    """Writes every load-dependent friction loss once per plant period.

    Parameters
    ----------
    hm : HmtModel
        The compiled model (built by :func:`hmt_mj.plant.model.build_spec`, which calls
        :func:`add_losses`).
    data : mujoco.MjData
        Its data.
    """

    __slots__ = ("_dof", "_ten", "_fl_dof", "_fl_ten", "_dp", "_dm", "_eta", "_cp", "_w",
                 "_rows", "_eq", "_zs", "_zr", "_q", "_data", "_m", "f")

    def __init__(self, hm: Any, data: mujoco.MjData) -> None:
        m = hm.model
        p = hm.params
        lp = p.losses
        self._m, self._data = m, data
        self._dof = [hm.ids.dof[j] for j in LOSS_JOINTS]
        ten = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, t) for t, _ in MESH_TENDONS]
        if ten != list(range(ten[0], ten[0] + len(ten))):
            raise ValueError(f"losses: the mesh tendons {ten} must have consecutive ids")
        self._ten = ten[0]
        # memoryviews: item writes from plain floats, no numpy conversion per period
        self._fl_dof = memoryview(m.dof_frictionloss)
        self._fl_ten = memoryview(m.tendon_frictionloss)
        self._dp = p.hsu.disp_pump_max_m3_rad
        self._dm = p.hsu.disp_motor_m3_rad
        def pair(*etas: float) -> tuple[float, float]:
            """Loss factors (side driven, side driving) of elements in series: Π(1 + k) − 1."""
            return (math.prod(1.0 + _factor(e, True) for e in etas) - 1.0,
                    math.prod(1.0 + _factor(e, False) for e in etas) - 1.0)

        d_rev = lp.mesh_eta_direction ** 2  # REV: two meshes through the idler
        # the HSU unit and its gear in series (pump: e→p gear; motor: m→R gear)
        self._eta = (*pair(lp.hsu_pump_eta_hm, lp.mesh_eta_ep),
                     *pair(lp.hsu_motor_eta_hm, lp.mesh_eta_mr), 1.0 - lp.mesh_eta_planetary,
                     *pair(lp.mesh_eta_range), *pair(lp.mesh_eta_direction), *pair(d_rev))
        self._cp = p.supply.pump_disp_m3_rad / lp.charge_pump_eta_hm
        # the speeds that decide each element's direction of power flow
        self._w = [hm.ids.dof[j] for j in ("pump", "motor", "subshift_out", "hmt_out")]
        self._eq = (hm.ids.equality["willis_ring"], hm.ids.equality["willis_sun2"])
        g = p.gears
        self._zs = g.z_s1 / (g.z_s1 + g.z_r)
        self._zr = g.z_r / (g.z_s1 + g.z_r)
        self._q = g.q
        self._rows = -1  # the first Willis row; the second follows it
        self.f: list[float] = [FLOOR_NM] * len(LOSS_NAMES)
        """The friction losses written last, N·m, in :data:`LOSS_NAMES` order."""

    def locate_rows(self) -> None:
        """Find the Willis equalities' constraint rows (call after an ``mj_forward``)."""
        d = self._data
        rows = []
        for eq in self._eq:
            idx = np.flatnonzero((d.efc_type[:d.ne] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
                                 & (d.efc_id[:d.ne] == eq))
            rows.append(int(idx[0]) if idx.size == 1 else -1)
        # the two Willis equalities are added one after the other: their rows are adjacent
        self._rows = rows[0] if rows[0] >= 0 and rows[1] == rows[0] + 1 else -1

    def write(self, p_hsu_pa: float, stroke: float, p_line_pa: float,
              tq_cl: Sequence[float], qv: Sequence[float]) -> None:
        """Write the friction losses for the coming plant period.

        Parameters
        ----------
        p_hsu_pa, stroke
            HSU pressure difference (Pa) and stroke now.
        p_line_pa
            Clutch-supply line pressure, Pa (the charge pump delivers against it).
        tq_cl
            Clutch torques of the last step (CL1–CL4, FOR, REV; on the output-side joint).
        qv
            Joint velocities now (a plain list).
        """
        # loss per unit torque: k_drv = 1/η − 1 where the element's own side is driven,
        # k_dr = 1 − η where it drives (plain floats, precomputed: this runs every period)
        (kp_drv, kp_dr, km_drv, km_dr, k_pl, kr_drv, kr_dr, kd_drv, kd_dr, kv_drv,
         kv_dr) = self._eta
        w = self._w
        # pump: torque of the oil on the shaft -s·D_p·ΔP; it pumps when that torque opposes
        # the shaft's motion (the shaft gives power to the oil): the shaft side is driven
        th = -stroke * self._dp * p_hsu_pa
        f_pump = abs(th) * (kp_drv if th * qv[w[0]] < 0.0 else kp_dr)
        # motor: torque of the oil D_m·ΔP; it motors when that torque drives the shaft
        th = self._dm * p_hsu_pa
        f_motor = abs(th) * (km_dr if th * qv[w[1]] > 0.0 else km_drv)
        # range gears: the clutch torque on the sub-shift output; driven when it drives it
        w_so = qv[w[2]]
        f_range = 0.0
        for t in tq_cl[:4]:
            if t != 0.0:
                f_range += abs(t) * (kr_drv if t * w_so > 0.0 else kr_dr)
        w_ho = qv[w[3]]
        t, t2 = tq_cl[4], tq_cl[5]
        f_dir = abs(t) * (kd_drv if t * w_ho > 0.0 else kd_dr) + abs(t2) * (
            kv_drv if t2 * w_ho > 0.0 else kv_dr)
        f = self.f
        f[0] = self._cp * p_line_pa
        f[1], f[2], f[3], f[4] = f_pump, f_motor, f_range, f_dir
        # planetary meshes from the Willis equalities' forces of the last step
        r0 = self._rows
        if r0 >= 0:
            f1, f2 = self._data.efc_force[r0:r0 + 2].tolist()
            f[5] = k_pl * abs(self._zs * f1 + self._q * f2)
            f[6] = k_pl * abs(self._zr * f1)
            f[7] = k_pl * abs(f2)
        lo = FLOOR_NM
        fl = self._fl_dof
        for dof, v in zip(self._dof, f[:5], strict=True):
            fl[dof] = v if v > lo else lo
        fl, k = self._fl_ten, self._ten
        for v in f[5:]:
            fl[k] = v if v > lo else lo
            k += 1


def loss_signals(sig: Mapping[str, np.ndarray], p: Params) -> dict[str, np.ndarray]:
    """Loss powers of a run, W, from its recorded friction losses and speeds.

    Returns ``p_loss_<name>_w`` for every written friction loss (``f·|v|`` of its joint or
    tendon), ``p_loss_drag_w`` (``Σ c·ω²``), ``p_loss_leakage_w`` (``C_L·ΔP²``),
    ``p_loss_clutch_slip_w`` (``Σ |T_CL·slip|``) and their sum ``p_loss_total_w``.
    """
    def w(shaft: str) -> np.ndarray:
        return np.asarray(sig[f"w_{SIGNAL_NAME.get(shaft, shaft)}_rad_s"], dtype=float)

    out: dict[str, np.ndarray] = {}
    speeds = {"charge_pump": w("input"), "pump": w("pump"), "motor": w("motor"),
              "range_gears": w("subshift_out"), "direction_gears": w("hmt_out")}
    for tname, member in MESH_TENDONS:
        speeds[tname] = w(member) - w("carrier")
    for name in LOSS_NAMES:
        out[f"p_loss_{name}_w"] = np.asarray(sig[f"fl_{name}_nm"]) * np.abs(speeds[name])
    drag = np.zeros_like(w("input"))
    for shaft, c in drag_coefficients(p).items():
        drag = drag + c * w(shaft) ** 2
    out["p_loss_drag_w"] = drag
    p_hsu = np.asarray(sig["p_hsu_pa"], dtype=float)
    if "q_hsu_leak_m3_s" in sig:  # the leak joint's flow (an effect may change its law)
        out["p_loss_leakage_w"] = p_hsu * np.asarray(sig["q_hsu_leak_m3_s"], dtype=float)
    else:
        out["p_loss_leakage_w"] = p.hsu.leakage_m3_s_pa * p_hsu**2
    slip = np.zeros_like(drag)
    for c in ("cl1", "cl2", "cl3", "cl4", "for", "rev"):
        slip = slip + np.abs(np.asarray(sig[f"tq_{c}_nm"]) * np.asarray(sig[f"slip_{c}_rad_s"]))
    out["p_loss_clutch_slip_w"] = slip
    out["p_loss_total_w"] = sum(out.values())  # type: ignore[assignment]
    return out


def lossless(p: Params) -> Params:
    """``p`` without mechanical losses in the drivetrain: every efficiency 1, no drag.

    For checks against ideal closed forms (lever statics, Willis kinematics). The HSU leakage
    (a volumetric loss, :class:`~hmt_mj.params.HsuParams`) is kept, and so is the charge
    pump's torque ``D_cp·p_line`` on the input (it feeds the clutch supply; with
    ``charge_pump_eta_hm`` = 1 it is the ideal pump's).
    """
    lp = p.losses
    vals: dict[str, float] = {}
    for f in dataclasses.fields(lp):
        if "_eta" in f.name:
            vals[f.name] = 1.0
        elif f.name.startswith("drag_"):
            vals[f.name] = 0.0
    return dataclasses.replace(p, losses=dataclasses.replace(lp, **vals))
