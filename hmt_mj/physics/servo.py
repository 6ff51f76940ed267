"""The swash-plate servo's lag as a discrete-time system, for the plant and the TCU alike.

The servo piston follows the static (hysteresis) stroke ``y`` as a second-order lag,
``x'' = ω_n²·(y − x) − 2ζω_n·x'`` (PHYSICS.md §1.4, reduced); :func:`second_order_zoh`
discretises it exactly for an input held over one period. The plant
(:mod:`hmt_mj.plant.swash`) steps it; the stroke controller (:mod:`hmt_mj.controllers.stroke`)
uses it to predict the plate's response to its reference.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.linalg import expm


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
