"""Sub-shift logic: shift at the synchronous stroke, delay the off-going clutch, hold the stroke.

The paper's sub-shift (PHYSICS.md §1.6), for a shift from range j to range k:

1. **At the synchronous stroke** the on-coming clutch's valve is commanded (t0). It fills and
   carries nothing before its kissing point t_S.
2. **Torque balance.** The off-going valve is commanded ``t_delay`` after t0, the smallest delay
   for which ``T_off(t) + T_on(t) >= T_load`` at every t (:func:`hmt_mj.physics.timing.
   torque_balance_delay`): ``t_delay = t_S − td_off − a_dis·ln(T_cap/T_load)``, evaluated for
   the present output torque. This is the paper's balance, with the paper's gross capacity law
   and the two constants its published delays imply (``[tcu]``, :class:`hmt_mj.params.
   TcuParams`: t_S = 0.3366 s, a_dis = 72.8 ms); it is evaluated on the clutch torque, the
   output torque over the range and FOR gears' mesh efficiencies (the losses between the
   clutch and the output, :mod:`hmt_mj.plant.losses`).
3. **Stroke hold.** The stroke stays at the synchronous point for
   ``t_stroke_d = t_delay + td_off + t_zero`` (paper eq. 26), where ``t_zero`` is the time the
   off-going pack needs after its valve switches until its capacity is gone: while it still
   has capacity, moving the stroke makes the two clutches fight. The TCU's ``t_zero`` is the
   paper's (``[tcu] t_zero_s``: 0.42 s − 0.11 s − 0.02 s = 0.29 s from its published hold
   and delay); the nominal plant's pack opens 0.218 s after its valve switches (its dumping
   pressure reaches the spring preload, ``a_dis·ln(P_line/P_kiss)``,
   :mod:`hmt_mj.plant.hydraulics`), so the hold ends after the pack has opened.
4. Then the stroke reverses along the new range's speed-ratio line.

Upshifts 1→2→3→4 and downshifts 4→3→2→1 use the same sequence.

:class:`ShiftTiming` holds what the TCU believes about its clutches (from the parameter set it
was given: a TCU calibrated on a different rig is modelled by giving it different parameters).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from hmt_mj.controllers.stroke import StrokeControl
from hmt_mj.interface import Command, Observation
from hmt_mj.params import Params
from hmt_mj.physics.kinematics import (
    hsu_pressure_per_output_torque,
    leakage_stroke_offset,
    speed_ratio_line,
    stroke_for_speed,
    sync_stroke,
    zero_stroke_odd,
)
from hmt_mj.physics.timing import torque_balance_delay

DRIVE, FILL, RELEASE = 0, 1, 2
STATES = {DRIVE: "drive", FILL: "shift: on-coming filling, off-going held",
          RELEASE: "shift: off-going released, stroke held"}
FOR_VALVE = 4


@dataclass(frozen=True, kw_only=True)
class ShiftTiming:
    """The TCU's model of its clutch timing (PHYSICS.md §1.6)."""

    td_on_s: float
    td_off_s: float
    t_kiss_s: float
    """On-coming kissing time after the command the balance assumes, t_S, s."""
    a_dis_s: float
    capacity_nm: float
    t_zero_s: float
    """Time from the off-going valve switching until its capacity is gone, s."""
    load_factor: float = 1.0
    """Clutch torque per output torque: the off-going clutch carries the output torque plus the
    range and FOR gears' mesh losses downstream of it, ``1/(η_range·η_FOR)``
    (:class:`hmt_mj.params.LossParams`)."""

    @classmethod
    def from_params(cls, p: Params) -> ShiftTiming:
        """The timing a TCU calibrated on rig ``p`` uses."""
        c = p.clutch
        return cls(td_on_s=c.td_on_s, td_off_s=c.td_off_s, t_kiss_s=p.tcu.kiss_time_s,
                   a_dis_s=p.tcu.a_dis_s, capacity_nm=c.torque_per_pa * p.supply.line_pressure_pa,
                   t_zero_s=p.tcu.t_zero_s,
                   load_factor=p.losses.clutch_load_factor)

    def t_delay_s(self, load_nm: float) -> float:
        """Off-going delay from the torque balance at output torque ``load_nm``, s.

        The balance is on the clutch torque, ``load_factor·load_nm`` (the gears' losses
        between the clutch and the output).
        """
        return torque_balance_delay(self.t_kiss_s, self.td_off_s, self.a_dis_s,
                                    self.capacity_nm, max(self.load_factor * load_nm, 1e-3))

    def t_stroke_hold_s(self, t_delay_s: float) -> float:
        """Stroke hold t_stroke_d = t_delay + td_off + t_zero (paper eq. 26), s."""
        return t_delay_s + self.td_off_s + self.t_zero_s


