"""The model against a plant it did not generate: the labelled cases of the independent bench.

``shared/bench-cases/`` holds runs of the same virtual bench as ``shared/bench/``: its own
inertia lumping, fill law, losses and sensor placement, hardware deviations of 2-5 % drawn once
per case, and sensor noise. ``INDEX.md`` says what each case carries and gives the deviations, so
the true values of the declared parameters are known (nominal × (1 + d)). Each case is diagnosed
once, on its three sub-shift runs together, exactly as ``hmt-mj diagnose`` does (default
declared set, default settings), and the tests below share that result (issue 11, points 3-5).
``none`` is also diagnosed once with the identification settings (IDENTIFY_PARAMS,
IDENTIFY_DECLARED: ``--lockup-timing --measured-stroke --declare inertia.motor_kgm2``), which
meet points 3 and 4 together.
"""

from __future__ import annotations

import functools
import re
from pathlib import Path

import numpy as np
import pytest

from hmt_mj.analysis.bench_shifts import shift_agreement
from hmt_mj.diagnosis import lockup
from hmt_mj.diagnosis.calibrate import calibrate
from hmt_mj.diagnosis.diagnose import DECLARED, declared_parameter, diagnose
from hmt_mj.diagnosis.replay import MEASURED_STROKE_CUTOFF_HZ, compare, replay
from hmt_mj.io.measurement.readers import load_run
from hmt_mj.params import Params, with_paths
from hmt_mj.units import BAR_TO_PA, RPM_TO_RAD_S

RUNS = ("subshift-12-nodelay", "subshift-12-100nm", "subshift-12-300nm")

EXPECTED: dict[str, tuple[str, ...]] = {
    "none": (),
    "clutch_drag": ("open_clutch_drag",),
    "shaft_compliance": ("driveline_compliance",),
    "hsu_leak_growth": ("hsu_leakage_pressure",),
    "line_sag+clutch_drag": ("line_sag", "open_clutch_drag"),
}
"""What the diagnosis must accept, in order (INDEX.md names what each plant carries;
``line_sag+clutch_drag`` carries two effects, and line sag is the larger one in these runs)."""

INDEX_NAMES = {"clutch.mu": "cl_mu", "clutch.a_dis_s": "a_dis", "hsu.leakage_m3_s_pa": "C_L"}
"""Declared parameters and INDEX.md's column names for their deviations."""


def deviations(index_md: Path, case: str) -> dict[str, float]:
    """The hardware deviations of ``case`` from INDEX.md's table, as fractions."""
    lines = index_md.read_text().splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("| case | `cl_mu`"))
    cols = [c.strip().strip("`") for c in lines[head].strip("|").split("|")]
    for line in lines[head + 2:]:
        if not line.startswith("|"):
            break
        cells = [c.strip().strip("`") for c in line.strip("|").split("|")]
        if cells[0] == case:
            return {k: float(re.sub(r"[ %+]", "", v)) / 100.0
                    for k, v in zip(cols[1:], cells[1:], strict=True)}
    raise KeyError(case)


@pytest.fixture(scope="module")
def diagnosed(bench_cases_dir: Path):
    """``diagnosed(case)``: the diagnosis of the case's three sub-shift runs (cached)."""

    @functools.cache
    def get(case: str, lockup_timing: bool = False, identify: bool = False):
        runs = [load_run(bench_cases_dir / case / f"{n}.json") for n in RUNS]
        if identify:
            return diagnose(runs, IDENTIFY_PARAMS, declared=IDENTIFY_DECLARED,
                            lockup_timing=True)
        return diagnose(runs, lockup_timing=lockup_timing)

    return get


IDENTIFY_PARAMS = with_paths(Params(), {"sim.replay_stroke_cutoff_hz": MEASURED_STROKE_CUTOFF_HZ})
IDENTIFY_DECLARED = (*DECLARED, "inertia.motor_kgm2")
"""The identification settings (docs/diagnosis.md, "Identifying the declared parameters"):
``hmt-mj diagnose --lockup-timing --measured-stroke --declare inertia.motor_kgm2``."""


