"""A sub-shift that pre-loads the hydrostat during the clutch overlap (beyond the paper's TCU).

Why the paper's sub-shift still dips
------------------------------------
At the synchronous stroke both range clutches can be closed together (the tie-up): every
shaft's speed is then fixed by the input and output speeds, the motor's among them. The HSU
is a pressure between two locked flows: with the stroke ``s`` the pump delivers
``s·D_p·ω_p``, the motor takes what the locked kinematics give it (the ideal synchronous
stroke's flow, ``s_sync·D_p·ω_p``), the leak takes ``C_L·ΔP``, and the line's compliance
``V/β`` integrates the difference (PHYSICS.md §1.1 eq. (3)):

    (V/β)·dΔP/dt = (s − s_sync)·D_p·ω_p − C_L·ΔP.

So while the clutches are tied up the pressure settles, with the time constant
``V/(β·C_L)`` (28 ms for the default 0.1 L line), at ``ΔP = (s − s_sync)·D_p·ω_p/C_L``: the
stroke *sets* the pressure. Before the shift the HSU carries the old range's pressure
``ΔP_off``; after it, the new range's ``ΔP_on = ΔP_off·κ_on/κ_off`` (the lever statics,
:func:`hmt_mj.physics.kinematics.hsu_pressure_per_output_torque`: the sign swaps at every
sub-shift, PHYSICS.md §5 item 5). The paper's TCU holds one stroke through the shift, so the
pressure during the overlap settles between the two (the leakage-corrected TCU holds the mean
of the two ranges' points: at 120 N·m, 16 bar before the 2→3 shift, −27 bar in the overlap,
−77 bar needed after it). When the off-going clutch lets go, the rest of the swing must come
from a speed mismatch, the HSU's torque is missing while it does, and the output torque dips
(0.59 × load in the launch's 2→3).

What this TCU does
------------------
:class:`PreloadTcu` is the launch TCU (:class:`hmt_mj.controllers.shift.LaunchTcu`, leakage-
corrected synchronous stroke, the same stroke control and hold) with five elements, each
switchable:

1. **Pre-load** (``preload``): once the on-coming pack's capacity (its measured pressure and the
   declared capacity law) exceeds ``capacity_factor`` × the load observer's torque, the stroke
   moves to the new range's point, ``s_sync + C_L·ΔP_on/(D_p·ω_p)`` (the equilibrium above at
   ``ΔP_on``), plus an integral of the pressure error (``pressure_ki_1_s``) that takes out the
   leakage coefficient's error. The locked HSU moves the torque from the off-going clutch to the
   on-coming one: the torque phase is done by the hydrostat, with both packs closed. The
   pre-shift pressure that predicts ``ΔP_on`` is low-passed like the load observer (50 ms), not
   sampled in one period: it rings with the driveline, by half its value at 50 N·m.
2. **Release on pressure** (``release_on_pressure``): the off-going valve opens when the HSU
   pressure is within ``release_tolerance`` of its swing from ``ΔP_on`` (the off-going pack then
   carries almost nothing), at the latest ``release_timeout_s`` after the paper's torque-balance
   time; the stroke hold is moved by the same time, so the pack still opens inside it.
3. **Kiss matching** (``kiss_match``): before the on-coming pack touches, the held stroke goes
   ``kiss_match`` of the way to the old range's zero-slip point (where the motor turns at the
   synchronous speed and the pack meets no slip), ramped in over ``kiss_match_ramp_s``: a
   step of the stroke is a step of the vehicle's speed, whose inertia torque rings the
   driveline at the command. The zero-slip point is measured, not predicted: ``s_sync`` plus
   the HSU's volumetric slip in stroke at the command, the measured stroke less the stroke the
   measured motor speed corresponds to on an ideal unit (``ω_m·D_m/(D_p·i_ep·ω_in)``), low-
   passed; on the nominal rig it equals ``C_L·ΔP_off/(D_p·ω_p)`` to 1e-4 of itself, on a rig
   whose HSU is tighter or leakier than the TCU believes it is that rig's own.
4. **Arrival at the shift point** (``arrival``): the paper's TCU lets its speed reference run
   past the synchronous speed by a margin while the stroke is already clipped at the span's
   edge; the vehicle's acceleration stops within one period and the inertia torque it carried
   (half the output torque at 50 N·m in the launch) leaves as a step that rings the driveline
   (output torque down to 0.7 × load before the shift has begun). Here the reference tracks the
   target capped just beyond the synchronous speed (``arrival_accel_kmh_s`` / the reference's
   gain), so it approaches the shift point exponentially, and the shift is commanded when the
   reference reaches it (the target beyond it by the paper's margin: the hysteresis stays on
   the driver's demand). The acceleration the hold stops is then ``arrival_accel_kmh_s``.
5. **Rejoin** (``rejoin``): the hold freezes the vehicle's speed while the target moves on;
   the paper's TCU then catches up at up to its acceleration limit (1.5 km/h/s), and in a
   deceleration that extra deceleration is taken off the output torque. Here a gap the vehicle
   must lose speed to close closes at ``rejoin_rate_kmh_s`` on top of the target's own rate;
   one it must gain speed for (the launch) adds torque and closes as in the paper's TCU.

Constants: :class:`hmt_mj.params.PreloadParams` (``[preload]``). Measured effect:
``docs/preload.md``.
"""

