"""HSU stroke control: inverse-MPI feedforward plus PI feedback (the paper's Fig 7 structure).

The valve command is ``u = Γ⁻¹[istroke_cmd] + PI(istroke_cmd − istroke)``, limited to [-1, 1]
with conditional-integration anti-windup, computed every TCU period.

Deriving the PI gains from the servo's transfer function
--------------------------------------------------------
With the feedforward cancelling the static hysteresis, the loop the PI sees is the servo lag

    G(s) = ω_n² / (s² + 2ζω_n s + ω_n²)

sampled with a zero-order hold of period T (a delay of about T/2). Write the PI as
``C(s) = K_p·(1 + 1/(T_i s))``. Choose the crossover ω_c a fraction of the servo bandwidth
(``wc_fraction``, default ω_c = ω_n/2) and put the PI corner a factor ``ti_factor`` (4) below it,
T_i = ti_factor/ω_c, so the integral action costs only atan(1/ti_factor) = 14° of phase there.
|L(jω_c)| = 1 then gives

    K_p = 1 / (|G(jω_c)| · sqrt(1 + 1/ti_factor²)),      K_i = K_p / T_i.

With the default servo (ω_n = 2π·6 rad/s, ζ = 0.8) and T = 10 ms: ω_c = 18.8 rad/s,
|G(jω_c)| = 0.912, K_p = 1.06, K_i = 5.0 1/s, and a phase margin of about 114° (servo −47°, PI
−14°, ZOH −5°). :func:`pi_gains_from_servo` computes this; the tuned defaults of
:class:`StrokeControl` start from it (see ``tune`` in its docstring).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hmt_mj.hysteresis import MPIModel
from hmt_mj.interface import Command, Observation


def pi_gains_from_servo(wn_rad_s: float, zeta: float, *, wc_fraction: float = 0.5,
                        ti_factor: float = 4.0) -> tuple[float, float]:
    """PI gains (K_p [1], K_i [1/s]) from the servo's second-order transfer function.

    See the module docstring for the derivation.
    """
    wc = wc_fraction * wn_rad_s
    r = wc / wn_rad_s
    g_mag = 1.0 / math.sqrt((1.0 - r * r) ** 2 + (2.0 * zeta * r) ** 2)
    kp = 1.0 / (g_mag * math.sqrt(1.0 + 1.0 / ti_factor**2))
    ti = ti_factor / wc
    return kp, kp / ti


class StrokeControl:
    """The stroke control law, stepped once per TCU period.

    Parameters
    ----------
    mpi
        The hysteresis model whose inverse is the feedforward (``None``: no feedforward, i.e.
        the uncompensated controller of the paper's comparison).
    kp, ki
        PI gains on the stroke error (1 and 1/s); ``ki = kp = 0`` disables the feedback.
    period_s
        Call period, s.
    istroke0
        The stroke the rig rests at when the run starts (initialises the inverse's memory).
    lag_s
        Servo-lag feedforward, s: the feedforward inverts the hysteresis at
        ``istroke_cmd + lag_s·d(istroke_cmd)/dt``. For the second-order servo the ramp-following
        lag is 2ζ/ω_n, so ``lag_s = 2ζ/ω_n`` removes the tracking error of a ramp that the
        integrator would otherwise have to wind up for (and unwind, slowly through the dead
        band, when the ramp stops). 0 disables it (the paper's structure).
    """

    def __init__(self, mpi: MPIModel | None, kp: float, ki: float, period_s: float,
                 istroke0: float = 0.0, lag_s: float = 0.0) -> None:
        self.mpi = mpi
        self.kp = kp
        self.ki = ki
        self.period_s = period_s
        self.istroke0 = istroke0
        self.lag_s = lag_s
        self.reset()

    def reset(self) -> None:
        """Restore the initial state (integrator zero, inverse memory at the rest point)."""
        self.integ = 0.0
        if self.mpi is not None:
            inv = self.mpi.inverse()
            # The rig rests at istroke0 after a monotone approach from 0: the forward memory is
            # the plays' state after the command that produced it.
            u0 = float(inv.apply(np.array([0.0, self.istroke0]))[-1])
            z0 = self.mpi.memory_after(np.array([0.0, u0]))
            self._ff = inv.stream(z0)
            self._ff_rest = u0
        else:
            self._ff = None
            self._ff_rest = 0.0
        self.u_ff = self._ff_rest
        self.u = self.u_ff
        self._ref_prev = self.istroke0

    def update(self, istroke_cmd: float, istroke: float) -> float:
        """One TCU period: returns the valve command for reference ``istroke_cmd``."""
        ref_ff = istroke_cmd
        if self.lag_s:
            ref_ff += self.lag_s * (istroke_cmd - self._ref_prev) / self.period_s
            ref_ff = -1.0 if ref_ff < -1.0 else (1.0 if ref_ff > 1.0 else ref_ff)
        self._ref_prev = istroke_cmd
        ff = self._ff.step(ref_ff) if self._ff is not None else 0.0
        self.u_ff = ff
        e = istroke_cmd - istroke
        u_unsat = ff + self.kp * e + self.integ
        # Conditional integration: integrate only when not pushing further into a limit.
        if not ((u_unsat >= 1.0 and e > 0.0) or (u_unsat <= -1.0 and e < 0.0)):
            self.integ += self.ki * e * self.period_s
        u = ff + self.kp * e + self.integ
        self.u = -1.0 if u < -1.0 else (1.0 if u > 1.0 else u)
        return self.u


class StrokeTracking:
    """A TCU that only tracks a stroke reference with fixed clutch valves.

    Parameters
    ----------
    reference
        ``istroke_cmd(t_s)``: the stroke reference as a function of time.
    control
        The stroke control law.
    valves
        Valve states (0/1) of CL1–CL4, FOR, REV held throughout.
    """

    STATES = {0: "tracking"}

    def __init__(self, reference: Callable[[float], float], control: StrokeControl,
                 valves: list[int]) -> None:
        self.reference = reference
        self.control = control
        self.period_s = control.period_s
        self._cmd = Command(control.u, valves)

    def reset(self) -> None:
        """Restore the initial state."""
        self.control.reset()

    def step(self, t_s: float, obs: Observation) -> Command:
        """Track the reference at time ``t_s``."""
        ref = self.reference(t_s)
        self._cmd.istroke_cmd = ref
        self._cmd.u_stroke = self.control.update(ref, obs.istroke)
        return self._cmd


class OpenLoopStroke:
    """A TCU that sends a scheduled valve command (no feedback): the hysteresis test."""

    STATES = {0: "open loop"}

    def __init__(self, u_of_t: Callable[[float], float], valves: list[int],
                 period_s: float) -> None:
        self.u_of_t = u_of_t
        self.period_s = period_s
        self._cmd = Command(0.0, valves)

    def reset(self) -> None:
        """Nothing to reset."""

    def step(self, t_s: float, obs: Observation) -> Command:
        """Send the scheduled command."""
        self._cmd.u_stroke = self.u_of_t(t_s)
        return self._cmd