class SubShiftSequencer:
    """The valve and stroke-hold sequence of one sub-shift at a time.

    Parameters
    ----------
    timing
        The TCU's clutch timing.
    delay
        ``"balance"`` (the torque-balance delay), ``"none"`` (both valves switched together),
        or a fixed delay in seconds.
    """

    def __init__(self, timing: ShiftTiming, delay: str | float = "balance") -> None:
        if not (delay in ("balance", "none") or isinstance(delay, (int, float))):
            raise ValueError(f"delay: 'balance', 'none' or seconds, got {delay!r}")
        self.timing = timing
        self.delay = delay
        self.reset(1)

    def reset(self, rng: int) -> None:
        """Drive in range ``rng`` with no shift in progress."""
        self.state = DRIVE
        self.range = rng
        self.target = rng
        self.t0 = -math.inf
        self.t_release = math.inf
        self.t_hold_end = -math.inf
        self.t_delay = 0.0
        self._released = False

    def start(self, t_s: float, to_range: int, load_nm: float) -> float:
        """Begin a shift to ``to_range`` at ``t_s``; returns the off-going delay used, s."""
        if self.delay == "balance":
            td = self.timing.t_delay_s(load_nm)
        elif self.delay == "none":
            td = 0.0
        else:
            td = float(self.delay)
        self.state = FILL
        self.target = to_range
        self.t0 = t_s
        self.t_delay = td
        self.t_release = t_s + td
        self.t_hold_end = t_s + self.timing.t_stroke_hold_s(td)
        self._released = False
        return td

    def update(self, t_s: float, valves: list[int], period_s: float = 0.0) -> list[str]:
        """Advance to ``t_s``, writing the range valves into ``valves``; returns events.

        A scheduled switch happens at the TCU tick nearest to its time (``period_s`` is the
        tick), so a 0.11 s delay on a 10 ms TCU is 0.11 s, not 0.12 s.
        """
        ev: list[str] = []
        half = 0.5 * period_s - 1e-9
        if self.state == FILL and t_s >= self.t_release - half:
            self.state = RELEASE
            ev.append("off_release")
        if self.state == RELEASE and t_s >= self.t_hold_end - half:
            self.state = DRIVE
            self.range = self.target
            ev.append("stroke_hold_end")
        if self.state == FILL:
            on: tuple[int, ...] = (self.range, self.target)
        elif self.state == RELEASE:
            on = (self.target,)
        else:
            on = (self.range,)
        for k in (1, 2, 3, 4):
            valves[k - 1] = 1 if k in on else 0
        return ev

    @property
    def holding_stroke(self) -> bool:
        """Whether the stroke must stay at the synchronous point now."""
        return self.state != DRIVE