NOT_YET = {"hsu_leak_growth": (
    "not met: these runs record no HSU motor speed, so the growth (C_L x 1.12 / 1.34 at 30 / "
    "86 bar) shows only at each shift's kiss and lock-up. On our own model as the plant the "
    "same runs name it (test_diagnose.py::test_leak_growth_of_the_bench_strength); here "
    "hsu_leakage_pressure's compensated screen loses 15 %, and the true growth with the "
    "declared set refitted to it fits 3.4-6 % worse than a constant coefficient (6 % with the "
    "rig's inertia at its truth): it gives the bench's speed step at the 300 N·m lock-up, and "
    "the model's torque after the lock-up does not take that step the bench's way (stop 29). "
    "With the HSU motor's drag declared too, the true growth fits 0.24 % better than the "
    "constant and recovers C_L0 within 1 %, a twentieth of the 5 % held-out gain the rule asks: "
    "these runs carry too little of its evidence (stop 30). docs/diagnosis.md")}
"""Cases the diagnosis does not get right yet, and why (strict: a pass is reported)."""


def group(case: str) -> pytest.MarkDecorator:
    """The pytest-xdist group of the tests that read ``diagnosed(case)``: each case's diagnosis
    is computed on one worker, once (tests/conftest.py)."""
    return pytest.mark.xdist_group(f"bench-case-{case}")


def cases(not_met: dict[str, str]) -> list:
    """Every case of EXPECTED in its xdist group, those in ``not_met`` as strict xfails."""
    return [pytest.param(c, marks=[group(c)] + ([pytest.mark.xfail(strict=True, reason=not_met[c])]
                                                if c in not_met else [])) for c in EXPECTED]


@pytest.mark.slow
@pytest.mark.parametrize("case", cases(NOT_YET))
def test_diagnosis_of_the_independent_cases(diagnosed, case: str):
    d = diagnosed(case)
    want = EXPECTED[case]
    # issue 11 point 5: none -> nothing accepted; one effect -> that effect; line sag + drag ->
    # line sag ranked and accepted first
    assert d.accepted[:1] == want[:1], d.summary
    if want:
        assert d.ranking[0].name == want[0]
        # the screen never kept the true effect from its full fit
        assert next(c for c in d.ranking if c.name == want[0]).fitted
        # issue 12 point 2: selected in at least 80 % of the time-block resamples
        assert d.steps[0].ranking[0].inclusion >= 0.8
    # the sub-shift runs hold the stroke through the shift (the bench TCU's valve command moves
    # by ~0.01, a servo rate far below the rate limit's lower bound of 0.5 1/s): a swash-plate
    # rate limit changes no output, and its screen says so instead of fitting it
    swash = next(c for c in d.steps[0].ranking if c.name == "swash_rate_limit")
    assert swash.screen["inert"] and not swash.fitted, swash.message


EXTRA: dict[str, str] = {}
"""Cases whose whole set the forward selection does not get right yet, and why (strict)."""


@pytest.mark.slow
@pytest.mark.parametrize("case", cases(NOT_YET | EXTRA))
def test_forward_selection_finds_the_whole_set(diagnosed, case: str):
    """issue 12 points 1, 2 and 4: the whole set, in order, and nothing more; every accepted
    effect selected in ≥ 80 % of the resamples; line sag + drag: both, line sag first."""
    d = diagnosed(case)
    want = EXPECTED[case]
    assert d.accepted == want, d.summary
    for step, name in zip(d.steps, want, strict=False):
        assert step.accepted == name
        assert step.ranking[0].inclusion >= 0.8
    if len(want) == 2:
        # the masking check: the reduced model without the second effect is the second step's
        # baseline, taken from there (no replay); the one without the first effect was only
        # screened in the first step (its screen below a quarter of the first effect's,
        # SCREEN_DOMINANCE), so it is refitted, from its screen's step (docs/diagnosis.md)
        reused = {m["name"]: m["reused"] for m in d.masking}
        assert reused == {want[0]: False, want[1]: True}
        assert all(not m["reasons"] for m in d.masking)
        assert d.replays["masking"] == next(m["n_sims"] for m in d.masking
                                            if m["name"] == want[0])


