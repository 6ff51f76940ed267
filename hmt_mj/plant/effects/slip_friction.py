"""Friction coefficient depending on the slip speed: Stribeck / μ_s > μ_k (PHYSICS.md §5 item 11).

Physics
-------
The nominal pack's capacity is N·μ·R_eff·A·P with one μ (``clutch.mu``), the sliding value
(PHYSICS.md eq. 22). A wet friction pair's μ depends on the sliding speed of its plates: higher
at (near) standstill, where the oil film is squeezed out (boundary friction, μ_s), falling to the
sliding value μ_k over a characteristic speed (Stribeck), plus a slope of the hydrodynamic part:

    μ(v)/μ_k = 1 + (μ_s/μ_k − 1)·exp(−|v|/v_s) + σ·|v|

with v the **pack's** slip speed (rad/s; for a range pack i_k times the tendon slip, which the
model measures at the sub-shift output) and μ_k = ``clutch.mu``. Each plant period this effect
scales every capacity ``hyd.cap[i]`` by μ(v_i)/μ_k with v_i from the clutch bank's last
observation (1 ms old: the friction law is explicit). A locked pack (v = 0) holds μ_s/μ_k times
its sliding capacity (the static friction, as ``ClutchBank(peak=...)`` would).

Residual signature
------------------
While a pack slips, the clutch torque (``tq_cl*_nm``) and hence ``tq_out_nm`` deviate from the
pressure law by the factor μ(v)/μ_k, so the torque residual correlates with the slip speed; at
the end of a slip (v → 0) the torque rises by up to μ_s/μ_k: a lock-up spike. A negative slope
(μ_s > μ_k, or σ < 0) can drive stick-slip judder at 5–30 Hz during long slips.

Parameters and sources
----------------------
``static_ratio`` μ_s/μ_k = 1.3 and ``stribeck_speed_rad_s`` v_s = 2 rad/s (0.15 m/s at
R_eff = 75 mm): assumed (PHYSICS.md §5 item 11; wet paper-based friction pairs show μ_s/μ_k of
about 1.1–1.4 and a Stribeck speed of 0.05–0.5 m/s). ``slope_per_rad_s`` σ = 0: assumed (no
hydrodynamic slope by default).

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): 0.84 µs of
Python at dt=1e-3 s, 0.85 µs at 5e-4 s (one exp per engaged pack, two packs while driving);
``mj_step`` −0.27 and −0.18 µs per step.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

from hmt_mj.params import SlipFrictionParams
from hmt_mj.physics.topology import CLUTCHES, clutch_ratio
from hmt_mj.plant.effects import Effect, register


@register
class SlipFriction(Effect):
    """Scale every clutch capacity by μ(v)/μ_k of its pack slip speed."""

    name: ClassVar[str] = "slip_friction"
    Params: ClassVar[type] = SlipFrictionParams
    outputs: ClassVar[tuple[str, ...]] = ("tq_out_nm", "tq_cl1_nm", "tq_cl2_nm", "tq_cl3_nm",
                                          "tq_cl4_nm", "w_out_rad_s")

    def attach(self, plant: Any) -> None:
        """Pack slip per tendon slip (1/|ratio|) of every clutch."""
        self._inv = [1.0 / abs(clutch_ratio(plant.params, n)[2]) for n in CLUTCHES]
        # the clutch tendons' slip speeds of the last step, read as plain floats
        self._slip = memoryview(plant.data.ten_velocity)
        self._tid = list(plant.ids.clutch_tendon)

    def before_step(self, t_s: float, plant: Any) -> None:
        """Scale the capacities computed by the hydraulics by μ(v)/μ_k."""
        cap = plant.hyd.cap
        slip, tid = self._slip, self._tid
        a = self.p.static_ratio - 1.0
        inv_vs = 1.0 / self.p.stribeck_speed_rad_s
        sigma = self.p.slope_per_rad_s
        exp = math.exp
        for i, inv in enumerate(self._inv):
            c = cap[i]
            if c > 0.0:
                v = abs(slip[tid[i]]) * inv
                f = 1.0 + a * exp(-v * inv_vs) + sigma * v
                cap[i] = c * f if f > 0.0 else 0.0