class SubShiftTest:
    """The paper's sub-shift test: stroke held at a fixed value, one shift at ``t_shift_s``.

    Parameters
    ----------
    params
        The TCU's parameter knowledge.
    stroke
        Stroke control law (tracks ``istroke_hold``).
    istroke_hold
        The stroke held throughout (the synchronous point).
    from_range, to_range
        The shift.
    t_shift_s
        Shift command time, s.
    delay
        As in :class:`SubShiftSequencer`.
    load_filter_s
        Averaging window of the output torque used in the torque balance, s.
    """

    STATES = STATES

    def __init__(self, params: Params, stroke: StrokeControl, istroke_hold: float,
                 from_range: int, to_range: int, t_shift_s: float,
                 delay: str | float = "balance", load_filter_s: float = 0.05) -> None:
        self.seq = SubShiftSequencer(ShiftTiming.from_params(params), delay)
        self.stroke = stroke
        self.period_s = stroke.period_s
        self.istroke_hold = istroke_hold
        self.from_range, self.to_range = from_range, to_range
        self.t_shift_s = t_shift_s
        self._alpha = min(1.0, self.period_s / load_filter_s)
        self.reset()

    def reset(self) -> None:
        """Restore the initial state."""
        self.stroke.reset()
        self.seq.reset(self.from_range)
        self.events: list[dict[str, object]] = []
        self._cmd = Command(self.stroke.u, [0] * 6)
        self._cmd.valves[self.from_range - 1] = 1
        self._cmd.valves[FOR_VALVE] = 1
        self._cmd.range = self.from_range
        self._tq = math.nan
        self._shifted = False

    def step(self, t_s: float, obs: Observation) -> Command:
        """One TCU period."""
        self._tq = obs.tq_out_nm if math.isnan(self._tq) else (
            self._tq + self._alpha * (obs.tq_out_nm - self._tq))
        if not self._shifted and t_s >= self.t_shift_s - 1e-9:
            td = self.seq.start(t_s, self.to_range, self._tq)
            self._shifted = True
            self.events.append({"t_s": t_s, "kind": "shift_command",
                                "text": f"{self.from_range}->{self.to_range} commanded, "
                                        f"t_delay {td:.3f} s for {self._tq:.0f} N·m, stroke "
                                        f"hold {self.seq.t_hold_end - t_s:.3f} s",
                                "t_delay_s": td, "t_stroke_hold_s": self.seq.t_hold_end - t_s,
                                "load_nm": self._tq})
        for ev in self.seq.update(t_s, self._cmd.valves, self.period_s):
            self.events.append({"t_s": t_s, "kind": ev, "text": ev.replace("_", " ")})
        self._cmd.state = self.seq.state
        self._cmd.range = self.seq.range
        self._cmd.istroke_cmd = self.istroke_hold
        self._cmd.u_stroke = self.stroke.update(self.istroke_hold, obs.istroke)
        return self._cmd