def recovered(d, bench_cases_dir: Path):
    """(key, tolerance, true value, fitted row) of the declared parameters point 3 names, on
    bench-cases/none: μ ±5 %, a_dis ±10 %, C_L ±20 %, the truth nominal × (1 + d) (INDEX.md)."""
    dev = deviations(bench_cases_dir / "INDEX.md", "none")
    nominal = Params()
    fitted = {p["key"]: p for p in d.baseline.parameters}
    for key, tol in (("clutch.mu", 0.05), ("clutch.a_dis_s", 0.10),
                     ("hsu.leakage_m3_s_pa", 0.20)):
        section, name = key.split(".")
        truth = getattr(getattr(nominal, section), name) * (1.0 + dev[INDEX_NAMES[key]])
        yield key, tol, truth, fitted[key]


@pytest.mark.slow
@group("none")
def test_declared_calibration_recovers_the_true_values(diagnosed, bench_cases_dir: Path):
    """issue 11 point 3 on bench-cases/none: μ ±5 %, a_dis ±10 %, C_L ±20 % of the truth
    (nominal × (1 + d), INDEX.md), each true value inside its 95 % interval. The bench's losses
    are the HSU's efficiencies, shaft drags and the charge pump (INDEX.md): it has no mesh
    losses, so the truth of the declared mesh efficiency is 1, the end of its valid range, and
    the only finding allowed is the one that says so."""
    d = diagnosed("none")
    fitted = {p["key"]: p for p in d.baseline.parameters}
    for key, tol, truth, p in recovered(d, bench_cases_dir):
        assert p["value"] == pytest.approx(truth, rel=tol), key
        assert p["ci95"][0] <= truth <= p["ci95"][1], (key, p["ci95"], truth)
    # truth 1 (no mesh loss); 0.995 is half the nominal 0.99's loss
    assert fitted["losses.mesh_eta_planetary"]["value"] >= 0.995
    for f in d.findings:
        assert "end of its physically valid range" in f and "mesh_eta" in f, d.findings


@pytest.mark.slow
@group("none")
def test_lockup_timing_calibration_of_the_plant_without_effects(diagnosed,
                                                                bench_cases_dir: Path):
    """``diagnose(..., lockup_timing=True)`` on bench-cases/none (hmt_mj.diagnosis.lockup): the
    fits weigh each clutch lock-up by its timing instead of the torque samples at it. Point 3's
    tolerances hold, μ's and the leakage coefficient's truths inside their intervals (a_dis's
    interval ends 0.03 ms above its truth, 0.05 of its half-width, too close to assert),
    nothing is accepted, the leakage coefficient lands closer to its truth than the plain fit's
    (whose optimum is set by which lock-up sample flips, docs/diagnosis.md), and every fitted
    lock-up is within one sample of the bench's (the interval the samples give it)."""
    d = diagnosed("none", lockup_timing=True)
    plain = diagnosed("none")
    assert d.accepted == ()
    errors = {}
    for fit in (d, plain):
        for key, tol, truth, p in recovered(fit, bench_cases_dir):
            errors[(fit is d, key)] = abs(p["value"] / truth - 1.0)
            if fit is d:
                assert errors[(True, key)] <= tol, (key, p["value"], truth)
                if key != "clutch.a_dis_s":
                    assert p["ci95"][0] <= truth <= p["ci95"][1], (key, p["ci95"], truth)
    key = "hsu.leakage_m3_s_pa"
    assert errors[(True, key)] < errors[(False, key)], errors
    for run, res in zip(d.measured, d.results_after, strict=True):
        t = np.asarray(run.time_s)
        locks = lockup.find_lockups(run)
        assert len(locks) == 1, run.name  # each sub-shift's CL2
        t_lock = lockup.model_lock_time(res, locks[0], t)
        assert t_lock is not None and abs(t_lock - locks[0].t_mid_s) <= locks[0].period_s, (
            run.name, t_lock, locks[0].t_mid_s)


