"""Clutch hydraulics: on/off valves, piston fill, pressure rise and dump, and the line supply.

The model of one clutch (PHYSICS.md §1.6, §3.3; the paper's Figs 13–15):

1. **Valve dead time.** A command edge switches the valve spool ``td_on`` (0.07 s) later when it
   opens and ``td_off`` (0.02 s) later when it closes (paper). A newer edge cancels a pending one.
2. **Fill.** With the spool open and the piston not yet at the kissing point, oil fills the
   clearance volume at the rate that fills it in ``fill_time_s`` at the nominal line pressure,
   scaled by sqrt(p_line/p_line,nom) (orifice flow). The piston pressure is the return spring's,
   rising with the stroke from its preload ``spring_preload_pa`` to ``kiss_pressure_pa`` at
   full stroke; the pack carries **no torque** before the kissing point.
3. **Rise.** From the kissing point the valve-side pressure rises towards the line pressure
   with time constant ``a_eng_s``, and the piston's pressure follows it through the lag
   ``ring_time_s`` (a seal ring or the plates' compliance taking up the first clamp force;
   0 by default, as measured on the independent bench, where the clamp force starts with a
   kink at the kiss).
4. **Dump.** With the spool closed the pressure decays exponentially with time constant
   ``a_dis_s`` (72.8 ms, PHYSICS.md §3.3); below the kissing pressure the piston retracts and
   the pack is open.

Torque capacity of a clamped pack is N·μ·R_eff·A·(P − P_kiss) (PHYSICS.md eq. 22 on the *net*
clamp pressure, §3.3: the return spring's preload P_kiss holds the piston back, so only the
pressure above it clamps the plates). It is zero before the kissing point, rises from zero
there, and falls to zero as a dumping pack's pressure reaches the kissing pressure (the piston
then retracts and the pack is open): continuous at both ends. The paper's TCU balances torques
with the gross law N·μ·R_eff·A·P (its eqs (24)–(25)); that is the TCU's model of the pack
(:class:`hmt_mj.params.TcuParams`, ``controllers/shift.py``), not the plant's.

The line: a charge pump on the input shaft delivers into the supply volume; a relief valve
holds ``line_pressure_pa``; the filling clutches draw from it. The relief valve is stiff (a time
constant of tens of µs), so the line pressure is advanced implicitly.

Everything runs on plain floats once per plant period (1 ms): it is on the simulation's hot
path.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from hmt_mj.params import ClutchParams, SupplyParams


class ClutchHydraulics:
    """The valves, pistons and pressures of a set of clutches sharing one supply line.

    Parameters
    ----------
    clutch
        Pack and valve parameters (one design for every clutch).
    supply
        Line supply parameters.
    n
        Number of clutches.
    dt_s
        Update period, s.
    """

    __slots__ = (
        "n", "dt", "cmd", "spool", "_switch_at", "fill", "p", "p_valve", "p_line", "cap", "_ring",
        "_k_torque", "_p_kiss", "_p_pre", "_tau_eng", "_tau_ring", "_fill_rate", "_p_nom", "_rise",
        "_dump", "_td_on", "_td_off",
        "_v_fill", "_k_line", "_q_pump_per_rad", "_g_relief", "q_fill", "clamped", "_active",
        "_k_dt", "_q_relief_set", "_relief_den",
    )

    def __init__(self, clutch: ClutchParams, supply: SupplyParams, n: int, dt_s: float) -> None:
        self.n = n
        self.dt = dt_s
        self._k_torque = clutch.torque_per_pa
        self._p_kiss = clutch.kiss_pressure_pa
        self._p_pre = clutch.spring_preload_pa
        self._fill_rate = 1.0 / clutch.fill_time_s  # fraction of the fill volume per s
        self._p_nom = supply.line_pressure_pa
        self._rise = 1.0 - math.exp(-dt_s / clutch.a_eng_s)
        self._tau_eng, self._tau_ring = clutch.a_eng_s, clutch.ring_time_s
        self._ring = 1.0 - math.exp(-dt_s / clutch.ring_time_s) if clutch.ring_time_s > 0 else 1.0
        self._dump = math.exp(-dt_s / clutch.a_dis_s)
        self._td_on = clutch.td_on_s
        self._td_off = clutch.td_off_s
        self._v_fill = clutch.fill_volume_m3
        self._k_line = supply.bulk_modulus_pa / supply.line_volume_m3
        self._q_pump_per_rad = supply.pump_disp_m3_rad
        self._g_relief = supply.relief_gain_m3_s_pa
        # the line update's constant terms, evaluated once
        self._k_dt = self._k_line * dt_s
        self._q_relief_set = self._g_relief * self._p_nom
        self._relief_den = 1.0 + self._k_dt * self._g_relief
        self.cmd = [0] * n
        self.spool = [0] * n
        self._switch_at = [math.inf] * n
        self.fill = [0.0] * n
        self.p = [0.0] * n
        self.p_valve = [0.0] * n
        """Valve-side pressure of each piston, Pa (leads :attr:`p` by the ring lag)."""
        self.cap = [0.0] * n
        self.clamped = [False] * n
        self.q_fill = 0.0
        self.p_line = supply.line_pressure_pa
        # the clutches whose state can change (a pending valve switch, an open spool or a
        # pressure left), in index order; the others are empty and closed and stay so
        self._active: list[int] = []

    def set_engaged(self, engaged: Sequence[int]) -> None:
        """Set the initial state: clutches with 1 are commanded, filled and at line pressure."""
        for i, e in enumerate(engaged):
            on = 1 if e else 0
            self.cmd[i] = on
            self.spool[i] = on
            self._switch_at[i] = math.inf
            self.fill[i] = float(on)
            self.clamped[i] = bool(on)
            self.p[i] = self.p_line if on else 0.0
            self.p_valve[i] = self.p[i]
            self.cap[i] = self._k_torque * (self.p[i] - self._p_kiss) if on else 0.0
        self._active = [i for i in range(self.n) if self.spool[i] or self.p[i] != 0.0
                        or self._switch_at[i] != math.inf]

    def command(self, t_s: float, valves: Sequence[int]) -> None:
        """Apply valve commands (0/1 per clutch) given at time ``t_s``."""
        cmd = self.cmd
        if valves == cmd:
            return  # nothing changed (the usual case: commands change at shifts only)
        for i in range(self.n):
            v = valves[i]
            if v != cmd[i]:
                cmd[i] = v
                if v == self.spool[i]:
                    self._switch_at[i] = math.inf  # edge cancelled before the spool moved
                else:
                    self._switch_at[i] = t_s + (self._td_on if v else self._td_off)
                    if i not in self._active:
                        self._active = sorted([*self._active, i])

    def _rise_after(self, t: float) -> tuple[float, float]:
        """Unit-step responses of the valve side and the piston ``t`` s after the kiss.

        The valve side is one lag (``a_eng``), the piston two in series (``a_eng``, ring).
        """
        t1, t2 = self._tau_eng, self._tau_ring
        e1 = math.exp(-t / t1)
        if t2 <= 0.0:
            return 1.0 - e1, 1.0 - e1
        if abs(t1 - t2) < 1e-12:
            return 1.0 - e1, 1.0 - (1.0 + t / t1) * e1
        return 1.0 - e1, 1.0 - (t1 * e1 - t2 * math.exp(-t / t2)) / (t1 - t2)

    def step(self, t_s: float, w_pump_shaft_rad_s: float) -> None:
        """Advance the valves, pistons and line by one period ending at ``t_s``.

        Parameters
        ----------
        t_s
            Time at the end of the period, s.
        w_pump_shaft_rad_s
            Speed of the shaft that drives the charge pump (the input shaft), rad/s.
        """
        dt = self.dt
        p_line = self.p_line
        p_kiss, p_pre = self._p_kiss, self._p_pre
        q_fill = 0.0
        p, fill, spool, cap, sw = self.p, self.fill, self.spool, self.cap, self._switch_at
        pv = self.p_valve
        k_t, rise, dump, ring = self._k_torque, self._rise, self._dump, self._ring
        # capacities below are ClutchParams.capacity_nm's law, k·(P − P_kiss), on plain floats
        clamped = self.clamped
        emptied = False
        for i in self._active:
            part = 1.0  # the share of this period the spool spends in its present position
            if t_s >= sw[i]:
                # the spool moved within this period: only the rest of it fills or dumps (the
                # valve's dead time is not rounded to the period)
                part = min(1.0, (t_s - sw[i]) / dt)
                spool[i] = self.cmd[i]
                sw[i] = math.inf
            elif not spool[i] and p[i] == 0.0:
                continue  # empty and closed, its valve switching later: nothing changes yet
            if spool[i]:
                f = fill[i]
                if f < 1.0:
                    # filling the clearance: spring pressure, no torque
                    fill_scale = (self._fill_rate * math.sqrt(max(p_line, 0.0) / self._p_nom) * dt
                                  * part)
                    if f + fill_scale < 1.0:
                        fill[i] = f + fill_scale
                        q_fill += fill_scale * self._v_fill / dt
                        p[i] = pv[i] = p_pre + (p_kiss - p_pre) * fill[i]
                        clamped[i] = False
                        cap[i] = 0.0  # at most the spring's pressure: nothing clamps yet
                    else:
                        # the kiss within this period: the rest of it is spent rising, so the
                        # kissing time is not rounded to the period (the fill time stays a
                        # smooth parameter of the response)
                        df = 1.0 - f
                        fill[i] = 1.0
                        q_fill += df * self._v_fill / dt
                        clamped[i] = True
                        y_v, y_p = self._rise_after(dt * part * (1.0 - df / fill_scale))
                        pv[i] = p_kiss + (p_line - p_kiss) * y_v
                        pi = p_kiss + (p_line - p_kiss) * y_p
                        p[i] = pi
                        cap[i] = k_t * (pi - p_kiss) if pi > p_kiss else 0.0
                else:
                    pvi = pv[i]
                    pvi = pvi + (p_line - pvi) * rise
                    pv[i] = pvi
                    pi = p[i]
                    pi = pi + (pvi - pi) * ring
                    p[i] = pi
                    clamped[i] = True
                    cap[i] = k_t * (pi - p_kiss) if pi > p_kiss else 0.0
            else:
                pi = p[i] * (dump if part == 1.0 else dump**part)
                p[i] = pv[i] = pi
                if pi < p_kiss:
                    # the return spring pushes the piston back: the pack is open
                    fi = (pi - p_pre) / (p_kiss - p_pre) if pi > p_pre < p_kiss else 0.0
                    fill[i] = fi
                    cap[i] = 0.0
                    if fi < 1e-3:
                        clamped[i] = False
                    if pi < 1.0:  # below 1 Pa the piston is home: empty
                        p[i] = pv[i] = fill[i] = cap[i] = 0.0
                        emptied = True
                else:
                    cap[i] = k_t * (pi - p_kiss) if clamped[i] else 0.0
        if emptied:
            self._active = [i for i in self._active if spool[i] or p[i] != 0.0
                            or sw[i] != math.inf]
        self.q_fill = q_fill
        # Line pressure: pump flow in, fill flow out, relief above the set pressure (implicit).
        q_net = self._q_pump_per_rad * abs(w_pump_shaft_rad_s) - q_fill
        k = self._k_dt
        p_free = p_line + k * q_net
        if p_free <= self._p_nom:
            p_new = p_free
        else:
            p_new = (p_line + k * (q_net + self._q_relief_set)) / self._relief_den
        self.p_line = p_new if p_new > 0.0 else 0.0
