"""Shared helper: replace the rigid HMT output → vehicle coupling by a tendon spring.

Used by :mod:`hmt_mj.plant.effects.driveline_compliance` and
:mod:`hmt_mj.plant.effects.gear_backlash` (the module name starts with ``_``, so it is not an effect
of its own).

The nominal model holds ``q_vehicle = q_hmt_out`` with the joint equality ``gear_vehicle``.
The compliant coupling is the fixed tendon

    L = q_vehicle − q_hmt_out         [rad, the twist of the coupling]

with stiffness k and damping c: its force on the vehicle is ``−k·(L − L0) − c·dL/dt`` and the
HMT output gets the reaction.

Why the equality is switched off at run time instead of deleted from the spec: the loop's initial
steady state (:func:`hmt_mj.sim.loop._steady_state`) solves the HSU pressure and input torque so
that input and vehicle do not accelerate; with an untwisted spring the vehicle's acceleration would
not depend on either and the solve would be singular. So the spec keeps ``gear_vehicle`` (a rigid
model for the steady-state solve), and :meth:`SpringCoupling.attach` pre-twists the spring to carry
exactly the torque the equality carried, then deactivates the equality (``data.eq_active``): the run
starts in steady state on the compliant coupling.
"""

from __future__ import annotations

from typing import Any

import mujoco

from hmt_mj.errors import InputError

TENDON = "coupling_vehicle"
"""Name of the coupling tendon (q_vehicle − q_hmt_out)."""

EQUALITY = "gear_vehicle"
"""The rigid equality the coupling replaces."""

OWNERS = ("driveline_compliance", "gear_backlash")
"""Effects that replace ``gear_vehicle``. Both may be enabled: the shaft's compliance and the
mesh's play are in series in one coupling (:func:`add_tendon`)."""


def series(a: float, b: float) -> float:
    """Two springs (or dampers) in series: ``a·b/(a + b)`` (0 if either is 0)."""
    return a * b / (a + b) if a > 0.0 and b > 0.0 else 0.0


def both_enabled(params: Any) -> bool:
    """Whether the compliance and the backlash share the coupling."""
    return all(params.effects.get(n, {}).get("enabled") for n in OWNERS)


def add_tendon(spec: Any, params: Any, owner: str, stiffness: float, damping: float) -> None:
    """Add the coupling tendon to ``spec``, or join the one another owner added.

    With the driveline compliance and the gear backlash both enabled, the play sits in series
    with the shaft: one tendon whose spring is the two stiffnesses in series
    (``k·k_c/(k + k_c)``; the dead band is set at attach by the backlash) and whose damping is
    the larger of the two given at build (the backlash's contact damping is switched at run
    time, :mod:`hmt_mj.plant.effects.gear_backlash`).
    """
    if spec.equality(EQUALITY) is None:
        raise InputError(f"effects.{owner}: the model has no equality {EQUALITY!r}")
    ten = spec.tendon(TENDON)
    if ten is not None:
        ten.stiffness = [series(float(ten.stiffness[0]), stiffness), 0.0, 0.0]
        ten.damping = [max(float(ten.damping[0]), damping), 0.0, 0.0]
        return
    ten = spec.add_tendon(name=TENDON, stiffness=[stiffness, 0.0, 0.0],
                          damping=[damping, 0.0, 0.0], springlength=[0.0, 0.0])
    ten.wrap_joint("vehicle", 1.0)
    ten.wrap_joint("hmt_out", -1.0)


class SpringCoupling:
    """Run-time side of the coupling: pre-twist, switch the equality off, read the twist.

    Parameters
    ----------
    plant
        The :class:`hmt_mj.sim.loop.Plant` of the run.
    dead_band_rad
        Width of the spring's dead band (the backlash), rad at the HMT output; 0 for a plain
        spring.
    """

    __slots__ = ("model", "data", "tendon", "eq", "torque0_nm", "k")

    def __init__(self, plant: Any, dead_band_rad: float = 0.0) -> None:
        m, d = plant.model, plant.data
        self.model, self.data = m, d
        self.tendon = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, TENDON)
        self.eq = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_EQUALITY, EQUALITY)
        if self.tendon < 0 or self.eq < 0:
            raise InputError(f"effects: the model lacks {TENDON!r} or {EQUALITY!r} (was it "
                             "built with the effect enabled?)")
        self.k = float(m.tendon_stiffness[self.tendon])
        mujoco.mj_forward(m, d)
        # torque the rigid coupling carries into the vehicle (the only constraint on that dof)
        t = float(d.qfrc_constraint[plant.ids.dof["vehicle"]])
        self.torque0_nm = t
        length = float(d.ten_length[self.tendon])
        # spring force on the vehicle −k·(L − L_contact) = t
        contact = length + t / self.k
        if t >= 0.0:
            lo, hi = contact, contact + dead_band_rad
        else:
            lo, hi = contact - dead_band_rad, contact
        m.tendon_lengthspring[self.tendon] = (lo, hi)
        d.eq_active[self.eq] = False

    def twist_rad(self) -> float:
        """Twist of the coupling relative to the middle of the dead band, rad."""
        ls = self.model.tendon_lengthspring[self.tendon]
        return float(self.data.ten_length[self.tendon]) - 0.5 * float(ls[0] + ls[1])