@pytest.mark.slow
@group("none")
def test_evidence_of_the_declared_parameters(diagnosed):
    """Where the baseline's parameters get their information on bench-cases/none (the
    diagnosis' evidence table, no replay). A clutch's friction and fill act only while it
    slips or fills, in the shift (0…0.5 s after the command, the windows 'fill' and 'plateau';
    these runs lock up 0.24 s after it): μ and the fill time draw at least 90 % of their
    information there. The HSU's mechanical-hydraulic efficiencies scale its pressure and the
    input torque per transmitted torque at the operating point (PHYSICS.md eqs (2), (4)): at
    least half of theirs comes from outside the shift. The groups listed (each ≥ 2 % of its
    parameter's information) cover at least 80 % of it, and at the optimum the share-weighted
    pulls of an interior parameter cancel to within 1 % of its value."""
    d = diagnosed("none")
    ev = d.baseline.evidence
    share: dict[str, dict[str, float]] = {}
    net: dict[str, float] = {}
    for r in ev:
        w = "shift" if r["window"] in ("fill", "plateau") else "outside"
        share.setdefault(r["parameter"], {"shift": 0.0, "outside": 0.0})[w] += r["share"]
        net[r["parameter"]] = net.get(r["parameter"], 0.0) + r["share"] * r["pull_rel"]
    assert set(share) == {p["key"] for p in d.baseline.parameters}
    for key in ("clutch.mu", "clutch.fill_time_s"):
        assert share[key]["shift"] >= 0.90, (key, share[key])
    for key in ("losses.hsu_pump_eta_hm", "losses.hsu_motor_eta_hm"):
        assert share[key]["outside"] >= 0.50, (key, share[key])
    at_bound = {p["key"] for p in d.baseline.parameters
                if min(p["value"] - p["bounds"][0], p["bounds"][1] - p["value"])
                <= 1e-3 * (p["bounds"][1] - p["bounds"][0])}
    for key, s in share.items():
        assert s["shift"] + s["outside"] >= 0.80, (key, s)
        if key not in at_bound:
            assert abs(net[key]) <= 0.01, (key, net[key])


@pytest.mark.slow
@group("clutch_drag")
def test_evidence_of_the_accepted_drag(diagnosed):
    """Where the accepted open_clutch_drag's coefficient gets its information on
    bench-cases/clutch_drag: in the no-delay sub-shift both range clutches are open between the
    off-going's dump and the on-coming's kiss, and the output torque is then the open packs'
    drag alone (PHYSICS.md §5 item 10), so that run's output torque in the shift window is the
    coefficient's largest evidence group."""
    d = diagnosed("clutch_drag")
    acc = [c for st in d.steps for c in st.ranking if c.accepted]
    assert [c.name for c in acc] == ["open_clutch_drag"], d.summary
    rows = [r for r in acc[0].evidence if r["parameter"].startswith("effects.open_clutch_drag.")]
    assert rows, acc[0].evidence
    top = max(rows, key=lambda r: r["share"])
    assert (top["run"], top["channel"], top["window"]) == (
        "subshift-12-nodelay", "tq_out_nm", "fill"), rows


@pytest.mark.slow
@group("none")
def test_residual_of_the_plant_without_effects(diagnosed):
    """issue 11 point 4 on bench-cases/none after the declared calibration: input and output
    torque ≤ 3 N·m RMS, HSU pressure ≤ 2.5 bar, output speed ≤ 1.5 r/min (its sensor noise is
    1 r/min). Met on every run and channel but the output torque of subshift-12-nodelay (3.79
    N·m: the kiss ramp and the ~16 Hz mode after lock-up, docs/diagnosis.md), which is asserted
    to improve only; with the identification settings it is met too
    (test_identification_of_the_plant_without_effects)."""
    d = diagnosed("none")
    limits = {"tq_in_nm": 3.0, "tq_out_nm": 3.0, "p_hsu_pa": 2.5 * BAR_TO_PA,
              "w_out_rad_s": 1.5 * RPM_TO_RAD_S}
    for k, name in enumerate(d.runs):
        after = {e.channel: e.rms for e in d.after[k]}
        before = {e.channel: e.rms for e in d.before[k]}
        for ch, lim in limits.items():
            if not (name.endswith("nodelay") and ch == "tq_out_nm"):
                assert after[ch] <= lim, (name, ch, after[ch])
        # the torques, the channels the losses and the clutch act on, improve on every run
        for ch in ("tq_in_nm", "tq_out_nm"):
            assert after[ch] < before[ch], (name, ch)


