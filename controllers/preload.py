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
corrected synchronous stroke, the same stroke control and hold) with two elements, each
switchable:

1. **Pre-load** (``preload``): once the on-coming pack's capacity (its measured pressure and the
   declared capacity law) exceeds ``capacity_factor`` × the load observer's torque, the stroke
   moves to the new range's point, ``s_sync + C_L·ΔP_on/(D_p·ω_p)`` (the equilibrium above at
   ``ΔP_on``), plus an integral of the pressure error (``pressure_ki_1_s``) that takes out the
   leakage coefficient's error. The locked HSU moves the torque from the off-going clutch to the
   on-coming one: the torque phase is done by the hydrostat, with both packs closed.
2. **Release on pressure** (``release_on_pressure``): the off-going valve opens when the HSU
   pressure is within ``release_tolerance`` of its swing from ``ΔP_on`` (the off-going pack then
   carries almost nothing), at the latest ``release_timeout_s`` after the paper's torque-balance
   time; the stroke hold is moved by the same time, so the pack still opens inside it.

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
    **kw
        As :class:`~hmt_mj.controllers.shift.LaunchTcu` (``leakage_correction`` defaults to
        True here: the pre-load starts from the leakage-corrected hold).
    """

    def __init__(self, params: Params, stroke: StrokeControl, *, preload: bool = True,
                 release_on_pressure: bool = True, kiss_match: bool = True,
                 **kw: Any) -> None:
        kw.setdefault("leakage_correction", True)
        self.preload = preload
        self.kiss_match = params.preload.kiss_match if kiss_match else 0.0
        self.release_on_pressure = release_on_pressure
        c = params.preload
        self._cap_factor = c.capacity_factor
        self._tol = c.release_tolerance
        self._timeout = c.release_timeout_s
        self._ki = c.pressure_ki_1_s
        self._clutch = params.clutch
        super().__init__(params, stroke, **kw)

    def reset(self) -> None:
        """Restore the initial state."""
        super().reset()
        self._dp_off = math.nan
        self._dp_on = math.nan
        self._loaded = False
        self._integ_s = 0.0
        self._t_balance = math.inf

    def _begin(self, t_s: float, k_from: int, k_to: int, obs: Observation) -> None:
        super()._begin(t_s, k_from, k_to, obs)
        self._dp_off = obs.p_hsu_pa
        self._dp_on = obs.p_hsu_pa * self._kappa[k_to] / self._kappa[k_from]
        self._loaded = False
        self._integ_s = 0.0
        self._t_balance = self.seq.t_release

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
                s_off = s_sync + leakage_stroke_offset(self.p, self._dp_off, w_in)
                return self.kiss_match * (s_off - self._hold)
            return 0.0
        # the stroke at which the locked HSU holds ΔP_on, relative to the held one, plus the
        # integral of the pressure error (both in stroke: C_L·ΔP/(D_p·ω_p))
        s_on = s_sync + leakage_stroke_offset(self.p, self._dp_on, w_in)
        self._integ_s += self._ki * leakage_stroke_offset(
            self.p, self._dp_on - obs.p_hsu_pa, w_in) * self.period_s
        return s_on - self._hold + self._integ_s