class LaunchTcu:
    """Speed-following TCU with automatic sub-shifts (the paper's launch test, Fig 16).

    The stroke reference follows the target vehicle speed along the engaged range's
    speed-ratio line (feedforward from the kinematics) with a PI trim on the speed error;
    when the reference reaches the synchronous stroke towards the next range, the sub-shift
    sequence runs with the stroke held there; downshifts mirror it.

    Parameters
    ----------
    params
        The TCU's parameter knowledge (gears, clutch timing, vehicle).
    stroke
        Stroke control law.
    start_range
        Range engaged at the start.
    delay
        As in :class:`SubShiftSequencer`.
    leakage_correction
        Correct the synchronous stroke for the HSU leakage (PHYSICS.md §5 items 4–5: the motor runs
        slow by C_L·ΔP/D_m, so the stroke that synchronises the clutch shafts is offset by
        C_L·ΔP/(D_p·ω_pump); ΔP swaps sign and size at the shift). The stroke is held at the mean of
        the two ranges' points, ``C_L·(ΔP_off + ΔP_on)/(2·D_p·ω_pump)`` from the ideal one, with
        ΔP_off measured and ΔP_on predicted from the lever statics for the same output torque
        (:func:`hmt_mj.physics.kinematics.hsu_pressure_per_output_torque`): the largest speed
        mismatch, at the kiss or after the handover, is then half the swing.
    speed_kp, speed_ki
        Speed-error trim gains, km/h → stroke via the range line's slope (1 and 1/s).
    load_filter_s
        Averaging window of the load observer, s. The torque balance needs the torque the
        clutches carry *during the stroke hold*, when the vehicle neither accelerates nor
        decelerates: the load, estimated as ``T_out − J_vehicle·dω_out/dt`` (the output torque
        less the inertia torque that vanishes when the stroke stops), not the output torque
        itself (which during a deceleration underestimates it and releases the off-going clutch
        too early).
    upshift_margin_kmh
        The speed reference must exceed the synchronous speed by this before an upshift (and
        fall below it by this before a downshift), km/h.
    min_dwell_s
        After a shift, a shift back the other way waits this long after the stroke hold, s
        (no hunting at the synchronous speed).
    max_range
        Highest range the TCU uses.
    max_stroke_rate
        Rate limit of the stroke reference, 1/s (a guard; range 2 needs about 0.5/s to follow
        1 km/h/s at 1600 r/min, PHYSICS.md §4).
    max_accel_kmh_s
        Rate limit of the TCU's own speed reference, km/h/s: after a stroke hold the vehicle
        has fallen behind the target, and the reference catches up from the actual speed at
        this acceleration instead of jumping (a jump in range 3, where 0.1 of stroke is
        1.1 km/h, would kick the vehicle and ring the hydraulic spring).
    max_jerk_kmh_s2, speed_gain_1_s
        The speed reference's acceleration moves towards ``speed_gain·(target − reference)``
        (bounded by ``max_accel``) at no more than this jerk: the catch-up after a hold starts
        gently, so the output torque does not dive when a decelerating vehicle resumes.
    """

    STATES = STATES

    def __init__(self, params: Params, stroke: StrokeControl, *, start_range: int = 1,
                 delay: str | float = "balance", leakage_correction: bool = False,
                 speed_kp: float = 0.5, speed_ki: float = 0.5, load_filter_s: float = 0.05,
                 upshift_margin_kmh: float = 0.1, max_range: int = 4,
                 max_stroke_rate: float = 2.0, max_accel_kmh_s: float = 1.5,
                 max_jerk_kmh_s2: float = 3.0, speed_gain_1_s: float = 4.0,
                 min_dwell_s: float = 1.0) -> None:
        self.p = params
        self._vehicle = params.vehicle
        self._r_tire = params.vehicle.tire_radius_m  # read every call: one attribute, not three
        self.seq = SubShiftSequencer(ShiftTiming.from_params(params), delay)
        self.stroke = stroke
        self.period_s = stroke.period_s
        self.start_range = start_range
        self.leakage_correction = leakage_correction
        # the on-coming pressure at which its piston is about to kiss: the fill's spring
        # pressure rises to the preload, then the clamp pressure builds (plant.hydraulics)
        self._p_touch = params.tcu.kiss_detect_ratio * params.clutch.kiss_pressure_pa
        self.speed_kp, self.speed_ki = speed_kp, speed_ki
        self._alpha = min(1.0, self.period_s / load_filter_s)
        self.margin = upshift_margin_kmh
        self.max_range = max_range
        self.max_stroke_rate = max_stroke_rate
        self.max_accel_kmh_s = max_accel_kmh_s
        self.max_jerk_kmh_s2 = max_jerk_kmh_s2
        self.speed_gain_1_s = speed_gain_1_s
        self.min_dwell_s = min_dwell_s
        g = params.gears
        self._sync = {(k, k + 1): sync_stroke(params, k, k + 1) for k in (1, 2, 3)}
        self._kmh_per_sr = None  # set per call from the input speed
        self._sr_line = {k: speed_ratio_line(params, k) for k in (1, 2, 3, 4)}
        self._s_zero = zero_stroke_odd(params)
        self._spans: dict[tuple[int, int], tuple[float, float]] = {}  # see _span
        # speed ratio at each synchronous point (sync_speed_kmh runs every TCU period)
        self._sync_sr = {k: self._sr_line[k][0] + self._sr_line[k][1] * self._sync[(k, k + 1)]
                         for k in (1, 2, 3)}
        self._g = g
        self._j_veh = params.vehicle.inertia_at_output_kgm2
        self._kappa = {k: hsu_pressure_per_output_torque(params, k) for k in (1, 2, 3, 4)}
        self.reset()

    # -- kinematics helpers ------------------------------------------------------------------
    def _kmh(self, sr: float, w_in: float) -> float:
        return sr * w_in * self._r_tire * 3.6

    def stroke_for_speed(self, v_kmh: float, rng: int, w_in: float) -> float:
        """The stroke that gives vehicle speed ``v_kmh`` in range ``rng`` at input ``w_in``."""
        return stroke_for_speed(self.p, v_kmh, rng, w_in, self._sr_line[rng])

    def sync_speed_kmh(self, lower: int, w_in: float) -> float:
        """Vehicle speed at the lower→lower+1 synchronous point, km/h."""
        return self._kmh(self._sync_sr[lower], w_in)

    def sync_point(self, lower: int, obs: Observation, k_from: int | None = None) -> float:
        """The synchronous stroke of shift lower↔lower+1, leakage-corrected if enabled."""
        s = self._sync[(lower, lower + 1)]
        if self.leakage_correction:
            k_from = k_from or self.seq.range
            k_to = lower + 1 if k_from == lower else lower
            dp_off = obs.p_hsu_pa
            dp_on = dp_off * self._kappa[k_to] / self._kappa[k_from]
            if self._g.i_ep * obs.w_in_rad_s > 1.0:
                s += leakage_stroke_offset(self.p, 0.5 * (dp_off + dp_on), obs.w_in_rad_s)
        return s

    # -- controller protocol -----------------------------------------------------------------
    def reset(self) -> None:
        """Restore the initial state."""
        self.stroke.reset()
        self.seq.reset(self.start_range)
        self.events: list[dict[str, object]] = []
        self._cmd = Command(self.stroke.u, [0] * 6)
        self._cmd.valves[self.start_range - 1] = 1
        self._cmd.valves[FOR_VALVE] = 1
        self._cmd.range = self.start_range
        self._tq = math.nan
        self._integ = 0.0
        self._hold = math.nan
        self._ref = self.stroke.istroke0
        self._v_ref = math.nan
        self._a_ref = 0.0
        self._lower = self.start_range
        self._w_prev = math.nan
        self._holding = False
        self._last_dir = 0

    def _observe_load(self, obs: Observation) -> None:
        """Load observer: output torque less the vehicle's inertia torque, low-passed."""
        if math.isnan(self._w_prev):
            acc = 0.0
        else:
            acc = (obs.w_out_rad_s - self._w_prev) / self.period_s
        self._w_prev = obs.w_out_rad_s
        self._tq = self._low_pass(self._tq, obs.tq_out_nm - self._j_veh * acc)

    def _low_pass(self, prev: float, x: float) -> float:
        """One period of the load observer's first-order filter (``load_filter_s``)."""
        return x if math.isnan(prev) else prev + self._alpha * (x - prev)

    def step(self, t_s: float, obs: Observation) -> Command:
        """One TCU period."""
        self._observe_load(obs)
        seq = self.seq
        w_in = max(obs.w_in_rad_s, 1.0)
        v_target = obs.v_target_kmh
        v_now = self._vehicle.speed_kmh(obs.w_out_rad_s)
        self._before_sequence(t_s, obs)
        for ev in seq.update(t_s, self._cmd.valves, self.period_s):
            self.events.append({"t_s": t_s, "kind": ev, "text": ev.replace("_", " ")})
        if seq.state == DRIVE:
            # shift decisions follow the TCU's own speed reference (the stroke follows it too)
            k = seq.range
            v_dec = v_target if math.isnan(self._v_ref) else self._v_ref
            settled = t_s >= seq.t_hold_end + self.min_dwell_s
            up, down = self._shift_due(k, v_dec, v_target, w_in)
            # no immediate reverse shift: after a shift the range is kept for min_dwell_s
            last = self._last_dir
            if up and (settled or last >= 0):
                self._begin(t_s, k, k + 1, obs)
            elif down and (settled or last <= 0):
                self._begin(t_s, k, k - 1, obs)
        if seq.holding_stroke:
            if self.leakage_correction and seq.state == FILL and (
                    obs.p_clutch_pa[seq.target - 1] < self._p_touch):
                # the leakage offset follows the pressure, which settles while the on-coming
                # clutch fills; from its kissing point on the stroke must not move (tie-up).
                # The kiss is seen on the on-coming pressure, not assumed from the balance's
                # t_S (the paper's balance constant, 0.09 s later than this plant kisses)
                self._hold = self.sync_point(self._lower, obs, self.seq.range)
            ref = self._hold + self._hold_trim(t_s, obs)
            self._v_ref = math.nan
            self._holding = True
        else:
            k = seq.range
            sr0, dsr = self._sr_line[k]
            dv_ds = dsr * w_in * self._r_tire * 3.6  # km/h per unit stroke
            if math.isnan(self._v_ref):
                self._v_ref, self._a_ref = v_now, 0.0
            # speed reference: follows the target with bounded acceleration and jerk
            a_des = self.speed_gain_1_s * (self._reference_goal(k, v_target, w_in) - self._v_ref)
            a_des = min(max(a_des, -self.max_accel_kmh_s), self.max_accel_kmh_s)
            da = self.max_jerk_kmh_s2 * self.period_s
            self._a_ref = min(max(a_des, self._a_ref - da), self._a_ref + da)
            self._v_ref += self._a_ref * self.period_s
            v_target = self._v_ref
            e = v_target - v_now
            if self._holding:
                # bumpless transfer out of the hold: the trim starts at the offset between the
                # held stroke (the last one commanded) and the new range's line at this speed
                self._holding = False
                self._integ = (self._ref - self.stroke_for_speed(v_target, k, w_in)) * dv_ds
                self._integ -= self.speed_kp * e
            self._integ += self.speed_ki * e * self.period_s
            trim = (self.speed_kp * e + self._integ) / dv_ds
            ref = self.stroke_for_speed(v_target, k, w_in) + trim
            lo, hi = self._span(k, obs)
            ref = min(max(ref, lo), hi)
            step = self.max_stroke_rate * self.period_s
            ref = min(max(ref, self._ref - step), self._ref + step)
        self._ref = ref
        self._cmd.state = seq.state
        self._cmd.range = seq.range
        self._cmd.istroke_cmd = ref
        self._cmd.u_stroke = self.stroke.update(ref, obs.istroke)
        return self._cmd

    # -- hooks of a TCU built on this one (controllers/preload.py); the paper's does nothing --
    def _before_sequence(self, t_s: float, obs: Observation) -> None:
        """Called every period before the shift sequence advances (may move its events)."""

    def _hold_trim(self, t_s: float, obs: Observation) -> float:
        """Stroke added to the held synchronous stroke while the stroke is held."""
        return 0.0

    def _shift_due(self, k: int, v_dec: float, v_target: float, w_in: float
                   ) -> tuple[bool, bool]:
        """(upshift due, downshift due) in range ``k``: ``v_dec`` past a synchronous speed.

        ``v_dec`` is the TCU's speed reference; it must pass the synchronous speed by the
        margin.
        """
        up = k < self.max_range and v_dec >= self.sync_speed_kmh(k, w_in) + self.margin
        down = k > 1 and v_dec < self.sync_speed_kmh(k - 1, w_in) - self.margin
        return up, down

    def _reference_goal(self, k: int, v_target: float, w_in: float) -> float:
        """What the speed reference tracks in range ``k`` (here: the target itself)."""
        return v_target

    def _span(self, k: int, obs: Observation) -> tuple[float, float]:
        """Stroke limits of range ``k``: its shift points (and the zero-speed stroke)."""
        key = (k, self.max_range)
        if not self.leakage_correction and key in self._spans:
            return self._spans[key]  # fixed shift points: the same span every period
        pts = []
        if k > 1:
            pts.append(self.sync_point(k - 1, obs))
        if k < self.max_range and k < 4:
            pts.append(self.sync_point(k, obs))
        if k == 1:
            pts.append(self._s_zero)
        if k == 4 or (k == self.max_range and k > 1):
            pts.append(1.0 if k in (2, 4) else -1.0)
        span = (min(pts), max(pts))
        if not self.leakage_correction:
            self._spans[key] = span
        return span

    def _begin(self, t_s: float, k_from: int, k_to: int, obs: Observation) -> None:
        lower = min(k_from, k_to)
        self._lower = lower
        self._last_dir = 1 if k_to > k_from else -1
        self._hold = self.sync_point(lower, obs, k_from)
        self._integ = 0.0
        td = self.seq.start(t_s, k_to, self._tq)
        self.events.append({"t_s": t_s, "kind": "shift_command",
                            "text": f"{k_from}->{k_to} commanded at stroke {self._hold:+.4f}, "
                                    f"t_delay {td:.3f} s for {self._tq:.0f} N·m, stroke hold "
                                    f"{self.seq.t_hold_end - t_s:.3f} s",
                            "from_range": k_from, "to_range": k_to, "t_delay_s": td,
                            "t_stroke_hold_s": self.seq.t_hold_end - t_s, "load_nm": self._tq,
                            "istroke_sync": self._hold})
