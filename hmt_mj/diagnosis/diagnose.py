"""Diagnosis: which effect of the library explains a replay's residual, if any.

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
   in-sample gains over the baseline's cost both stay below :data:`SCREEN_MIN_GAIN` (half the
   held-out gain the rule asks) is not fitted in full. The screen costs ``2 + k_effect``
   replays of each run, a full fit ``search + nfev·(k + 1)`` (k ≈ 10).
4. **Candidates.** Every candidate that passed the screen is switched on and its key
   parameters (:func:`candidate_parameters`) are fitted together with the declared ones,
   starting from the best of the baseline optimum, the nominal values and the screen's step.
   Screen and fits run in a process pool (2 workers).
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
   the report describes the residual's signature.

Every fit (baseline and candidates) starts with a derivative-free compass search
(:func:`hmt_mj.diagnosis.calibrate.pattern_search`) before the least-squares polish: time parameters
shift signal edges, and Gauss–Newton alone stalls far from their optimum.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hmt_mj.analysis.residual import ChannelResidual, analyse
from hmt_mj.diagnosis.calibrate import (
    CalibrationResult,
    FreeParameter,
    Objective,
    calibrate,
    fd_jacobian,
    findings,
    free_parameter,
    informative_channels,
    set_values,
)
from hmt_mj.diagnosis.replay import OUTPUT_CHANNELS, ChannelError, compare, replay, span_floor
from hmt_mj.errors import InputError, SimulationError
from hmt_mj.io.measurement import MeasuredRun
from hmt_mj.params import Params
from hmt_mj.plant.effects import effect_class, names
from hmt_mj.units import display_unit

__all__ = [
    "DECLARED",
    "RULE",
    "SCREEN_MIN_GAIN",
    "Candidate",
    "Diagnosis",
    "candidate_parameters",
    "diagnose",
    "fit_channels",
]

DECLARED: tuple[str, ...] = ("clutch.mu", "clutch.fill_time_s", "clutch.a_dis_s",
                             "hsu.leakage_m3_s_pa", "clutch.a_eng_s", "losses.hsu_pump_eta_hm",
                             "losses.hsu_motor_eta_hm")
"""Declared parameters calibrated with every model (the baseline's free set).

The clutch's friction, fill, rise and dump, the HSU's leakage and its two mechanical-hydraulic
efficiencies: the declared physics that sub-shift runs identify (docs/diagnosis.md, "The
independent bench without effects"). The viscous drags, the kissing pressure and the mesh
efficiencies are declared physics too, but sub-shift runs do not pin them: calibrated with the
others on shared/bench-cases/none, the drags moved 25-75 % between leave-one-run-out refits
and traded against the efficiencies, and freeing them moved μ from +2 % to +4 % of its true
value."""

RULE: Mapping[str, float] = {"min_gain_cv": 0.05, "max_delta_bic": -10.0,
                             "min_output_gain": 0.20}
"""Acceptance thresholds: held-out gain, BIC difference to the baseline, own-channel gain."""

MAX_EFFECT_PARAMS = 3
"""At most this many parameters of an effect are fitted."""

SCREEN_STEPS = 3
"""Chord steps of a candidate's screen (the Jacobian kept, one replay of each run per step)."""

SCREEN_MIN_GAIN = 0.025
"""In-sample gain over the baseline's cost a candidate's screen must predict (or its checked
step reach) to be fitted in full: half the held-out gain :data:`RULE` asks."""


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


def _heldout(obj: Objective, cal: CalibrationResult, folds: np.ndarray) -> list[float]:
    """Held-out cost of each fold at the one-step training-fold parameters."""
    out = []
    lo = np.array([f.lo for f in cal.free])
    hi = np.array([f.hi for f in cal.free])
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
        try:
            res = obj.residual(x_f)
        except SimulationError:
            out.append(math.inf)
            continue
        out.append(float(np.sum(res[folds == f] ** 2)))
    return out


def _fit_model(name: str | None, x_screen: Mapping[str, float] | None = None) -> dict[str, Any]:
    """Fit one model (``None``: the baseline) and cross-validate it; plain-data result.

    ``x_screen``: the screen's step for candidate ``name`` (key -> value), a third start.
    """
    ctx = _CTX
    t0 = time.perf_counter()
    base: Params = ctx["base"]
    declared: list[FreeParameter] = list(ctx["declared"])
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
        obj = Objective(ctx["runs"], base, free, channels=ctx["channels"], sigma=ctx["sigma"],
                        enable=enable)
        if name is not None:
            # the declared parameters start where the baseline ended, unless their nominal
            # values fit better with the effect in: the baseline's optimum may have moved a
            # declared parameter far to mimic the effect (a fill time stretched to the late
            # kiss a sagging line makes), from where the joint fit does not come back
            # (and the screen's linearised step, where it did better than both)
            x_nom = {f.key: f.start for f in ctx["declared"]}
            starts = [np.array([f.start for f in free]),
                      np.array([x_nom.get(f.key, f.start) for f in free])]
            if x_screen is not None:
                starts.append(np.array([x_screen.get(f.key, f.start) for f in free]))
            costs = [float(r @ r) for r in (obj.residual(x) for x in starts)]
            best = int(np.argmin(costs))
            if best:
                free = [dataclasses.replace(f, start=float(v))
                        for f, v in zip(free, starts[best], strict=True)]
                n_sims = obj.n_sims
                obj = Objective(ctx["runs"], base, free, channels=ctx["channels"],
                                sigma=ctx["sigma"], enable=enable)
                obj.n_sims += n_sims  # the start evaluations are counted
        # the compass search: every free parameter, a candidate's own ones first (the declared
        # ones start at the baseline's optimum, which may have compensated for the effect)
        keys = sorted((f.key for f in free), key=lambda k: not k.startswith("effects."))
        cal = calibrate(ctx["runs"], free, base, objective=obj, max_nfev=ctx["max_nfev"],
                        diff_step=ctx["diff_step"], search_evals=ctx["search_evals"],
                        search_keys=keys)
        if name is None:  # the screen linearises around the baseline optimum
            ctx["base_jac_u"] = cal.jac_u()
            ctx["base_cost"] = cal.cost
        folds = _folds(obj, ctx["block_s"])
        held = _heldout(obj, cal, folds)
        results = obj.simulate(cal.x)
        errors = [[e.to_dict() for e in compare(r, res)]
                  for r, res in zip(obj.runs, results, strict=True)]
        out.update(ok=True, keys=list(cal.names), x=cal.x.tolist(), x0=cal.x0.tolist(),
                   stderr=cal.stderr.tolist(), ci95=cal.ci95.tolist(),
                   units=[f.unit for f in cal.free], bounds=[[f.lo, f.hi] for f in cal.free],
                   cost=cal.cost, cost0=cal.cost0, m=cal.n_residuals, tau=cal.tau,
                   status=cal.status.value, message=cal.message, heldout=held,
                   errors=errors, n_sims=obj.n_sims, trace=list(cal.cost_trace))
    except (SimulationError, InputError, ValueError, np.linalg.LinAlgError) as exc:
        out["message"] = f"{type(exc).__name__}: {exc}"
    out["wall_s"] = time.perf_counter() - t0
    return out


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
        obj = Objective(ctx["runs"], base, free, channels=ctx["channels"], sigma=ctx["sigma"],
                        enable=(name,))
        u0 = np.array([f.to_u(f.start) for f in free])
        r0 = obj.residual_u(u0)
        # the effect's columns by forward differences; the declared ones from the baseline
        j_own = fd_jacobian(obj, u0, ctx["diff_step"], columns=range(len(declared), len(free)))
        jac = np.hstack([ctx["base_jac_u"], j_own])
        s_base = float(ctx["base_cost"])
        # chord steps: the Jacobian is kept, the residual re-evaluated (one replay each)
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
        checked = 1.0 - s_best / s_base
        x1 = {f.key: f.to_x(float(v)) for f, v in zip(free, u_best, strict=True)}
        out.update(ok=True, predicted=pred, checked=checked, gain=max(pred, checked),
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
        Fitted parameters: key, value, stderr, ci95, unit, start, bounds.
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

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready (per-channel errors included)."""
        return {"name": self.name, "parameters": self.parameters, "gain_cv": self.gain_cv,
                "delta_bic": self.delta_bic, "aic": self.aic, "bic": self.bic,
                "cost": self.cost, "heldout": self.heldout, "output_gain": self.output_gain,
                "outputs": list(self.outputs), "accepted": self.accepted,
                "reasons": self.reasons, "ok": self.ok, "message": self.message,
                "n_sims": self.n_sims, "wall_s": self.wall_s, "fitted": self.fitted,
                "screen": {k: v for k, v in self.screen.items() if k != "x"}}


@dataclass(frozen=True, kw_only=True)
class Diagnosis:
    """The outcome of :func:`diagnose`.

    Attributes
    ----------
    runs : tuple of str
        Run names.
    accepted : str or None
        The accepted effect, or None.
    ranking : tuple of Candidate
        Candidates, best first.
    baseline : Candidate
        The declared-only calibration (name ``"(declared only)"``).
    params_after : Params
        The calibrated parameters (with the accepted effect switched on).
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
    accepted: str | None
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
    (the full candidate fits), ``final``."""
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
        return {"accepted": self.accepted, "summary": self.summary, "runs": list(self.runs),
                "findings": list(self.findings),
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
    params = [{"key": k, "value": x, "stderr": se, "ci95": ci, "unit": u, "start": x0,
               "bounds": b}
              for k, x, se, ci, u, x0, b in zip(d["keys"], d["x"], d["stderr"], d["ci95"],
                                                d["units"], d["x0"], d["bounds"], strict=True)]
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
                     message=d.get("message", ""))


def _rank_key(c: Candidate) -> tuple[bool, float, float]:
    """Sort key: fitted candidates by held-out gain (ties by BIC), then the screened out.

    The candidates the screen kept from the full fit follow, by their screen's gain.
    """
    if c.fitted:
        return (False, -c.gain_cv, c.bic)
    return (True, -c.screen.get("gain", -math.inf), 0.0)


def _rule(c: Candidate) -> list[str]:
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
    return why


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


def _pool(workers: int) -> ProcessPoolExecutor | None:
    if workers <= 1 or "fork" not in mp.get_all_start_methods():
        return None
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork"))


def diagnose(runs: Sequence[MeasuredRun] | MeasuredRun, params: Params | None = None, *,
             declared: Sequence[str] = DECLARED, candidates: Sequence[str] | None = None,
             channels: Sequence[str] | None = None, workers: int = 2, max_nfev: int = 6,
             diff_step: float = 0.02, search_evals: int = 12, block_s: float = 0.1,
             progress: Callable[[str], None] | None = None) -> Diagnosis:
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
        Output channels to fit and score (default: the informative ones of the first run).
    workers : int
        Processes for the candidate loop (1: in-process).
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
    # 1. before
    before_res = [replay(r, p0) for r in runs_l]
    before = [compare(r, res) for r, res in zip(runs_l, before_res, strict=True)]
    if channels is None:
        chans = fit_channels(runs_l, before)
    else:
        chans = [c for c in channels if all(r.has(c) for r in runs_l)]
    if not chans:
        raise InputError("diagnose: no output channel common to every run to fit")
    resid_before = [analyse(r, res, chans) for r, res in zip(runs_l, before_res, strict=True)]
    declared_fp = [free_parameter(p0, k) for k in declared]
    probe = Objective(runs_l, p0, declared_fp, channels=chans)
    sigma = probe.sigma
    probe_sims = probe.n_sims
    say(f"nominal replay done ({len(runs_l)} run(s), channels {', '.join(chans)})")
    _CTX.clear()
    _CTX.update(runs=runs_l, base=p0, declared=declared_fp, channels=chans, sigma=sigma,
                max_nfev=max_nfev, diff_step=diff_step, block_s=block_s)
    # 2. baseline (cheap: only the declared parameters; given 3× the evaluations so that
    # candidates are not credited with the baseline's unfinished convergence)
    _CTX.update(max_nfev=3 * max_nfev, search_evals=3 * search_evals)
    base_d = _fit_model(None)
    _CTX.update(max_nfev=max_nfev, search_evals=search_evals)
    if not base_d.get("ok"):
        raise InputError(f"diagnose: the declared-parameter calibration failed: "
                         f"{base_d.get('message')}")
    _CTX["x_base"] = dict(zip(base_d["keys"], base_d["x"], strict=True))
    say(f"baseline: cost {base_d['cost0']:.4g} -> {base_d['cost']:.4g} "
        f"({base_d['n_sims']} replays, {base_d['wall_s']:.1f} s)")
    base_findings = tuple(baseline_findings(base_d))
    for f in base_findings:
        say(f"baseline: finding: {f}")
    m_eff = base_d["m"] / max(base_d["tau"], 1.0)
    # 3. screen, 4. full fits of the candidates that passed it
    pool = _pool(min(workers, len(cands)))
    try:
        if pool is None:
            screens = [_screen(c) for c in cands]
        else:
            screens = list(pool.map(_screen, cands))
        for sc in screens:
            sc["passed"] = bool(sc["ok"] and sc["gain"] >= SCREEN_MIN_GAIN)
            say(f"screen {sc['name']}: start {100 * sc.get('start_gain', math.nan):.1f} %, "
                f"predicted {100 * sc['predicted']:.1f} %, checked "
                f"{100 * sc['checked']:.1f} % ({'fit' if sc['passed'] else 'not fitted'}, "
                f"{sc['n_sims']} replays, {sc['wall_s']:.1f} s)")
        to_fit = [sc["name"] for sc in screens if sc["passed"]]
        x_scr = [sc.get("x") for sc in screens if sc["passed"]]
        if pool is None:
            raw_fit = [_fit_model(c, x) for c, x in zip(to_fit, x_scr, strict=True)]
        else:
            raw_fit = list(pool.map(_fit_model, to_fit, x_scr))
    finally:
        if pool is not None:
            pool.shutdown()
    fitted = dict(zip(to_fit, raw_fit, strict=True))
    baseline = _candidate(base_d, "(declared only)", None, m_eff, ())
    scored = []
    for c, sc in zip(cands, screens, strict=True):
        outs = tuple(o for o in effect_class(c).outputs if o in chans)
        if c in fitted:
            cand = _candidate(fitted[c], c, base_d, m_eff, outs, sigma)
        else:
            why = (sc.get("message") or "screen failed") if not sc["ok"] else (
                f"screened out: the linearised fit predicts an in-sample gain of "
                f"{100 * sc['predicted']:.1f} % and its step reaches {100 * sc['checked']:.1f} "
                f"% < {100 * SCREEN_MIN_GAIN:.1f} %")
            cand = Candidate(name=c, parameters=[], cost=math.nan, heldout=math.nan,
                             gain_cv=math.nan, aic=math.nan, bic=math.nan, delta_bic=math.nan,
                             output_gain=math.nan, outputs=outs, errors=[], ok=sc["ok"],
                             message=why, fitted=False)
        scored.append(dataclasses.replace(cand, screen=sc))
    for c in scored:
        if c.fitted:
            say(f"candidate {c.name}: gain_cv {100 * c.gain_cv:.1f} %, ΔBIC {c.delta_bic:+.1f}, "
                f"own channels {100 * c.output_gain:.1f} % ({c.wall_s:.1f} s)")
    scored.sort(key=_rank_key)
    accepted = None
    ranked = []
    for i, c in enumerate(scored):
        why = _rule(c)
        ok = i == 0 and not why
        ranked.append(dataclasses.replace(c, accepted=ok, reasons=why))
        if ok:
            accepted = c.name
    # final model
    if accepted is not None:
        best = ranked[0]
        p_after = set_values(p0, {q["key"]: q["value"] for q in best.parameters},
                             enable=(accepted,))
    else:
        p_after = set_values(p0, _CTX["x_base"])
    after_res = [replay(r, p_after) for r in runs_l]
    after = [compare(r, res) for r, res in zip(runs_l, after_res, strict=True)]
    resid_after = [analyse(r, res, chans) for r, res in zip(runs_l, after_res, strict=True)]
    summary = _summary(accepted, ranked, resid_after, runs_l)
    if base_findings:
        summary = (f"Before any ranking: {'; '.join(base_findings)}. The ranking below is built "
                   "on this declared-parameter baseline. " + summary)
    _CTX.clear()
    return Diagnosis(runs=tuple(r.name for r in runs_l), accepted=accepted,
                     findings=base_findings,
                     ranking=tuple(ranked), baseline=baseline, params_after=p_after,
                     before=before, after=after, residual_before=resid_before,
                     residual_after=resid_after, results_before=before_res,
                     results_after=after_res, measured=runs_l, channels=tuple(chans),
                     summary=summary, wall_s=time.perf_counter() - t_wall,
                     workers=max(1, min(workers, len(cands))),
                     replays={"nominal": len(runs_l) + probe_sims,
                              "baseline": int(base_d.get("n_sims", 0)),
                              "screen": int(sum(sc["n_sims"] for sc in screens)),
                              "fit": int(sum(d.get("n_sims", 0) for d in raw_fit)),
                              "final": len(runs_l)})


def baseline_findings(d: Mapping[str, Any]) -> list[str]:
    """:func:`hmt_mj.diagnosis.calibrate.findings` of a fit's plain-data result."""
    rows = [{"parameter": k, "value": x, "unit": u, "lo": b[0], "hi": b[1], "stderr": se,
             "ci95_lo": ci[0], "ci95_hi": ci[1]}
            for k, x, u, b, se, ci in zip(d["keys"], d["x"], d["units"], d["bounds"],
                                          d["stderr"], d["ci95"], strict=True)]
    return findings(rows)


def _summary(accepted: str | None, ranked: Sequence[Candidate],
             resid: Sequence[Mapping[str, ChannelResidual]],
             runs: Sequence[MeasuredRun]) -> str:
    if accepted is not None:
        c = ranked[0]
        return (f"The residual is explained by the effect '{accepted}': held-out error "
                f"{100 * c.gain_cv:.1f} % lower than the declared-parameter calibration, "
                f"ΔBIC {c.delta_bic:+.1f}, its own channels ({', '.join(c.outputs)}) "
                f"{100 * c.output_gain:.1f} % better.")
    lines = ["No candidate of the library explains the residual: the residual is "
             "unexplained."]
    if ranked:
        c = ranked[0]
        lines.append(f"The best candidate, '{c.name}', fails the rule: "
                     f"{'; '.join(c.reasons) or 'not significant'}.")
    for k, run in enumerate(runs):
        worst = sorted(resid[k].values(), key=lambda r: -r.ljung_box.q[0]
                       if r.ljung_box.q else 0.0)[:3]
        for r in worst:
            lines.append(f"Run {run.name}: {r.signature()}.")
    return " ".join(lines)