@pytest.mark.slow
@group("none")
def test_identification_of_the_plant_without_effects(diagnosed, bench_cases_dir: Path):
    """issue 11 points 3 and 4 together on bench-cases/none, with the identification settings
    (IDENTIFY_PARAMS, IDENTIFY_DECLARED): the stroke replayed as measured (the open-loop plate's
    drift no longer reads as leakage), each lock-up fitted by its timing, and the HSU motor's
    inertia declared (it sets the hydraulic spring's mode that rings after the no-delay
    lock-up, PHYSICS.md §5 item 8; the bench lumps its inertias its own way, INDEX.md). μ ±5 %,
    a_dis ±10 %, C_L ±20 % of the truth, each inside its 95 % interval; nothing accepted; and
    every channel of every run within point 4's bounds (input and output torque 3 N·m, HSU
    pressure 2.5 bar, output speed 1.5 r/min RMS), the no-delay run's output torque included."""
    d = diagnosed("none", identify=True)
    assert d.accepted == ()
    for key, tol, truth, p in recovered(d, bench_cases_dir):
        assert p["value"] == pytest.approx(truth, rel=tol), key
        assert p["ci95"][0] <= truth <= p["ci95"][1], (key, p["ci95"], truth)
    # the inertia is identified: inside its bounds, with a finite interval (no finding on it)
    assert not any("inertia.motor_kgm2" in f for f in d.findings), d.findings
    limits = {"tq_in_nm": 3.0, "tq_out_nm": 3.0, "p_hsu_pa": 2.5 * BAR_TO_PA,
              "w_out_rad_s": 1.5 * RPM_TO_RAD_S}
    for k, name in enumerate(d.runs):
        after = {e.channel: e.rms for e in d.after[k]}
        for ch, lim in limits.items():
            assert after[ch] <= lim, (name, ch, after[ch])


@pytest.mark.slow
@group("none")
def test_speed_loop_from_the_input_speed(diagnosed, bench_cases_dir: Path):
    """The replay's drive is a PI speed loop (DriveParams, gains assumed), so the input speed's
    dip and recovery at each shift are the model's own and a calibration may fit them
    (replay.REPLAYED_INPUTS). Fitting the loop's two gains to the input speed and the torques
    on the identification baseline of bench-cases/none: the fit lowers its cost, identifies
    both gains (inside their bounds, finite intervals: no finding), and the no-delay run's
    output torque falls, since in the tie-up after the lock-up (both range clutches locked) the
    drivetrain is geared to the input shaft and the output torque follows the input's
    acceleration, which the loop sets (docs/diagnosis.md, "The bench's speed loop"). On the
    launch, which neither fit saw, the 2→3 kiss jolt agrees within TOLERANCES with the loop
    held and with it fitted, and closer to the bench's with it fitted."""
    d = diagnosed("none", identify=True)
    keys = ("drive.speed_gain_nm_s_rad", "drive.integral_gain_nm_rad")
    free = [declared_parameter(d.params_after, k) for k in keys]
    cal = calibrate(d.measured, free, d.params_after,
                    channels=["tq_out_nm", "tq_in_nm", "w_in_rpm"], lockup_timing=True,
                    workers=2, max_nfev=4, search_evals=12)
    assert cal.cost < cal.cost0, (cal.cost, cal.cost0)
    assert cal.findings() == [], cal.findings()
    assert np.all(np.isfinite(cal.ci95)), cal.ci95
    k = list(d.runs).index("subshift-12-nodelay")
    before = {e.channel: e.rms for e in d.after[k]}["tq_out_nm"]
    after = compare(d.measured[k], replay(d.measured[k], cal.params), ["tq_out_nm"])[0].rms
    assert after < before, (after, before)
    # a run it was not fitted to: the launch's 2→3 kiss jolt (peak-to-peak of the output
    # torque) moves towards the bench's, replayed on the valve's plate as a TCU drives it
    launch = load_run(bench_cases_dir / "none" / "launch-15kph.json")
    err = []
    for p in (d.params_after, cal.params):
        pv = with_paths(p, {"sim.replay_stroke_cutoff_hz": 0.0})
        (a,) = [a for a in shift_agreement(launch, replay(launch, pv), pv)
                if a.label.startswith("2->3")]
        assert a.ok, (a.label, a.failures)
        err.append(abs(a.differences["peak_to_peak_rel"]))
    assert err[1] < err[0], err


