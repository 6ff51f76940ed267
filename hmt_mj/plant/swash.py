"""The swash plate of the pump: valve command → MPI hysteresis → servo lag → istroke.

The static, rate-independent part is the modified Prandtl–Ishlinskii model of
:mod:`hmt_mj.physics.hysteresis` with the weights in :class:`~hmt_mj.params.SwashParams`; the servo
piston that follows it is a second-order lag (natural frequency ω_n, damping ζ), discretised
exactly (zero-order hold) at the plant period. Plain floats: it runs once per plant period.
"""

from __future__ import annotations

import functools

import numpy as np

from hmt_mj.errors import InputError
from hmt_mj.params import SwashParams
from hmt_mj.physics.hysteresis import MPIModel, mpi_from_params
from hmt_mj.physics.servo import second_order_zoh


def servo_discrete(sw: SwashParams, dt_s: float) -> tuple[
        tuple[float, float, float, float], tuple[float, float]]:
    """The plate's servo lag discretised at ``dt_s`` (see :func:`second_order_zoh`)."""
    return second_order_zoh(sw.servo_wn_rad_s, sw.servo_zeta, dt_s)


@functools.lru_cache(maxsize=256)
def _rest(sw: SwashParams, istroke0: float, u0: float | None) -> tuple[float, np.ndarray, float]:
    """The plate's rest state (command, play memory, output), found once per plate and start.

    Finding it costs a bisection over turning points (6 ms, as much as 3 % of a bench replay,
    which every calibration repeats with the same plate). The memory is read-only: copy it.
    """
    mpi = mpi_from_params(sw)
    if u0 is None:
        u, z0 = mpi.rest_state(istroke0)
    else:
        u = min(max(float(u0), -1.0), 1.0)
        z0 = mpi.state_at(istroke0, u)
    z = np.array(z0, dtype=float)
    z.flags.writeable = False
    return float(u), z, float(mpi.apply(np.array([u]), z0)[-1])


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
    u0
        The command known to hold the plate at ``istroke0`` (a measured run's first valve
        command), or ``None`` (:meth:`reset`).
    """

    __slots__ = ("_mpi", "_sw", "_stream", "_a", "_b", "x", "v", "y", "u", "_u_in")

    def __init__(self, sw: SwashParams, dt_s: float, istroke0: float = 0.0,
                 u0: float | None = None) -> None:
        self._mpi = mpi_from_params(sw)
        self._sw = sw
        self._a, self._b = servo_discrete(sw, dt_s)
        self.reset(istroke0, u0)

    def reset(self, istroke0: float = 0.0, u0: float | None = None) -> None:
        """Put the plate at rest at ``istroke0``.

        Without ``u0``: after a monotone approach from 0 (:meth:`MPIModel.rest_state`). With
        ``u0``, the command known to hold it there (a measured run's first valve command): the
        memory in which ``u0`` gives ``istroke0`` (:meth:`MPIModel.state_at`).
        """
        u0, z0, self.y = _rest(self._sw, float(istroke0), None if u0 is None else float(u0))
        self._stream = self._mpi.stream(z0.copy())
        self.u = u0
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


class PrescribedStroke:
    """A swash plate that follows a given stroke trajectory instead of its valve command.

    For replaying the hydromechanical part on a plate whose stroke was measured
    (:func:`hmt_mj.diagnosis.replay.replay` with ``sim.replay_stroke_cutoff_hz`` > 0): the
    hysteresis and the servo are bypassed, and the HSU strokes as recorded. The same interface
    as :class:`SwashPlate` (``x``, ``v``, ``y``, ``u``, ``step``), so that an effect can wrap it.

    Parameters
    ----------
    istroke
        The stroke at every plant period, from the first (index 0, the initial state) on;
        clipped to [-1, 1]. :meth:`step` number ``i`` returns sample ``i + 1`` (held at the
        last one).
    dt_s
        The plant period, s (for the stroke rate ``v``).
    """

    __slots__ = ("_s", "_i", "_dt", "x", "v", "y", "u")

    def __init__(self, istroke: np.ndarray, dt_s: float) -> None:
        s = np.clip(np.asarray(istroke, dtype=float), -1.0, 1.0)
        if s.ndim != 1 or s.size < 1 or not np.all(np.isfinite(s)):
            raise InputError("PrescribedStroke: istroke: must be a non-empty 1-D array of "
                             f"finite strokes, got shape {s.shape}")
        if not dt_s > 0.0:
            raise InputError(f"PrescribedStroke: dt_s: must be > 0 s, got {dt_s}")
        self._s = s.tolist()
        self._dt = float(dt_s)
        self._i = 0
        self.x = self.y = self._s[0]
        self.v = 0.0
        self.u = 0.0  # the last valve command handed to step (it drives nothing)

    def step(self, u: float) -> float:
        """Advance one period (``u`` is recorded, not used); returns the next stroke."""
        self.u = u
        i = self._i + 1 if self._i + 1 < len(self._s) else self._i
        x_new = self._s[i]
        self.v = (x_new - self.x) / self._dt
        self._i = i
        self.x = self.y = x_new
        return x_new
