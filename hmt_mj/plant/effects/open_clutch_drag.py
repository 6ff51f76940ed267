"""Viscous drag of open clutch packs (PHYSICS.md §5 item 10).

Physics
-------
An open wet pack still shears the oil film between its separated plates: a drag torque about
proportional to the pack's slip speed (Newtonian film, laminar; it levels off at high speed
when the film breaks up, which this linear law ignores). Referred to the sub-shift output,
the side the model's clutch tendons measure slip on (``L = q_out − q_shaft/i_k`` for the range
packs, ratio ±1 for FOR and REV),

    T_drag = c · s,      c = 0.086 N·m·s/rad,   s the pack's slip at the sub-shift output,

the same coefficient for each of the range packs CL1–CL4: PHYSICS.md §5 item 10 estimates
4.5/13.6/27 N·m at 500/1500/3000 r/min of slip (c = 0.086, 0.087, 0.086 N·m·s/rad: linear),
and the independent bench declares its drag in the same form, N·m at 1000 r/min of slip, both
referred to the sub-shift output (shared/bench-cases/INDEX.md). The tendon damping of every
range pack is ``c``. The direction packs FOR and REV are not part of this effect (they sit after the
sub-shift output; their drag belongs to the declared direction-gear losses): on the
independent bench's clutch-drag runs, an REV pack dragging at its 2·ω_out of slip would add
2.6 N·m of input torque the runs do not show.

(The drag of identical packs at their own slip would be c·i_k² at the output instead: forty
times the CL3 pack's for the CL2 pack. The packs are not identical, their films differ with
the shaft speed and cooling, and that law fitted the independent bench's drag with the
coefficient at the bottom of its range, so the output-referred law is used.)

Each plant period the damping of every *open* range pack (not clamped: before its kissing
point or after its piston retracted) is ``c`` and that of a clamped pack 0 (its friction takes
over).
``implicitfast`` integrates tendon damping implicitly: cheap and unconditionally stable.

Residual signature
------------------
A steady power loss Σ c·s_k² (s_k the tendon slip of the open packs): on this bench, whose
dynamometer holds a torque, it shows as a higher input torque (``tq_in_nm``) by that power over
ω_in and a different HSU pressure (``p_hsu_pa``); on a speed-held output it is an output torque
(``tq_out_nm``) changed by the drag referred to the output. It rises with the open packs' slip
speed (the fast S2 shaft) and is present at steady state; it falls as the oil warms (§5 item 7).

Parameters and sources
----------------------
``drag_nm_s_rad`` 0.086 N·m·s/rad per pack, referred to the sub-shift output: PHYSICS.md §5
item 10 (estimate, assumed), the slope of 4.5/13.6/27 N·m at 500/1500/3000 r/min.

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): 0.16 µs of
Python at both dt=1e-3 and 5e-4 s (one list comparison; the loop over the packs and the damping
writes run only when a pack opens or closes); ``mj_step`` +0.01 and −0.04 µs per step.
"""

from __future__ import annotations

from typing import Any, ClassVar

from hmt_mj.params import OpenClutchDragParams
from hmt_mj.physics.topology import CLUTCHES, RANGE_CLUTCHES
from hmt_mj.plant.effects import Effect, register


@register
class OpenClutchDrag(Effect):
    """Tendon damping c on every open range pack (drag referred to the sub-shift output)."""

    name: ClassVar[str] = "open_clutch_drag"
    Params: ClassVar[type] = OpenClutchDragParams
    outputs: ClassVar[tuple[str, ...]] = ("tq_in_nm", "tq_out_nm", "p_hsu_pa")

    def attach(self, plant: Any) -> None:
        """Per-tendon damping c; set it on the packs open at the start."""
        c = self.p.drag_nm_s_rad
        self._tid = list(plant.ids.clutch_tendon)
        # the range packs CL1-CL4 (the sub-shift's); FOR and REV are not part of this effect
        self.b = [c if n in RANGE_CLUTCHES else 0.0 for n in CLUTCHES]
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