from __future__ import annotations

import math
from typing import Any

from hmt_mj.controllers.shift import DRIVE, FILL, LaunchTcu
from hmt_mj.controllers.stroke import StrokeControl
from hmt_mj.interface import Observation
from hmt_mj.params import Params
from hmt_mj.physics.kinematics import leakage_stroke_offset


class PreloadTcu(LaunchTcu):
    """The launch TCU with the HSU pre-loaded during the clutch overlap (module docstring).

    Parameters
    ----------
    params
        The TCU's parameter knowledge (its ``[preload]`` constants among them).
    stroke
        Stroke control law.
    preload
        Move the stroke to the new range's pressure point during the overlap.
    release_on_pressure
        Open the off-going valve when the pressure is there (else at the paper's balance time).
    kiss_match
        Move the held stroke part of the way to the old range's point before the kiss.
    arrival
        Approach the shift point with the speed reference (else the paper's margin and clip).
    rejoin
        After the hold, close the gap to the speed target at a bounded rate (else the paper's
        catch-up at up to the reference's acceleration limit).
    **kw
        As :class:`~hmt_mj.controllers.shift.LaunchTcu` (``leakage_correction`` defaults to
        True here: the pre-load starts from the leakage-corrected hold).
    """

    def __init__(self, params: Params, stroke: StrokeControl, *, preload: bool = True,
                 release_on_pressure: bool = True, kiss_match: bool = True,
                 arrival: bool = True, rejoin: bool = True, **kw: Any) -> None:
        kw.setdefault("leakage_correction", True)
        self.preload = preload
        self.kiss_match = params.preload.kiss_match if kiss_match else 0.0
        self.release_on_pressure = release_on_pressure
        c = params.preload
        self._cap_factor = c.capacity_factor
        self._tol = c.release_tolerance
        self._timeout = c.release_timeout_s
        self._ki = c.pressure_ki_1_s
        self._kiss_ramp_s = c.kiss_match_ramp_s
        h = params.hsu
        self._motor_per_stroke = h.disp_motor_m3_rad / (h.disp_pump_max_m3_rad * params.gears.i_ep)
        self._clutch = params.clutch
        super().__init__(params, stroke, **kw)
        # the reference's goal lies this far beyond the synchronous speed (km/h): it crosses
        # the synchronous speed with the arrival acceleration (its law a = gain·(goal − v))
        self._arrive_kmh = (c.arrival_accel_kmh_s / self.speed_gain_1_s) if arrival else None
        self._rejoin = c.rejoin_rate_kmh_s if rejoin else None

    def reset(self) -> None:
        """Restore the initial state."""
        super().reset()
        self._dp_off = math.nan
        self._dp_on = math.nan
        self._loaded = False
        self._integ_s = 0.0
        self._t_balance = math.inf
        self._p_lp = math.nan
        self._slip_lp = math.nan
        self._slip_at_cmd = math.nan
        self._t_cmd = math.nan
        self._gap_kmh = 0.0

    def _observe_load(self, obs: Observation) -> None:
        super()._observe_load(obs)
        # the HSU pressure low-passed like the load observer's torque (the pre-shift pressure
        # rings with the driveline: one period's sample may be off by half)
        self._p_lp = self._low_pass(self._p_lp, obs.p_hsu_pa)
        # the HSU's volumetric slip in stroke: the measured stroke less the one the measured
        # motor speed corresponds to on an ideal unit (C_L·ΔP/(D_p·ω_p) plus the compliance's
        # flow), low-passed the same way
        w_in = max(obs.w_in_rad_s, 1.0)
        self._slip_lp = self._low_pass(
            self._slip_lp, obs.istroke - obs.w_motor_rad_s * self._motor_per_stroke / w_in)

    def _shift_due(self, k: int, v_dec: float, v_target: float, w_in: float
                   ) -> tuple[bool, bool]:
        if self._arrive_kmh is None:
            return super()._shift_due(k, v_dec, v_target, w_in)
        # the driver's target beyond the shift point by the margin, the reference there
        up = down = False
        if k < self.max_range:
            v_up = self.sync_speed_kmh(k, w_in)
            up = v_target >= v_up + self.margin and v_dec >= v_up
        if k > 1:
            v_down = self.sync_speed_kmh(k - 1, w_in)
            down = v_target < v_down - self.margin and v_dec <= v_down
        return up, down

    def _reference_goal(self, k: int, v_target: float, w_in: float) -> float:
        if self._rejoin is not None:
            if self._holding:
                # the first period after a hold: the reference restarts at the vehicle's
                # speed; the gap to the target closes at the rejoin rate
                self._gap_kmh = self._v_ref - v_target if self._v_ref > v_target else 0.0
            # only a gap the vehicle must lose speed to close is held: closing it takes torque
            # off the output; one it must gain speed for adds torque and closes as the paper's
            if self._gap_kmh > 0.0:
                self._gap_kmh = max(0.0, self._gap_kmh - self._rejoin * self.period_s)
                v_target += self._gap_kmh
        if self._arrive_kmh is None:
            return v_target
        if k < self.max_range:
            v_target = min(v_target, self.sync_speed_kmh(k, w_in) + self._arrive_kmh)
        if k > 1:
            v_target = max(v_target, self.sync_speed_kmh(k - 1, w_in) - self._arrive_kmh)
        return v_target

    def _begin(self, t_s: float, k_from: int, k_to: int, obs: Observation) -> None:
        super()._begin(t_s, k_from, k_to, obs)
        self._dp_off = obs.p_hsu_pa if math.isnan(self._p_lp) else self._p_lp
        self._dp_on = self._dp_off * self._kappa[k_to] / self._kappa[k_from]
        self._loaded = False
        self._integ_s = 0.0
        self._t_balance = self.seq.t_release
        self._t_cmd = t_s
        self._slip_at_cmd = self._slip_lp

    def _before_sequence(self, t_s: float, obs: Observation) -> None:
        seq = self.seq
        if seq.state != FILL:
            return
        if not self._loaded:
            cap = float(self._clutch.capacity_nm(obs.p_clutch_pa[seq.target - 1]))
            self._loaded = cap >= self._cap_factor * abs(self._tq)
        if not (self.preload and self.release_on_pressure):
            return
        swing = abs(self._dp_on - self._dp_off)
        there = self._loaded and abs(obs.p_hsu_pa - self._dp_on) <= self._tol * swing
        if not there and t_s < self._t_balance + self._timeout:
            # not yet: the release (and the end of the hold with it) waits one more period
            late = max(0.0, t_s + self.period_s - seq.t_release)
            seq.t_release += late
            seq.t_hold_end += late

    def _hold_trim(self, t_s: float, obs: Observation) -> float:
        if self.seq.state == DRIVE:
            return 0.0
        w_in = max(obs.w_in_rad_s, 1.0)
        s_sync = self._sync[(self._lower, self._lower + 1)]
        if not (self.preload and self._loaded):
            if self.kiss_match > 0.0 and self.seq.state == FILL:
                # the old range's point at its pressure at the command: the motor then turns
                # at the synchronous speed and the on-coming pack meets no slip (the pressure
                # at the command, not the present one: the stroke moves the pressure through
                # the vehicle's acceleration, and following it would feed that back)
                if math.isnan(self._slip_at_cmd):  # no measurement yet: the declared leakage
                    s_off = s_sync + leakage_stroke_offset(self.p, self._dp_off, w_in)
                else:  # measured: whatever the rig's leakage really is
                    s_off = s_sync + self._slip_at_cmd
                # ramped in, not stepped: a step of the stroke is a step of the vehicle's
                # speed, whose inertia torque rings the driveline at the command
                ramp = min(1.0, (t_s - self._t_cmd + self.period_s) / self._kiss_ramp_s)
                return self.kiss_match * ramp * (s_off - self._hold)
            return 0.0
        # the stroke at which the locked HSU holds ΔP_on, relative to the held one, plus the
        # integral of the pressure error (both in stroke: C_L·ΔP/(D_p·ω_p))
        s_on = s_sync + leakage_stroke_offset(self.p, self._dp_on, w_in)
        self._integ_s += self._ki * leakage_stroke_offset(
            self.p, self._dp_on - obs.p_hsu_pa, w_in) * self.period_s
        return s_on - self._hold + self._integ_s
