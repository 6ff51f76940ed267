"""The clutch timing law of the sub-shift (PHYSICS.md §1.6): kissing time and torque balance.

The TCU computes its off-going delay from it (:mod:`hmt_mj.controllers.shift`); the metrics and
the sweep examples compare the simulated shift against it. It lives here, with the other
closed-form physics, so that neither has to import the other.
"""

from __future__ import annotations

import math

from hmt_mj.errors import check_nonneg, check_positive
from hmt_mj.params import Params


def torque_balance_delay(t_kiss_s: float, td_off_s: float, a_dis_s: float, capacity_nm: float,
                         load_nm: float) -> float:
    r"""Smallest off-going command delay that keeps the output torque at the load (§1.6).

    With the command at ``t0 = 0``, the off-going clutch holds its full capacity ``T_cap`` until
    ``t_delay + td_off`` and then decays as (PHYSICS.md eq. (24))
    ``T_off(t) = T_cap·exp(-(t - t_delay - td_off)/a_dis)``, while the on-coming clutch carries
    nothing before its kissing time ``t_S`` (eq. (25) and the text). By eq. (23) the output
    torque is ``T_off + T_on``; it stays ``>= T_load`` up to ``t_S`` iff
    ``T_cap·exp(-(t_S - t_delay - td_off)/a_dis) >= T_load``, i.e.
    ``t_delay >= t_S - td_off - a_dis·ln(T_cap/T_load)``. The smallest such delay, clipped at 0
    (a clutch that decays fast enough may be released at once), is returned:

    .. math:: t_{delay} = \max\left(0,\; t_S - t_{d,off} - a_{dis}\ln(T_{cap}/T_{load})\right)

    This assumes the on-coming clutch can carry the load from ``t_S`` on (``N μ R A P_SV >=
    T_load``, PHYSICS.md §1.6). With ``T_load > T_cap`` the off-going clutch slips already, and
    the formula asks for a release after the kiss.

    Parameters
    ----------
    t_kiss_s
        On-coming kissing time ``t_S`` after the command, s; >= 0 (see
        :func:`oncoming_kiss_time`).
    td_off_s
        Off-going valve delay, s; >= 0 (0.02 s in the paper).
    a_dis_s
        Off-going torque decay time constant, s; > 0 (72.8 ms implied by the paper).
    capacity_nm
        Off-going clutch capacity at line pressure, referred to the same shaft as the load,
        N·m; > 0.
    load_nm
        Load torque to be carried through the shift, N·m; > 0.

    Returns
    -------
    float
        ``t_delay``, s.

    Examples
    --------
    The paper's numbers (PHYSICS.md §3.1): 0.11 s at 100 N·m and 0.19 s at 300 N·m.

    >>> round(torque_balance_delay(0.3366, 0.02, 0.0728, 1706.5, 100.0), 3)
    0.11
    >>> round(torque_balance_delay(0.3366, 0.02, 0.0728, 1706.5, 300.0), 3)
    0.19
    """
    where = "torque_balance_delay"
    check_nonneg(where, t_kiss_s=t_kiss_s, td_off_s=td_off_s)
    check_positive(where, a_dis_s=a_dis_s, capacity_nm=capacity_nm, load_nm=load_nm)
    return max(0.0, t_kiss_s - td_off_s - a_dis_s * math.log(capacity_nm / load_nm))


def oncoming_kiss_time(td_on_s: float, fill_time_s: float) -> float:
    """On-coming kissing time after the command: valve delay plus piston fill, s.

    ``t_S = td_on + t_fill``: the on-coming clutch carries no torque until its valve has
    opened (``td_on``, 0.07 s in the paper, PHYSICS.md §3.1) and its piston has filled the
    clearance and met the return spring (``t_fill``).

    Parameters
    ----------
    td_on_s
        On-coming valve delay, s; >= 0.
    fill_time_s
        Piston fill time from valve opening to the kissing point, s; >= 0.

    Returns
    -------
    float
        ``t_S``, s.
    """
    check_nonneg("oncoming_kiss_time", td_on_s=td_on_s, fill_time_s=fill_time_s)
    return td_on_s + fill_time_s


def net_torque_balance_delay(t_kiss_s: float, td_off_s: float, a_dis_s: float,
                             p_line_pa: float, p_kiss_pa: float, torque_per_pa: float,
                             load_nm: float) -> float:
    r"""The smallest off-going delay of a pack whose capacity is on the net clamp pressure, s.

    The plant's law (PHYSICS.md eq. (22) on ``P − P_kiss``, §3.3): the dumping pack's pressure
    ``P_l·exp(−τ/a_dis)`` carries ``k·(P − P_kiss)``, which falls to the load ``T`` at
    ``τ = a_dis·ln(P_l/(P_kiss + T/k))`` after the valve switched. With the on-coming pack
    carrying from its kissing time ``t_S`` on, as in :func:`torque_balance_delay`:

    .. math:: t_{delay} = \max\left(0,\; t_S - t_{d,off}
              - a_{dis}\ln\frac{P_l}{P_{kiss} + T_{load}/k}\right)

    With ``P_kiss = 0`` this is :func:`torque_balance_delay` (``T_cap = k·P_l``).

    Examples
    --------
    >>> d0 = torque_balance_delay(0.27, 0.02, 0.0728, 85.3 * 20.0, 100.0)
    >>> abs(net_torque_balance_delay(0.27, 0.02, 0.0728, 20.0, 0.0, 85.3, 100.0) - d0) < 1e-12
    True
    """
    where = "net_torque_balance_delay"
    check_nonneg(where, t_kiss_s=t_kiss_s, td_off_s=td_off_s, p_kiss_pa=p_kiss_pa)
    check_positive(where, a_dis_s=a_dis_s, p_line_pa=p_line_pa, torque_per_pa=torque_per_pa,
                   load_nm=load_nm)
    return max(0.0, t_kiss_s - td_off_s
               - a_dis_s * math.log(p_line_pa / (p_kiss_pa + load_nm / torque_per_pa)))


def plant_balance_delay(p: Params, load_nm: float) -> float:
    """:func:`net_torque_balance_delay` with rig ``p``'s own clutch, s: what the plant needs.

    The kissing time is the plant's, ``td_on + fill_time_s``; the balance is on the clutch
    torque, the output torque ``load_nm`` over the gears' mesh efficiencies
    (:attr:`hmt_mj.params.LossParams.clutch_load_factor`). The paper's TCU uses its own
    constants instead (:class:`hmt_mj.params.TcuParams`).
    """
    c = p.clutch
    return net_torque_balance_delay(
        oncoming_kiss_time(c.td_on_s, c.fill_time_s), c.td_off_s, c.a_dis_s,
        p.supply.line_pressure_pa, c.kiss_pressure_pa, c.torque_per_pa,
        p.losses.clutch_load_factor * load_nm)
