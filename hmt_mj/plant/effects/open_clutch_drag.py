"""Viscous drag of open clutch packs (PHYSICS.md §5 item 10).

Physics
-------
An open wet pack still shears the oil film between its separated plates: a drag torque about
proportional to the pack's slip speed (Newtonian film, laminar; it levels off at high speed
when the film breaks up, which this linear law ignores),

    T_drag = c · ω_pack,      c = 0.086 N·m·s/rad

(PHYSICS.md §5 item 10 estimates 4.5/13.6/27 N·m at 500/1500/3000 r/min, i.e. c = 0.086,
0.087, 0.086 N·m·s/rad: linear). The model's clutch tendons measure slip at the sub-shift
output side for the range packs (L = q_out − q_shaft/i_k) while the pack itself slips at
ω_pack = i_k·(tendon slip); its drag referred to the tendon is i_k·c·ω_pack, so the tendon
damping is

    b_k = c·i_k²      (CL1–CL4),      b = c      (FOR, REV: ratio ±1).

Each plant period the damping of every *open* pack (not clamped: before its kissing point or
after its piston retracted) is ``b_k`` and that of a clamped pack 0 (its friction takes over).
``implicitfast`` integrates tendon damping implicitly: cheap and unconditionally stable.

Residual signature
------------------
A steady power loss Σ b_k·s_k² (s_k the tendon slip of the open packs): on this bench, whose
dynamometer holds a torque, it shows as a higher input torque (``tq_in_nm``) by that power over
ω_in and a different HSU pressure (``p_hsu_pa``); on a speed-held output it is an output torque
(``tq_out_nm``) lower by the drag referred to the output (REV, turning at twice the output
speed against FOR, alone brakes the output with 4c·ω_out). It rises with the open packs' slip
speed (the fast S2 shaft) and is present at steady state; it falls as the oil warms (§5 item 7).

Parameters and sources
----------------------
``drag_nm_s_rad`` 0.086 N·m·s/rad per pack: PHYSICS.md §5 item 10 (estimate, assumed), the
slope of 4.5/13.6/27 N·m at 500/1500/3000 r/min.

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): 0.16 µs of
Python at both dt=1e-3 and 5e-4 s (one list comparison; the loop over the packs and the damping
writes run only when a pack opens or closes); ``mj_step`` +0.01 and −0.04 µs per step.
"""

from __future__ import annotations

from typing import Any, ClassVar

from hmt_mj.params import OpenClutchDragParams
from hmt_mj.physics.topology import CLUTCHES, clutch_ratio
from hmt_mj.plant.effects import Effect, register


@register
class OpenClutchDrag(Effect):
    """Tendon damping c·i_k² on every open clutch pack."""

    name: ClassVar[str] = "open_clutch_drag"
    Params: ClassVar[type] = OpenClutchDragParams
    outputs: ClassVar[tuple[str, ...]] = ("tq_in_nm", "tq_out_nm", "p_hsu_pa")

    def attach(self, plant: Any) -> None:
        """Per-tendon damping b_k = c·(1/ratio)²; set it on the packs open at the start."""
        c = self.p.drag_nm_s_rad
        self._tid = list(plant.ids.clutch_tendon)
        # tendon ratio 1/i_k for a range pack: pack slip = tendon slip / ratio
        self.b = [c / clutch_ratio(plant.params, n)[2] ** 2 for n in CLUTCHES]
        self._damp = plant.model.tendon_damping
        self._open: list[bool | None] = [None] * len(self._tid)
        self._clamped: list[bool] | None = None  # hyd.clamped at the last update
        self._update(plant.hyd)

    def _update(self, hyd: Any) -> None:
        clamped, opened, damp = hyd.clamped, self._open, self._damp
        if clamped == self._clamped:
            return  # no pack opened or closed (nearly every period)
        self._clamped = list(clamped)
        for i, t in enumerate(self._tid):
            o = not clamped[i]
            if o is not opened[i]:
                opened[i] = o
                damp[t] = self.b[i] if o else 0.0

    def before_step(self, t_s: float, plant: Any) -> None:
        """Switch the drag on for the packs that opened and off for those that clamped."""
        self._update(plant.hyd)
