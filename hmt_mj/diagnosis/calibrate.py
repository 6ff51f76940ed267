"""Calibration of declared (and effect) parameters against measured runs, with intervals.

The model is replayed open-loop on every run (:func:`hmt_mj.diagnosis.replay.replay`) and the
weighted residual of the selected output channels is minimised by bounded, finite-difference
nonlinear least squares (:func:`scipy.optimize.least_squares`, trust-region reflective).

Why not ``mujoco.sysid``
------------------------
``mujoco.sysid`` (MuJoCo 4.0) calibrates parameters that a callback writes into an
``MjSpec``, and its rollout (``sysid_rollout``) steps the bare ``MjModel`` with a control
sequence. This model's plant is partly Python: the swash-plate hysteresis and servo, the clutch
valves, fill and pressure, the line supply and every effect hook run between MuJoCo steps
(:mod:`hmt_mj.sim.loop`), and most calibrated parameters (``clutch.mu``, ``clutch.fill_time_s``,
``hsu.leakage_m3_s_pa``, effect parameters) live in :class:`hmt_mj.params.Params`, not in the
spec. Its rollout therefore cannot produce this model's outputs; what remains usable is its
``optimize`` (a thin wrapper over the same scipy solver) and ``calculate_intervals``. In the
project's environment ``import mujoco.sysid`` is moreover empty: its ``__init__`` swallows the
``ModuleNotFoundError`` of its ``absl-py`` dependency. So this module calls
``scipy.optimize.least_squares`` directly and computes the intervals the same way
``calculate_intervals`` does (``s²·(JᵀJ)⁻¹`` at the optimum), with one correction for the
residual's autocorrelation (below).

Parametrisation
---------------
A free parameter is named ``section.field`` (``clutch.mu``) or ``effects.NAME.field``. Its
bounds default to its start value × [0.5, 2] intersected with the field's ``lo``/``hi``
metadata (effect fields: their ``lo``/``hi`` metadata). The solver works in ``u ∈ [0, 1]``
(``x = lo + u·(hi − lo)``, or logarithmic when ``hi/lo > 20``) so that one finite-difference
step (``diff_step``, default 0.02 of the range, absolute in ``u``: :func:`fd_jacobian`) is large
enough to see time parameters move across the 1 ms plant grid.

Search, then polish
-------------------
The replayed plant is piecewise (1 ms plant steps, valve ticks), and a time parameter shifts
edges of the signals: the cost is V-shaped around its optimum, and a Gauss–Newton model built
from a finite difference there predicts almost no step (the changed residual is nearly
orthogonal to the current one), so the solver stops at ``xtol`` far from the optimum. A short
derivative-free compass search (:func:`pattern_search`, ``search_evals``) runs first; the
least-squares solver then polishes from its best point and provides the Jacobian for the
intervals.

Residual and weights
--------------------
For run ``k`` and channel ``c`` the residual is ``(measured − model) / σ_kc`` on every sample,
with ``σ_kc`` the RMS residual of the *starting* model on that run and channel (floored at a
fiftieth of the channel's span floor): at the start every channel has a weighted mean square of
1, so the cost weighs every channel alike whatever its unit or its misfit.

Intervals
---------
``cov = τ · s² · (JᵀJ)⁻¹`` in physical units, ``s² = S / (m − k)`` (``S`` the weighted sum of
squares, ``m`` residuals, ``k`` parameters), and ``τ ≥ 1`` the residual's integrated
autocorrelation time in samples (``1 + 2Σρ_j`` up to the first negative ``ρ_j``, median over the
channels): neighbouring residual samples are not independent, and ignoring that makes the
intervals too narrow by ``√τ``. The 95 % interval is ``x ± t_{0.975, m/τ − k} · se``.

That interval assumes the model is right. When several runs are fitted together, a model that
lacks something is pulled differently by each run; the delete-one-run jackknife measures it
(:func:`run_jackknife`): the estimate without run ``j`` is one Gauss–Newton step from the joint
optimum on the other runs' residual (no new replay), and ``se_jack² = (n−1)/n·Σ(x_−j − x̄)²``.
The reported standard error is the larger of the two. On ``shared/bench-cases/none`` (three
sub-shift runs, the independent bench) the jackknife widens μ's from 1.5 % to 6 % and the
leakage coefficient's from 2 % to 5 %: the fits of μ that leave out the no-delay run move it by
10 %; the model-based interval had excluded the true μ at +3.9 %.
"""

from __future__ import annotations

import contextlib
import enum
import math
import multiprocessing as mp
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import optimize, stats

from hmt_mj.diagnosis import lockup
from hmt_mj.diagnosis.replay import (
    FIT_CHANNELS,
    OUTPUT_CHANNELS,
    channel_span,
    fit_si_name,
    replay,
    span_floor,
)
from hmt_mj.errors import InputError, SimulationError
from hmt_mj.io.measurement import MeasuredRun
from hmt_mj.params import Params, get_path, path_field, with_paths
from hmt_mj.sim.result import RunResult

__all__ = [
    "CalibrationResult",
    "FAILED_RESIDUAL",
    "FreeParameter",
    "Objective",
    "Status",
    "calibrate",
    "can_fork",
    "evidence",
    "free_parameter",
    "get_value",
    "informative_channels",
    "integrated_time",
    "run_jackknife",
    "set_values",
]


# --------------------------------------------------------------------------------------------
# Parameter access by dotted key
# --------------------------------------------------------------------------------------------


def get_value(params: Params, key: str) -> float:
    """The value of parameter ``key`` (``clutch.mu``, ``effects.line_sag.x``), SI."""
    v = get_path(params, key, where="calibrate")
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise InputError(f"calibrate: {key}: not a scalar number ({v!r})")
    return float(v)


def set_values(params: Params, values: Mapping[str, float], *,
               enable: Sequence[str] = ()) -> Params:
    """``params`` with the calibration's ``values`` (dotted keys, SI) applied.

    The values are the optimiser's floats (whole-number parameters are rounded); an effect
    parameter, or a name in ``enable``, switches its effect on (:func:`hmt_mj.params.with_paths`).
    """
    vals = {k: (round(v) if path_field(k, params, where="calibrate")[1].get("integer")
                else float(v)) for k, v in values.items()}
    return with_paths(params, vals, enable=tuple(enable), origin="calibrate")


