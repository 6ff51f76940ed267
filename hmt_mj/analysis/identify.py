"""Identification of the swash-plate MPI hysteresis model from an open-loop record.

The method is the one of PHYSICS.md §2.4–§2.5:

(a) **Linear error model.** ``E = w_hᵀ·H_r[u] − w_s*ᵀ·S_d*[y]`` is linear in the play weights
    ``w_h`` and the dead-zone weights ``w_s*`` of the *inverse* superposition S* (thresholds
    on the output side). S* is parametrised by its segment slopes σ; ``σ_0 = w_s0* = 1`` is
    fixed (removes the scale ambiguity), ``w_h0 ≥ ε``, ``w_hi ≥ 0`` and ``σ_i ≥ ε`` keep the
    result invertible. ``scipy.optimize.lsq_linear`` solves this bounded linear problem. The
    forward S is then ``(S*)⁻¹`` by the closed-form inverse of §2.6.
(b) **Output-error refinement.** ``Σ (Γ[u] − y)²`` over ``w_h`` and the segment slopes of S
    (forward thresholds kept from (a)), by ``scipy.optimize.least_squares`` with bounds and
    an analytic Jacobian, starting from (a).

Both S and S* are odd (mirrored thresholds and tied weights), as the paper reports the
negative-stroke response to be the same as the positive one (PHYSICS.md §2.4); a record on the
positive side only thus identifies the whole ±1 model.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.optimize import least_squares, lsq_linear

from hmt_mj.errors import InputError
from hmt_mj.physics.hysteresis import (
    MPIModel,
    _invert_dead_zones,
    nccp,
    play_bank,
    reversal_anchors,
    rms,
)

__all__ = [
    "MIN_SAMPLES",
    "IdentificationResult",
    "identify_mpi",
    "output_thresholds",
    "play_thresholds",
    "ramp_test_input",
]

FloatArray = NDArray[np.float64]

#: Fewest samples a record must have (and fewest the decimated fit keeps).
MIN_SAMPLES: Final[int] = 200

#: Lower bound of w_h0 and of every dead-zone segment slope (keeps Γ strictly invertible).
EPS: Final[float] = 1e-3

# Cap on residual evaluations of the refinement (it converges in 30–100 on ramp records).
_MAX_NFEV: Final[int] = 300


def play_thresholds(n: int = 10, r_max: float = 0.1) -> FloatArray:
    """Play thresholds dense in [0, r_max]: ``r_i = r_max·i/(n+1)``, i = 0..n (PHYSICS §2.4).

    Parameters
    ----------
    n : int
        Number of plays besides the r = 0 one.
    r_max : float
        Upper end of the threshold range (1, valve-command units). The swash-plate loop is
        narrow (width 0.05), hence the default 0.1.

    Returns
    -------
    ndarray, shape (n + 1,)
    """
    if n < 0 or not r_max > 0:
        raise InputError(f"play_thresholds: need n ≥ 0 and r_max > 0, got n={n}, r_max={r_max}")
    return r_max * np.arange(n + 1) / (n + 1)


def output_thresholds(y_max: float, l: int = 8, fine: tuple[float, ...] = (0.01,)) -> FloatArray:  # noqa: E741
    """Positive output-side dead-zone thresholds of S* (PHYSICS.md §2.4).

    ``d*_i = i/(l+1)·y_max`` for i = 1..l, plus the ``fine`` ones near 0 (in units of
    ``y_max``) that capture the dead band. The negative side is the mirror image.

    Parameters
    ----------
    y_max : float
        Largest |output| in the record (1).
    l : int
        Number of evenly spaced thresholds.
    fine : tuple of float
        Extra thresholds as fractions of ``y_max``.

    Returns
    -------
    ndarray
        Sorted, strictly positive thresholds.
    """
    if not y_max > 0:
        raise InputError(f"output_thresholds: y_max must be > 0, got {y_max}")
    d = np.concatenate((np.arange(1, l + 1) / (l + 1), np.asarray(fine, dtype=np.float64)))
    return np.unique(d[d > 0]) * y_max


def ramp_test_input(
    amplitudes: tuple[float, ...] = (1.0, 0.8, 0.6, 0.4),
    *,
    period_s: float = 40.0,
    duration_s: float = 150.0,
    dt_s: float = 1e-3,
) -> tuple[FloatArray, FloatArray]:
    """Ramp sequence 0 → A → 0 per period, one amplitude per period (the paper's test, §3.1).

    Parameters
    ----------
    amplitudes : tuple of float
        Peak command of each period (1). The record is cut at ``duration_s``.
    period_s : float
        Period of one 0 → A → 0 triangle (s). The paper uses 40 s.
    duration_s : float
        Record length (s). The paper's fit covers 0–150 s.
    dt_s : float
        Sample time (s).

    Returns
    -------
    t_s, u : ndarray
        Time (s) and valve command (1).
    """
    n = int(round(duration_s / dt_s)) + 1
    t = np.arange(n) * dt_s
    knots_t = [0.0]
    knots_u = [0.0]
    for k, a in enumerate(amplitudes):
        knots_t += [(k + 0.5) * period_s, (k + 1) * period_s]
        knots_u += [a, 0.0]
    return t, np.interp(t, knots_t, knots_u)


@dataclass(frozen=True, kw_only=True)
class IdentificationResult:
    """Outcome of :func:`identify_mpi`.

    Attributes
    ----------
    model : MPIModel
        Identified forward model Γ (invertible by construction).
    nccp : float
        NCCP (PHYSICS.md §2.7) between the measured and the modelled output, full record.
    rms_error : float
        RMS of (model − measured) output over the full record (1).
    max_error : float
        Largest |model − measured| output over the full record (1).
    n_samples : int
        Samples in the record (all of them enter the metrics).
    n_fit_samples : int
        Samples used by the fits after decimation.
    error_model_rms : float
        RMS of the linear error model E of stage (a) on the fit samples (units of H).
    refined : bool
        Whether stage (b) ran.
    """

    model: MPIModel
    nccp: float
    rms_error: float
    max_error: float
    n_samples: int
    n_fit_samples: int
    error_model_rms: float
    refined: bool


def _check_record(
    u: ArrayLike, y: ArrayLike, time_s: ArrayLike | None, dt_s: float | None
) -> tuple[FloatArray, FloatArray, float]:
    uu = np.asarray(u, dtype=np.float64)
    yy = np.asarray(y, dtype=np.float64)
    for name, a in (("u", uu), ("y", yy)):
        if a.ndim != 1:
            raise InputError(f"{name}: expected a 1-D array, got shape {a.shape}")
    if uu.size != yy.size:
        raise InputError(f"u and y differ in length ({uu.size} vs {yy.size} samples)")
    if uu.size < MIN_SAMPLES:
        raise InputError(
            f"record too short: {uu.size} samples, identification needs at least {MIN_SAMPLES}"
        )
    for name, a in (("u", uu), ("y", yy)):
        bad = np.flatnonzero(~np.isfinite(a))
        if bad.size:
            raise InputError(f"{name}: NaN or infinite value at sample {int(bad[0])}")
    if (time_s is None) == (dt_s is None):
        raise InputError("give exactly one of time_s (array of sample times) and dt_s")
    if time_s is not None:
        t = np.asarray(time_s, dtype=np.float64)
        if t.shape != uu.shape:
            raise InputError(f"time_s: expected {uu.size} samples, got shape {t.shape}")
        bad = np.flatnonzero(~np.isfinite(t))
        if bad.size:
            raise InputError(f"time_s: NaN or infinite value at sample {int(bad[0])}")
        steps = np.diff(t)
        bad = np.flatnonzero(steps <= 0)
        if bad.size:
            k = int(bad[0]) + 1
            raise InputError(
                f"time_s: not strictly increasing at sample {k} ({t[k - 1]!r} s then {t[k]!r} s)"
            )
        dt = float(np.median(steps))
    else:
        dt = float(dt_s)  # type: ignore[arg-type]
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt_s: sample time must be finite and > 0 s, got {dt_s!r}")
    if reversal_anchors(uu).size < 3:
        raise InputError(
            "u: no reversal in the command; the record must rise and fall (or fall and rise) "
            "at least once to expose the hysteresis"
        )
    if np.ptp(yy) == 0.0:
        raise InputError("y: the measured output is constant")
    return uu, yy, dt


def _segment_basis(z: FloatArray, d: FloatArray) -> FloatArray:
    """Odd segment-ramp basis: column i is sign(z)·(clip(|z|, d_i, d_{i+1}) − d_i).

    ``d`` holds 0 and the positive thresholds, sorted; the last segment is unbounded.
    """
    a = np.abs(z)[:, None]
    lo = d[None, :]
    hi = np.concatenate((d[1:], [np.inf]))[None, :]
    return np.sign(z)[:, None] * (np.clip(a, lo, hi) - lo)


def _slopes_to_weights(sigma: FloatArray) -> FloatArray:
    """Dead-zone weights of one side from its segment slopes (w_0 = σ_0, w_i = σ_i − σ_{i−1})."""
    return np.diff(sigma, prepend=0.0)


def _odd_model(r: FloatArray, w_h: FloatArray, d_pos: FloatArray, sigma: FloatArray) -> MPIModel:
    """Build Γ with S odd: d = [−d_pos[::-1], 0, d_pos], slopes ``sigma`` on each side."""
    w = _slopes_to_weights(sigma)
    return MPIModel(
        r=r,
        w_h=w_h,
        d=np.concatenate((-d_pos[::-1], [0.0], d_pos)),
        w_s=np.concatenate((w[1:][::-1], w[:1], w[1:])),
    )


def identify_mpi(
    u: ArrayLike,
    y: ArrayLike,
    *,
    time_s: ArrayLike | None = None,
    dt_s: float | None = None,
    r: ArrayLike | None = None,
    d_out: ArrayLike | None = None,
    fit_rate_hz: float = 100.0,
    refine: bool = True,
    z0: float = 0.0,
) -> IdentificationResult:
    """Identify an odd MPI model Γ from an open-loop record ``y ≈ Γ[u]``.

    Parameters
    ----------
    u : array_like, shape (N,)
        Valve command (1), e.g. the ``u_stroke`` column.
    y : array_like, shape (N,)
        Measured stroke (1), e.g. the ``istroke`` column.
    time_s : array_like, shape (N,), optional
        Sample times (s), strictly increasing. Give this or ``dt_s``.
    dt_s : float, optional
        Sample time (s).
    r : array_like, optional
        Play thresholds (1). Default :func:`play_thresholds` (11 plays dense in [0, 0.1]).
    d_out : array_like, optional
        Positive output-side thresholds of S* (1), mirrored for the negative side. Default
        :func:`output_thresholds` of max|y|.
    fit_rate_hz : float
        Rate the fits run at (Hz). The play outputs are computed on the full record and then
        decimated, which is exact: the operator is rate-independent, and a slow ramp record
        holds no information above a few hertz. Default 100 Hz.
    refine : bool
        Run the output-error refinement (b). Default True.
    z0 : float
        Initial state of every play (1); the same value for all is admissible. Default 0,
        the rest state of a record that starts at u = 0.

    Returns
    -------
    IdentificationResult
        The model and its fit metrics. NCCP, RMS and maximum error are computed on the
        **full** record (every sample), not on the decimated fit samples.

    Raises
    ------
    InputError
        Record shorter than :data:`MIN_SAMPLES`, no reversal in ``u``, time not strictly
        increasing, NaN/inf, mismatched lengths, constant output.
    """
    uu, yy, dt = _check_record(u, y, time_s, dt_s)
    if not fit_rate_hz > 0:
        raise InputError(f"fit_rate_hz: must be > 0 Hz, got {fit_rate_hz!r}")
    rr = play_thresholds() if r is None else np.asarray(r, dtype=np.float64)
    y_max = float(np.max(np.abs(yy)))
    dpos = output_thresholds(y_max) if d_out is None else np.asarray(d_out, dtype=np.float64)
    if dpos.ndim != 1 or np.any(dpos <= 0) or np.any(np.diff(dpos) <= 0):
        raise InputError(f"d_out: thresholds must be > 0 and strictly increasing, got {dpos}")
    dseg = np.concatenate(([0.0], dpos))

    n = uu.size
    stride = max(1, int(round(1.0 / (dt * fit_rate_hz))))
    stride = max(1, min(stride, n // MIN_SAMPLES))
    p_full = play_bank(uu, rr, z0)
    p_fit = p_full[::stride]
    y_fit = yy[::stride]
    nh = rr.size

    # (a) linear error model: P·w_h − Σ_{i≥1} σ_i·B_i(y) = B_0(y), σ_0 = 1 fixed
    basis = _segment_basis(y_fit, dseg)
    a_mat = np.hstack((p_fit, -basis[:, 1:]))
    lb = np.concatenate(([EPS], np.zeros(nh - 1), np.full(dpos.size, EPS)))
    sol = lsq_linear(a_mat, basis[:, 0], bounds=(lb, np.inf), method="bvls")
    w_h = sol.x[:nh]
    sigma_star = np.concatenate(([1.0], sol.x[nh:]))
    error_model_rms = rms(a_mat @ sol.x - basis[:, 0])

    # forward S = (S*)⁻¹ by the closed-form inverse (§2.6); keep the positive side
    star = _odd_model(rr, w_h, dpos, sigma_star)
    d_fwd, w_fwd = _invert_dead_zones(star.d, star.w_s)
    i0 = d_fwd.index(0.0)
    d_f = np.asarray(d_fwd[i0 + 1 :])
    sigma_f = np.cumsum(np.asarray(w_fwd[i0:]))
    # scale H to unit final slope (Σ w_h = 1) and S accordingly: S(z) → S(c·z)
    c = float(np.sum(w_h))
    w_h = w_h / c
    d_f = d_f / c
    sigma_f = sigma_f * c
    dseg_f = np.concatenate(([0.0], d_f))

    refined = False
    if refine:

        def s_eval(z: FloatArray, sig: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
            b = _segment_basis(z, dseg_f)
            k = np.searchsorted(dseg_f, np.abs(z), side="right") - 1
            return b @ sig, sig[k], b

        def resid(theta: FloatArray) -> FloatArray:
            z = p_fit @ theta[:nh]
            return s_eval(z, theta[nh:])[0] - y_fit

        def jac(theta: FloatArray) -> FloatArray:
            z = p_fit @ theta[:nh]
            _, slope, b = s_eval(z, theta[nh:])
            return np.hstack((slope[:, None] * p_fit, b))

        theta0 = np.concatenate((w_h, sigma_f))
        lb_b = np.concatenate(([EPS], np.zeros(nh - 1), np.full(sigma_f.size, EPS)))
        theta0 = np.maximum(theta0, lb_b)
        res = least_squares(
            resid,
            theta0,
            jac=jac,
            bounds=(lb_b, np.inf),
            method="trf",
            x_scale="jac",
            # the iterative sub-solver: the exact (SVD) one needs ~300 slow iterations here
            tr_solver="lsmr",
            max_nfev=_MAX_NFEV,
        )
        if res.cost <= 0.5 * float(np.sum(resid(theta0) ** 2)):
            w_h, sigma_f = res.x[:nh], res.x[nh:]
            refined = True

    model = _odd_model(rr, w_h, d_f, sigma_f)
    model.check_invertible()
    y_hat = model.apply(uu, z0)
    err = y_hat - yy
    return IdentificationResult(
        model=model,
        nccp=nccp(yy, y_hat),
        rms_error=rms(err),
        max_error=float(np.max(np.abs(err))),
        n_samples=n,
        n_fit_samples=int(y_fit.size),
        error_model_rms=error_model_rms,
        refined=refined,
    )