@pytest.fixture(scope="module")
def none_shifts(diagnosed, bench_cases_dir: Path) -> list:
    """(run name, ShiftAgreement) of every shift of the calibrated model of bench-cases/none:
    the three sub-shifts it was fitted to and the launch's 1→2 and 2→3, which it was not
    (the launch replayed once for the two tests below, which share the "none" group)."""
    d = diagnosed("none")
    assert d.accepted == ()
    p = d.params_after
    launch = load_run(bench_cases_dir / "none" / "launch-15kph.json")
    pairs = [*zip(d.measured, d.results_after, strict=True), (launch, replay(launch, p))]
    out = [(run.name, a) for run, res in pairs for a in shift_agreement(run, res, p)]
    assert len(out) == 5, [f"{n} {a.label}" for n, a in out]  # three sub-shifts, launch's two
    return out


def _launch_2_3(name: str, label: str) -> bool:
    return name == "launch-15kph" and label.startswith("2->3")


@pytest.mark.slow
@group("none")
def test_shift_quality_of_the_calibrated_model(none_shifts):
    """issue 14 point 5: the model a TCU is tuned on (the declared calibration of the three
    sub-shift runs of bench-cases/none, nothing accepted) reproduces the measured shifts within
    TOLERANCES: minimum torque ratio ±0.05, duration ±10 ms, peak-to-peak ±15 %. Asserted here
    for the three sub-shifts and the launch's 1→2; its 2→3 in the test below."""
    for name, a in none_shifts:
        if not _launch_2_3(name, a.label):
            assert a.ok, (name, a.label, a.failures)


@pytest.mark.slow
@group("none")
@pytest.mark.xfail(strict=True, reason=(
    "not met since the PI replay drive: the launch's 2→3 kiss jolt, peak-to-peak, is 16.6 % "
    "larger in the model than on the bench (tolerance ±15 %; it was +12 % with the former "
    "proportional drive, and the integral gain trades it: 500 N·m/rad gives +12.6 % but moves "
    "the leakage coefficient's interval off its true value). The identification settings' "
    "calibration meets it: test_shift_quality_of_the_identified_model. docs/diagnosis.md"))
def test_shift_quality_of_the_launch_2_3(none_shifts):
    """issue 14 point 5 for the launch's 2→3, which the calibration was not fitted to."""
    for name, a in none_shifts:
        if _launch_2_3(name, a.label):
            assert a.ok, (name, a.label, a.failures)


@pytest.mark.slow
@group("none")
def test_shift_quality_of_the_identified_model(diagnosed, bench_cases_dir: Path):
    """issue 14 point 5 with the identification settings' calibration (IDENTIFY_PARAMS,
    IDENTIFY_DECLARED), replayed as a TCU would drive it: the plate from the valve's command
    (sim.replay_stroke_cutoff_hz 0; the measured plate kept only the plate's drift out of the
    fit, and a launch's stroke is not held). Every shift of bench-cases/none agrees within
    TOLERANCES, the launch's 2→3 included, which the default calibration misses (the strict
    expected failure above): the launch was not fitted, so this is the calibration predicting
    a run it has not seen."""
    d = diagnosed("none", identify=True)
    p = with_paths(d.params_after, {"sim.replay_stroke_cutoff_hz": 0.0})
    launch = load_run(bench_cases_dir / "none" / "launch-15kph.json")
    shifts = [(r.name, a) for r in (*d.measured, launch)
              for a in shift_agreement(r, replay(r, p), p)]
    assert len(shifts) == 5, [f"{n} {a.label}" for n, a in shifts]
    for name, a in shifts:
        assert a.ok, (name, a.label, a.failures)