@dataclass(frozen=True, kw_only=True)
class FreeParameter:
    """A parameter the calibration may move.

    Attributes
    ----------
    key : str
        ``section.field`` or ``effects.NAME.field``.
    start : float
        Start value, SI.
    lo, hi : float
        Bounds, SI (``lo < hi``).
    unit : str
        SI unit.
    log : bool
        Whether the solver moves it on a logarithmic scale.
    lo_limit, hi_limit : bool
        Whether ``lo`` (``hi``) is the end of the parameter's physically valid range (its
        metadata bound: an efficiency of 1, a drag of 0), not a plausibility bound around its
        start value.
    """

    key: str
    start: float
    lo: float
    hi: float
    unit: str = ""
    log: bool = False
    lo_limit: bool = False
    hi_limit: bool = False

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi) and self.lo < self.hi):
            raise InputError(f"calibrate: {self.key}: bounds [{self.lo}, {self.hi}] are not a "
                             "finite interval")
        if self.log and self.lo <= 0.0:
            raise InputError(f"calibrate: {self.key}: a logarithmic scale needs lo > 0")
        if not self.lo <= self.start <= self.hi:
            object.__setattr__(self, "start", min(max(self.start, self.lo), self.hi))

    def to_u(self, x: float) -> float:
        """Physical value -> solver coordinate in [0, 1]."""
        if self.log:
            return (math.log(x) - math.log(self.lo)) / (math.log(self.hi) - math.log(self.lo))
        return (x - self.lo) / (self.hi - self.lo)

    def to_x(self, u: float) -> float:
        """Solver coordinate -> physical value."""
        u = min(max(u, 0.0), 1.0)
        if self.log:
            return math.exp(math.log(self.lo) + u * (math.log(self.hi) - math.log(self.lo)))
        return self.lo + u * (self.hi - self.lo)

    def dx_du(self, u: float) -> float:
        """Derivative of the physical value by the solver coordinate."""
        if self.log:
            return self.to_x(u) * (math.log(self.hi) - math.log(self.lo))
        return self.hi - self.lo


def free_parameter(params: Params, key: str, *, lo: float | None = None,
                   hi: float | None = None, rel: tuple[float, float] = (0.5, 2.0),
                   start: float | None = None) -> FreeParameter:
    """A :class:`FreeParameter` for ``key`` with bounds from its metadata.

    Parameters
    ----------
    params : Params
        Where the start value is read.
    key : str
        Dotted key.
    lo, hi : float, optional
        Explicit bounds (SI).
    rel : (float, float)
        Default bounds relative to the start value (for parameters with a non-zero start
        value), intersected with the metadata bounds.
    start : float, optional
        Start value (default: the current value, or the effect's default).
    """
    v, meta = path_field(key, params, where="calibrate")
    x0 = float(start if start is not None else (v if v is not None else 0.0))
    m_lo, m_hi = meta.get("lo"), meta.get("hi")
    if lo is None:
        lo = x0 * rel[0] if x0 > 0 else (x0 * rel[1] if x0 < 0 else m_lo)
        if m_lo is not None and lo is not None:
            lo = max(lo, float(m_lo))
    if hi is None:
        hi = x0 * rel[1] if x0 > 0 else (x0 * rel[0] if x0 < 0 else m_hi)
        if m_hi is not None and hi is not None:
            hi = min(hi, float(m_hi))
    if lo is None or hi is None:
        raise InputError(f"calibrate: {key}: no bounds (start {x0}, metadata lo {m_lo}, hi "
                         f"{m_hi}); give lo and hi")
    if meta.get("lo_open") and lo <= (m_lo or 0.0):
        lo = float(m_lo or 0.0) + 1e-6 * max(abs(hi), 1e-30)
    log = lo > 0 and hi / lo > 20.0
    return FreeParameter(key=key, start=x0, lo=float(lo), hi=float(hi),
                         unit=str(meta.get("unit", "")), log=log,
                         lo_limit=m_lo is not None and not meta.get("lo_open")
                         and float(lo) == float(m_lo),
                         hi_limit=m_hi is not None and float(hi) == float(m_hi))


# --------------------------------------------------------------------------------------------
# The objective
# --------------------------------------------------------------------------------------------


def informative_channels(run: MeasuredRun, factor: float = 4.0) -> list[str]:
    """Output channels of ``run`` whose measured span exceeds ``factor`` × the span floor."""
    out = []
    for c in OUTPUT_CHANNELS:
        if run.has(c) and channel_span(c, np.asarray(run[c])) > factor * span_floor(c):
            out.append(c)
    return out


