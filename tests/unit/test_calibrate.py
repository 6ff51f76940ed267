"""The calibration's bookkeeping on a residual with a closed form (no simulation).

A linear residual ``r(x) = a·(x − x*)`` has the Jacobian ``a`` everywhere, so the interval the
calibration reports at any point is known exactly: ``se = sqrt(τ·σ²/(aᵀa))`` with
``σ² = rᵀr/(m − k)`` at *that* point.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import optimize

from hmt_mj.diagnosis import calibrate as cal
from hmt_mj.diagnosis.calibrate import FreeParameter, calibrate
from hmt_mj.diagnosis.diagnose import baseline_findings
from hmt_mj.params import Params

A = np.array([1.0, 2.0, -1.5, 0.5])
X_TRUE = 0.12


class LinearObjective:
    """Duck-typed :class:`hmt_mj.diagnosis.calibrate.Objective` with ``r = A·(x − X_TRUE)``."""

    def __init__(self, free: FreeParameter) -> None:
        self.free = (free,)
        self.n_sims = 0
        self.trace: list[float] = []

    def residual(self, x) -> np.ndarray:
        self.n_sims += 1
        r = A * (float(x[0]) - X_TRUE) + np.array([0.01, -0.02, 0.015, 0.005])
        self.trace.append(float(r @ r))
        return r

    def residual_u(self, u) -> np.ndarray:
        return self.residual([self.free[0].to_x(float(u[0]))])

    def tau(self, x) -> float:
        return 1.0

    def params_at(self, x) -> Params:
        return Params()


def _free() -> FreeParameter:
    return FreeParameter(key="clutch.mu", start=0.10, lo=0.05, hi=0.20, unit="1")


def test_intervals_belong_to_the_start_point_when_the_start_is_kept(monkeypatch):
    # Bug (issue 10): when the solver ended worse than the start, the start values were kept
    # but the solver's Jacobian from its end point was used for their intervals.
    def worse_end(fun, u0, **kw):
        u_end = np.array([0.99])
        return optimize.OptimizeResult(x=u_end, fun=fun(u_end) * 10.0, status=1,
                                       message="fake end point",
                                       jac=np.full((A.size, 1), 1e3))

    monkeypatch.setattr(cal.optimize, "least_squares", worse_end)
    res = calibrate([], [_free()], objective=LinearObjective(_free()), search_evals=0)
    assert "start values kept" in res.message
    assert res.x[0] == pytest.approx(0.10)
    # the Jacobian in x is A (the residual is linear): the reported one must be it
    np.testing.assert_allclose(res.jac[:, 0], A, rtol=1e-6)
    r = res.residual
    se = np.sqrt((r @ r) / (A.size - 1) / (A @ A))
    assert res.stderr[0] == pytest.approx(se, rel=1e-6)


def test_intervals_at_the_solution_on_a_linear_residual():
    res = calibrate([], [_free()], objective=LinearObjective(_free()), search_evals=0,
                    max_nfev=20)
    np.testing.assert_allclose(res.jac[:, 0], A, rtol=1e-5)
    # least squares of r = A·(x − x*) + e: x = x* − (A·e)/(A·A)
    e = np.array([0.01, -0.02, 0.015, 0.005])
    assert res.x[0] == pytest.approx(X_TRUE - (A @ e) / (A @ A), abs=1e-6)
    lo, hi = res.ci95[0]
    assert lo < res.x[0] < hi


def test_a_parameter_at_a_bound_is_a_finding():
    # issue 11: the optimum of r = A·(x − 0.30) lies beyond the upper bound 0.20, so the fit
    # ends on it: the declared physics cannot reach the data inside the valid range
    class Beyond(LinearObjective):
        def residual(self, x):
            self.n_sims += 1
            r = A * (float(x[0]) - 0.30)
            self.trace.append(float(r @ r))
            return r

    res = calibrate([], [_free()], objective=Beyond(_free()), search_evals=8, max_nfev=20)
    assert res.x[0] == pytest.approx(0.20, rel=1e-3)
    found = res.findings()
    assert any("clutch.mu sits at its upper bound" in f for f in found), found
    assert res.to_dict()["findings"] == found


def test_an_unidentified_parameter_is_a_finding():
    # a residual that does not depend on the parameter: zero Jacobian, infinite interval
    class Flat(LinearObjective):
        def residual(self, x):
            self.n_sims += 1
            r = np.array([0.01, -0.02, 0.015, 0.005])
            self.trace.append(float(r @ r))
            return r

    res = calibrate([], [_free()], objective=Flat(_free()), search_evals=0)
    assert any("do not identify clutch.mu" in f for f in res.findings()), res.findings()


def test_findings_of_a_clean_fit_are_empty():
    rows = [{"parameter": "clutch.mu", "value": 0.1, "unit": "1", "lo": 0.05, "hi": 0.2,
             "stderr": 0.001, "ci95_lo": 0.098, "ci95_hi": 0.102}]
    assert cal.findings(rows) == []
    rows[0]["value"] = 0.05
    assert cal.findings(rows) == [
        "the declared physics cannot fit these runs: clutch.mu sits at its lower bound "
        "(0.05, bounds [0.05, 0.2])"]


def test_a_parameter_at_its_physical_limit_is_a_finding_that_says_so():
    # a mesh efficiency's valid range ends at 1 (LossParams metadata): free_parameter marks
    # that bound as the physical limit, and a fit ending there says it sits at the end of its
    # valid range (a plant without mesh losses has η = 1), not that the physics cannot fit
    from hmt_mj.params import Params

    fp = cal.free_parameter(Params(), "losses.mesh_eta_range")
    assert (fp.lo, fp.hi, fp.hi_limit) == (0.9, 1.0, True)
    assert not cal.free_parameter(Params(), "clutch.mu").hi_limit  # 0.5-2x: a plausibility bound
    rows = [{"parameter": fp.key, "value": 1.0, "unit": "1", "lo": fp.lo, "hi": fp.hi,
             "lo_limit": fp.lo_limit, "hi_limit": fp.hi_limit, "stderr": 0.002,
             "ci95_lo": 0.996, "ci95_hi": 1.004}]
    assert cal.findings(rows) == [
        "losses.mesh_eta_range sits at the upper end of its physically valid range (1, range "
        "[0.9, 1]): these runs put it there, or would put it beyond"]
    d = {"keys": [fp.key], "x": [1.0], "units": ["1"], "bounds": [[0.9, 1.0]],
         "limits": [[True, True]], "stderr": [0.002], "ci95": [[0.996, 1.004]]}
    assert baseline_findings(d) == cal.findings(rows)


def test_diagnosis_baseline_findings_from_the_fit_record():
    d = {"keys": ["hsu.leakage_m3_s_pa"], "x": [1.5e-12], "units": ["m³/(s·Pa)"],
         "bounds": [[1.5e-12, 6e-12]], "stderr": [1e-13], "ci95": [[1.3e-12, 1.7e-12]]}
    assert baseline_findings(d) == [
        "the declared physics cannot fit these runs: hsu.leakage_m3_s_pa sits at its lower "
        "bound (1.5e-12 m³/(s·Pa), bounds [1.5e-12, 6e-12])"]


def test_run_jackknife_measures_how_the_runs_disagree():
    # two "runs" whose data say c_1 and c_2 of a model y = x (one parameter): the residual is
    # r = c_j − x, its Jacobian −1, the joint optimum the mean of c_1 and c_2; leaving out run j
    # moves it to the other run's c, so the delete-one jackknife's standard error is
    # sqrt((n−1)/n·Σ(x_−j − x̄)²) = |c_1 − c_2|/2 for n = 2
    m = 50
    jac = -np.ones((2 * m, 1))
    run = np.repeat([0, 1], m)
    c1, c2 = 0.095, 0.105
    x = 0.5 * (c1 + c2)
    residual = np.concatenate([np.full(m, c1 - x), np.full(m, c2 - x)])
    se = cal.run_jackknife(jac, residual, run)
    assert se[0] == pytest.approx(abs(c1 - c2) / 2.0, rel=1e-9)
    # runs that agree: no spread; one run: nothing to leave out
    assert cal.run_jackknife(jac, np.zeros(2 * m), run)[0] == pytest.approx(0.0, abs=1e-15)
    assert cal.run_jackknife(jac[:m], residual[:m], run[:m])[0] == 0.0


def test_evidence_says_which_samples_pull_a_parameter_which_way():
    # a model y = x fitted to two groups of samples that say c_1 and c_2 (weights w_1, w_2 on
    # the residual r = w·(c − x)): the joint optimum is the information-weighted mean, each
    # group's information share is w_g²·m_g / Σ w²·m, and its one-parameter Gauss-Newton step
    # from the optimum is c_g − x (its own least-squares value)
    m1, m2, w1, w2 = 30, 70, 2.0, 1.0
    c1, c2 = 0.090, 0.105
    g1 = np.r_[np.ones(m1, bool), np.zeros(m2, bool)]
    w = np.where(g1, w1, w2)
    c = np.where(g1, c1, c2)
    x = float(np.sum(w**2 * c) / np.sum(w**2))
    jac = -w[:, None]
    residual = w * (c - x)
    rows = cal.evidence(jac, residual, [x], ["clutch.mu"], {"one": g1, "two": ~g1})
    by = {r["group"]: r for r in rows}
    i1, i2 = w1**2 * m1, w2**2 * m2
    assert by["one"]["share"] == pytest.approx(i1 / (i1 + i2), rel=1e-12)
    assert by["two"]["share"] == pytest.approx(i2 / (i1 + i2), rel=1e-12)
    assert by["one"]["pull"] == pytest.approx(c1 - x, rel=1e-12)
    assert by["two"]["pull"] == pytest.approx(c2 - x, rel=1e-12)
    assert by["one"]["pull_rel"] == pytest.approx((c1 - x) / x, rel=1e-12)
    # at the optimum the share-weighted pulls cancel; the larger share comes first
    assert sum(r["share"] * r["pull"] for r in rows) == pytest.approx(0.0, abs=1e-15)
    assert [r["group"] for r in rows] == ["one", "two"]
    # a group below min_share, and one the parameter does not reach, are left out
    assert [r["group"] for r in cal.evidence(jac, residual, [x], ["clutch.mu"],
                                             {"one": g1, "two": ~g1}, min_share=0.5)] == ["one"]
    none = np.zeros(m1 + m2, bool)
    assert cal.evidence(jac, residual, [x], ["clutch.mu"], {"empty": none}) == []
    with pytest.raises(ValueError, match="do not match"):
        cal.evidence(jac, residual[:-1], [x], ["clutch.mu"], {"one": g1})


def test_evidence_groups_partition_the_residual_by_run_channel_and_window(bench_cases_dir):
    # the groups of a diagnosis' evidence table: every residual element in exactly one group,
    # each window the shift-locked one of analysis.residual.WINDOWS on the run's shift command
    from hmt_mj.analysis.residual import WINDOWS, shift_time
    from hmt_mj.diagnosis.diagnose import declared_parameter, evidence_groups
    from hmt_mj.io.measurement.readers import load_run

    run = load_run(bench_cases_dir / "none" / "subshift-12-100nm.json")
    chans = ["tq_out_nm", "p_hsu_pa"]
    obj = cal.Objective([run], Params(), [declared_parameter(Params(), "clutch.mu")],
                        channels=chans, sigma={(0, c): 1.0 for c in chans})  # no replay
    groups = evidence_groups(obj)
    count = np.sum([m.astype(int) for m in groups.values()], axis=0)
    assert count.shape == obj.layout.t_s.shape and np.all(count == 1)
    names = [w for w, _, _ in WINDOWS]
    assert {k[0] for k in groups} == {run.name} and {k[1] for k in groups} == set(chans)
    assert {k[2] for k in groups} == set(names)  # the run spans every window
    t0 = shift_time(run)
    for (_, _, w), mask in groups.items():
        a, b = dict((n, (lo, hi)) for n, lo, hi in WINDOWS)[w]
        dt = obj.layout.t_s[mask] - t0
        assert dt.max() < b and (w == names[0] or dt.min() >= a)


def test_speculative_compass_search_takes_the_same_steps():
    """pattern_search with ``fun_many`` (both directions of a coordinate evaluated together,
    the way a pool replays them) returns the same point and cost as the plain search, within
    the same evaluation budget: the second direction is counted only where the first failed.
    A bent quadratic valley on the unit box, its optimum at (0.62, 0.31)."""
    def fun(u):
        return np.array([3.0 * (u[0] - 0.62) + 0.5 * (u[1] - 0.31), 2.0 * (u[1] - 0.31),
                         (u[0] - 0.62) * (u[1] - 0.31)])

    calls = []

    def many(vs):
        calls.append(len(vs))
        return [fun(v) for v in vs]

    u0 = np.array([0.3, 0.7])
    f0 = float(fun(u0) @ fun(u0))
    for budget in (5, 12, 40):
        plain = cal.pattern_search(fun, u0, f0, step=0.05, max_evals=budget)
        spec = cal.pattern_search(fun, u0, f0, step=0.05, max_evals=budget, fun_many=many)
        np.testing.assert_array_equal(plain[0], spec[0])
        assert plain[1] == spec[1]
    assert calls and all(c == 2 for c in calls)
    assert cal.pattern_search(fun, u0, f0, step=0.05, max_evals=40)[1] < 1e-3 * f0
