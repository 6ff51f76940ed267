"""Line-pressure sag and the lubrication circuit A fill (PHYSICS.md §5 items 1–2).

Physics
-------
The nominal supply (:mod:`hmt_mj.plant.hydraulics`) has the whole charge-pump flow D·ω (427 cm³/s at
1600 r/min) for the clutches, so its relief valve never closes and the line holds 20 bar. On
the rig the clutch line gets only what is left after the priority consumers (HSU boost,
cooling, steady lubrication): a flow ``q_avail`` of the order of the on-coming piston's fill
flow. Two things then draw more than that:

1. **the on-coming piston fill** (``hyd.q_fill``, an orifice flow ∝ sqrt(p_line)): the line
   falls until the fill flow equals the supply,

       q_fill,nom·sqrt(p_line/p_nom) = q_avail   →   p_sag = p_nom·(q_avail/q_fill,nom)²;

   every open valve sees the sagging line, so the **off-going** pressure falls with it before
   its own dump (it relaxes towards the line with a_eng), and the fill itself slows by
   sqrt(p_sag/p_nom), which moves the kissing point later;
2. **circuit A** (the pack's lubrication/cooling circuit, drained while the pack is open,
   opened at the kissing point): it fills behind a valve that opens at ``P_SV``, so while it is
   not full the line cannot rise above ``P_SV`` (plus q/g); the on-coming pressure, which
   rises towards the line, stays at the plateau ``P_SV`` for

       t_SV = V_A / q_avail

   after the kissing point, then rises with a_eng when the circuit is full.

The line is the same compliant volume as the nominal one, (V/β)·dp/dt = q_avail − q_fill −
q_relief − q_A, with the relief valve (gain g above p_set) and the circuit A inlet (the same
gain above P_SV, while V_A is not full) advanced implicitly, as in :mod:`hmt_mj.plant.hydraulics`.
Circuit A is assumed drained again whenever a pack is released (shifts are seconds apart); it is
refilled at every kissing point.

Implementation: ``before_step`` runs after ``hyd.step`` and overwrites ``hyd.p_line`` with this
line's state (``hyd`` uses it in the next period for the fill rate and the pressure rise).

Residual signature
------------------
``p_line_pa`` drops from t0 + td_on until the kissing point (to p_sag, 15 bar by default, the
bench's 19.6 → 15.4 bar) and sits at P_SV for t_SV after it; the off-going pressure
(``p_cl1_pa`` in a 1→2 shift) falls with it before its dump, so r_P,off < 0 correlates with the
on-coming fill flow (dP_on/dt); the on-coming pressure (``p_cl2_pa``) stays at P_SV for t_SV
after the kiss (r_P,on < 0), its torque rises late; the output torque dips before the kiss
(the kissing point comes later than the TCU's torque balance assumed).

Parameters and sources
----------------------
``plateau_pressure_pa`` 5 bar: PHYSICS.md §3.3 (P_SV, assumed) and shared/bench/INDEX.md
(≈ 5 bar). ``supply_flow_m3_s`` 80 cm³/s: assumed (PHYSICS.md §5 item 1) so that the sag
during the fill is p_nom·(80/92.6)² = 15 bar, the bench's 19.6 → 15.4 bar
(shared/bench/subshift-12-100nm.csv). ``lube_fill_volume_m3`` 12 cm³: assumed (PHYSICS.md §5
item 2), t_SV = 12/80 = 0.15 s, the bench's ≈ 0.15 s. The supply is also limited by the charge
pump itself, min(D·|ω_in|, q_avail), so it shrinks at low input speed.

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): 1.11 µs of
Python at dt=1e-3 s, 1.17 µs at 5e-4 s (a loop over the 6 clutches and the implicit line
update); no change of ``mj_step``.
"""

from __future__ import annotations

from typing import Any, ClassVar

from hmt_mj.params import LineSagParams
from hmt_mj.plant.effects import Effect, register


@register
class LineSag(Effect):
    """A flow-limited clutch supply with the lubrication circuit A filling after each kiss."""

    name: ClassVar[str] = "line_sag"
    Params: ClassVar[type] = LineSagParams
    outputs: ClassVar[tuple[str, ...]] = ("p_line_pa", "p_cl1_pa", "p_cl2_pa", "p_cl3_pa",
                                          "p_cl4_pa", "tq_out_nm")

    def attach(self, plant: Any) -> None:
        """Read the supply parameters; start from this supply's steady line pressure."""
        sup = plant.params.supply
        hyd = plant.hyd
        self._dt = plant.params.sim.plant_dt_s
        self._k = sup.bulk_modulus_pa / sup.line_volume_m3 * self._dt
        self._g = sup.relief_gain_m3_s_pa
        self._p_set = sup.line_pressure_pa
        self._p_sv = self.p.plateau_pressure_pa
        self._q_max = self.p.supply_flow_m3_s
        self._q_per_rad = sup.pump_disp_m3_rad
        self._d_in = plant.ids.dof["input"]
        self._qvel = memoryview(plant.data.qvel)  # items are plain floats
        self._v_rem = 0.0  # circuit A volume still to fill, m³
        self._on = [bool(hyd.spool[i] and hyd.clamped[i]) for i in range(hyd.n)]
        q0 = min(self._q_per_rad * abs(float(self._qvel[self._d_in])), self._q_max)
        self._p = self._p_set + q0 / self._g
        hyd.p_line = self._p
        self.q_lube = 0.0

    def before_step(self, t_s: float, plant: Any) -> None:
        """Circuit A state, then the line pressure of this period (overrides ``hyd.p_line``)."""
        hyd = plant.hyd
        on = self._on
        spool, clamped = hyd.spool, hyd.clamped
        for i in range(hyd.n):
            now = bool(spool[i] and clamped[i])
            if now is not on[i]:
                if now:
                    self._v_rem = self.p.lube_fill_volume_m3  # kissing point: circuit A opens
                on[i] = now
        k, g = self._k, self._g
        q_in = min(self._q_per_rad * abs(self._qvel[self._d_in]), self._q_max)
        p0 = self._p  # this line's state (hyd.step has just advanced its own, discarded)
        base = p0 + k * (q_in - hyd.q_fill)
        num, den = base, 1.0
        p = base
        if self._v_rem > 0.0 and p > self._p_sv:
            num += k * g * self._p_sv
            den += k * g
            p = num / den
        if p > self._p_set:
            num += k * g * self._p_set
            den += k * g
            p = num / den
        q_a = g * (p - self._p_sv) if (self._v_rem > 0.0 and p > self._p_sv) else 0.0
        if q_a > 0.0:
            self._v_rem -= q_a * self._dt
        self.q_lube = q_a
        p = p if p > 0.0 else 0.0
        self._p = p
        hyd.p_line = p
