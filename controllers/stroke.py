"""HSU stroke control: inverse-MPI feedforward plus PI feedback (the paper's Fig 7 structure).

With the compensator the valve command is ``u = Γ⁻¹[ref + PI(e)]``: the inverse of the
identified hysteresis linearises the plate, and the PI acts in the stroke domain on the
deviation ``e`` of the stroke from the servo's predicted response to the reference (a
two-degree-of-freedom structure, see :meth:`StrokeControl.update`), with conditional-integration
anti-windup, every TCU period. Without the compensator (``mpi=None``) the valve command is the
PI of the stroke error alone, the paper's comparison case: the feedforward *is* the
compensator.

Deriving the PI gains from the servo's transfer function
--------------------------------------------------------
With the feedforward cancelling the static hysteresis, the loop the PI sees is the servo lag

    G(s) = ω_n² / (s² + 2ζω_n s + ω_n²)

sampled with a zero-order hold of period T (a delay of about T/2). Write the PI as
``C(s) = K_p·(1 + 1/(T_i s))``. Choose the crossover ω_c a fraction of the servo bandwidth
(``wc_fraction``) and put the PI corner a factor ``ti_factor`` (4) below it, T_i = ti_factor/ω_c,
so the integral action costs only atan(1/ti_factor) = 14° of phase there. |L(jω_c)| = 1 gives

    K_p = 1 / (|G(jω_c)| · sqrt(1 + 1/ti_factor²)),      K_i = K_p / T_i.

A first design at ω_c = ω_n/2 (default servo ω_n = 2π·6 rad/s, ζ = 0.8; T = 10 ms) gives
|G(jω_c)| = 0.912, K_p = 1.06, K_i = 5.0 1/s and a phase margin of about 114°.

Tuning. The compensated loop is insensitive to the crossover (10 s ramp RMS error 0.0045 at
both ω_n/2 and ω_n/4): the feedforward does the work. The uncompensated loop is not: the
integrator alone must push the valve through the dead band after every reversal, and with
ω_c = ω_n/2 it does so in 0.43 s. The default is tuned down to **ω_c = ω_n/4** (9.4 rad/s,
1.5 Hz): |G(jω_c)| = 0.981, **K_p = 0.99, K_i = 2.33 1/s**, phase margin about 140° (servo
−23°, PI −14°, ZOH −3°), which is as slow as the paper's bench loop appears to be (the stroke
held near 0.016 for about 1 s at command 0 without the compensator; here 0.88 s), so the
comparison with and without the compensator is the paper's. :func:`pi_gains_from_servo`
computes both designs.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from hmt_mj.interface import Command, Observation
from hmt_mj.physics.hysteresis import MPIModel
from hmt_mj.physics.servo import second_order_zoh


def servo_model(servo: tuple[float, float] | None, period_s: float) -> tuple[
        tuple[float, float, float, float], tuple[float, float]]:
    """ZOH discretisation (A flat 2×2, B) of the servo model; identity-like if ``None``."""
    if servo is None:
        return (0.0, 0.0, 0.0, 0.0), (1.0, 0.0)
    return second_order_zoh(servo[0], servo[1], period_s)


def pi_gains_from_servo(wn_rad_s: float, zeta: float, *, wc_fraction: float = 0.25,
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
    servo
        The TCU's model of the servo, (ω_n [rad/s], ζ [1]), predicting the stroke's response
        to the feedforward; ``None`` predicts no lag.
    lag_s
        Servo-lag feedforward, s: the feedforward inverts the hysteresis at
        ``istroke_cmd + lag_s·d(istroke_cmd)/dt``. For the second-order servo the ramp-following
        lag is 2ζ/ω_n, so ``lag_s = 2ζ/ω_n`` removes the tracking error of a ramp that the
        integrator would otherwise have to wind up for (and unwind, slowly through the dead
        band, when the ramp stops). 0 disables it (the paper's structure).
    """

    def __init__(self, mpi: MPIModel | None, kp: float, ki: float, period_s: float,
                 istroke0: float = 0.0, lag_s: float = 0.0,
                 servo: tuple[float, float] | None = None) -> None:
        self.mpi = mpi
        self.kp = kp
        self.ki = ki
        self.period_s = period_s
        self.istroke0 = istroke0
        self.lag_s = lag_s
        # the TCU's model of the servo lag (ω_n, ζ); None: no lag model (x_model = ref)
        self._servo = servo_model(servo, period_s)
        # the largest stroke the plate reaches (Γ at full command): the corrected reference is
        # kept inside it so that the inverse's memory stays the plant's
        self.v_max = float(mpi.apply(np.array([0.0, 1.0]))[-1]) if mpi is not None else 1.0
        self.reset()

    def reset(self) -> None:
        """Restore the initial state (integrator zero, inverse memory at the rest point)."""
        self.integ = 0.0
        if self.mpi is not None:
            # The rig rests at istroke0 (MPIModel.rest_state, as the plant's plate does).
            u0, z0 = self.mpi.rest_state(self.istroke0)
            self._ff = self.mpi.inverse().stream(z0)
            self._ff_rest = u0
        else:
            self._ff = None
            self._ff_rest = 0.0
        self.u_ff = self._ff_rest
        self.u = self.u_ff
        self._ref_prev = self.istroke0
        self._xm = self.istroke0
        self._vm = 0.0

    def update(self, istroke_cmd: float, istroke: float) -> float:
        """One TCU period: returns the valve command for reference ``istroke_cmd``.

        Two-degree-of-freedom structure: the feedforward ``Γ⁻¹`` of the (lag-compensated)
        reference makes the plate follow the servo's own response to it, which a model of
        the servo predicts (``x_model``); the PI acts on the deviation from that prediction,
        ``e = x_model − istroke``, in the stroke domain, and the inverse maps the corrected
        reference ``v = ref + K_p·e + ∫K_i·e`` to the valve command, ``u = Γ⁻¹[v]``. With an
        exact model e stays 0 and a step is the servo's step response; the hysteresis the
        model lacks (or all of it, without the compensator) shows up in e and the PI removes
        it. Feeding the inverse the whole command keeps its play memory equal to the plate's.
        """
        if self._ff is None:
            # without the compensator: PI feedback on the stroke error only (the paper's
            # comparison case); anti-windup on the valve command's limits
            e = istroke_cmd - istroke
            u_unsat = self.kp * e + self.integ
            if not ((u_unsat >= 1.0 and e > 0.0) or (u_unsat <= -1.0 and e < 0.0)):
                self.integ += self.ki * e * self.period_s
            u = self.kp * e + self.integ
            self.u = -1.0 if u < -1.0 else (1.0 if u > 1.0 else u)
            return self.u
        ref_ff = istroke_cmd
        if self.lag_s:
            ref_ff += self.lag_s * (istroke_cmd - self._ref_prev) / self.period_s
        self._ref_prev = istroke_cmd
        lim = self.v_max
        ref_ff = -lim if ref_ff < -lim else (lim if ref_ff > lim else ref_ff)
        (a0, a1, a2, a3), (b0, b1) = self._servo
        xm, vm = self._xm, self._vm
        self._xm = a0 * xm + a1 * vm + b0 * ref_ff
        self._vm = a2 * xm + a3 * vm + b1 * ref_ff
        e = xm - istroke
        v_unsat = ref_ff + self.kp * e + self.integ
        # Conditional integration: integrate only when not pushing further into a limit.
        if not ((v_unsat >= lim and e > 0.0) or (v_unsat <= -lim and e < 0.0)):
            self.integ += self.ki * e * self.period_s
        v = ref_ff + self.kp * e + self.integ
        v = -lim if v < -lim else (lim if v > lim else v)
        u = self._ff.step(v)
        self.u_ff = u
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
