"""Gear backlash in the final coupling HMT output → vehicle (PHYSICS.md §5 item 9).

Physics
-------
The meshes between the HMT output and the wheels (bevel, final drive; on the bench the output
gear and the dyno's coupling) have play. Referred to the HMT output it is one dead band of total
width b: the teeth transmit nothing while the flanks travel across the gap and, once in
contact, a stiff mesh spring k_c. This effect replaces the rigid equality ``gear_vehicle`` by
the fixed tendon L = q_vehicle − q_hmt_out whose spring has MuJoCo's two-value ``springlength``
(a dead band: no force for L_lo ≤ L ≤ L_hi):

    T = −k_c·(L − L_lo)   (L < L_lo, driving flank),    0 (in the gap),
        −k_c·(L − L_hi)   (L > L_hi, coast flank),      L_hi − L_lo = b

plus a contact damping c_c = 2ζ_c·sqrt(k_c·J_veh), switched on (tendon damping) only while the
flanks touch: a damper in the gap would couple the shafts through the play. The damping is
switched once per plant period from the tendon length (the gap takes tens of ms to cross, the
contact mode is ~25 Hz: the 1 ms granularity is fine). ``implicitfast`` integrates the damping
implicitly; the contact spring is explicit (ω·dt = 0.016 at dt = 1e-4 s).

Residual signature
------------------
When the transmitted torque changes sign (power-flow reversal at a sub-shift, drive ↔ coast) the
coupling carries nothing while the gap is crossed, t_gap ≈ sqrt(2·b·J/ΔT): a short dead time
with ``tq_out_nm`` ≈ 0, then an impact spike ≈ v_impact·sqrt(k_c·J) and ringing at the contact
mode; the speed residual (``w_out_rad_s`` against the vehicle) integrates to a step equal to the
lash angle b. Spikes are time-locked to the sign changes of T.

Parameters and sources
----------------------
``lash_rad`` 0.02 rad (1.15°) at the HMT output: assumed (PHYSICS.md §5 item 9): 0.2°–0.3° of
play at the final-drive/bevel meshes and couplings, as seen from the HMT output.
``contact_stiffness_nm_rad`` 1.0e5 N·m/rad: assumed, mesh plus shaft stiffness referred to the
output (contact mode sqrt(k_c/J_veh)/2π = 25 Hz). ``contact_damping_ratio`` 0.1: assumed
(PHYSICS.md §5 item 8's 0.05–0.2).

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): 0.17 µs of
Python at dt=1e-3 s, 0.16 µs at 5e-4 s (one tendon-length read and a comparison; the damping is
written only when the flanks meet or part); ``mj_step`` +0.50 and −0.11 µs per step (its
trajectory differs from the nominal one).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from hmt_mj.params import GearBacklashParams
from hmt_mj.plant.effects import Effect, register
from hmt_mj.plant.effects._coupling import SpringCoupling, add_tendon, both_enabled, series


@register
class GearBacklash(Effect):
    """A dead-band spring (play b, stiff flanks) instead of the rigid HMT output coupling."""

    name: ClassVar[str] = "gear_backlash"
    Params: ClassVar[type] = GearBacklashParams
    outputs: ClassVar[tuple[str, ...]] = ("tq_out_nm", "w_out_rad_s")

    def build(self, spec: Any, params: Any) -> None:
        """Add the coupling tendon (stiff flanks; the dead band is set at attach)."""
        add_tendon(spec, params, self.name, self.p.contact_stiffness_nm_rad, 0.0)

    def attach(self, plant: Any) -> None:
        """Put the flanks in contact carrying the initial torque; switch ``gear_vehicle`` off."""
        self.coupling = SpringCoupling(plant, self.p.lash_rad)
        jv = plant.params.vehicle.inertia_at_output_kgm2
        self._c = 2.0 * self.p.contact_damping_ratio * math.sqrt(
            self.p.contact_stiffness_nm_rad * jv)
        self._t = self.coupling.tendon
        if both_enabled(plant.params):
            # the shaft's damper, which the compliance built into the tendon, in series with
            # the contact's
            self._c = series(self._c, float(plant.model.tendon_damping[self._t]))
        # memoryviews: items read as plain floats (the dead band is fixed during the run)
        self._ls = memoryview(plant.model.tendon_lengthspring[self._t])
        self._len = memoryview(plant.data.ten_length)
        self._damp = memoryview(plant.model.tendon_damping)
        self._contact: bool | None = None
        self.before_step(0.0, plant)

    def before_step(self, t_s: float, plant: Any) -> None:
        """Contact damping on while the flanks touch, off in the gap."""
        length = self._len[self._t]
        contact = length < self._ls[0] or length > self._ls[1]
        if contact is not self._contact:
            self._contact = contact
            self._damp[self._t] = self._c if contact else 0.0
