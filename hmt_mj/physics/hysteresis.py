"""Swash-plate hysteresis: the modified Prandtl–Ishlinskii (MPI) model and its exact inverse.

The model maps the normalised valve command ``u`` (1, −1..1) to the normalised stroke
``istroke`` (1, −1..1). It is the standard Kuhnen form (PHYSICS.md §1.5, §2):

* play (backlash) operator with threshold ``r`` and initial state ``z0`` (§2.1)::

      y[0] = max(u[0] − r, min(u[0] + r, z0))
      y[k] = max(u[k] − r, min(u[k] + r, y[k−1]))

* one-sided dead zone (§2.2), memoryless::

      S_d(z) = max(z − d, 0)  (d > 0),   z  (d = 0),   min(z − d, 0)  (d < 0)

* superposition (§2.3): ``H[u] = Σ w_h,i · play_{r_i}[u; z0_i]``, ``S[z] = Σ w_s,j · S_{d_j}(z)``
  and ``Γ[u] = S[H[u]]``;

* closed-form inverse (§2.6): ``Γ⁻¹[y] = H'[S'[y]]`` with primed thresholds, weights and memory
  computed from the forward ones.

Every operator is rate-independent: only the order of the input values matters.

Two evaluation forms give the same numbers (to rounding, far below 1e-12):

* the vectorised form, :meth:`MPIModel.apply` and :meth:`MPIInverse.apply`, for whole arrays;
* the streaming form, :meth:`MPIModel.stream` and :meth:`MPIInverse.stream`, a small stateful
  :class:`MPIStream` whose :meth:`MPIStream.step` takes and returns plain floats, for use
  inside a 1 kHz simulation loop (plant and feedforward controller).
"""

from __future__ import annotations

import bisect
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hmt_mj.errors import InputError
from hmt_mj.params import SwashParams

__all__ = [
    "MPIInverse",
    "MPIModel",
    "MPIStream",
    "admissible_memory_error",
    "dead_zone",
    "dead_zone_bank",
    "mpi_from_params",
    "load",
    "nccp",
    "play",
    "play_bank",
    "rms",
    "superposition",
]

FloatArray = NDArray[np.float64]

#: File format tag written by :meth:`MPIModel.save`.
MODEL_FORMAT = "hmt-mpi/1"

# Relative slack when checking |z0_i − z0_j| ≤ |r_i − r_j|: memory taken from a previous run
# of the operator satisfies the bound only up to rounding of u ± r.
_MEMORY_TOL = 1e-12


# --------------------------------------------------------------------------------------------
# Play (backlash) operator, §2.1
# --------------------------------------------------------------------------------------------


