"""Diagnosis: which effects of the library explain a replay's residual, in order, if any.

Procedure (``docs/diagnosis.md`` explains the choices):

1. **Before.** Replay every run with the nominal parameters; per-channel errors and residual
   analysis (:mod:`hmt_mj.analysis.residual`). The residual weights ``σ`` (run, channel) are the
   nominal RMS residuals, fixed for every model below, so that all costs are comparable.
2. **Baseline.** Calibrate the declared parameters (default :data:`DECLARED`) alone.
3. **Screening.** Every candidate is first scored cheaply (:func:`_screen`): switched on at its
   default parameters with the declared ones at the baseline optimum, one replay of the runs and
   one more per effect parameter (its finite-difference Jacobian) give, with the baseline's own
   Jacobian for the declared parameters, a linearised bounded least-squares fit of all of them
   together; one replay at that fit's step checks it. A candidate whose predicted and checked
   in-sample gains over the baseline's cost both stay below :func:`screen_min_gain` (half the
   held-out gain the rule asks, or half the in-sample gain its ΔBIC threshold needs with the
   effect's parameters, whichever is larger) is not fitted in full, nor is one whose screen
   gain is below :data:`SCREEN_DOMINANCE` of the step's best, nor one whose parameters change
   no residual sample at all (its finite-difference columns exactly zero: a swash-plate rate
   limit on runs at constant stroke), which neither a screen nor a fit can move. The screen costs
   ``2 + k_effect`` replays of each run, a full fit ``search + nfev·(k + 1)`` (k ≈ 10).
4. **Candidates.** Every candidate that passed the screen is switched on and its key
   parameters (:func:`candidate_parameters`) are fitted together with the declared ones,
   starting from the best of the baseline optimum, the nominal values and the screen's step.
   Screen and fits run in a process pool (2 workers); the baseline's and the refits'
   finite-difference Jacobians spread their replays over the same number of processes.
5. **Cross-validation.** The samples are split in alternating time blocks (``block_s``, 0.1 s)
   into two folds. For each model and fold, the parameters are re-estimated on the other fold
   only, by one Gauss–Newton step from the full-data optimum (with the Jacobian already at
   hand), and the model is *simulated* at them; the held-out fold's weighted sum of squares is
   the held-out error. ``gain_cv = 1 − H_candidate / H_baseline``.
6. **Information criteria.** ``AIC = m_eff·ln(S/m) + 2k``, ``BIC = m_eff·ln(S/m) + k·ln m_eff``
   with ``S`` the weighted cost of the full fit, ``m`` the number of residual samples and
   ``m_eff = m/τ`` (``τ`` the baseline residual's integrated autocorrelation time): the
   penalty counts the extra parameters against the *effective* number of independent samples.
7. **Ranking and decision.** Candidates are ranked by ``gain_cv``. The best is accepted only if
   all of :data:`RULE` hold: held-out gain ≥ 5 %, ``ΔBIC = BIC − BIC_baseline ≤ −10``, and a
   held-out-independent check that the effect acts where it claims: the weighted sum of
   squares (the fit's weights ``1/σ²``) over its own ``outputs`` channels (the channels it says
   it changes most) falls by ≥ 20 % against the baseline. Otherwise nothing is accepted, and
   the report describes the residual's signature. A fit that is ill-conditioned (condition
   number > ``RULE["max_cond"]``) or leaves an effect parameter at a bound or unidentified is
   ranked after every well-posed one and never accepted.
8. **Stability.** The best candidate is accepted only if it is selected in at least 80 % of
   time-block bootstrap resamples of the runs (:func:`inclusion_frequency`).
9. **Forward selection.** An accepted effect joins the baseline (its parameters refitted with
   the declared ones) and the remaining candidates are screened, fitted and ranked again
   against it, until none passes or :data:`MAX_EFFECTS` are accepted; a **masking check** then
   refits the final set without each effect and drops one the others explain as well.
10. **What the library lacks.** Lines left in the final residual, locked to a shaft's rotation
    or at a fixed frequency, are named by shaft, order and amplitude (:func:`residual_lines`).

Every fit (baseline and candidates) starts with a derivative-free compass search
(:func:`hmt_mj.diagnosis.calibrate.pattern_search`) before the least-squares polish: time parameters
shift signal edges, and Gauss–Newton alone stalls far from their optimum.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import multiprocessing as mp
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hmt_mj.analysis.orders import SHAFTS, find_order_lines_runs
from hmt_mj.analysis.residual import (
    WINDOWS,
    ChannelResidual,
    analyse,
    decimate,
    ljung_box,
    shift_time,
)
from hmt_mj.diagnosis import lockup
from hmt_mj.diagnosis.calibrate import (
    CalibrationResult,
    FreeParameter,
    Objective,
    calibrate,
    can_fork,
    evidence,
    fd_jacobian,
    findings,
    free_parameter,
    informative_channels,
    set_values,
)
from hmt_mj.diagnosis.replay import (
    FIT_CHANNELS,
    OUTPUT_CHANNELS,
    ChannelError,
    compare,
    fit_si_name,
    replay,
    span_floor,
)
from hmt_mj.errors import InputError, SimulationError
from hmt_mj.io.measurement import MeasuredRun
from hmt_mj.params import Params
from hmt_mj.plant.effects import effect_class, names
from hmt_mj.units import display_name, display_unit

__all__ = [
    "DECLARED",
    "DECLARED_DRAG_REL",
    "DECLARED_DRIVE_REL",
    "DECLARED_INERTIA_REL",
    "EVIDENCE_MIN_SHARE",
    "MAX_EFFECTS",
    "RESAMPLES",
    "RULE",
    "SCREEN_MIN_GAIN",
    "SCREEN_TOP",
    "SCREEN_DOMINANCE",
    "screen_min_gain",
    "Candidate",
    "Diagnosis",
    "Step",
    "candidate_parameters",
    "condition_number",
    "declared_parameter",
    "diagnose",
    "evidence_groups",
    "evidence_window_span",
    "fit_channels",
    "fit_evidence",
    "inclusion_frequency",
    "residual_lines",
]

DECLARED: tuple[str, ...] = ("clutch.mu", "clutch.fill_time_s", "clutch.a_dis_s",
                             "hsu.leakage_m3_s_pa", "clutch.a_eng_s", "losses.hsu_pump_eta_hm",
                             "losses.hsu_motor_eta_hm", "losses.mesh_eta_planetary",
                             "losses.drag_input_nm_s_rad")
"""Declared parameters calibrated with every model (the baseline's free set).

The clutch's friction, fill, rise and dump, the HSU's leakage and its two mechanical-hydraulic
efficiencies, and the split of the mechanical losses into a part that grows with the load (the
planetary's mesh efficiency, which the power of every range passes) and a part that does not
(the input shaft's drag, which at the bench's constant input speed also stands for the charge
pump's torque): the declared physics that sub-shift runs at two loads identify
(docs/diagnosis.md, "The independent bench without effects"). The split needs the replay's PI
drive: with the former proportional one, the replayed input speed's sensor noise hid it and the
drags traded against the efficiencies. The other drags, the other meshes and the kissing
pressure stay at their declared values: sub-shift runs do not separate them from these (freed as
well, the range gears' mesh efficiency took a ±6 % interval and moved the leakage coefficient's
interval off its true value on shared/bench-cases/none; the e_p and m_R gears' were not
identified at all)."""

DECLARED_DRAG_REL: tuple[float, float] = (0.25, 8.0)
"""Bounds of a declared viscous drag relative to its nominal value: the nominal drags are
orders of magnitude (``LossParams``), not measurements (the other declared parameters get
0.5-2×, :func:`hmt_mj.diagnosis.calibrate.free_parameter`)."""


DECLARED_INERTIA_REL: tuple[float, float] = (0.25, 4.0)
"""Bounds of a declared shaft inertia (``inertia.*``, not in :data:`DECLARED`; a user adds one,
``hmt-mj diagnose --declare inertia.motor_kgm2``) relative to its nominal value: the nominal
inertias are assumptions, the paper gives none (PHYSICS.md §3.2)."""


DECLARED_DRIVE_REL: tuple[float, float] = (0.2, 5.0)
"""Bounds of a declared gain of the bench's speed loop (``drive.speed_gain_nm_s_rad``,
``drive.integral_gain_nm_rad``; not in :data:`DECLARED`, a user adds them with ``hmt-mj
diagnose --declare``) relative to its nominal value: the nominal gains are assumptions
(``DriveParams``), and on shared/bench-cases the integral gain comes out at 0.35-0.4× nominal
(docs/diagnosis.md, "The bench's speed loop")."""


def declared_parameter(params: Params, key: str) -> FreeParameter:
    """The :class:`FreeParameter` of one declared parameter.

    A viscous drag gets :data:`DECLARED_DRAG_REL`, a shaft inertia :data:`DECLARED_INERTIA_REL`,
    a gain of the speed loop :data:`DECLARED_DRIVE_REL`; the others ``free_parameter``'s
    defaults.
    """
    if key.startswith("losses.drag_"):
        return free_parameter(params, key, rel=DECLARED_DRAG_REL)
    if key.startswith("inertia."):
        return free_parameter(params, key, rel=DECLARED_INERTIA_REL)
    if key in ("drive.speed_gain_nm_s_rad", "drive.integral_gain_nm_rad"):
        return free_parameter(params, key, rel=DECLARED_DRIVE_REL)
    return free_parameter(params, key)


RULE: Mapping[str, float] = {"min_gain_cv": 0.05, "max_delta_bic": -10.0,
                             "min_output_gain": 0.20, "min_inclusion": 0.80, "max_cond": 1e4}
"""Acceptance thresholds: held-out gain, BIC difference to the baseline, own-channel gain,
share of the time-block resamples that select it (:func:`inclusion_frequency`), condition
number of the fit (:func:`condition_number`; at 1e4 a relative residual perturbation of 1e-3
can move the parameters by 10 % along the worst direction). An effect parameter at a bound or
with an infinite interval also fails it."""

MAX_EFFECTS = 3
"""Forward selection stops after this many accepted effects."""

RESAMPLES = 200
"""Time-block bootstrap resamples of the stability check."""

MAX_EFFECT_PARAMS = 3
"""At most this many parameters of an effect are fitted."""

SCREEN_STEPS = 3
"""Chord steps of a candidate's screen (the Jacobian kept, one replay of each run per step)."""

SCREEN_TOP = 4
"""At most this many candidates of a step are fitted in full: those whose screens gained the
most (two rounds of the 2-worker pool). The tests check on every synthetic and bench case that
the true effect was among them (it is then ranked and accepted)."""

SCREEN_DOMINANCE = 0.25
"""A candidate is fitted in full only if its screen's gain reaches this share of the step's best
screen gain. The full fit of a candidate gained at most about twice its screen's in-sample gain
as held-out gain on the bench cases (open-clutch drag 15.4 % -> 18.2 %, driveline compliance
8.1 % -> 16.1 %, sensor lag 10.3 % -> 15.4 %, against line sag's 71.8 % -> 73.5 % on
``bench-cases/line_sag+clutch_drag``), so one at a quarter of the leader's cannot outrank it;
the stability check's rivals are the candidates that could. The tests check on every synthetic
and bench case that the true effect was fitted."""

SCREEN_RECHECK = 0.5
"""A later step's screen, made with the candidate's own-parameter Jacobian of its first screen,
is made again with fresh columns if its gain reaches this share of the gain the candidate
needs (:func:`screen_min_gain`); below it the kept columns' verdict stands (not fitted). On
``bench-cases/line_sag+clutch_drag`` (three runs) the hopeless screens of steps 2 and 3 then
cost two replays of each run and their chord steps instead of 2 + k."""

SCREEN_MIN_GAIN = 0.025
"""In-sample gain over the baseline's cost a candidate's screen must predict (or its checked
step reach) to be fitted in full: half the held-out gain :data:`RULE` asks."""


def screen_min_gain(k: int, m_eff: float) -> float:
    """In-sample gain a screen must reach for a candidate with ``k`` effect parameters.

    Half of each gain the rule asks: :data:`SCREEN_MIN_GAIN` (half the held-out gain), and half
    the in-sample gain at which ``ΔBIC = m_eff·ln(1 − g) + k·ln(m_eff)`` reaches
    ``RULE["max_delta_bic"]``, ``g_bic = 1 − exp((ΔBIC_max − k·ln m_eff)/m_eff)``. On a short
    single run (m_eff ≈ 70) that is 9 % for one parameter and 14 % for three: a fit that cannot
    reach the BIC threshold is not paid for; on three runs (m_eff ≈ 200–400) the held-out term
    decides.
    """
    g_bic = 1.0 - math.exp((RULE["max_delta_bic"] - k * math.log(max(m_eff, 1.0)))
                           / max(m_eff, 1.0))
    return max(SCREEN_MIN_GAIN, 0.5 * g_bic)


def candidate_parameters(name: str, params: Params) -> list[FreeParameter]:
    """The key parameters of effect ``name`` to fit, with their bounds.

    An effect class may name them in ``fit_params`` (a tuple of field names); otherwise the
    first :data:`MAX_EFFECT_PARAMS` numeric fields of its ``Params`` that carry ``lo`` or ``hi``
    metadata are used. Bounds: the field's default × [0.25, 4], intersected with its metadata
    (logarithmic scale for positive defaults); a zero default uses the metadata bounds.
    """
    cls = effect_class(name)
    fields = {f.name: f for f in dataclasses.fields(cls.Params)}
    keys = list(getattr(cls, "fit_params", ()) or ())
    if not keys:
        for f in fields.values():
            meta = f.metadata
            if f.name == "enabled" or not meta or meta.get("integer"):
                continue
            if f.default is dataclasses.MISSING or isinstance(f.default, bool | tuple | str):
                continue
            if meta.get("lo") is None and meta.get("hi") is None:
                continue
            keys.append(f.name)
            if len(keys) == MAX_EFFECT_PARAMS:
                break
    out = []
    for k in keys:
        fp = free_parameter(params, f"effects.{name}.{k}", rel=(0.25, 4.0))
        if fp.lo > 0 and not fp.log:
            fp = dataclasses.replace(fp, log=True)
        out.append(fp)
    return out


# --------------------------------------------------------------------------------------------
# Worker side
# --------------------------------------------------------------------------------------------

_CTX: dict[str, Any] = {}
"""Context shared with forked workers (runs and parameters are not picklable)."""


def _folds(obj: Objective, block_s: float) -> np.ndarray:
    t = obj.layout.t_s
    starts = np.array([float(r.time_s[0]) for r in obj.runs])[obj.layout.run]
    return (np.floor((t - starts) / block_s).astype(int) % 2)


def _blocks(obj: Objective, block_s: float) -> np.ndarray:
    """Index of each residual element's time block (``block_s`` long, counted per run)."""
    t = obj.layout.t_s
    starts = np.array([float(r.time_s[0]) for r in obj.runs])[obj.layout.run]
    key = obj.layout.run.astype(np.int64) * 1_000_000 + np.floor((t - starts) / block_s)
    return np.unique(key.astype(np.int64), return_inverse=True)[1].ravel()


def _heldout(obj: Objective, cal: CalibrationResult,
             folds: np.ndarray) -> tuple[list[float], np.ndarray]:
    """Held-out cost of each fold at the one-step training-fold parameters.

    Also returns every element's held-out squared residual (each element is held out in
    exactly one fold), which the stability check resamples.
    """
    h = np.full(folds.size, np.inf)
    lo = np.array([f.lo for f in cal.free])
    hi = np.array([f.hi for f in cal.free])
    xs = []
    for f in (0, 1):
        train = folds != f
        if cal.jac.shape[1]:
            j, r = cal.jac[train], cal.residual[train]
            jtj = j.T @ j
            lam = 1e-6 * float(np.trace(jtj)) / max(jtj.shape[0], 1)
            step = np.linalg.lstsq(jtj + lam * np.eye(jtj.shape[0]), -j.T @ r, rcond=1e-10)[0]
            # a trust region of 10 % of each range: an ill-conditioned direction must not
            # throw the fold estimate across the box (the step is a local estimate)
            step = np.clip(step, -0.1 * (hi - lo), 0.1 * (hi - lo))
            x_f = np.clip(np.asarray(cal.x) + step, lo, hi)
        else:
            x_f = np.asarray(cal.x)
        xs.append(x_f)
    out = []
    for f, res in zip((0, 1), obj.residuals(xs), strict=True):  # the two folds together
        if res is None:
            out.append(math.inf)
            continue
        h[folds == f] = res[folds == f] ** 2
        out.append(float(np.sum(h[folds == f])))
    return out, h


def condition_number(jac: np.ndarray) -> float:
    """Condition number of the column-normalised Jacobian (1 for orthogonal columns).

    Each column is scaled to unit norm first, so that the number measures how nearly the
    parameters' effects on the residual are linearly dependent, not their units. A zero
    column (a parameter the runs do not inform at all: a clutch's friction in a stroke test)
    is left out: its interval is infinite, which the findings report on their own. ``inf``
    for linearly dependent columns.
    """
    if jac.ndim != 2 or jac.shape[1] == 0:
        return 1.0
    norms = np.linalg.norm(jac, axis=0)
    live = norms > 0.0
    if not np.any(live):
        return 1.0
    sv = np.linalg.svd(jac[:, live] / norms[live], compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else math.inf


def _model(effects: Sequence[str]) -> tuple[Params, list[FreeParameter]]:
    """The baseline of a forward-selection step: the declared parameters and ``effects``.

    The effects are switched on at their current values (``_CTX["values"]``) and their key
    parameters (:func:`candidate_parameters`) join the declared ones as free parameters, every
    one starting at its current value.
    """
    ctx = _CTX
    vals = ctx["values"]
    free = [dataclasses.replace(f, start=vals[f.key]) for f in ctx["declared0"]]
    for e in effects:
        free += [dataclasses.replace(f, start=vals.get(f.key, f.start))
                 for f in candidate_parameters(e, ctx["p0"])]
    base = set_values(ctx["p0"], {f.key: f.start for f in free}, enable=tuple(effects))
    return base, free


def _fit_model(name: str | None, x_screen: Mapping[str, float] | None = None,
               effects: Sequence[str] | None = None,
               jac0: np.ndarray | None = None) -> dict[str, Any]:
    """Fit one model (``None``: the baseline) and cross-validate it; plain-data result.

    ``x_screen``: the screen's step for candidate ``name`` (key -> value), a third start.
    ``effects``: the baseline's effects (default: the ones accepted so far); the masking check
    refits the final set without one of them. ``jac0``: the Jacobian at the start, known from
    the fit that ended there (the refit of an accepted candidate; no compass search).
    """
    ctx = _CTX
    t0 = time.perf_counter()
    if effects is None:
        base: Params = ctx["base"]
        declared: list[FreeParameter] = list(ctx["declared"])
    else:
        base, declared = _model(effects)
    enable: tuple[str, ...] = ()
    if name is not None:
        base = set_values(base, ctx["x_base"], enable=(name,))
        declared = [dataclasses.replace(f, start=ctx["x_base"][f.key]) for f in declared]
        free = declared + candidate_parameters(name, base)
        enable = (name,)
    else:
        free = declared
    out: dict[str, Any] = {"name": name, "ok": False}
    try:
        # the declared-only baseline starts at the nominal values: its replays there are the
        # nominal ones, already made
        nominal = (ctx.pop("nominal_results", None)
                   if name is None and effects is None and not ctx["effects"] else None)
        obj = _objective(base, free, enable=enable, workers=ctx["workers"],
                         start_results=nominal)
        if name is not None or x_screen is not None:
            # the declared parameters start where the baseline ended, unless their nominal
            # values fit better with the effect in: the baseline's optimum may have moved a
            # declared parameter far to mimic the effect (a fill time stretched to the late
            # kiss a sagging line makes), from where the joint fit does not come back
            # (and the screen's linearised step, where it did better than both; a masking
            # refit has only that one: the screen of its set in an earlier step)
            starts = [np.array([f.start for f in free])]
            if name is not None:
                starts += _restarts(name, base, free)
            if x_screen is not None:
                starts.append(np.array([x_screen.get(f.key, f.start) for f in free]))
            with obj.parallel():
                costs = [float(r @ r) if r is not None else math.inf
                         for r in obj.residuals(starts)]
            if not math.isfinite(costs[0]):
                raise SimulationError(f"the start of {name or _label(effects or ())} failed "
                                      "to replay")
            best = int(np.argmin(costs))
            if best:
                free = [dataclasses.replace(f, start=float(v))
                        for f, v in zip(free, starts[best], strict=True)]
                n_sims = obj.n_sims
                kept = obj
                obj = _objective(base, free, enable=enable, workers=ctx["workers"])
                obj.n_sims += n_sims  # the start evaluations are counted
                obj.adopt(kept)  # the same model: its evaluations hold (the new start's too)
        # the compass search: every free parameter, a candidate's own ones first (the declared
        # ones start at the baseline's optimum, which may have compensated for the effect)
        keys = sorted((f.key for f in free), key=lambda k: not k.startswith("effects."))
        with obj.parallel():  # in the main process: the replays in a pool (Objective.workers)
            cal = calibrate(ctx["runs"], free, base, objective=obj, max_nfev=ctx["max_nfev"],
                            diff_step=ctx["diff_step"], search_evals=ctx["search_evals"],
                            search_keys=keys, jac0=jac0)
            folds = _folds(obj, ctx["block_s"])
            held, h_el = _heldout(obj, cal, folds)
            results = obj.simulate(cal.x)  # the fitted model's signals, for its error table
        if name is None:  # the screen linearises around the baseline optimum
            ctx["base_jac_u"] = cal.jac_u()
            ctx["base_cost"] = cal.cost
        out["evidence"] = fit_evidence(obj, cal)
        blk = _blocks(obj, ctx["block_s"])
        nb, nch = int(blk.max()) + 1, len(obj.layout.channel)
        fit_blocks = np.bincount(blk * nch + obj.layout.chan, weights=cal.residual ** 2,
                                 minlength=nb * nch).reshape(nb, nch)
        block_run = np.zeros(nb, dtype=int)
        block_run[blk] = obj.layout.run  # a block lies within one run
        errors = [[e.to_dict() for e in compare(r, res)]
                  for r, res in zip(obj.runs, results, strict=True)]
        out.update(ok=True, keys=list(cal.names), x=cal.x.tolist(), x0=cal.x0.tolist(),
                   stderr=cal.stderr.tolist(), ci95=cal.ci95.tolist(),
                   units=[f.unit for f in cal.free], bounds=[[f.lo, f.hi] for f in cal.free],
                   limits=[[f.lo_limit, f.hi_limit] for f in cal.free],
                   cost=cal.cost, cost0=cal.cost0, m=cal.n_residuals, tau=cal.tau,
                   status=cal.status.value, message=cal.message, heldout=held,
                   errors=errors, n_sims=obj.n_sims, trace=list(cal.cost_trace),
                   cond=condition_number(cal.jac_u()),
                   held_blocks=np.bincount(blk, weights=h_el, minlength=nb),
                   fit_blocks=fit_blocks, block_run=block_run,
                   block_channels=list(obj.layout.channel), jac_u=cal.jac_u(),
                   effects=list(effects) if effects is not None else list(ctx["effects"]))
    except (SimulationError, InputError, ValueError, np.linalg.LinAlgError) as exc:
        out["message"] = f"{type(exc).__name__}: {exc}"
    out["wall_s"] = time.perf_counter() - t0
    return out


EVIDENCE_MIN_SHARE = 0.02
"""Groups below this share of a parameter's information are left out of its evidence table."""


def _objective(base: Params, free: Sequence[FreeParameter], **kw: Any) -> Objective:
    """The diagnosis' objective of ``free`` on ``base``, the rest of its arguments from ``kw``.

    The runs, channels, weights and lock-up treatment are the diagnosis in progress' (``_CTX``).
    """
    ctx = _CTX
    return Objective(ctx["runs"], base, free, channels=ctx["channels"], sigma=ctx["sigma"],
                     lockup_timing=ctx["lockup_timing"], **kw)


def evidence_groups(obj: Objective) -> dict[tuple[str, str, str], np.ndarray]:
    """``(run, channel, window)`` -> mask of ``obj``'s residual elements.

    The windows are :data:`hmt_mj.analysis.residual.WINDOWS` on each run's shift command
    (:func:`hmt_mj.analysis.residual.shift_time`), the samples before the first window counted
    in it; a run without a shift command is one window, ``"run"``.
    """
    lay = obj.layout
    out = {}
    for k, run in enumerate(obj.runs):
        in_run = lay.run == k
        t0 = shift_time(run)
        window = np.full(lay.t_s.size, "run" if t0 is None else WINDOWS[0][0], dtype=object)
        if t0 is not None:
            for w, a, _ in WINDOWS[1:]:  # contiguous, in order: each start ends the one before
                window[lay.t_s - t0 >= a] = w
        for ci, c in enumerate(lay.channel):
            of_chan = in_run & (lay.chan == ci)
            for w in dict.fromkeys(window[of_chan]):
                out[(run.name, c, str(w))] = of_chan & (window == w)
    return out


def evidence_window_span(window: str) -> str:
    """``window`` of :func:`evidence_groups` with its span from the shift command, for reading.

    The first window holds every sample before its end, the last every sample from its start.
    """
    spans = {w: f"{w} ({a:+.1f}…{b:+.1f} s)" for w, a, b in WINDOWS[1:-1]}
    spans[WINDOWS[0][0]] = f"{WINDOWS[0][0]} (< {WINDOWS[0][2]:+.1f} s)"
    spans[WINDOWS[-1][0]] = f"{WINDOWS[-1][0]} (≥ {WINDOWS[-1][1]:+.1f} s)"
    return spans.get(window, window)


def fit_evidence(obj: Objective, cal: CalibrationResult) -> list[dict[str, Any]]:
    """A fit's :func:`hmt_mj.diagnosis.calibrate.evidence` by run, channel and window.

    One row per fitted parameter and group with at least :data:`EVIDENCE_MIN_SHARE` of its
    information: ``parameter``, ``run``, ``channel``, ``window``, ``share``, ``pull`` (SI),
    ``pull_rel``. No replay: the fit's Jacobian and residual.
    """
    rows = evidence(cal.jac, cal.residual, cal.x, cal.names, evidence_groups(obj),
                    min_share=EVIDENCE_MIN_SHARE)
    for r in rows:
        r["run"], r["channel"], r["window"] = r.pop("group")
    return rows


def _restarts(name: str, base: Params, free: Sequence[FreeParameter]) -> list[np.ndarray]:
    """Starts of candidate ``name``'s ``free`` parameters besides their ``start`` values.

    ``base`` is the baseline's model with the effect switched on; ``free`` starts at the
    step's baseline optimum. The declared parameters at their nominal values
    (``_CTX["declared"]``'s starts); and, if the effect says which declared values compensate
    for it (:meth:`hmt_mj.plant.effects.Effect.compensated`), the baseline's optimum with
    those values: the model the baseline was, at the runs' operating point, now with the
    effect in it. The effect's own parameters stay at their starts; every value is kept in
    its bounds. Each start costs one replay of every run.
    """
    ctx = _CTX
    alts = [{f.key: f.start for f in ctx["declared"]}]
    comp = effect_class(name).compensated(base, ctx["runs"])
    if comp:
        alts.append({k: v for k, v in comp.items() if k in ctx["x_base"]})
    return [np.array([min(max(x.get(f.key, f.start), f.lo), f.hi) for f in free])
            for x in alts]


def _screen(name: str) -> dict[str, Any]:
    """Cheap score of one candidate: a linearised fit around the baseline optimum.

    The effect is switched on at its default parameters and the declared ones at the baseline's
    optimum (one replay of every run); the effect parameters' finite-difference Jacobian (one
    replay each) and the baseline's Jacobian of the declared parameters give the linearised
    residual ``r0 + J·Δu``, minimised over the box by :func:`scipy.optimize.lsq_linear`; a
    replay at ``u0 + Δu`` checks it, and up to :data:`SCREEN_STEPS` chord steps (the same
    Jacobian, the residual re-evaluated) follow while they improve. ``predicted`` is the first
    linearised gain, ``checked`` the best replayed one, ``gain`` the larger, all in-sample and
    against the baseline's cost.
    """
    from scipy import optimize

    ctx = _CTX
    t0 = time.perf_counter()
    out: dict[str, Any] = {"name": name, "ok": False, "gain": -math.inf, "predicted": -math.inf,
                           "checked": -math.inf, "n_sims": 0}
    try:
        base = set_values(ctx["base"], ctx["x_base"], enable=(name,))
        declared = [dataclasses.replace(f, start=ctx["x_base"][f.key]) for f in ctx["declared"]]
        own = candidate_parameters(name, base)
        free = declared + own
        obj = _objective(base, free, enable=(name,))
        u0 = np.array([f.to_u(f.start) for f in free])
        r0 = obj.residual_u(u0)
        # or from the step's starting values of the declared parameters (the nominal ones in
        # the first step), if the effect fits better there: the baseline may have moved a
        # declared parameter far to mimic the effect (a leakage coefficient inflated to stand
        # for a leakage that grows with pressure), and adding the effect on top of that is a
        # start the linearised steps do not come back from (one replay more); or from the
        # declared values the effect names to make up for it (Effect.compensated, one more)
        for x_alt in _restarts(name, base, free):
            u_n = np.array([f.to_u(float(v)) for f, v in zip(free, x_alt, strict=True)])
            if not np.allclose(u_n, u0):
                r_n = obj.residual_u(u_n)
                if float(r_n @ r_n) < float(r0 @ r0):
                    u0, r0 = u_n, r_n
        s_base = float(ctx["base_cost"])

        def chords(j_own: np.ndarray) -> tuple[float, float, np.ndarray]:
            """Chord steps: the Jacobian kept, the residual re-evaluated (one replay each)."""
            jac = np.hstack([ctx["base_jac_u"], j_own])
            u, r, s_best, pred = u0, r0, float(r0 @ r0), -math.inf
            u_best = u0
            for _ in range(SCREEN_STEPS):
                lin = optimize.lsq_linear(jac, -r, bounds=(-u, 1.0 - u), lsmr_tol="auto")
                if not math.isfinite(pred):
                    pred = 1.0 - float(np.sum((r + jac @ lin.x) ** 2)) / s_base
                u_n = np.clip(u + lin.x, 0.0, 1.0)
                r_n = obj.residual_u(u_n)
                s_n = float(r_n @ r_n)
                if s_n >= s_best:
                    break
                u, r, s_best, u_best = u_n, r_n, s_n, u_n
            return pred, s_best, u_best

        # the effect's own columns: in a later step first the ones of its first screen (the
        # declared ones always from the step's baseline); if that screen's gain comes within
        # SCREEN_RECHECK of the gain the candidate needs, it is screened again with fresh
        # columns, exactly as in its first screen, so that a candidate that may be fitted is
        # screened (and started) the same way whatever the step
        kept = ctx["own_jac"].get(name)
        need = screen_min_gain(len(own), ctx["m_eff"])
        pred = -math.inf
        if kept is not None and kept.shape == (r0.size, len(own)):
            pred, s_best, u_best = chords(kept)
            out["kept_jacobian"] = True
        j_own = kept
        if kept is None or max(pred, 1.0 - s_best / s_base) >= SCREEN_RECHECK * need:
            j_own = fd_jacobian(obj, u0, ctx["diff_step"],
                                columns=range(len(declared), len(free)))
            if kept is None:
                out["own_jac"] = j_own
            out["kept_jacobian"] = False
            pred, s_best, u_best = chords(j_own)
        # parameters that change no residual sample: the linearised gain is the declared
        # parameters' alone, and a full fit could not move them either (zero gradient)
        out["inert"] = bool(not np.any(j_own))
        checked = 1.0 - s_best / s_base
        x1 = {f.key: f.to_x(float(v)) for f, v in zip(free, u_best, strict=True)}
        out.update(ok=True, predicted=pred, checked=checked, gain=max(pred, checked),
                   k=len(own),
                   start_gain=1.0 - float(r0 @ r0) / s_base,
                   x=x1 if s_best < float(r0 @ r0) else None, n_sims=obj.n_sims)
    except (SimulationError, InputError, ValueError, np.linalg.LinAlgError) as exc:
        out["message"] = f"{type(exc).__name__}: {exc}"
    out["wall_s"] = time.perf_counter() - t0
    return out


# --------------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class Candidate:
    """One candidate effect, fitted and scored.

    Attributes
    ----------
    name : str
        Effect name (as the library names it).
    parameters : list of dict
        Fitted parameters: key, value, stderr, ci95, unit, start, bounds, limits (whether
        each bound is the end of the physically valid range).
    cost : float
        Weighted cost of the full fit.
    heldout : float
        Held-out weighted cost (sum over both folds).
    gain_cv : float
        ``1 − heldout / heldout_baseline``.
    aic, bic : float
        Information criteria; ``delta_bic`` is BIC minus the baseline's.
    output_gain : float
        Relative fall, against the baseline, of the weighted sum of squares (weights ``1/σ²``
        as in the fit) over the effect's own output channels and every run.
    outputs : tuple of str
        The effect's declared output channels.
    errors : list of list of dict
        Per run, per channel errors of the fitted model.
    accepted : bool
        Whether the decision rule accepted it.
    reasons : list of str
        Which rule failed (empty if it passed).
    n_sims, wall_s : int, float
        Replays and wall time spent (the full fit; the screen's are in ``screen``).
    ok : bool
        False if the fit failed (``message`` says why).
    screen : dict
        The screen's result (:func:`_screen`): ``predicted`` and ``checked`` in-sample gains,
        ``gain`` (the larger), ``passed``, ``n_sims``, ``wall_s``.
    fitted : bool
        False for a candidate the screen kept from the full fit (its scores are NaN).
    cond : float
        Condition number of the fit's column-normalised Jacobian (:func:`condition_number`).
    inclusion : float
        Share of the time-block resamples in which this candidate is the best and passes the
        rule (:func:`inclusion_frequency`); NaN where not examined (only a round's best
        candidate that passes the rest of the rule is).
    step : int
        The forward-selection round (0: against the declared-only baseline).
    evidence : list of dict
        Where each fitted parameter's information comes from, by run, channel and shift-locked
        window, and which way each part pulls it (:func:`fit_evidence`; empty for a candidate
        the screen kept from the full fit).
    """

    name: str
    parameters: list[dict[str, Any]]
    cost: float
    heldout: float
    gain_cv: float
    aic: float
    bic: float
    delta_bic: float
    output_gain: float
    outputs: tuple[str, ...]
    errors: list[list[dict[str, Any]]] = field(repr=False)
    accepted: bool = False
    reasons: list[str] = field(default_factory=list)
    n_sims: int = 0
    wall_s: float = 0.0
    ok: bool = True
    message: str = ""
    screen: dict[str, Any] = field(default_factory=dict)
    fitted: bool = True
    cond: float = math.nan
    inclusion: float = math.nan
    step: int = 0
    evidence: list[dict[str, Any]] = field(default_factory=list, repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (per-channel errors included)."""
        return {"name": self.name, "parameters": self.parameters, "gain_cv": self.gain_cv,
                "delta_bic": self.delta_bic, "aic": self.aic, "bic": self.bic,
                "cost": self.cost, "heldout": self.heldout, "output_gain": self.output_gain,
                "outputs": list(self.outputs), "accepted": self.accepted,
                "reasons": self.reasons, "ok": self.ok, "message": self.message,
                "n_sims": self.n_sims, "wall_s": self.wall_s, "fitted": self.fitted,
                "cond": self.cond, "inclusion": self.inclusion, "step": self.step,
                "screen": {k: v for k, v in self.screen.items() if k != "x"},
                "evidence": [dict(r) for r in self.evidence]}


@dataclass(frozen=True, kw_only=True)
class Step:
    """One step of the forward selection.

    Attributes
    ----------
    index : int
        0 for the declared-only baseline, k after k accepted effects.
    effects : tuple of str
        The effects in this step's baseline, in the order accepted.
    baseline : Candidate
        This step's baseline fit (the declared parameters and ``effects``).
    ranking : tuple of Candidate
        The remaining candidates ranked against it (empty after the last accepted effect when
        the selection stopped at :data:`MAX_EFFECTS` or ran out of candidates).
    accepted : str or None
        The effect accepted in this step.
    """

    index: int
    effects: tuple[str, ...]
    baseline: Candidate
    ranking: tuple[Candidate, ...]
    accepted: str | None

    def channel_rms(self, runs: Sequence[str]) -> list[dict[str, Any]]:
        """Per run and channel: the RMS error of this step's baseline (display units)."""
        rows = []
        for k, name in enumerate(runs):
            for e in self.baseline.errors[k]:
                f, u = display_unit(e["channel"])
                rows.append({"run": name, "channel": e["channel"], "unit": u,
                             "rms": e["rms"] * f})
        return rows

    def to_dict(self, runs: Sequence[str]) -> dict[str, Any]:
        """JSON-ready: the step's model, its channel errors and the ranking against it."""
        return {"index": self.index, "label": self.baseline.name,
                "effects": list(self.effects), "accepted": self.accepted,
                "baseline": self.baseline.to_dict(), "channels": self.channel_rms(runs),
                "ranking": [c.to_dict() for c in self.ranking]}


@dataclass(frozen=True, kw_only=True)
class Diagnosis:
    """The outcome of :func:`diagnose`.

    Attributes
    ----------
    runs : tuple of str
        Run names.
    accepted : tuple of str
        The accepted effects, in the order the forward selection found them (empty: none);
        the masking check's drops are not in it.
    steps : tuple of Step
        Every forward-selection step: its baseline (declared-only first, then with each
        accepted effect added), its channel errors and its ranking.
    masked : tuple of dict
        Effects accepted in a step but dropped by the masking check (``name``, ``reasons``,
        ``gain_cv``, ``delta_bic``, ``without``: the set that explains the data without it).
    ranking : tuple of Candidate
        The first step's candidates (against the declared-only baseline), best first.
    baseline : Candidate
        The declared-only calibration (name ``"(declared only)"``).
    params_after : Params
        The calibrated parameters (with the accepted effects switched on).
    before, after : list of list of ChannelError
        Per run, the nominal model's and the final model's channel errors.
    residual_before, residual_after : list of dict
        Per run, channel -> :class:`~hmt_mj.analysis.residual.ChannelResidual`.
    results_before, results_after : list of RunResult
        The replays.
    summary : str
        Plain-language verdict.
    wall_s : float
        Wall time, s.
    """

    runs: tuple[str, ...]
    accepted: tuple[str, ...]
    ranking: tuple[Candidate, ...]
    baseline: Candidate
    params_after: Params
    before: list[list[ChannelError]]
    after: list[list[ChannelError]]
    residual_before: list[dict[str, ChannelResidual]] = field(repr=False)
    residual_after: list[dict[str, ChannelResidual]] = field(repr=False)
    results_before: list[Any] = field(repr=False)
    results_after: list[Any] = field(repr=False)
    measured: list[MeasuredRun] = field(repr=False)
    channels: tuple[str, ...] = ()
    summary: str = ""
    wall_s: float = 0.0
    workers: int = 1
    replays: dict[str, int] = field(default_factory=dict)
    """Replays of single runs spent per stage: ``nominal``, ``baseline``, ``screen``, ``fit``
    (the full candidate fits), ``refit`` (each new baseline after an accepted effect),
    ``masking``, ``final``; summed over the steps."""
    steps: tuple[Step, ...] = ()
    masked: tuple[dict[str, Any], ...] = ()
    masking: tuple[dict[str, Any], ...] = ()
    """Every check of the masking check, round by round: ``name``, ``without`` (the reduced
    set), ``reasons`` (the rule it fails against it; empty: it stays), ``gain_cv``,
    ``delta_bic``, ``output_gain``, ``n_sims`` (the reduced model's replays) and ``reused``
    (the reduced model was fitted on the way and taken from there)."""
    lines: tuple[dict[str, Any], ...] = ()
    """Spectral lines left in the final residual (:func:`residual_lines`): what the library
    does not hold, named by shaft and order."""
    findings: tuple[str, ...] = ()
    """What the declared-parameter baseline says about the declared physics: every declared
    parameter that ended at a bound or whose interval is infinite
    (:func:`hmt_mj.diagnosis.calibrate.findings`). The ranking is built on that baseline."""

    def channel_table(self) -> list[dict[str, Any]]:
        """Per run and channel: error before and after (RMS, NRMS, NCCP), display units."""
        rows = []
        for k, name in enumerate(self.runs):
            after = {e.channel: e for e in self.after[k]}
            for b in self.before[k]:
                a = after[b.channel]
                f, u = display_unit(b.channel)
                rows.append({"run": name, "channel": b.channel, "unit": u,
                             "rms_before": b.rms * f, "rms_after": a.rms * f,
                             "nrms_before": b.nrms, "nrms_after": a.nrms,
                             "nccp_before": b.nccp, "nccp_after": a.nccp,
                             "max_before": b.max * f, "max_after": a.max * f,
                             "change": a.rms / b.rms - 1.0 if b.rms > 0 else 0.0})
        return rows

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``hmt-mj diagnose --json``."""
        whiteness = []
        for k, name in enumerate(self.runs):
            for c in self.residual_before[k]:
                whiteness.append({
                    "run": name, "channel": c,
                    "ljung_box_p_before": self.residual_before[k][c].ljung_box.p[0],
                    "ljung_box_p_after": self.residual_after[k][c].ljung_box.p[0]})
        return {"accepted": list(self.accepted), "summary": self.summary,
                "runs": list(self.runs), "findings": list(self.findings),
                "steps": [st.to_dict(self.runs) for st in self.steps],
                "masked": [dict(m) for m in self.masked],
                "masking": [dict(m) for m in self.masking],
                "lines": [dict(x) for x in self.lines],
                "rule": dict(RULE),
                "baseline": self.baseline.to_dict(),
                "ranking": [c.to_dict() for c in self.ranking],
                "channels": self.channel_table(), "whiteness": whiteness,
                "signature": [{"run": name, "channel": c, "text": r.signature(),
                               **{k: v for k, v in r.to_dict().items() if k != "channel"}}
                              for k, name in enumerate(self.runs)
                              for c, r in self.residual_after[k].items()],
                "wall_s": self.wall_s, "workers": self.workers, "replays": dict(self.replays)}


def _ic(cost: float, m: int, m_eff: float, k: int) -> tuple[float, float]:
    ll = m_eff * math.log(max(cost, 1e-300) / m)
    return ll + 2.0 * k, ll + k * math.log(m_eff)


def _candidate(d: Mapping[str, Any], name: str, base: Mapping[str, Any] | None,
               m_eff: float, outputs: tuple[str, ...],
               sigma: Mapping[tuple[int, str], float] | None = None) -> Candidate:
    if not d.get("ok"):
        return Candidate(name=name, parameters=[], cost=math.inf, heldout=math.inf,
                         gain_cv=-math.inf, aic=math.inf, bic=math.inf, delta_bic=math.inf,
                         output_gain=0.0, outputs=outputs, errors=[], ok=False,
                         message=d.get("message", ""), wall_s=d.get("wall_s", 0.0))
    params = _parameters(d)
    aic, bic = _ic(d["cost"], d["m"], m_eff, len(d["keys"]))
    held = float(sum(d["heldout"]))
    gain = 0.0 if base is None else 1.0 - held / float(sum(base["heldout"]))
    dbic = 0.0 if base is None else bic - _ic(base["cost"], base["m"], m_eff,
                                              len(base["keys"]))[1]
    sigma = sigma or {}
    og = 0.0
    if base is not None and outputs:
        # the fit's own weighting (σ of the nominal residual) restricted to the effect's
        # channels: a channel the effect lists but barely moves, and that the baseline already
        # fits, does not dilute the gain on the channel it does explain
        s_c = s_b = 0.0
        for k, (run_e, base_e) in enumerate(zip(d["errors"], base["errors"], strict=True)):
            be = {e["channel"]: e["rms"] for e in base_e}
            for e in run_e:
                c = e["channel"]
                if c in outputs and c in be:
                    w = 1.0 / sigma.get((k, c), 1.0) ** 2
                    s_c += w * e["rms"] ** 2
                    s_b += w * be[c] ** 2
        og = 1.0 - s_c / s_b if s_b > 0 else 0.0
    return Candidate(name=name, parameters=params, cost=d["cost"], heldout=held, gain_cv=gain,
                     aic=aic, bic=bic, delta_bic=dbic, output_gain=og, outputs=outputs,
                     errors=d["errors"], n_sims=d["n_sims"], wall_s=d["wall_s"],
                     message=d.get("message", ""), cond=float(d.get("cond", math.nan)),
                     evidence=list(d.get("evidence", ())))


def _rank_key(c: Candidate) -> tuple[int, float, float]:
    """Sort key: well-posed fits by gain, then the ill-posed, then the screened out.

    Fits are ordered by held-out gain (ties by BIC). A fit that is ill-conditioned or leaves
    an effect parameter at a bound or unidentified (:func:`_ill_posed`) is not a model of the
    data, whatever its gain: it ranks after every well-posed fit, so that it cannot hide the
    best well-posed candidate behind it. The candidates the screen kept from the full fit
    follow, by their screen's gain.
    """
    if c.fitted and c.ok:
        return (1 if _ill_posed(c) else 0, -c.gain_cv, c.bic)
    return (2, -c.screen.get("gain", -math.inf), 0.0)


def _ill_posed(c: Candidate) -> list[str]:
    """Why the fit of ``c`` does not say what its parameters are (empty: well posed)."""
    own = [q for q in c.parameters if q["key"].startswith(f"effects.{c.name}.")]
    why = [f.replace("the declared physics cannot fit these runs: ", "")
           for f in _findings_of(own)]
    if not c.cond <= RULE["max_cond"]:
        why.append(f"ill-conditioned fit: condition number {c.cond:.3g} > "
                   f"{RULE['max_cond']:.0e}")
    return why


def _rule(c: Candidate) -> list[str]:
    """Why ``c`` fails the decision rule (empty: it passes); stability is checked after."""
    why = []
    if not c.fitted:
        return [c.message]
    if not c.ok:
        return [f"fit failed: {c.message}"]
    if c.gain_cv < RULE["min_gain_cv"]:
        why.append(f"held-out gain {100 * c.gain_cv:.1f} % < {100 * RULE['min_gain_cv']:.0f} %")
    if c.delta_bic > RULE["max_delta_bic"]:
        why.append(f"ΔBIC {c.delta_bic:+.1f} > {RULE['max_delta_bic']:+.0f}")
    if c.output_gain < RULE["min_output_gain"]:
        why.append(f"its own channels ({', '.join(c.outputs) or 'none declared'}) improve by "
                   f"{100 * c.output_gain:.1f} % < {100 * RULE['min_output_gain']:.0f} %")
    return why + _ill_posed(c)


def inclusion_frequency(chosen: str, fitted: Mapping[str, Mapping[str, Any]],
                        base: Mapping[str, Any], outputs: Mapping[str, Sequence[str]],
                        m_eff: float, *, resamples: int = 200, seed: int = 0) -> float:
    """Share of time-block bootstrap resamples in which ``chosen`` is selected.

    The runs' 0.1 s cross-validation blocks are drawn with replacement, within each run (a
    run keeps its number of blocks). In each resample the statistics of the rule are
    recomputed from the per-block sums every fit already holds — held-out error, weighted
    in-sample cost (for ΔBIC) and the own-channel cost — for the baseline and every fitted
    candidate; ``chosen`` is selected if it has the largest held-out gain and passes
    :data:`RULE`. The fits are not repeated per resample (their parameter uncertainty is in the
    intervals): this measures whether the *selection* rests on the whole record or on a few
    blocks of it.

    Parameters
    ----------
    chosen : str
        The candidate examined.
    fitted : mapping
        Name -> plain-data fit result (``held_blocks``, ``fit_blocks``, ``keys``) of every
        candidate that competes with ``chosen``: the step's well-posed fits.
    base : mapping
        The step's baseline fit result.
    outputs : mapping
        Name -> the candidate's own output channels.
    m_eff : float
        Effective number of independent samples (the BIC's).
    """
    rng = np.random.default_rng(seed)
    runs = np.asarray(base["block_run"], dtype=int)
    idx = np.concatenate([rng.choice(np.flatnonzero(runs == k), size=(resamples,
                                                                       int(np.sum(runs == k))))
                          for k in np.unique(runs)], axis=1)
    chans = list(base["block_channels"])
    hb = np.asarray(base["held_blocks"])[idx].sum(axis=1)
    fb_all = np.asarray(base["fit_blocks"])
    sb = fb_all.sum(axis=1)[idx].sum(axis=1)
    names_ = [n for n, d in fitted.items() if d.get("ok")]
    if chosen not in names_:
        return 0.0
    gains, passes = [], []
    for n in names_:
        d = fitted[n]
        g = 1.0 - np.asarray(d["held_blocks"])[idx].sum(axis=1) / hb
        fc = np.asarray(d["fit_blocks"])
        dk = len(d["keys"]) - len(base["keys"])
        dbic = m_eff * np.log(fc.sum(axis=1)[idx].sum(axis=1) / sb) + dk * math.log(m_eff)
        own = [chans.index(c) for c in outputs.get(n, ()) if c in chans]
        if own:
            og = 1.0 - (fc[:, own].sum(axis=1)[idx].sum(axis=1)
                        / np.maximum(fb_all[:, own].sum(axis=1)[idx].sum(axis=1), 1e-300))
        else:
            og = np.zeros(resamples)
        gains.append(g)
        passes.append((g >= RULE["min_gain_cv"]) & (dbic <= RULE["max_delta_bic"])
                      & (og >= RULE["min_output_gain"]))
    gains_a = np.nan_to_num(np.array(gains), nan=-np.inf)
    best = np.argmax(gains_a, axis=0)
    i = names_.index(chosen)
    return float(np.mean((best == i) & passes[i]))


def fit_channels(runs: Sequence[MeasuredRun],
                 before: Sequence[Sequence[ChannelError]]) -> list[str]:
    """Channels to fit and score (SI names).

    A channel is chosen if every run carries it and, in some run, it is either informative
    (its span exceeds 4× the span floor, :func:`hmt_mj.diagnosis.calibrate.informative_channels`)
    or misfit by the nominal model (RMS residual above 2× the span floor).
    """
    chosen = set()
    for r, errs in zip(runs, before, strict=True):
        chosen |= set(informative_channels(r))
        chosen |= {e.channel for e in errs if e.rms > 2.0 * span_floor(e.channel)}
    return [c for c in OUTPUT_CHANNELS if c in chosen and all(r.has(c) for r in runs)]


def _asked_channels(channels: Sequence[str], runs: Sequence[MeasuredRun]) -> list[str]:
    """Return the SI names of ``channels`` (file columns or SI names), in table order.

    Refused, naming the argument and the run's file, if one is neither a measured output nor a
    replayed input (:data:`hmt_mj.diagnosis.replay.REPLAYED_INPUTS`), or a run lacks it.
    """
    asked = {fit_si_name(c, "diagnose: channels"): c for c in channels}
    if not asked:
        raise InputError("diagnose: channels: empty; name at least one output channel, or "
                         "leave it out to fit the informative ones")
    chans = [c for c in FIT_CHANNELS if c in asked]
    for r in runs:
        missing = [asked[c] for c in chans if not r.has(c)]
        if missing:
            raise InputError(f"diagnose: channels: run {r.name!r} "
                             f"({r.data_path or r.json_path or 'in memory'}) has no "
                             f"channel {', '.join(missing)}")
    return chans


def _shutdown(pool: ProcessPoolExecutor | None) -> None:
    """Shut ``pool`` down (if any); returns None, for ``pool = _shutdown(pool)``."""
    if pool is not None:
        pool.shutdown()


def _pool(workers: int) -> ProcessPoolExecutor | None:
    if workers <= 1 or not can_fork():
        return None
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork"))


def diagnose(runs: Sequence[MeasuredRun] | MeasuredRun, params: Params | None = None, *,
             declared: Sequence[str] = DECLARED, candidates: Sequence[str] | None = None,
             channels: Sequence[str] | None = None, workers: int = 2, max_nfev: int = 6,
             diff_step: float = 0.02, search_evals: int = 12, block_s: float = 0.1,
             progress: Callable[[str], None] | None = None,
             lockup_timing: bool = False) -> Diagnosis:
    """Diagnose which effect of the library explains the residual of the runs, if any.

    Parameters
    ----------
    runs : MeasuredRun or sequence of MeasuredRun
        The measurements (fitted together).
    params : Params, optional
        The nominal model (default: the defaults).
    declared : sequence of str
        Declared parameters calibrated with every model.
    candidates : sequence of str, optional
        Effect names (default: the whole library, :func:`hmt_mj.plant.effects.names`). Effects
        already enabled in ``params`` are not candidates.
    channels : sequence of str, optional
        Output channels to fit and score, by file column (``w_out_rpm``) or SI name; every run
        must carry each (default: :func:`fit_channels`, the informative or misfit ones).
    workers : int
        Processes for the candidate loop and for the replays of the baseline's Jacobians
        (1: in-process).
    max_nfev : int
        Solver evaluations per fit (each costs ``k + 1`` replays).
    diff_step : float
        Finite-difference step, fraction of each parameter's range.
    search_evals : int
        Budget of each candidate's compass search over its free parameters (its own first,
        then the declared ones) before the least-squares polish
        (:func:`hmt_mj.diagnosis.calibrate.pattern_search`); the baseline gets 3× this.
    block_s : float
        Length of the alternating cross-validation time blocks, s.
    progress : callable, optional
        Receives progress lines.
    lockup_timing : bool
        Every fit weighs each clutch lock-up by its timing instead of the torques' samples at
        it (:mod:`hmt_mj.diagnosis.lockup`); the reported errors stay the plain ones.

    Returns
    -------
    Diagnosis
    """
    t_wall = time.perf_counter()
    say = progress or (lambda s: None)
    runs_l = [runs] if isinstance(runs, MeasuredRun) else list(runs)
    if not runs_l:
        raise InputError("diagnose: runs: need at least one measured run")
    p0 = params if params is not None else Params()
    cands = [c for c in (candidates if candidates is not None else names())
             if not p0.effects.get(c, {}).get("enabled", False)]
    for c in cands:
        effect_class(c, origin="diagnose: candidates")
    declared_fp = [declared_parameter(p0, k) for k in declared]  # an unknown key: refused here
    chans = _asked_channels(channels, runs_l) if channels is not None else None
    # 1. before
    before_res = [replay(r, p0) for r in runs_l]
    before = [compare(r, res) for r, res in zip(runs_l, before_res, strict=True)]
    if chans is None:
        chans = fit_channels(runs_l, before)
        if not chans:
            raise InputError("diagnose: no output channel common to every run to fit")
    resid_before = [analyse(r, res, chans) for r, res in zip(runs_l, before_res, strict=True)]
    # the weights from the nominal replays just made (the declared parameters at their
    # nominal values are p0 itself)
    probe = Objective(runs_l, p0, declared_fp, channels=chans, start_results=before_res,
                      lockup_timing=lockup_timing)
    sigma = probe.sigma
    probe_sims = probe.n_sims
    say(f"nominal replay done ({len(runs_l)} run(s), channels {', '.join(chans)})")
    _CTX.clear()
    _CTX.update(runs=runs_l, p0=p0, declared0=declared_fp, channels=chans, sigma=sigma,
                lockup_timing=lockup_timing, max_nfev=max_nfev, diff_step=diff_step,
                block_s=block_s, workers=workers,
                values={f.key: f.start for f in declared_fp}, effects=(),
                nominal_results=before_res)
    _set_model(())
    # 2. baseline (cheap: only the declared parameters; given 3× the evaluations so that
    # candidates are not credited with the baseline's unfinished convergence)
    _CTX.update(max_nfev=3 * max_nfev, search_evals=3 * search_evals)
    base_d = _fit_model(None)
    base_d.pop("jac_u", None)  # kept in _CTX["base_jac_u"]
    _CTX.update(max_nfev=max_nfev, search_evals=search_evals)
    if not base_d.get("ok"):
        raise InputError(f"diagnose: the declared-parameter calibration failed: "
                         f"{base_d.get('message')}")
    say(f"baseline: cost {base_d['cost0']:.4g} -> {base_d['cost']:.4g} "
        f"({base_d['n_sims']} replays, {base_d['wall_s']:.1f} s)")
    base_findings = tuple(baseline_findings(base_d))
    for f in base_findings:
        say(f"baseline: finding: {f}")
    m_eff = base_d["m"] / max(base_d["tau"], 1.0)
    _CTX.update(m_eff=m_eff, own_jac={})
    outs_of = {c: tuple(o for o in effect_class(c).outputs if o in chans) for c in cands}
    replays = {"nominal": len(runs_l) + probe_sims, "baseline": int(base_d.get("n_sims", 0)),
               "screen": 0, "fit": 0, "refit": 0, "masking": 0, "final": len(runs_l)}
    # 3.-7. forward selection: screen, fit, rank and decide against the current baseline;
    # an accepted effect joins the baseline (its parameters refitted with the declared ones)
    accepted: list[str] = []
    steps: list[Step] = []
    step_d = base_d
    remaining = list(cands)
    # every model fitted on the way, by its set of effects: the masking check's reduced models
    # are among them whenever a step fitted that set (the last effect's is the baseline of
    # its step, whatever the number of effects)
    fits_by_set: dict[frozenset[str], dict[str, Any]] = {frozenset(): base_d}
    screens_by_set: dict[frozenset[str], dict[str, float]] = {}
    while True:
        k = len(steps)
        ranked, raw, screens = _select(remaining, step_d, m_eff, outs_of, k, say)
        replays["screen"] += int(sum(sc["n_sims"] for sc in screens))
        replays["fit"] += int(sum(d.get("n_sims", 0) for d in raw.values()))
        for c, d in raw.items():
            if d.get("ok"):
                fits_by_set[frozenset((*accepted, c))] = d
        for sc in screens:
            if sc.get("x") is not None:
                screens_by_set[frozenset((*accepted, sc["name"]))] = sc["x"]
        best = ranked[0] if ranked and ranked[0].accepted else None
        steps.append(Step(index=k, effects=tuple(accepted),
                          baseline=_candidate(step_d, _label(accepted), None, m_eff, ()),
                          ranking=tuple(ranked), accepted=best.name if best else None))
        if best is None:
            break
        accepted.append(best.name)
        remaining.remove(best.name)
        say(f"step {k + 1}: accepted {best.name} (gain_cv {100 * best.gain_cv:.1f} %, "
            f"selected in {100 * best.inclusion:.0f} % of the resamples)")
        best_d = raw[best.name]
        jac = best_d.pop("jac_u", None)
        for d in raw.values():  # the Jacobians are large; only the new baseline's is kept
            d.pop("jac_u", None)
        _CTX["values"].update(_values(best_d))
        _set_model(tuple(accepted))
        # the accepted fit's Jacobian is the new baseline's if their free parameters agree
        if jac is not None and list(best_d["keys"]) != [f.key for f in _CTX["declared"]]:
            jac = None
        if best_d.get("status") == "converged" and jac is not None:
            # the new baseline is the accepted fit itself: the same model with the same free
            # parameters (the declared ones and the effect's, fitted together), converged and
            # cross-validated; its Jacobian linearises the next step's screens
            step_d = {**best_d, "name": None, "effects": list(accepted), "n_sims": 0,
                      "reused": True}
            _CTX["base_jac_u"] = jac
            _CTX["base_cost"] = best_d["cost"]
            say(f"step {k + 1}: the baseline of the next step is the converged fit of "
                f"{_label(accepted)} (no refit)")
        else:
            # a fit that stopped at its evaluation budget is polished once more with its
            # Jacobian and cross-validated as a baseline (no compass search: it starts at the
            # optimum)
            with _no_search():
                step_d = _fit_model(None, jac0=jac)
            step_d.pop("jac_u", None)
            replays["refit"] += int(step_d.get("n_sims", 0))
            if not step_d.get("ok"):
                raise SimulationError(f"diagnose: the refit with {_label(accepted)} failed: "
                                      f"{step_d.get('message')}")
            say(f"step {k + 1}: refit {_label(accepted)} ({best_d.get('status')} before): "
                f"cost {step_d['cost0']:.4g} -> {step_d['cost']:.4g} ({step_d['n_sims']} "
                f"replays, {step_d['wall_s']:.1f} s)")
        _CTX["values"].update(_values(step_d))
        fits_by_set[frozenset(accepted)] = step_d
        if len(accepted) >= MAX_EFFECTS or not remaining:
            steps.append(Step(index=k + 1, effects=tuple(accepted),
                              baseline=_candidate(step_d, _label(accepted), None, m_eff, ()),
                              ranking=(), accepted=None))
            break
    # masking: with two or more accepted, each must still pass the rule against the others
    masked: list[dict[str, Any]] = []
    checks: list[dict[str, Any]] = []
    while len(accepted) >= 2:
        with _no_search():  # the reduced models start at the final values
            drops = _masking(accepted, step_d, m_eff, outs_of, workers, fits_by_set,
                             screens_by_set)
        replays["masking"] += int(sum(m["n_sims"] for m in drops))
        checks += [{k_: v for k_, v in m.items() if k_ != "fit"} for m in drops]
        failing = [m for m in drops if m["reasons"]]
        if not failing:
            break
        worst = min(failing, key=lambda m: m["gain_cv"])
        say(f"masking: {worst['name']} dropped ({'; '.join(worst['reasons'])})")
        masked.append({k_: v for k_, v in worst.items() if k_ not in ("fit",)})
        accepted.remove(worst["name"])
        step_d = worst["fit"]
        _CTX["values"].update(_values(step_d))
    # final model
    p_after = set_values(p0, _values(step_d), enable=tuple(accepted))
    after_res = [replay(r, p_after) for r in runs_l]
    after = [compare(r, res) for r, res in zip(runs_l, after_res, strict=True)]
    resid_after = [analyse(r, res, chans) for r, res in zip(runs_l, after_res, strict=True)]
    ranking0 = steps[0].ranking
    lines = residual_lines(runs_l, after_res)
    summary = _summary(accepted, steps, masked, resid_after, runs_l, lines)
    if base_findings:
        summary = (f"Before any ranking: {'; '.join(base_findings)}. The ranking below is built "
                   "on this declared-parameter baseline. " + summary)
    timing = lockup.timing_lines(runs_l, after_res)
    if timing:
        summary += (" Clutch lock-ups (fitted by their timing): " if lockup_timing
                    else " Clutch lock-ups: ") + "; ".join(timing) + "."
    _CTX.clear()
    return Diagnosis(runs=tuple(r.name for r in runs_l), accepted=tuple(accepted),
                     findings=base_findings, steps=tuple(steps), masked=tuple(masked),
                     masking=tuple(checks),
                     ranking=ranking0, baseline=steps[0].baseline, params_after=p_after,
                     before=before, after=after, residual_before=resid_before,
                     residual_after=resid_after, results_before=before_res,
                     results_after=after_res, measured=runs_l, channels=tuple(chans),
                     summary=summary, wall_s=time.perf_counter() - t_wall,
                     workers=max(1, min(workers, len(cands))), replays=replays,
                     lines=tuple(lines))


def residual_lines(runs: Sequence[MeasuredRun], results: Sequence[Any]) -> list[dict[str, Any]]:
    """Spectral lines locked to a shaft (or at a fixed frequency) left in the final residual.

    Every output channel that every run carries (fitted or not: a ripple can sit in a channel
    too quiet to be fitted) and whose residual is not white in some run (Ljung–Box on the
    100 Hz block means, :func:`hmt_mj.analysis.residual.ljung_box`) is searched, the runs
    together, for order lines (:func:`hmt_mj.analysis.orders.find_order_lines_runs`) with the
    replayed speeds of the shafts of :data:`hmt_mj.analysis.orders.SHAFTS`. Returns one dict
    per line: ``channel``, ``text`` (the engineer's sentence) and the line's fields.
    """
    out = []
    for c in OUTPUT_CHANNELS:
        if not all(r.has(c) for r in runs):
            continue
        series, white = [], True
        for run, res in zip(runs, results, strict=True):
            r = np.asarray(run[c], dtype=float) - np.asarray(res[c], dtype=float)
            white = white and ljung_box(decimate(r, float(run.sample_rate_hz))).white
            speeds = {name: np.asarray(res[sig], dtype=float)
                      for name, sig in SHAFTS.items() if sig in res}
            series.append((np.asarray(run.time_s, dtype=float), r, speeds))
        if white:
            continue
        try:
            found = find_order_lines_runs(series)
        except InputError:
            continue  # too short a run for an order analysis
        for line in found:
            out.append({"channel": c, "text": line.text(c), **line.to_dict()})
    return out


def _values(d: Mapping[str, Any]) -> dict[str, float]:
    """Key -> fitted value of a plain-data fit result."""
    return dict(zip(d["keys"], d["x"], strict=True))


@contextlib.contextmanager
def _no_search() -> Iterator[None]:
    """Fits inside start at an optimum: Gauss–Newton only, no compass search."""
    kept = _CTX["search_evals"]
    _CTX["search_evals"] = 0
    try:
        yield
    finally:
        _CTX["search_evals"] = kept


def _label(effects: Sequence[str]) -> str:
    return "(declared only)" if not effects else "declared + " + " + ".join(effects)


def _set_model(effects: tuple[str, ...]) -> None:
    """Make ``effects`` (with the declared parameters) the baseline of the next step."""
    base, free = _model(effects)
    _CTX.update(effects=effects, base=base, declared=free)


def _screened_out(sc: Mapping[str, Any]) -> str:
    """Why a candidate was not fitted in full, from its screen (:func:`_screen`)."""
    if not sc["ok"]:
        return sc.get("message") or "screen failed"
    if sc.get("inert"):
        return ("screened out: its parameters change no output of these runs (their "
                "finite-difference columns are exactly zero), so the runs cannot identify it")
    if sc.get("below_top"):
        return (f"screened out: its screen's gain ({100 * sc['gain']:.1f} %) is not among the "
                f"{SCREEN_TOP} best of the step")
    if sc.get("dominated"):
        return (f"screened out: its screen's gain ({100 * sc['gain']:.1f} %) is below "
                f"{100 * SCREEN_DOMINANCE:.0f} % of the step's best "
                f"({100 * sc['dominated']:.1f} %): it cannot outrank it")
    return (f"screened out: the linearised fit predicts an in-sample gain of "
            f"{100 * sc['predicted']:.1f} % and its step reaches {100 * sc['checked']:.1f} "
            f"% < {100 * sc['min_gain']:.1f} % (half the gains the rule asks)")


def _select(cands: Sequence[str], base_d: Mapping[str, Any], m_eff: float,
            outs_of: Mapping[str, tuple[str, ...]], step: int,
            say: Callable[[str], None]) -> tuple[list[Candidate], dict[str, Any], list[dict]]:
    """One forward-selection step against the baseline ``base_d``: screen, fit, rank, decide.

    Returns the ranked candidates (the first one ``accepted`` if it passes the rule and the
    stability check), the plain-data fits by name and the screens.
    """
    _CTX["x_base"] = _values(base_d)
    if not cands:
        return [], {}, []
    pool = _pool(min(_CTX.get("workers", 2), len(cands)))
    try:
        if pool is None:
            screens = [_screen(c) for c in cands]
        else:
            # the dearest screens first (2 + k replays of each run): the pool's last task is
            # then a short one
            by_cost = sorted(cands, key=lambda c: -len(candidate_parameters(c, _CTX["base"])))
            done = dict(zip(by_cost, pool.map(_screen, by_cost), strict=True))
            screens = [done[c] for c in cands]
        for sc in screens:
            j_own = sc.pop("own_jac", None)
            if j_own is not None:
                _CTX["own_jac"][sc["name"]] = j_own
            sc["min_gain"] = screen_min_gain(int(sc.get("k", 0)), m_eff)
            sc["passed"] = bool(sc["ok"] and sc["gain"] >= sc["min_gain"]
                                and not sc.get("inert"))
            verdict = "fit" if sc["passed"] else "inert" if sc.get("inert") else "not fitted"
            say(f"step {step + 1}: screen {sc['name']}: start "
                f"{100 * sc.get('start_gain', math.nan):.1f} %, predicted "
                f"{100 * sc['predicted']:.1f} %, checked {100 * sc['checked']:.1f} % "
                f"({verdict}, {sc['n_sims']} replays, {sc['wall_s']:.1f} s)")
        # at most SCREEN_TOP full fits, the best screens first
        ranked_sc = sorted((sc for sc in screens if sc["passed"]), key=lambda sc: -sc["gain"])
        for sc in ranked_sc[SCREEN_TOP:]:
            sc["passed"] = False
            sc["below_top"] = True
        # and only those that could outrank the leader (SCREEN_DOMINANCE)
        lead = ranked_sc[0]["gain"] if ranked_sc else math.inf
        for sc in ranked_sc[1:SCREEN_TOP]:
            if sc["gain"] < SCREEN_DOMINANCE * lead:
                sc["passed"] = False
                sc["dominated"] = lead
        to_fit = [sc["name"] for sc in screens if sc["passed"]]
        x_scr = [sc.get("x") for sc in screens if sc["passed"]]
        if pool is not None and len(to_fit) > 1:
            raw_fit = list(pool.map(_fit_model, to_fit, x_scr))
        else:  # one fit: here, its replays spread over the workers (Objective.parallel)
            pool = _shutdown(pool)
            raw_fit = [_fit_model(c, x) for c, x in zip(to_fit, x_scr, strict=True)]
    finally:
        _shutdown(pool)
    fitted = dict(zip(to_fit, raw_fit, strict=True))
    scored = []
    for c, sc in zip(cands, screens, strict=True):
        outs = outs_of[c]
        if c in fitted:
            cand = _candidate(fitted[c], c, base_d, m_eff, outs, _CTX["sigma"])
        else:
            why = _screened_out(sc)
            cand = Candidate(name=c, parameters=[], cost=math.nan, heldout=math.nan,
                             gain_cv=math.nan, aic=math.nan, bic=math.nan, delta_bic=math.nan,
                             output_gain=math.nan, outputs=outs, errors=[], ok=sc["ok"],
                             message=why, fitted=False)
        scored.append(dataclasses.replace(cand, screen=sc, step=step))
    for c in scored:
        if c.fitted:
            say(f"step {step + 1}: candidate {c.name}: gain_cv {100 * c.gain_cv:.1f} %, "
                f"ΔBIC {c.delta_bic:+.1f}, own channels {100 * c.output_gain:.1f} %, cond "
                f"{c.cond:.3g} ({c.wall_s:.1f} s)")
    scored.sort(key=_rank_key)
    ranked = []
    for i, c in enumerate(scored):
        why = _rule(c)
        if i == 0 and not why:
            # its competitors in the resamples: the well-posed fits (as in the ranking)
            rivals = {o.name: fitted[o.name] for o in scored
                      if o.name in fitted and o.ok and not _ill_posed(o)}
            inc = inclusion_frequency(c.name, rivals, base_d, outs_of, m_eff,
                                      resamples=RESAMPLES)
            c = dataclasses.replace(c, inclusion=inc)
            if inc < RULE["min_inclusion"]:
                why.append(f"selected in {100 * inc:.0f} % of the time-block resamples < "
                           f"{100 * RULE['min_inclusion']:.0f} %")
        if why and (miss := _unmeasured(c.name)):
            why.append(miss)
        ranked.append(dataclasses.replace(c, accepted=i == 0 and not why, reasons=why))
    return ranked, fitted, screens


def _unmeasured(name: str) -> str:
    """A note if the channel effect ``name`` changes most is in none of the runs (else "")."""
    outs = effect_class(name).outputs
    if not outs or any(r.has(outs[0]) for r in _CTX["runs"]):
        return ""
    return (f"the channel it changes most, {display_name(outs[0])[0]}, is not measured in "
            "these runs")


def _masking(accepted: Sequence[str], full_d: Mapping[str, Any], m_eff: float,
             outs_of: Mapping[str, tuple[str, ...]], workers: int,
             fitted: Mapping[frozenset[str], Mapping[str, Any]] | None = None,
             screened: Mapping[frozenset[str], Mapping[str, float]] | None = None
             ) -> list[dict[str, Any]]:
    """Refit the final set without each accepted effect; score the effect against the rest.

    A reduced model the forward selection already fitted (``fitted``: fits by their set of
    effects; the same parameters on the same data) is taken from there, not fitted again
    (``n_sims`` 0, ``reused`` True): the last effect's reduced model is the baseline of the
    step that accepted it, and with two effects the first one's is the other's fit in the
    first step. A reduced model that was only screened (``screened``: the screens' steps by
    their set of effects) also starts from the screen's step if that fits better.

    Returns one entry per effect: ``name``, the rule's ``reasons`` it fails against the
    others (empty: it stays), ``gain_cv``, ``delta_bic``, ``output_gain``, ``n_sims`` and the
    reduced model's ``fit`` (the baseline if the effect is dropped).
    """
    rests = [tuple(e for e in accepted if e != name) for name in accepted]
    known = fitted or {}
    fits: list[dict[str, Any] | None] = []
    for r in rests:
        d = known.get(frozenset(r))
        fits.append(None if d is None or not d.get("ok") else
                    {**d, "name": None, "effects": list(r), "n_sims": 0, "reused": True})
    todo = [r for r, d in zip(rests, fits, strict=True) if d is None]
    x_scr = [(screened or {}).get(frozenset(r)) for r in todo]
    pool = _pool(min(workers, len(todo))) if todo else None
    try:
        if pool is None:
            new = [_fit_model(None, x, r) for r, x in zip(todo, x_scr, strict=True)]
        else:
            new = list(pool.map(_fit_model, [None] * len(todo), x_scr, todo))
    finally:
        if pool is not None:
            pool.shutdown()
    for d in new:
        d.pop("jac_u", None)
    it = iter(new)
    fits = [d if d is not None else next(it) for d in fits]
    out = []
    for name, red in zip(accepted, fits, strict=True):
        if not red.get("ok"):
            out.append({"name": name, "reasons": [], "gain_cv": math.nan,
                        "delta_bic": math.nan, "output_gain": math.nan,
                        "n_sims": int(red.get("n_sims", 0)), "fit": red,
                        "message": f"the refit without it failed: {red.get('message')}"})
            continue
        c = _candidate(full_d, name, red, m_eff, outs_of[name], _CTX["sigma"])
        why = [w for w in _rule(c) if not w.startswith("ill-conditioned")]
        out.append({"name": name, "reasons": why, "gain_cv": c.gain_cv,
                    "delta_bic": c.delta_bic, "output_gain": c.output_gain,
                    "n_sims": int(red.get("n_sims", 0)), "fit": red,
                    "without": list(red["effects"]), "reused": bool(red.get("reused"))})
    return out


def _parameters(d: Mapping[str, Any]) -> list[dict[str, Any]]:
    """A fit's parameters as :attr:`Candidate.parameters` lists them.

    A record without its start values (``x0``) gives the fitted ones as the start.
    """
    limits = d.get("limits", [[False, False]] * len(d["keys"]))
    return [{"key": k, "value": x, "stderr": se, "ci95": ci, "unit": u, "start": x0,
             "bounds": b, "limits": lim}
            for k, x, se, ci, u, x0, b, lim in zip(d["keys"], d["x"], d["stderr"], d["ci95"],
                                                   d["units"], d.get("x0", d["x"]), d["bounds"],
                                                   limits, strict=True)]


def _findings_of(parameters: Sequence[Mapping[str, Any]]) -> list[str]:
    """:func:`hmt_mj.diagnosis.calibrate.findings` of :attr:`Candidate.parameters` entries."""
    rows = []
    for q in parameters:
        (lo, hi), (lo_limit, hi_limit) = q["bounds"], q.get("limits", (False, False))
        rows.append({"parameter": q["key"], "value": q["value"], "unit": q["unit"], "lo": lo,
                     "hi": hi, "lo_limit": lo_limit, "hi_limit": hi_limit,
                     "stderr": q["stderr"], "ci95_lo": q["ci95"][0], "ci95_hi": q["ci95"][1]})
    return findings(rows)


def baseline_findings(d: Mapping[str, Any]) -> list[str]:
    """:func:`hmt_mj.diagnosis.calibrate.findings` of a fit's plain-data result."""
    return _findings_of(_parameters(d))


def _summary(accepted: Sequence[str], steps: Sequence[Step],
             masked: Sequence[Mapping[str, Any]],
             resid: Sequence[Mapping[str, ChannelResidual]],
             runs: Sequence[MeasuredRun],
             order_lines: Sequence[Mapping[str, Any]] = ()) -> str:
    lines = []
    if accepted:
        parts = []
        for st in steps:
            if st.accepted is None or st.accepted not in accepted:
                continue
            c = st.ranking[0]
            parts.append(f"'{c.name}' (step {st.index + 1}: held-out error "
                         f"{100 * c.gain_cv:.1f} % lower than {st.baseline.name}, ΔBIC "
                         f"{c.delta_bic:+.1f}, its own channels ({', '.join(c.outputs)}) "
                         f"{100 * c.output_gain:.1f} % better, selected in "
                         f"{100 * c.inclusion:.0f} % of the resamples)")
        noun = "effect" if len(accepted) == 1 else "effects, in this order"
        lines.append(f"The residual is explained by the {noun}: {'; then '.join(parts)}.")
    else:
        lines.append("No candidate of the library explains the residual: the residual is "
                     "unexplained.")
    for m in masked:
        lines.append(f"'{m['name']}' was accepted in its step but the others explain the data "
                     f"as well without it (masking check: {'; '.join(m['reasons'])}); dropped.")
    last = steps[-1] if steps else None
    if last is not None and last.ranking and not last.accepted:
        c = last.ranking[0]
        lines.append(f"The best {'remaining ' if accepted else ''}candidate, '{c.name}', "
                     f"fails the rule: {'; '.join(c.reasons) or 'not significant'}.")
    if order_lines:
        lines.append(("Not in the library" if not accepted else
                      "Left in the residual, not in the library") + ": "
                     + "; ".join(x["text"] for x in order_lines) + ".")
    if not accepted:
        for k, run in enumerate(runs):
            worst = sorted(resid[k].values(), key=lambda r: -r.ljung_box.q[0]
                           if r.ljung_box.q else 0.0)[:3]
            for r in worst:
                lines.append(f"Run {run.name}: {r.signature()}.")
    return " ".join(lines)
