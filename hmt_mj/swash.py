"""The swash plate of the pump: valve command → MPI hysteresis → servo lag → istroke.

The static, rate-independent part is the modified Prandtl–Ishlinskii model of
:mod:`hmt_mj.hysteresis` with the weights in :class:`~hmt_mj.params.SwashParams`; the servo
piston that follows it is a second-order lag (natural frequency ω_n, damping ζ), discretised
exactly (zero-order hold) at the plant period. Plain floats: it runs once per plant period.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import expm

from hmt_mj.hysteresis import MPIModel
from hmt_mj.params import SwashParams


def mpi_from_params(sw: SwashParams) -> MPIModel:
    """The plant's hysteresis model from the parameter set."""
    return MPIModel(r=sw.mpi_r, w_h=sw.mpi_w_h, d=sw.mpi_d, w_s=sw.mpi_w_s)


@functools.lru_cache(maxsize=64)
def second_order_zoh(wn_rad_s: float, zeta: float, dt_s: float) -> tuple[
        tuple[float, float, float, float], tuple[float, float]]:
    """ZOH discretisation of ``x'' = ω²(y − x) − 2ζω x'``: returns (A flat 2×2, B 2).

    The state is (x, x'); ``x_next = A·(x, x') + B·y`` for an input ``y`` held over ``dt_s``.
    Cached (plain-float tuples): every run builds a plate and a stroke controller, and
    ``expm`` took 10 ms per call with multi-threaded BLAS on a busy machine (0.14 ms
    single-threaded).
    """
    wn, z = wn_rad_s, zeta
    a = np.array([[0.0, 1.0, 0.0], [-wn * wn, -2.0 * z * wn, wn * wn], [0.0, 0.0, 0.0]])
    e = expm(a * dt_s).tolist()  # plain floats: numpy scalars would slow every sample 5x
    return (e[0][0], e[0][1], e[1][0], e[1][1]), (e[0][2], e[1][2])


def servo_discrete(sw: SwashParams, dt_s: float) -> tuple[
        tuple[float, float, float, float], tuple[float, float]]:
    """The plate's servo lag discretised at ``dt_s`` (see :func:`second_order_zoh`)."""
    return second_order_zoh(sw.servo_wn_rad_s, sw.servo_zeta, dt_s)


class SwashPlate:
    """Stateful swash-plate plant at a fixed period.

    Parameters
    ----------
    sw
        Swash-plate parameters.
    dt_s
        Update period, s.
    istroke0
        Initial stroke; the hysteresis memory is set so the plate rests there with command
        ``u`` such that Γ[u] = istroke0 along the initial loading curve.
    """

    __slots__ = ("_mpi", "_stream", "_a", "_b", "x", "v", "y", "u", "_u_in")

    def __init__(self, sw: SwashParams, dt_s: float, istroke0: float = 0.0) -> None:
        self._mpi = mpi_from_params(sw)
        self._a, self._b = servo_discrete(sw, dt_s)
        self.reset(istroke0)

    def rest_command(self, istroke: float) -> float:
        """The command that holds the plate at ``istroke`` after a monotone approach from 0."""
        inv = self._mpi.inverse()
        return float(inv.apply(np.array([0.0, istroke]))[-1])

    def reset(self, istroke0: float = 0.0) -> None:
        """Put the plate at rest at ``istroke0`` (memory from a monotone approach from 0)."""
        u0 = self.rest_command(istroke0) if istroke0 != 0.0 else 0.0
        z0 = self._mpi.memory_after(np.array([0.0, u0]))
        self._stream = self._mpi.stream(z0)
        self.u = u0
        self.y = float(self._mpi.apply(np.array([u0]), z0)[-1])
        self.x = self.y
        self.v = 0.0
        self._u_in = float("nan")  # the hysteresis' last input (none yet)

    @property
    def mpi(self) -> MPIModel:
        """The hysteresis model of this plate."""
        return self._mpi

    def step(self, u: float) -> float:
        """Advance one period with valve command ``u`` (clipped to [-1, 1]); returns istroke."""
        u = -1.0 if u < -1.0 else (1.0 if u > 1.0 else u)
        self.u = u
        if u != self._u_in:
            # the hysteresis is rate-independent: the same input again leaves its memory and
            # output as they are (the command changes once per TCU period, not every period)
            self._u_in = u
            self.y = self._stream.step(u)
        y = self.y
        (a0, a1, a2, a3), (b0, b1) = self._a, self._b
        x, v = self.x, self.v
        x_new = a0 * x + a1 * v + b0 * y
        self.x = x_new
        self.v = a2 * x + a3 * v + b1 * y
        return x_new
