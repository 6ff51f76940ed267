"""Swash-plate rate limit: servo flow saturation (PHYSICS.md §5 item 12).

Physics
-------
The servo piston that strokes the swash plate moves at the flow its control valve passes,
ẋ_pis = Q/A_pis, and that flow is bounded by the valve's full opening and the supply
(Q ≤ Q_max, PHYSICS.md §1.4: the orifice law saturates). In stroke units

    |d istroke/dt| ≤ r = Q_max / (A_pis · x_pis,max)

possibly different for stroking up (+) and down (−) (unequal areas or orifices, a spring that
helps one way). The nominal :class:`hmt_mj.plant.swash.SwashPlate` (hysteresis → linear second-order
servo) has no such bound. This effect wraps the plate (in ``attach``; the loop then steps the
wrapper) and, after each period of the linear servo, clips the stroke increment to
[−r_down·Δt, r_up·Δt] and the servo velocity to [−r_down, r_up], so the servo's own state stays
consistent (the piston cannot run ahead of the saturated flow).

Residual signature
------------------
A stroke error (``istroke``) proportional to |d istroke_cmd/dt| above the threshold r: ramps at
the limited rate in steps and fast reversals (right after the stroke hold t_stroke_d of a
sub-shift), asymmetric up/down, absent in the slow 0.025 Hz hysteresis test, present at 0.1 Hz
and in steps; the output speed (``w_out_rad_s``) follows the stroke late.

Parameters and sources
----------------------
``rate_up_1_s`` = ``rate_down_1_s`` = 2.0 1/s (full stroke in 0.5 s): assumed (PHYSICS.md §5
item 12; with A_pis 4 cm² and x_max 15 mm of §1.4 this is a servo flow of 12 cm³/s). The
nominal servo (6 Hz, ζ = 0.8) reaches about 6 1/s in a 0 → 0.5 step, so the limit is clearly
active in a step.

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): 0.26 µs of
Python at dt=1e-3 s, 0.38 µs at 5e-4 s (the wrapper's comparisons around the nominal plate's
step, less that step); ``mj_step`` −0.18 and +0.05 µs per step.
"""

from __future__ import annotations

from typing import Any, ClassVar

from hmt_mj.params import SwashRateLimitParams
from hmt_mj.plant.effects import Effect, register


class RateLimitedSwash:
    """A swash plate whose stroke rate is bounded; the same interface as ``SwashPlate``.

    Parameters
    ----------
    plate
        The plate to wrap (its servo state is clipped in place).
    dt_s
        Its update period, s.
    rate_up_1_s, rate_down_1_s
        Bounds of d istroke/dt upwards and downwards, 1/s (both > 0).
    """

    __slots__ = ("plate", "_up", "_down", "_r_up", "_r_down")

    def __init__(self, plate: Any, dt_s: float, rate_up_1_s: float,
                 rate_down_1_s: float) -> None:
        self.plate = plate
        self._r_up, self._r_down = rate_up_1_s, rate_down_1_s
        self._up, self._down = rate_up_1_s * dt_s, rate_down_1_s * dt_s

    @property
    def x(self) -> float:
        """Stroke, dimensionless."""
        return self.plate.x

    @property
    def v(self) -> float:
        """Stroke rate, 1/s."""
        return self.plate.v

    @property
    def u(self) -> float:
        """Last valve command."""
        return self.plate.u

    @property
    def y(self) -> float:
        """Static (hysteresis) stroke the servo follows."""
        return self.plate.y

    def __getattr__(self, name: str) -> Any:
        # mpi, reset: those of the wrapped plate
        return getattr(self.plate, name)

    def step(self, u: float) -> float:
        """Advance one period with valve command ``u``; returns the rate-limited istroke."""
        pl = self.plate
        x0 = pl.x
        x = pl.step(u)
        dx = x - x0
        if dx > self._up:
            pl.x = x0 + self._up
            if pl.v > self._r_up:
                pl.v = self._r_up
        elif dx < -self._down:
            pl.x = x0 - self._down
            if pl.v < -self._r_down:
                pl.v = -self._r_down
        return pl.x


@register
class SwashRateLimit(Effect):
    """Bound the swash plate's stroke rate (servo flow saturation)."""

    name: ClassVar[str] = "swash_rate_limit"
    Params: ClassVar[type] = SwashRateLimitParams
    outputs: ClassVar[tuple[str, ...]] = ("istroke", "w_out_rad_s", "w_motor_rad_s")

    def attach(self, plant: Any) -> None:
        """Replace ``plant.swash`` by the rate-limited plate."""
        plant.swash = RateLimitedSwash(plant.swash, plant.params.sim.plant_dt_s,
                                       self.p.rate_up_1_s, self.p.rate_down_1_s)