def integrated_time(r: np.ndarray, max_lag: int = 200) -> float:
    """Integrated autocorrelation time of a residual, in samples (``1 + 2Σρ_j``, ≥ 1).

    The sum runs to the first negative autocorrelation (at most ``max_lag``).
    """
    x = np.asarray(r, dtype=float) - float(np.mean(r))
    n = x.size
    v = float(np.dot(x, x))
    if n < 8 or v == 0.0:
        return 1.0
    nfft = 1 << (2 * n - 1).bit_length()
    f = np.fft.rfft(x, nfft)
    acf = np.fft.irfft(f * np.conj(f), nfft)[: min(max_lag, n // 2) + 1] / v
    tau = 1.0
    for rho in acf[1:]:
        if rho <= 0.0:
            break
        tau += 2.0 * float(rho)
    return tau


@dataclass(frozen=True)
class Layout:
    """Where each element of the residual vector comes from.

    Attributes
    ----------
    run : ndarray of int
        Run index of each element.
    channel : tuple of str
        The channels, in order; ``chan`` indexes into it.
    chan : ndarray of int
        Channel index of each element.
    t_s : ndarray of float
        Sample time of each element, s.
    """

    run: np.ndarray
    channel: tuple[str, ...]
    chan: np.ndarray
    t_s: np.ndarray


class Objective:
    """The weighted residual of a parameter vector over a set of runs.

    Parameters
    ----------
    runs : sequence of MeasuredRun
        The measurements.
    base : Params
        Parameters that are not free (effects enabled in it stay enabled).
    free : sequence of FreeParameter
        The free parameters.
    channels : sequence of str, optional
        Channels to fit, measured outputs or the replayed input speed, by file column or SI
        name (:func:`hmt_mj.diagnosis.replay.fit_si_name`; default: :func:`informative_channels`
        of each run).
    sigma : mapping, optional
        ``(run index, channel) -> σ`` weights (default: from the starting model).
    enable : sequence of str
        Effects switched on (even when none of their parameters is free).
    workers : int
        Processes for the independent replays of a finite-difference Jacobian
        (:meth:`residuals_u`; 1: in-process). Forked, so only where ``fork`` exists; never
        from inside a worker.
    start_results : sequence of RunResult, optional
        The replays of every run at the start values, already made (with exactly the
        parameters :meth:`params_at` gives there): kept as that point's evaluation, not
        replayed (nor counted) again.
    lockup_timing : bool
        Whether the torques' residual at each clutch lock-up of a run is its timing term
        (:mod:`hmt_mj.diagnosis.lockup`) instead of the plain one (default: plain).
    """

    def __init__(self, runs: Sequence[MeasuredRun], base: Params,
                 free: Sequence[FreeParameter], *, channels: Sequence[str] | None = None,
                 sigma: Mapping[tuple[int, str], float] | None = None,
                 enable: Sequence[str] = (), workers: int = 1,
                 start_results: Sequence[RunResult] | None = None,
                 lockup_timing: bool = False) -> None:
        if not runs:
            raise InputError("calibrate: runs: need at least one measured run")
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise InputError(f"calibrate: workers: a whole number >= 1, got {workers!r}")
        self.workers = workers
        self.runs = list(runs)
        self.base = base
        self.free = tuple(free)
        self.enable = tuple(enable)
        self.channels: list[list[str]] = []
        for r in self.runs:
            chans = ([fit_si_name(c, "calibrate: channels") for c in channels]
                     if channels is not None else informative_channels(r))
            chans = [c for c in chans if r.has(c)]
            if not chans:
                raise InputError(f"calibrate: run {r.name!r}: no output channel to fit")
            self.channels.append(chans)
        self.lockups = [lockup.find_lockups(r) if lockup_timing else () for r in self.runs]
        self.n_sims = 0
        self.trace: list[float] = []
        self.sim_wall_s = 0.0
        self._cache: dict[tuple[float, ...], np.ndarray] = {}  # raw residual by point
        self._results: dict[tuple[float, ...], list[RunResult]] = {}  # replays by point
        self._pool: ProcessPoolExecutor | None = None  # open inside parallel()
        names = sorted({c for cs in self.channels for c in cs},
                       key=lambda c: FIT_CHANNELS.index(c))
        runs_idx, chan_idx, ts = [], [], []
        for k, (r, cs) in enumerate(zip(self.runs, self.channels, strict=True)):
            t = np.asarray(r.time_s)
            for c in cs:
                runs_idx.append(np.full(t.size, k))
                chan_idx.append(np.full(t.size, names.index(c)))
                ts.append(t)
        self.layout = Layout(run=np.concatenate(runs_idx), channel=tuple(names),
                             chan=np.concatenate(chan_idx), t_s=np.concatenate(ts))
        x0 = np.array([f.start for f in self.free])
        if start_results is not None:
            if len(start_results) != len(self.runs):
                raise InputError(f"calibrate: start_results: {len(start_results)} results for "
                                 f"{len(self.runs)} runs")
            results0 = list(start_results)
            self._store(tuple(float(v) for v in x0), self._raw_of(results0), results0)
        if sigma is None:
            raw = self.raw_residual(x0)
            sigma = {}
            for k, cs in enumerate(self.channels):
                for c in cs:
                    sel = (self.layout.run == k) & (self.layout.chan == names.index(c))
                    s = float(np.sqrt(np.mean(raw[sel] ** 2)))
                    sigma[(k, c)] = max(s, span_floor(c) / 50.0)
        self.sigma = dict(sigma)
        w = np.empty(self.layout.t_s.size)
        for k, cs in enumerate(self.channels):
            for c in cs:
                sel = (self.layout.run == k) & (self.layout.chan == names.index(c))
                w[sel] = 1.0 / self.sigma[(k, c)]
        self.weight = w

    # -- evaluation ---------------------------------------------------------------------------

    def params_at(self, x: Sequence[float]) -> Params:
        """The full parameter set at physical values ``x``."""
        return set_values(self.base, {f.key: float(v) for f, v in zip(self.free, x,
                                                                        strict=True)},
                          enable=self.enable)

    def simulate(self, x: Sequence[float]) -> list[RunResult]:
        """The replays of every run at ``x`` (inside :meth:`parallel`, the runs in the pool)."""
        key = tuple(float(v) for v in x)
        if key not in self._results:
            self._simulate(key)
        return self._results[key]

    def raw_residual(self, x: Sequence[float]) -> np.ndarray:
        """``measured − model`` of every selected run, channel and sample (SI), unweighted.

        Inside :meth:`parallel`, the runs of a several-run objective are replayed in the pool.
        """
        key = tuple(float(v) for v in x)
        if key not in self._cache:
            if self._pool is not None and len(self.runs) > 1:
                raw = self._pooled([key])[0]
                if raw is None:
                    raise SimulationError(f"calibrate: a replay at {key} failed (MuJoCo "
                                          "warned or reset)")
            else:
                self._simulate(key)
        return self._cache[key]

    def _simulate(self, key: tuple[float, ...]) -> None:
        """Replay every run at ``key`` (inside :meth:`parallel`, several runs in the pool)."""
        t0 = time.perf_counter()
        if self._pool is not None and len(self.runs) > 1:
            results = list(self._pool.map(_replay_result,
                                          [(key, j) for j in range(len(self.runs))]))
        else:
            p = self.params_at(key)
            results = [replay(r, p) for r in self.runs]
        self.sim_wall_s += time.perf_counter() - t0
        self.n_sims += len(self.runs)
        self._store(key, self._raw_of(results), results)

    def _raw_of(self, results: Sequence[RunResult]) -> np.ndarray:
        return np.concatenate([self._raw_of_run(j, res) for j, res in enumerate(results)])

    def _raw_of_run(self, j: int, result: RunResult) -> np.ndarray:
        """``measured − model`` of run ``j``'s selected channels, in layout order.

        With ``lockup_timing``, each lock-up's torque samples carry its timing term instead
        (:mod:`hmt_mj.diagnosis.lockup`).
        """
        run = self.runs[j]
        raw = np.concatenate([np.asarray(run[c]) - np.asarray(result[c])
                              for c in self.channels[j]])
        if self.lockups[j]:
            lockup.apply(raw, self.channels[j], self.lockups[j], result,
                         np.asarray(run.time_s, dtype=float))
        return raw

    def adopt(self, other: Objective) -> None:
        """Take the evaluations of ``other``, the same objective but for its start values.

        The same runs, model, free parameters (in the same order), weights and lock-up
        treatment: a residual at a point is the same in both.
        """
        same_runs = len(other.runs) == len(self.runs) and all(
            a is b for a, b in zip(other.runs, self.runs, strict=True))
        if (not same_runs or other.base is not self.base or other.enable != self.enable
                or [f.key for f in other.free] != [f.key for f in self.free]
                or other.sigma != self.sigma or other.channels != self.channels
                or other.lockups != self.lockups):
            raise ValueError("Objective.adopt: not the same objective")
        self._cache.update(other._cache)
        self._results.update(other._results)

    def _store(self, key: tuple[float, ...], raw: np.ndarray,
               results: list[RunResult] | None) -> None:
        if len(self._cache) > 64:
            self._cache.clear()
            self._results.clear()
        self._cache[key] = raw
        if results is not None:
            self._results[key] = results

    def residual(self, x: Sequence[float]) -> np.ndarray:
        """The weighted residual vector at physical values ``x``."""
        return self.raw_residual(x) * self.weight

    @contextlib.contextmanager
    def parallel(self) -> Iterator[Objective]:
        """Replay in a forked pool of ``workers`` processes while inside.

        Every (point, run) replay is a task: the columns of a finite-difference Jacobian
        (:meth:`residuals_u`) and the runs of one point. The workers are forked from this
        process with this objective (runs and parameters are not picklable); the points travel
        as tuples of floats, the residuals back as arrays. Serial (no pool) with ``workers``
        1, without ``fork``, inside a worker, or while another objective's pool is open.
        """
        global _POOL_OBJ
        if self.workers <= 1 or not can_fork() or _POOL_OBJ is not None:
            yield self
            return
        _POOL_OBJ = self
        self._pool = ProcessPoolExecutor(max_workers=self.workers,
                                         mp_context=mp.get_context("fork"))
        try:
            yield self
        finally:
            self._pool.shutdown(cancel_futures=True)
            self._pool = None
            _POOL_OBJ = None

    def _pooled(self, keys: Sequence[tuple[float, ...]]) -> list[np.ndarray | None]:
        """Raw residuals of the points ``keys`` from the pool (None where a replay failed)."""
        assert self._pool is not None
        tasks = [(key, j) for key in keys for j in range(len(self.runs))]
        t0 = time.perf_counter()
        parts = list(self._pool.map(_replay_part, tasks))
        self.sim_wall_s += time.perf_counter() - t0
        self.n_sims += len(tasks)
        n = len(self.runs)
        out: list[np.ndarray | None] = []
        for k, key in enumerate(keys):
            got = parts[k * n:(k + 1) * n]
            if any(g is None for g in got):
                out.append(None)
                continue
            raw = np.concatenate([g for g in got if g is not None])
            self._store(key, raw, None)
            out.append(raw)
        return out

    def residuals(self, xs: Sequence[Sequence[float]]) -> list[np.ndarray | None]:
        """Weighted residuals at several independent points ``xs`` (physical values).

        None where a replay failed. Inside :meth:`parallel` the replays run in the pool.
        """
        keys = [tuple(float(v) for v in x) for x in xs]
        failed: set[tuple[float, ...]] = set()
        if self._pool is not None:
            todo = list(dict.fromkeys(k for k in keys if k not in self._cache))
            if todo:
                failed = {k for k, raw in zip(todo, self._pooled(todo), strict=True)
                          if raw is None}
        out: list[np.ndarray | None] = []
        for k in keys:
            try:
                out.append(None if k in failed else self.residual(k))
            except SimulationError:
                out.append(None)
        return out

    def residuals_u(self, us: Sequence[np.ndarray]) -> list[np.ndarray]:
        """:meth:`residual_u` at several independent points (a Jacobian's columns).

        Inside :meth:`parallel` their replays run in the pool; the counts, the cost trace and
        the cache are kept as if the points had been evaluated here, in order.
        """
        us = [np.asarray(u, dtype=float) for u in us]
        if self._pool is None:
            return [self.residual_u(u) for u in us]
        xs = [tuple(f.to_x(float(v)) for f, v in zip(self.free, u, strict=True)) for u in us]
        new = {x for x in xs if x not in self._cache}
        out = []
        for x, r in zip(xs, self.residuals(xs), strict=True):
            r = r if r is not None else self._failed()
            if x in new:  # a cached point is not a new evaluation
                new.discard(x)
                self.trace.append(float(np.dot(r, r)))
            out.append(r)
        return out

    @property
    def pooled(self) -> bool:
        """Whether a pool is open (:meth:`parallel`): several points replay at once."""
        return self._pool is not None

    def _failed(self) -> np.ndarray:
        """The residual a solver sees where a replay failed: large and finite everywhere."""
        return np.full(self.weight.size, FAILED_RESIDUAL)

    def residual_u(self, u: np.ndarray) -> np.ndarray:
        """The weighted residual at solver coordinates ``u`` (records the cost trace)."""
        x = [f.to_x(float(v)) for f, v in zip(self.free, u, strict=True)]
        n0 = self.n_sims
        try:
            r = self.residual(x)
        except SimulationError:
            r = self._failed()
            if self.n_sims == n0:  # (a pooled evaluation has counted its replays)
                self.n_sims += len(self.runs)
        if self.n_sims != n0:  # a cached point is not a new evaluation
            self.trace.append(float(np.dot(r, r)))
        return r

    def tau(self, x: Sequence[float]) -> float:
        """Median integrated autocorrelation time of the residual at ``x`` over the channels."""
        r = self.residual(x)
        taus = []
        for k, cs in enumerate(self.channels):
            for c in cs:
                sel = (self.layout.run == k) & (self.layout.chan == self.layout.channel.index(c))
                taus.append(integrated_time(r[sel]))
        return float(np.median(taus)) if taus else 1.0


FAILED_RESIDUAL = 1e3
"""Weighted residual of every sample where a replay failed (MuJoCo warned or reset): 1000 σ,
a cost no fit accepts, finite so that the solver can step back."""

_POOL_OBJ: Objective | None = None
"""The objective whose pool is open (:meth:`Objective.parallel`); its forked workers read it."""


def can_fork() -> bool:
    """Whether a pool can fork here: ``fork`` exists and this is not already a worker."""
    return "fork" in mp.get_all_start_methods() and mp.parent_process() is None


def _replay_part(task: tuple[tuple[float, ...], int]) -> np.ndarray | None:
    """Worker: the raw residual of run ``j`` at point ``x`` (None if the replay failed)."""
    try:
        res = _replay_result(task)
    except SimulationError:
        return None
    return _POOL_OBJ._raw_of_run(task[1], res)


def _replay_result(task: tuple[tuple[float, ...], int]) -> RunResult:
    """Worker: the replay of run ``j`` at point ``x`` (a failed replay raises)."""
    obj = _POOL_OBJ
    assert obj is not None, "a pool worker without its objective"
    x, j = task
    return replay(obj.runs[j], obj.params_at(x))


# --------------------------------------------------------------------------------------------
# Result
# --------------------------------------------------------------------------------------------


class Status(enum.Enum):
    """How a calibration ended."""

    CONVERGED = "converged"
    """A tolerance was met."""
    MAX_EVALUATIONS = "max_evaluations"
    """The evaluation budget ran out (the best point so far is returned)."""
    NOTHING_FREE = "nothing_free"
    """No free parameter: the result is the start point evaluated."""
    FAILED = "failed"
    """The solver failed (see ``message``)."""


def _ro(a: Any) -> np.ndarray:
    out = np.array(a, dtype=float)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, kw_only=True)
class CalibrationResult:
    """The outcome of :func:`calibrate`.

    Attributes
    ----------
    params : Params
        The calibrated parameter set (free values applied, effects switched on).
    free : tuple of FreeParameter
        The free parameters (start values and bounds).
    x, x0 : ndarray
        Calibrated and start values, SI.
    stderr : ndarray
        Standard errors, SI (NaN where not identifiable).
    ci95 : ndarray, shape (k, 2)
        95 % confidence intervals, SI.
    correlation : ndarray, shape (k, k)
        Parameter correlation matrix.
    cost, cost0 : float
        Weighted sum of squares at ``x`` and at ``x0``.
    cost_trace : tuple of float
        Weighted sum of squares of every evaluation (finite-difference ones included).
    n_residuals : int
        Number of residual samples ``m``.
    tau : float
        Integrated autocorrelation time used to widen the intervals, samples.
    n_sims : int
        Number of run replays spent.
    wall_s : float
        Wall time, s.
    status : Status
        How it ended.
    message : str
        The solver's message.
    residual : ndarray
        Weighted residual at ``x``.
    jac : ndarray, shape (m, k)
        Jacobian of the weighted residual by the physical parameters at ``x``.
    """

    params: Params
    free: tuple[FreeParameter, ...]
    x: np.ndarray
    x0: np.ndarray
    stderr: np.ndarray
    ci95: np.ndarray
    correlation: np.ndarray
    cost: float
    cost0: float
    cost_trace: tuple[float, ...]
    n_residuals: int
    tau: float
    n_sims: int
    wall_s: float
    status: Status
    message: str
    residual: np.ndarray = field(repr=False)
    jac: np.ndarray = field(repr=False)

    @property
    def names(self) -> tuple[str, ...]:
        """The free parameters' keys."""
        return tuple(f.key for f in self.free)

    def jac_u(self) -> np.ndarray:
        """The Jacobian by the solver's normalised coordinates ``u`` (``jac · dx/du``)."""
        dxdu = np.array([f.dx_du(f.to_u(float(v))) for f, v in zip(self.free, self.x,
                                                                     strict=True)])
        return np.asarray(self.jac) * dxdu

    def values(self) -> dict[str, float]:
        """Key -> calibrated value, SI."""
        return {f.key: float(v) for f, v in zip(self.free, self.x, strict=True)}

    def table(self) -> list[dict[str, Any]]:
        """One row per parameter: start, value, standard error, interval, unit."""
        rows = []
        for i, f in enumerate(self.free):
            rows.append({"parameter": f.key, "unit": f.unit, "start": float(self.x0[i]),
                         "value": float(self.x[i]), "stderr": float(self.stderr[i]),
                         "ci95_lo": float(self.ci95[i, 0]), "ci95_hi": float(self.ci95[i, 1]),
                         "lo": f.lo, "hi": f.hi, "lo_limit": f.lo_limit,
                         "hi_limit": f.hi_limit,
                         "at_bound": bool(min(self.x[i] - f.lo, f.hi - self.x[i])
                                          <= 1e-3 * (f.hi - f.lo))})
        return rows

    def findings(self) -> list[str]:
        """What the fit says about the declared physics (:func:`findings` of :meth:`table`)."""
        return findings(self.table())

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (no arrays of residuals)."""
        return {"parameters": self.table(), "findings": self.findings(),
                "cost": self.cost, "cost0": self.cost0,
                "n_residuals": self.n_residuals, "tau": self.tau, "n_sims": self.n_sims,
                "wall_s": self.wall_s, "status": self.status.value, "message": self.message}


def findings(rows: Sequence[Mapping[str, Any]]) -> list[str]:
    """Findings of a fit: every parameter that ends at a bound or whose interval is infinite.

    A fitted parameter at a bound means that the model cannot reach the data inside the
    physically valid range: the declared physics cannot fit these runs (something the model
    lacks is being absorbed). At the end of the physically valid range itself (``lo_limit``,
    ``hi_limit``: a mesh efficiency of 1) the sentence says so instead: there the value may be
    the truth (a plant without mesh losses has η = 1) or the data may ask for more than is
    physical, and the fit cannot tell the two apart. An infinite (or undefined) interval
    means the runs do not identify it. Each is one sentence; an empty list means neither
    happened.

    Parameters
    ----------
    rows : sequence of mapping
        :meth:`CalibrationResult.table` rows (``parameter``, ``value``, ``unit``, ``lo``,
        ``hi``, ``stderr``, ``ci95_lo``, ``ci95_hi``); "at a bound" is within 1e-3 of the
        range, as in the table's ``at_bound``.
    """
    out = []
    for r in rows:
        key, v, lo, hi = r["parameter"], float(r["value"]), float(r["lo"]), float(r["hi"])
        unit = r.get("unit", "")
        unit = "" if unit in ("", "1") else f" {unit}"  # dimensionless: no unit
        tol = 1e-3 * (hi - lo)
        at_lo, at_hi = v - lo <= tol, hi - v <= tol
        if at_lo or at_hi:
            side = "lower" if at_lo else "upper"
            if r.get("lo_limit" if at_lo else "hi_limit"):
                out.append(f"{key} sits at the {side} end of its physically valid range "
                           f"({v:.4g}{unit}, range [{lo:.4g}, {hi:.4g}]): these runs put it "
                           "there, or would put it beyond")
            else:
                out.append(f"the declared physics cannot fit these runs: {key} sits at its "
                           f"{side} bound ({v:.4g}{unit}, bounds [{lo:.4g}, {hi:.4g}])")
        ci = (float(r.get("ci95_lo", math.nan)), float(r.get("ci95_hi", math.nan)))
        se = float(r.get("stderr", math.nan))
        if not (math.isfinite(se) and all(math.isfinite(c) for c in ci)):
            out.append(f"these runs do not identify {key}: its 95 % interval is infinite")
    return out


def _scaled_columns(jac: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(jac / scale, scale)`` with unit-norm columns (a zero column keeps scale 1)."""
    scale = np.linalg.norm(jac, axis=0)
    scale[scale == 0.0] = 1.0
    return jac / scale, scale


def intervals(jac: np.ndarray, residual: np.ndarray, tau: float, level: float = 0.95,
              se_min: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Standard errors, interval half-widths and correlations from the Jacobian at the optimum.

    Parameters
    ----------
    jac : ndarray, shape (m, k)
        Jacobian of the weighted residual by the physical parameters.
    residual : ndarray, shape (m,)
        Weighted residual at the optimum.
    tau : float
        Integrated autocorrelation time (samples); the covariance is multiplied by it.
    level : float
        Confidence level.
    se_min : ndarray, shape (k,), optional
        A floor for the finite standard errors (the run jackknife's, :func:`run_jackknife`).

    Returns
    -------
    (stderr, halfwidth, correlation)
    """
    m, k = jac.shape
    if k == 0:
        return np.zeros(0), np.zeros(0), np.zeros((0, 0))
    s2 = float(np.dot(residual, residual)) / max(m - k, 1)
    js, scale = _scaled_columns(jac)  # for conditioning
    h = js.T @ js
    lam, v = np.linalg.eigh(h)
    lam_max = float(np.max(lam)) if lam.size else 0.0
    good = lam > 1e-12 * lam_max if lam_max > 0 else np.zeros(k, dtype=bool)
    inv = (v[:, good] / lam[good]) @ v[:, good].T
    unidentifiable = np.any(np.abs(v[:, ~good]) > 1e-6, axis=1)
    cov = inv * s2 * max(tau, 1.0) / np.outer(scale, scale)
    cov[unidentifiable, unidentifiable] = np.inf
    with np.errstate(invalid="ignore"):
        se = np.sqrt(np.abs(np.diag(cov)))
        corr = cov / np.outer(se, se)
    if se_min is not None:
        se = np.where(np.isfinite(se), np.maximum(se, se_min), se)
    dof = max(m / max(tau, 1.0) - k, 1.0)
    half = se * float(stats.t.ppf(0.5 + level / 2.0, dof))
    return se, half, corr


def run_jackknife(jac: np.ndarray, residual: np.ndarray, run: np.ndarray) -> np.ndarray:
    """Delete-one-run jackknife standard errors from the Jacobian at the joint optimum.

    ``jac`` and ``residual`` as for :func:`intervals`; ``run`` the run index of each residual
    element.

    Returns
    -------
    ndarray, shape (k,)
        ``sqrt((n−1)/n·Σ_j (x_−j − x̄)²)``, with ``x_−j − x`` the Gauss–Newton step on every
        run but ``j`` (pseudo-inverse: a direction the remaining runs do not identify does not
        move); zeros with fewer than two runs.
    """
    m, k = jac.shape
    runs = np.unique(run)
    if runs.size < 2 or k == 0:
        return np.zeros(k)
    js, scale = _scaled_columns(jac)
    steps = []
    for j in runs:
        keep = run != j
        a, b = js[keep], residual[keep]
        steps.append(-(np.linalg.pinv(a.T @ a, rcond=1e-10) @ (a.T @ b)) / scale)
    d = np.array(steps)
    n = runs.size
    return np.sqrt((n - 1) / n * np.sum((d - d.mean(axis=0)) ** 2, axis=0))


def evidence(jac: np.ndarray, residual: np.ndarray, x: Sequence[float],
             names: Sequence[str], groups: Mapping[Any, np.ndarray], *,
             min_share: float = 0.0) -> list[dict[str, Any]]:
    """Where each fitted parameter's information comes from, and which way each part pulls it.

    ``jac`` and ``residual`` as for :func:`intervals` (weighted, at the optimum ``x``);
    ``groups`` maps a label (run, channel, window, ...) to a boolean mask of the residual's
    elements. For parameter ``i`` and group ``g``:

    * ``share`` = ``‖J_gi‖² / ‖J_i‖²``: the group's part of the parameter's diagonal
      information (the groups of a partition add up to 1);
    * ``pull`` = ``−J_giᵀ r_g / ‖J_gi‖²``: the one-parameter Gauss–Newton step the group's
      samples alone would take from ``x`` (SI), and ``pull_rel`` = ``pull / |x_i|``.

    At the joint optimum the pulls, weighted by their shares, cancel (up to the other
    parameters' share of the gradient). Large pulls of opposite sign on large shares say that
    the parameter is fitted to a compromise between samples that disagree: the model lacks
    something there, and the parameter stands in for it.

    Returns
    -------
    list of dict
        ``parameter``, ``group`` (the label), ``share``, ``pull``, ``pull_rel``; per parameter
        (in ``names`` order) the groups with ``share >= min_share``, largest share first.
    """
    jac = np.asarray(jac, dtype=float)
    r = np.asarray(residual, dtype=float)
    if (jac.ndim != 2 or jac.shape[0] != r.size or jac.shape[1] != len(names)
            or len(names) != len(x)):
        raise ValueError(f"evidence: jac {jac.shape}, residual {r.shape}, {len(names)} names "
                         f"and {len(x)} values do not match")
    out: list[dict[str, Any]] = []
    for i, name in enumerate(names):
        col = jac[:, i]
        total = float(col @ col)
        rows = []
        for label, mask in groups.items() if total > 0.0 else ():
            cg = col[mask]
            info = float(cg @ cg)
            if info <= 0.0 or info / total < min_share:
                continue
            pull = -float(cg @ r[mask]) / info
            rows.append({"parameter": name, "group": label, "share": info / total,
                         "pull": pull, "pull_rel": pull / abs(x[i]) if x[i] else math.nan})
        out += sorted(rows, key=lambda d: -d["share"])
    return out


def pattern_search(fun: Callable[[np.ndarray], np.ndarray], u0: np.ndarray, f0: float, *,
                   step: float = 0.02, min_step: float | None = None, max_evals: int = 24,
                   dims: Sequence[int] | None = None,
                   fun_many: Callable[[list[np.ndarray]], list[np.ndarray]] | None = None,
                   ) -> tuple[np.ndarray, float]:
    """Derivative-free compass search of ``|fun(u)|²`` on the box ``[0, 1]^k``.

    Each coordinate in ``dims`` is tried at ``u_i ± s_i`` (the last successful direction
    first); a success moves there and doubles ``s_i`` (at most 0.25), a failure of both
    directions halves it. Ends when every ``s_i < min_step`` (default ``step/8``) or after
    ``max_evals`` evaluations. Returns the best point and its cost.

    ``fun_many``: evaluates several points at once (:meth:`Objective.residuals_u` with a pool
    open). Both directions of a coordinate are then evaluated together, the second one
    speculatively: the search takes the same steps and counts the same evaluations against
    ``max_evals`` as without it (the second direction only where the first failed), and only
    its wall time changes.
    """
    u = np.array(u0, dtype=float)
    f = float(f0)
    dims = list(range(u.size)) if dims is None else list(dims)
    lo_step = step / 8.0 if min_step is None else min_step
    s = dict.fromkeys(dims, step)
    sign = dict.fromkeys(dims, -1.0)
    n = 0
    while n < max_evals and any(s[i] >= lo_step for i in dims):
        for i in dims:
            if s[i] < lo_step or n >= max_evals:
                continue
            trials = []
            for sg in (sign[i], -sign[i]):
                v = u.copy()
                v[i] = min(max(u[i] + sg * s[i], 0.0), 1.0)
                if v[i] != u[i]:
                    trials.append((sg, v))
            done: list[np.ndarray] | None = None
            if fun_many is not None and len(trials) == 2 and max_evals - n >= 2:
                done = fun_many([v for _, v in trials])
            moved = False
            for k, (sg, v) in enumerate(trials):
                if n >= max_evals:
                    break
                r = done[k] if done is not None else fun(v)
                n += 1
                fv = float(np.dot(r, r))
                if fv < f:
                    u, f, sign[i], moved = v, fv, sg, True
                    s[i] = min(2.0 * s[i], 0.25)
                    break
            if not moved:
                s[i] /= 2.0
    return u, f


def fd_jacobian(obj: Objective, u: np.ndarray, step: float,
                columns: Sequence[int] | None = None) -> np.ndarray:
    """Forward-difference Jacobian of ``obj.residual_u`` with an *absolute* step in ``u``.

    ``step`` is a fraction of each parameter's range (scipy's ``diff_step`` is relative to
    ``|u|`` and shrinks to nothing near a bound); the step goes backwards where a forward one
    would leave the box. ``columns``: only these parameters' columns (default: all), in order.
    """
    u = np.asarray(u, dtype=float)
    x = [f.to_x(float(v)) for f, v in zip(obj.free, u, strict=True)]
    r0 = obj.residual(x)  # cached: the solver has just evaluated it
    cols = list(range(u.size)) if columns is None else list(columns)
    jac = np.empty((r0.size, len(cols)))
    vs = []
    for i in cols:
        v = u.copy()
        v[i] += step if u[i] + step <= 1.0 else -step
        vs.append(v)
    many = getattr(obj, "residuals_u", None)  # several points at once (Objective.parallel)
    rs = many(vs) if many is not None else [obj.residual_u(v) for v in vs]
    for j, (i, v, r) in enumerate(zip(cols, vs, rs, strict=True)):
        jac[:, j] = (r - r0) / (v[i] - u[i])
    return jac


def calibrate(runs: Sequence[MeasuredRun] | MeasuredRun, free: Sequence[str | FreeParameter],
              params: Params | None = None, *, channels: Sequence[str] | None = None,
              sigma: Mapping[tuple[int, str], float] | None = None, enable: Sequence[str] = (),
              max_nfev: int = 8, diff_step: float = 0.02, ftol: float = 1e-3,
              search_evals: int = 24, search_step: float = 0.02,
              search_keys: Sequence[str] | None = None,
              objective: Objective | None = None, workers: int = 1,
              callback: Callable[[str], None] | None = None,
              jac0: np.ndarray | None = None,
              lockup_timing: bool = False) -> CalibrationResult:
    """Fit free parameters to measured runs by bounded least squares on replays.

    Parameters
    ----------
    runs : MeasuredRun or sequence of MeasuredRun
        The measurements (one or several runs, fitted together).
    free : sequence of str or FreeParameter
        Dotted keys (``"clutch.mu"``, ``"effects.line_sag.lube_fill_volume_m3"``; bounds from
        :func:`free_parameter`) or explicit :class:`FreeParameter`.
    params : Params, optional
        Start and fixed values (default: the nominal set).
    channels : sequence of str, optional
        Channels to fit (as :class:`Objective` takes them; default: the informative ones of
        each run).
    sigma : mapping, optional
        Channel weights ``(run index, channel) -> σ`` in SI (default: the start model's RMS
        residual).
    enable : sequence of str
        Effects to switch on even if none of their parameters is free.
    max_nfev : int
        Solver iterations' function evaluations (each adds ``k`` finite-difference replays).
    diff_step : float
        Finite-difference step as a fraction of each parameter's range.
    ftol : float
        Relative cost tolerance.
    search_evals : int
        Budget of the derivative-free compass search (:func:`pattern_search`) run before the
        least-squares polish (0: none). The replayed plant is piecewise (1 ms plant steps,
        valve ticks) and a time parameter (fill time, dead time, fill volume) shifts edges of
        the signals: the Gauss–Newton model of such a residual is poor once the shift exceeds
        the edge's width, and the solver stalls (``xtol``) far from the optimum.
    search_step : float
        The search's initial step, fraction of each parameter's range (halved down to
        1/8 of it).
    search_keys : sequence of str, optional
        Only these free parameters are searched, in this order (default: all).
    objective : Objective, optional
        A prepared objective (its runs, weights, free parameters and workers are used).
    workers : int
        Processes for the finite-difference Jacobian's replays (:class:`Objective`).
    callback : callable, optional
        Called with a progress line after the fit.
    jac0 : ndarray, optional
        The weighted residual's Jacobian by the normalised coordinates at the start point,
        already known (a fit of the same objective that ended there): the solver's first
        Jacobian, not replayed again. Only with ``search_evals`` 0.
    lockup_timing : bool
        Fit each clutch lock-up's timing instead of the torques' samples at it
        (:mod:`hmt_mj.diagnosis.lockup`; without ``objective`` only).

    Returns
    -------
    CalibrationResult

    Raises
    ------
    InputError
        For unknown keys, empty runs or bad bounds.
    """
    t_wall = time.perf_counter()
    runs_l = [runs] if isinstance(runs, MeasuredRun) else list(runs)
    p0 = params if params is not None else Params()
    if objective is None:
        fps = tuple(f if isinstance(f, FreeParameter) else free_parameter(p0, f) for f in free)
        objective = Objective(runs_l, p0, fps, channels=channels, sigma=sigma, enable=enable,
                              workers=workers, lockup_timing=lockup_timing)
    obj = objective
    # the Jacobians' replays in a pool of obj.workers (an objective without one: in-process)
    parallel = getattr(obj, "parallel", None)
    with parallel() if parallel is not None else contextlib.nullcontext():
        out = _calibrate(obj, search_evals, search_step, search_keys, diff_step, ftol, max_nfev,
                         t_wall, jac0 if search_evals <= 0 else None)
    if callback is not None:
        callback(f"calibrate: cost {out.cost0:.4g} -> {out.cost:.4g} in {obj.n_sims} replays")
    return out


def _calibrate(obj: Objective, search_evals: int, search_step: float,
               search_keys: Sequence[str] | None, diff_step: float, ftol: float,
               max_nfev: int, t_wall: float,
               jac0: np.ndarray | None = None) -> CalibrationResult:
    """The fit of :func:`calibrate` on its prepared objective."""
    fps = obj.free
    x0 = np.array([f.start for f in fps])
    n0 = obj.n_sims
    r0 = obj.residual(x0)
    cost0 = float(np.dot(r0, r0))
    if obj.n_sims != n0 or not obj.trace:  # the start point (maybe simulated for σ) once
        obj.trace.append(cost0)
    if not fps:
        tau = obj.tau(x0)
        return CalibrationResult(
            params=obj.params_at(x0), free=fps, x=_ro(x0), x0=_ro(x0), stderr=_ro([]),
            ci95=_ro(np.zeros((0, 2))), correlation=_ro(np.zeros((0, 0))), cost=cost0,
            cost0=cost0, cost_trace=(cost0,), n_residuals=int(r0.size), tau=tau,
            n_sims=obj.n_sims, wall_s=time.perf_counter() - t_wall, status=Status.NOTHING_FREE,
            message="no free parameter", residual=_ro(r0), jac=_ro(np.zeros((r0.size, 0))))
    u0 = np.array([f.to_u(v) for f, v in zip(fps, x0, strict=True)])
    u_start = u0
    if search_evals > 0:
        keys = [f.key for f in fps]
        dims = (list(range(len(fps))) if search_keys is None else
                [keys.index(k) for k in search_keys if k in keys])  # in search_keys' order
        # with a pool open, both directions of a coordinate replay together
        many = obj.residuals_u if getattr(obj, "pooled", False) else None
        u_start, _ = pattern_search(obj.residual_u, u0, cost0, step=search_step,
                                    max_evals=search_evals, dims=dims, fun_many=many)

    known = [jac0 if jac0 is not None and np.shape(jac0) == (r0.size, len(fps)) else None]

    def jac_fd(u: np.ndarray) -> np.ndarray:
        j, known[0] = known[0], None  # the known Jacobian only for the solver's first call
        if j is not None and np.allclose(u, u_start, rtol=0.0, atol=1e-12):
            return np.array(j, dtype=float)
        return fd_jacobian(obj, u, diff_step)

    try:
        sol = optimize.least_squares(obj.residual_u, u_start, bounds=(0.0, 1.0), method="trf",
                                     jac=jac_fd, x_scale=1.0,
                                     ftol=ftol, xtol=1e-3, gtol=1e-6, max_nfev=max_nfev)
        status = Status.CONVERGED if sol.status > 0 else Status.MAX_EVALUATIONS
        if sol.status < 0:
            status = Status.FAILED
        u, message = np.asarray(sol.x, dtype=float), str(sol.message)
        jac_u = np.asarray(sol.jac)  # the solver's Jacobian at sol.x
        res = np.asarray(sol.fun)
    except (ValueError, np.linalg.LinAlgError) as exc:
        status, message, u = Status.FAILED, str(exc), u_start
        res = obj.residual_u(u_start)
        jac_u = None
    x = np.array([f.to_x(float(v)) for f, v in zip(fps, u, strict=True)])
    if float(np.dot(res, res)) > cost0:  # never return worse than the start
        x, u, res = x0, u0, r0
        jac_u = None
        message += " (no improvement: start values kept)"
    if jac_u is None:
        # The intervals belong to the reported point: a Jacobian from another point (the
        # solver's end point, or none after a failure) would describe different values.
        jac_u = jac_fd(u)
    dxdu = np.array([f.dx_du(float(v)) for f, v in zip(fps, u, strict=True)])
    jac = jac_u / dxdu
    tau = obj.tau(x)
    layout = getattr(obj, "layout", None)  # an objective of one series has no run layout
    se_jack = run_jackknife(jac, res, layout.run) if layout is not None else None
    se, half, corr = intervals(jac, res, tau, se_min=se_jack)
    ci = np.column_stack([x - half, x + half])
    out = CalibrationResult(
        params=obj.params_at(x), free=fps, x=_ro(x), x0=_ro(x0), stderr=_ro(se), ci95=_ro(ci),
        correlation=_ro(corr), cost=float(np.dot(res, res)), cost0=cost0,
        cost_trace=tuple(obj.trace), n_residuals=int(res.size), tau=tau, n_sims=obj.n_sims,
        wall_s=time.perf_counter() - t_wall, status=status, message=message, residual=_ro(res),
        jac=_ro(jac))
    return out