def _as_signal(u: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(u, dtype=np.float64)
    if arr.ndim != 1:
        raise InputError(f"{name}: expected a 1-D array, got shape {arr.shape}")
    if arr.size == 0:
        raise InputError(f"{name}: empty signal")
    if not np.all(np.isfinite(arr)):
        k = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise InputError(f"{name}: non-finite value {arr[k]} at sample {k}")
    return arr


def reversal_anchors(u: FloatArray) -> NDArray[np.intp]:
    """Return sample 0, every turning point of ``u`` and the last sample, in order.

    Between two consecutive anchors ``u`` is monotone (not strictly: equal samples continue
    the current run).
    """
    n = u.size
    if n <= 2:
        return np.arange(n)
    sgn = np.sign(np.diff(u))
    nz = np.flatnonzero(sgn)
    if nz.size == 0:
        return np.array([0, n - 1])
    # forward-fill the zero steps with the previous direction (leading zeros take the first)
    idx = np.zeros(sgn.size, dtype=np.intp)
    idx[nz] = nz
    np.maximum.accumulate(idx, out=idx)
    idx[: nz[0]] = nz[0]
    filled = sgn[idx]
    # sample k+1 ends a run when the direction of step k+1 differs from that of step k
    turns = np.flatnonzero(filled[1:] != filled[:-1]) + 1
    return np.concatenate(([0], turns, [n - 1]))


def _clamp_scan(lo: FloatArray, hi: FloatArray, z0: FloatArray) -> FloatArray:
    """Run y[:, k] = max(lo[:, k], min(hi[:, k], y[:, k−1])), y[:, −1] = z0, along axis 1.

    Clamps compose into clamps: clamp₂∘clamp₁ = clamp(L, H) with L = clamp₂(lo₁) and
    H = clamp₂(hi₁). A Hillis–Steele prefix scan then needs log₂(N) vectorised passes. Only
    ``min``/``max`` are applied, so the result is bitwise identical to the sample-by-sample
    recursion. ``lo`` and ``hi`` (shape (n, N), one row per play) are overwritten.
    """
    n = lo.shape[1]
    tmp_lo = np.empty_like(lo)
    tmp_hi = np.empty_like(hi)
    s = 1
    while s < n:
        a = tmp_lo[:, : n - s]
        b = tmp_hi[:, : n - s]
        np.minimum(hi[:, s:], lo[:, :-s], out=a)
        np.maximum(lo[:, s:], a, out=a)
        np.minimum(hi[:, s:], hi[:, :-s], out=b)
        np.maximum(lo[:, s:], b, out=b)
        lo[:, s:] = a
        hi[:, s:] = b
        s *= 2
    return np.maximum(lo, np.minimum(hi, z0[:, None]))


# Below this many anchors a plain Python loop beats the log-scan's array passes.
_LOOP_MAX_ANCHORS = 64


def play_bank(u: ArrayLike, r: ArrayLike, z0: ArrayLike | None = None) -> FloatArray:
    """Apply a bank of play operators with thresholds ``r`` to one input signal.

    Parameters
    ----------
    u : array_like, shape (N,)
        Input signal (any unit; the thresholds share it).
    r : array_like, shape (n,)
        Thresholds, each ≥ 0.
    z0 : array_like, shape (n,) or scalar, optional
        Initial state of each play (PHYSICS.md §2.1). Default 0. Admissibility is *not*
        checked here; :class:`MPIModel` does that.

    Returns
    -------
    ndarray, shape (N, n)
        Output of each play at each sample.

    Notes
    -----
    The loop over time is reduced to the turning points of ``u``: between two turning points
    the input is monotone and the output is ``max(u − r, min(u + r, y_turn))`` with ``y_turn``
    the output at the previous turning point (rate independence). The sequential part runs
    on the turning points only, as a clamp-composition prefix scan. The result is bitwise
    equal to the sample-by-sample recursion of §2.1.
    """
    uu = _as_signal(u, "u")
    rr = np.atleast_1d(np.asarray(r, dtype=np.float64))
    if rr.ndim != 1 or np.any(rr < 0) or not np.all(np.isfinite(rr)):
        raise InputError(f"r: thresholds must be a finite 1-D array ≥ 0, got {rr!r}")
    zz = np.broadcast_to(np.asarray(0.0 if z0 is None else z0, dtype=np.float64), rr.shape)

    anchors = reversal_anchors(uu)
    ua = uu[anchors]
    if anchors.size <= _LOOP_MAX_ANCHORS:
        lo = ua[:, None] - rr[None, :]
        hi = ua[:, None] + rr[None, :]
        ya = np.empty_like(lo)
        y = zz.copy()
        for k in range(anchors.size):
            y = np.maximum(lo[k], np.minimum(hi[k], y))
            ya[k] = y
    else:
        ya = _clamp_scan(ua[None, :] - rr[:, None], ua[None, :] + rr[:, None], zz).T

    # fill every sample k > 0 from the output at the last anchor before k (the anchors
    # themselves included: a run's end obeys the same formula)
    prev = np.empty((uu.size, rr.size))
    prev[0] = zz
    if anchors.size > 1:
        prev[1:] = np.repeat(ya[:-1], np.diff(anchors), axis=0)
    out = np.minimum(uu[:, None] + rr[None, :], prev, out=prev)
    np.maximum(uu[:, None] - rr[None, :], out, out=out)
    return out


def play(u: ArrayLike, r: float, z0: float = 0.0) -> FloatArray:
    """Apply one play operator (PHYSICS.md §2.1).

    Parameters
    ----------
    u : array_like, shape (N,)
        Input signal.
    r : float
        Threshold ≥ 0 (same unit as ``u``). ``r = 0`` is the identity.
    z0 : float, optional
        Initial state. Default 0.

    Returns
    -------
    ndarray, shape (N,)
        Play output; ``|y − u| ≤ r`` at every sample.
    """
    return play_bank(u, [r], [z0])[:, 0]


# --------------------------------------------------------------------------------------------
# Dead-zone and superposition operators, §2.2
# --------------------------------------------------------------------------------------------


def dead_zone(z: ArrayLike, d: float) -> FloatArray:
    """One-sided dead-zone operator S_d (PHYSICS.md §2.2), memoryless.

    Parameters
    ----------
    z : array_like
        Input (any shape).
    d : float
        Threshold: ``max(z − d, 0)`` for d > 0, ``z`` for d = 0, ``min(z − d, 0)`` for d < 0.

    Returns
    -------
    ndarray
        Same shape as ``z``.
    """
    zz = np.asarray(z, dtype=np.float64)
    if d > 0:
        return np.maximum(zz - d, 0.0)
    if d < 0:
        return np.minimum(zz - d, 0.0)
    return zz.copy()


def dead_zone_bank(z: ArrayLike, d: ArrayLike) -> FloatArray:
    """Apply several one-sided dead zones to one signal.

    Parameters
    ----------
    z : array_like, shape (N,)
        Input.
    d : array_like, shape (m,)
        Thresholds.

    Returns
    -------
    ndarray, shape (N, m)
    """
    zz = np.asarray(z, dtype=np.float64).reshape(-1, 1)
    dd = np.asarray(d, dtype=np.float64).reshape(1, -1)
    diff = zz - dd
    return np.where(dd > 0, np.maximum(diff, 0.0), np.where(dd < 0, np.minimum(diff, 0.0), zz))


def superposition(z: ArrayLike, d: ArrayLike, w: ArrayLike) -> FloatArray:
    """Superposition operator ``S[z] = Σ w_j · S_{d_j}(z)`` (PHYSICS.md §2.2).

    Parameters
    ----------
    z : array_like, shape (N,)
        Input.
    d, w : array_like, shape (m,)
        Dead-zone thresholds and weights.

    Returns
    -------
    ndarray, shape (N,)
    """
    return dead_zone_bank(z, d) @ np.asarray(w, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Metrics, §2.7
# --------------------------------------------------------------------------------------------


def nccp(x: ArrayLike, y: ArrayLike) -> float:
    """Normalised cross-correlation power of two equally long signals (PHYSICS.md §2.7).

    ``NCCP = max_τ R_xy(τ) / max(R_xx(0), R_yy(0))`` with ``R_xy(τ) = (1/N)·Σ_k x_k·y_{k+τ}``
    over all lags τ (both signs), computed by FFT correlation (zero padding, no wrap-around).
    This is the gain-sensitive definition: a pure gain error ``a`` gives ``min(a, 1/a)``, and
    only identical signals give 1. (The Pearson-type variant that divides by
    ``sqrt(R_xx(0)·R_yy(0))`` is blind to gain errors and is not used.)

    Parameters
    ----------
    x, y : array_like, shape (N,)
        Signals (same unit), not both zero.

    Returns
    -------
    float
        NCCP, ≤ 1.
    """
    xx = _as_signal(x, "x")
    yy = _as_signal(y, "y")
    if xx.size != yy.size:
        raise InputError(f"nccp: x and y differ in length ({xx.size} vs {yy.size})")
    rxx = float(np.dot(xx, xx))
    ryy = float(np.dot(yy, yy))
    den = max(rxx, ryy)
    if den == 0.0:
        raise InputError("nccp: both signals are identically zero")
    n = xx.size
    nfft = 1 << (2 * n - 1).bit_length()
    fx = np.fft.rfft(xx, nfft)
    fy = np.fft.rfft(yy, nfft)
    rxy = np.fft.irfft(np.conj(fx) * fy, nfft)  # rxy[τ] = Σ_k x_k y_{k+τ}, τ mod nfft
    rxy[0] = np.dot(xx, yy)  # the zero lag exactly: FFT rounding could exceed 1 for x = y
    return min(float(np.max(rxy)) / den, 1.0)


def rms(e: ArrayLike) -> float:
    """Root mean square of a signal (same unit as the signal)."""
    ee = _as_signal(e, "e")
    return float(np.sqrt(np.mean(ee * ee)))


# --------------------------------------------------------------------------------------------
# Piecewise-linear form of a superposition operator (shared by both evaluation forms)
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class _PiecewiseLinear:
    """``f(z) = v[k] + s[k]·(z − b[k])`` with ``k = bisect_right(d, z)``.

    ``b``, ``v`` and ``s`` have one entry more than the breakpoints ``d``: entry 0 is the
    segment left of ``d[0]``.
    """

    d: tuple[float, ...]
    b: tuple[float, ...]
    v: tuple[float, ...]
    s: tuple[float, ...]

    @classmethod
    def from_dead_zones(cls, d: Sequence[float], w: Sequence[float]) -> _PiecewiseLinear:
        dd = np.asarray(d, dtype=np.float64)
        ww = np.asarray(w, dtype=np.float64)
        vals = superposition(dd, dd, ww)
        i0 = int(np.flatnonzero(dd == 0.0)[0])
        m = dd.size
        slopes = np.empty(m + 1)  # slopes[k+1] on [d_k, d_{k+1}); slopes[0] left of d_0
        for k in range(-1, m):
            if k >= i0:
                slopes[k + 1] = ww[i0 : k + 1].sum()
            else:  # segment [d_k, d_{k+1}] left of 0: active negative dead zones j ≥ k+1
                slopes[k + 1] = ww[k + 1 : i0 + 1].sum()
        b = np.concatenate(([dd[0]], dd))
        v = np.concatenate(([vals[0]], vals))
        return cls(
            d=tuple(dd.tolist()),
            b=tuple(b.tolist()),
            v=tuple(v.tolist()),
            s=tuple(slopes.tolist()),
        )

    def __call__(self, z: FloatArray) -> FloatArray:
        k = np.searchsorted(np.asarray(self.d), z, side="right")
        b = np.asarray(self.b)[k]
        v = np.asarray(self.v)[k]
        s = np.asarray(self.s)[k]
        return v + s * (z - b)


# --------------------------------------------------------------------------------------------
# Parameter validation helpers
# --------------------------------------------------------------------------------------------


def _floats(name: str, x: Any) -> tuple[float, ...]:
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: expected a list of numbers, got {x!r}") from exc
    if arr.ndim != 1 or arr.size == 0:
        raise InputError(f"{name}: expected a non-empty 1-D list of numbers, got {x!r}")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}: non-finite entry in {arr.tolist()}")
    return tuple(float(v) for v in arr)


def _check_thresholds(
    r: tuple[float, ...], w_h: tuple[float, ...], d: tuple[float, ...], w_s: tuple[float, ...]
) -> None:
    if len(w_h) != len(r):
        raise InputError(f"w_h: {len(w_h)} weights for {len(r)} thresholds r")
    if len(w_s) != len(d):
        raise InputError(f"w_s: {len(w_s)} weights for {len(d)} thresholds d")
    if r[0] != 0.0:
        raise InputError(f"r[0]: the first play threshold must be 0, got {r[0]}")
    if any(b <= a for a, b in zip(r, r[1:], strict=False)):
        raise InputError(f"r: thresholds must be strictly increasing, got {list(r)}")
    if any(b <= a for a, b in zip(d, d[1:], strict=False)):
        raise InputError(f"d: thresholds must be strictly increasing, got {list(d)}")
    if 0.0 not in d:
        raise InputError(f"d: the dead-zone thresholds must contain 0 (d_0 = 0), got {list(d)}")


def admissible_memory_error(r: ArrayLike, z0: ArrayLike) -> str | None:
    """Check that play states are admissible: ``|z0_i − z0_j| ≤ |r_i − r_j|`` (PHYSICS §2.1).

    Parameters
    ----------
    r : array_like, shape (n,)
        Play thresholds.
    z0 : array_like, shape (n,)
        Play states.

    Returns
    -------
    str or None
        ``None`` if admissible, else a message naming the worst pair.
    """
    rr = np.asarray(r, dtype=np.float64)
    zz = np.asarray(z0, dtype=np.float64)
    dz = np.abs(zz[:, None] - zz[None, :])
    dr = np.abs(rr[:, None] - rr[None, :])
    scale = max(1.0, float(np.max(np.abs(zz))), float(np.max(rr)))
    excess = dz - dr
    if np.all(excess <= _MEMORY_TOL * scale):
        return None
    i, j = np.unravel_index(int(np.argmax(excess)), excess.shape)
    return (
        f"inadmissible initial memory: |z0[{i}] − z0[{j}]| = {dz[i, j]:.6g} exceeds "
        f"|r[{i}] − r[{j}]| = {dr[i, j]:.6g}; use the states the plays hold after an earlier "
        f"input (MPIModel.memory_after) or the same value for all plays"
    )


# --------------------------------------------------------------------------------------------
# Streaming form
# --------------------------------------------------------------------------------------------


class MPIStream:
    """Sample-by-sample evaluation of ``post(Σ w_i·play_{r_i}[pre(x)])`` on plain floats.

    The forward model uses ``pre`` = identity and ``post`` = S; the inverse uses ``pre`` = S'
    and ``post`` = identity. Built by :meth:`MPIModel.stream` or :meth:`MPIInverse.stream`.
    """

    __slots__ = ("_r", "_w", "_z", "_z_init", "_pre", "_post", "_pre_t", "_post_t", "_rw")

    def __init__(
        self,
        r: Sequence[float],
        w: Sequence[float],
        z0: Sequence[float],
        pre: _PiecewiseLinear | None,
        post: _PiecewiseLinear | None,
    ) -> None:
        self._r = [float(v) for v in r]
        self._w = [float(v) for v in w]
        self._rw = tuple(zip(range(len(self._r)), self._r, self._w, strict=True))
        self._z_init = [float(v) for v in z0]
        self._z = list(self._z_init)
        self._pre = pre
        self._post = post
        # the piecewise-linear maps as plain tuples (no attribute lookups per sample)
        self._pre_t = None if pre is None else (pre.d, pre.v, pre.s, pre.b)
        self._post_t = None if post is None else (post.d, post.v, post.s, post.b)

    @property
    def memory(self) -> tuple[float, ...]:
        """Current play states (after the last :meth:`step`)."""
        return tuple(self._z)

    def reset(self) -> None:
        """Restore the initial memory given at construction."""
        self._z = list(self._z_init)

    def step(self, x: float) -> float:
        """Advance one sample.

        Parameters
        ----------
        x : float
            Input sample (valve command for the forward model, stroke for the inverse).

        Returns
        -------
        float
            Output sample.
        """
        pre = self._pre_t
        if pre is not None:
            d, v, s, b = pre
            k = bisect.bisect_right(d, x)
            x = v[k] + s[k] * (x - b[k])
        z = self._z
        acc = 0.0
        for i, r, w in self._rw:
            y = z[i]
            hi = x + r
            if y > hi:
                y = hi
            else:
                lo = x - r
                if y < lo:
                    y = lo
            z[i] = y
            acc += w * y
        post = self._post_t
        if post is not None:
            d, v, s, b = post
            k = bisect.bisect_right(d, acc)
            return v[k] + s[k] * (acc - b[k])
        return acc


# --------------------------------------------------------------------------------------------
# Models
# --------------------------------------------------------------------------------------------


def _memory(r: tuple[float, ...], z0: ArrayLike | None, name: str = "z0") -> FloatArray:
    n = len(r)
    if z0 is None:
        return np.zeros(n)
    zz = np.asarray(z0, dtype=np.float64)
    if zz.ndim == 0:
        zz = np.full(n, float(zz))
    if zz.shape != (n,):
        raise InputError(f"{name}: expected {n} play states, got shape {zz.shape}")
    if not np.all(np.isfinite(zz)):
        raise InputError(f"{name}: non-finite play state in {zz.tolist()}")
    msg = admissible_memory_error(r, zz)
    if msg is not None:
        raise InputError(f"{name}: {msg}")
    return zz


def _invert_play_weights(
    r: tuple[float, ...], w_h: tuple[float, ...], name: str = "w_h"
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    w = np.asarray(w_h)
    rr = np.asarray(r)
    ps = np.cumsum(w)
    for i, p in enumerate(ps):
        if not p > 0:
            raise InputError(
                f"{name}[{i}]: not invertible, partial sum {name}[0]+…+{name}[{i}] = {p:.6g} "
                f"must be > 0 (PHYSICS.md §2.5/§2.6)"
            )
    w_inv = np.empty_like(w)
    w_inv[0] = 1.0 / w[0]
    w_inv[1:] = -w[1:] / (ps[1:] * ps[:-1])
    r_inv = np.array([np.sum(w[: i + 1] * (rr[i] - rr[: i + 1])) for i in range(rr.size)])
    return tuple(r_inv.tolist()), tuple(w_inv.tolist())


def _invert_dead_zones(
    d: tuple[float, ...], w_s: tuple[float, ...], name: str = "w_s"
) -> tuple[tuple[float, ...], tuple[float, ...]]:
    dd = np.asarray(d)
    w = np.asarray(w_s)
    i0 = d.index(0.0)
    d_inv = np.zeros_like(dd)
    w_inv = np.zeros_like(w)
    # positive side, then negative side (mirror of the same formula)
    for side in (+1, -1):
        prev = None
        i = i0
        while 0 <= i < dd.size:
            lo, hi = (i0, i) if side > 0 else (i, i0)
            ps = float(np.sum(w[lo : hi + 1]))
            if not ps > 0:
                raise InputError(
                    f"{name}[{i}]: not invertible, the slope of S beyond d[{i}] = {dd[i]:.6g} "
                    f"(away from 0) is {ps:.6g}, must be > 0 (PHYSICS.md §2.2/§2.6)"
                )
            d_inv[i] = float(np.sum(w[lo : hi + 1] * (dd[i] - dd[lo : hi + 1])))
            w_inv[i] = 1.0 / ps if prev is None else -w[i] / (ps * prev)
            prev = ps
            i += side
    return tuple(d_inv.tolist()), tuple(w_inv.tolist())


@dataclass(frozen=True, kw_only=True)
class MPIModel:
    """Modified Prandtl–Ishlinskii hysteresis ``Γ[u] = S[H[u]]`` (PHYSICS.md §1.5, §2.3).

    Parameters
    ----------
    r : sequence of float, shape (n,)
        Play thresholds, r[0] = 0 < r[1] < … (unit of ``u``, 1).
    w_h : sequence of float, shape (n,)
        Play weights (1).
    d : sequence of float, shape (m,)
        Dead-zone thresholds, strictly increasing and containing 0 (unit of H, 1).
    w_s : sequence of float, shape (m,)
        Dead-zone weights (1); the entry at d = 0 is w_s0.

    Notes
    -----
    The fields are stored as tuples of floats (the instance is immutable and hashable).
    Invertibility is checked by :meth:`check_invertible` and :meth:`inverse`, not on
    construction: a forward model need not be invertible.
    """

    r: tuple[float, ...]
    w_h: tuple[float, ...]
    d: tuple[float, ...]
    w_s: tuple[float, ...]

    def __post_init__(self) -> None:
        for name in ("r", "w_h", "d", "w_s"):
            object.__setattr__(self, name, _floats(name, getattr(self, name)))
        _check_thresholds(self.r, self.w_h, self.d, self.w_s)
        object.__setattr__(self, "_pwl", _PiecewiseLinear.from_dead_zones(self.d, self.w_s))

    # ---- building blocks -------------------------------------------------------------------

    def check_memory(self, z0: ArrayLike | None) -> FloatArray:
        """Return the play states as an array; raise :class:`InputError` if inadmissible.

        Parameters
        ----------
        z0 : array_like, shape (n,), scalar or None
            Play states; a scalar gives all plays the same state (admissible); None is 0.
        """
        return _memory(self.r, z0)

    def plays(self, u: ArrayLike, z0: ArrayLike | None = None) -> FloatArray:
        """Output of each play, shape (N, n)."""
        return play_bank(u, self.r, self.check_memory(z0))

    def memory_after(self, u: ArrayLike, z0: ArrayLike | None = None) -> FloatArray:
        """Play states after the input ``u`` (an admissible memory), shape (n,)."""
        return self.plays(u, z0)[-1].copy()

    def H(self, u: ArrayLike, z0: ArrayLike | None = None) -> FloatArray:  # noqa: N802
        """Weighted play superposition ``H[u] = Σ w_h,i·play_{r_i}[u; z0_i]``, shape (N,)."""
        return self.plays(u, z0) @ np.asarray(self.w_h)

    def S(self, z: ArrayLike) -> FloatArray:  # noqa: N802
        """Superposition of dead zones ``S[z] = Σ w_s,j·S_{d_j}(z)`` (memoryless)."""
        zz = np.asarray(z, dtype=np.float64)
        return self._pwl(zz)  # type: ignore[attr-defined]

    def loading_curve(self, x: ArrayLike) -> FloatArray:
        """Evaluate the initial loading curve ``φ(x) = Σ w_h,i·max(x − r_i, 0)`` (§2.3)."""
        xx = np.asarray(x, dtype=np.float64)
        return np.maximum(xx[..., None] - np.asarray(self.r), 0.0) @ np.asarray(self.w_h)

    # ---- evaluation --------------------------------------------------------------------------

    def apply(self, u: ArrayLike, z0: ArrayLike | None = None) -> FloatArray:
        """Evaluate ``Γ[u]`` for a whole input array.

        Parameters
        ----------
        u : array_like, shape (N,)
            Valve command (1).
        z0 : array_like, shape (n,), scalar or None
            Initial play memory; must be admissible. Default 0 (rest state).

        Returns
        -------
        ndarray, shape (N,)
            Stroke (1).
        """
        return self.S(self.H(u, z0))

    __call__ = apply

    def stream(self, z0: ArrayLike | None = None) -> MPIStream:
        """Return a sample-by-sample evaluator of Γ starting from memory ``z0``."""
        zz = self.check_memory(z0)
        return MPIStream(self.r, self.w_h, zz.tolist(), None, self._pwl)  # type: ignore[attr-defined]

    # ---- inverse ----------------------------------------------------------------------------

    def check_invertible(self) -> None:
        """Raise :class:`InputError` naming the weight that makes Γ non-invertible.

        Γ is invertible iff every partial sum ``w_h[0]+…+w_h[i]`` is > 0 and every segment
        slope of S is > 0 (PHYSICS.md §2.5, §2.6).
        """
        _invert_play_weights(self.r, self.w_h)
        _invert_dead_zones(self.d, self.w_s)

    def rest_state(self, istroke: float) -> tuple[float, FloatArray]:
        """The command and play memory that hold the plate at ``istroke`` at rest.

        The rest state is the one reached by a monotone approach from zero (the initial loading
        curve): the command ``u0 = Γ⁻¹[0 → istroke]`` and the plays' memory after ``0 → u0``.
        Both the plant (:class:`hmt_mj.plant.swash.SwashPlate`) and the TCU's inverse
        (:class:`hmt_mj.controllers.stroke.StrokeControl`) start from it.
        """
        u0 = float(self.inverse().apply(np.array([0.0, istroke]))[-1]) if istroke != 0.0 else 0.0
        return u0, self.memory_after(np.array([0.0, u0]))

    def state_at(self, istroke: float, u: float) -> FloatArray:
        """A play memory in which command ``u`` holds the output at ``istroke``.

        For a measured run whose history is unknown but whose first command and stroke are:
        the memory after the path ``0 → u_a → u`` whose output is ``istroke``, ``u_a`` found by
        bisection over [−1, 1] (a turning point beyond ``u`` makes the output more extreme, one
        on the other side less, so the output after the path rises with ``u_a``). If no
        turning point reaches ``istroke`` (a stroke outside the loop at ``u``), the closest end
        is kept. A monotone approach (:meth:`rest_state`) would start such a run off by up to
        the loop width.
        """
        u = min(max(float(u), -1.0), 1.0)

        def after(u_a: float) -> tuple[FloatArray, float]:
            path = np.array([0.0, u_a, u])
            z = self.memory_after(path)
            return z, float(self.apply(np.array([u]), z)[-1])

        lo, hi = -1.0, 1.0
        z, y = after(lo)
        if y >= istroke:
            return z
        z_hi, y_hi = after(hi)
        if y_hi <= istroke:
            return z_hi
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            z_mid, y_mid = after(mid)
            if y_mid < istroke:
                lo = mid
            else:
                hi, z_hi = mid, z_mid
        return z_hi

    def inverse(self) -> MPIInverse:
        """Closed-form inverse Γ⁻¹ (PHYSICS.md §2.6)."""
        r_i, w_hi = _invert_play_weights(self.r, self.w_h)
        d_i, w_si = _invert_dead_zones(self.d, self.w_s)
        return MPIInverse(r=r_i, w_h=w_hi, d=d_i, w_s=w_si, forward=self)

    def inverse_memory(self, z0: ArrayLike | None = None) -> FloatArray:
        """Memory of the inverse plays that matches forward memory ``z0`` (§2.6).

        ``z0'_i = (Σ_{j≤i} w_h,j)·z0_i + Σ_{j>i} w_h,j·z0_j``.
        """
        zz = self.check_memory(z0)
        w = np.asarray(self.w_h)
        ps = np.cumsum(w)
        tail = np.concatenate((np.cumsum((w * zz)[::-1])[::-1][1:], [0.0]))
        return ps * zz + tail

    # ---- persistence ------------------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description of the model."""
        return {
            "format": MODEL_FORMAT,
            "r": list(self.r),
            "w_h": list(self.w_h),
            "d": list(self.d),
            "w_s": list(self.w_s),
        }

    def save(self, path: str | Path) -> None:
        """Write the model to a JSON file (format ``hmt-mpi/1``)."""
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n", encoding="utf-8")

    @classmethod
    def load(cls, path: str | Path) -> MPIModel:
        """Read a model written by :meth:`save`; bad input raises :class:`InputError`."""
        return load(path)


@dataclass(frozen=True, kw_only=True)
class MPIInverse:
    """Closed-form inverse ``Γ⁻¹[y] = H'[S'[y]]`` of an :class:`MPIModel` (PHYSICS.md §2.6).

    Note the order: S' (memoryless) is applied first, then the play part H'.

    Parameters
    ----------
    r, w_h : sequence of float
        Thresholds r' and weights w_h' of the inverse plays.
    d, w_s : sequence of float
        Thresholds d' and weights w_s' of the inverse dead zones.
    forward : MPIModel
        The model this is the inverse of (used to translate forward memory).
    """

    r: tuple[float, ...]
    w_h: tuple[float, ...]
    d: tuple[float, ...]
    w_s: tuple[float, ...]
    forward: MPIModel

    def __post_init__(self) -> None:
        for name in ("r", "w_h", "d", "w_s"):
            object.__setattr__(self, name, _floats(name, getattr(self, name)))
        _check_thresholds(self.r, self.w_h, self.d, self.w_s)
        object.__setattr__(self, "_pwl", _PiecewiseLinear.from_dead_zones(self.d, self.w_s))

    def S(self, y: ArrayLike) -> FloatArray:  # noqa: N802
        """Inverse dead-zone superposition S' = S⁻¹ (memoryless)."""
        return self._pwl(np.asarray(y, dtype=np.float64))  # type: ignore[attr-defined]

    def loading_curve_inverse(self, x: ArrayLike) -> FloatArray:
        """``φ⁻¹(x) = Σ w_h,i'·max(x − r_i', 0)``, the inverse of the forward loading curve."""
        xx = np.asarray(x, dtype=np.float64)
        return np.maximum(xx[..., None] - np.asarray(self.r), 0.0) @ np.asarray(self.w_h)

    def _memory(self, z0: ArrayLike | None) -> FloatArray:
        zi = self.forward.inverse_memory(z0)
        msg = admissible_memory_error(self.r, zi)
        if msg is not None:  # pragma: no cover - follows from forward admissibility
            raise InputError(f"z0 (inverse): {msg}")
        return zi

    def apply(self, y: ArrayLike, z0: ArrayLike | None = None) -> FloatArray:
        """Evaluate ``Γ⁻¹[y]``: the valve command that makes the model output ``y``.

        Parameters
        ----------
        y : array_like, shape (N,)
            Desired stroke (1).
        z0 : array_like, shape (n,), scalar or None
            Memory of the *forward* model's plays at the start (admissible); translated to
            the inverse memory by :meth:`MPIModel.inverse_memory`. Default 0.

        Returns
        -------
        ndarray, shape (N,)
            Valve command (1).
        """
        yy = _as_signal(y, "y")
        v = self.S(yy)
        return play_bank(v, self.r, self._memory(z0)) @ np.asarray(self.w_h)

    __call__ = apply

    def stream(self, z0: ArrayLike | None = None) -> MPIStream:
        """Sample-by-sample Γ⁻¹ (feedforward), starting from forward-model memory ``z0``."""
        zi = self._memory(z0)
        return MPIStream(self.r, self.w_h, zi.tolist(), self._pwl, None)  # type: ignore[attr-defined]

    def inverse(self) -> MPIModel:
        """Return the forward model."""
        return self.forward


# --------------------------------------------------------------------------------------------
# Defaults and persistence
# --------------------------------------------------------------------------------------------


def mpi_from_params(sw: SwashParams | None = None) -> MPIModel:
    """The swash plate's hysteresis model from the parameter set (default: the default rig).

    The default weights are paper-like (PHYSICS.md §2.6, assumed, not identified from the
    paper's data); features checked by the tests: dead band 0.04 from rest, branch gap ≈ 0.05 at
    u = 0.5, output ≈ 0.96 at u = 1, ≈ 0.014 held at command 0 after a down-ramp, odd symmetry
    (the paper, §3.1: 0.04, 0.05 and 0.016).
    """
    sw = sw if sw is not None else SwashParams()
    return MPIModel(r=sw.mpi_r, w_h=sw.mpi_w_h, d=sw.mpi_d, w_s=sw.mpi_w_s)

def load(path: str | Path) -> MPIModel:
    """Read an :class:`MPIModel` from a JSON file written by :meth:`MPIModel.save`.

    Parameters
    ----------
    path : str or Path
        JSON file with keys ``format`` (``"hmt-mpi/1"``), ``r``, ``w_h``, ``d``, ``w_s``.

    Raises
    ------
    InputError
        Naming the file and the key on any bad input (missing file, bad JSON, unknown or
        missing key, wrong type, invalid parameters).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{p}: cannot read MPI model file: {exc.strerror or exc}") from exc
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise InputError(f"{p}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt != MODEL_FORMAT:
        raise InputError(f"{p}: format: expected {MODEL_FORMAT!r}, got {fmt!r}")
    keys = ("r", "w_h", "d", "w_s")
    unknown = sorted(set(data) - set(keys) - {"format"})
    if unknown:
        raise InputError(f"{p}: {unknown[0]}: unknown key (expected format, {', '.join(keys)})")
    fields: dict[str, tuple[float, ...]] = {}
    for k in keys:
        if k not in data:
            raise InputError(f"{p}: {k}: missing key")
        v = data[k]
        if not isinstance(v, list) or not all(
            isinstance(x, int | float) and not isinstance(x, bool) for x in v
        ):
            raise InputError(f"{p}: {k}: expected a list of numbers, got {v!r}")
        if not all(math.isfinite(x) for x in v):
            raise InputError(f"{p}: {k}: non-finite entry in {v!r}")
        fields[k] = tuple(float(x) for x in v)
    try:
        return MPIModel(**fields)
    except InputError as exc:
        raise InputError(f"{p}: {exc}") from exc
