"""Replay of measured runs: playback, time base, error table, calibration, residual analysis."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import synthetic  # noqa: E402

from hmt_mj.analysis.residual import analyse, ljung_box, shift_time  # noqa: E402
from hmt_mj.diagnosis.calibrate import calibrate, free_parameter, integrated_time  # noqa: E402
from hmt_mj.diagnosis.replay import ReplayTcu, compare, replay, smooth_speed  # noqa: E402
from hmt_mj.errors import InputError  # noqa: E402
from hmt_mj.interface import Observation  # noqa: E402
from hmt_mj.io.measurement import load_run  # noqa: E402
from hmt_mj.params import Params, with_paths  # noqa: E402

SUBSHIFTS = ("subshift-12-100nm", "subshift-12-300nm", "subshift-12-nodelay")


@pytest.fixture(scope="module")
def nominal_run():
    """A synthetic sub-shift of the nominal rig (no deviations, no effect), with noise."""
    from hmt_mj.experiments.scenarios import run_subshift

    r = run_subshift(synthetic.at_replay_step(Params()), "nominal", load_nm=100.0)
    return synthetic.to_measured(r, "nominal", seed=1, t_start_s=0.3, t_end_s=1.4)


def test_replay_tcu_zero_order_hold(nominal_run):
    run = nominal_run
    tcu = ReplayTcu(run, period_s=1e-3)
    obs = Observation()
    t = run.time_s
    i = len(t) // 2
    c = tcu.step(float(t[i]) + 0.0004, obs)  # between samples: the earlier one holds
    assert c.u_stroke == run["u_stroke"][i]
    assert c.valves == [int(round(run[f"cmd_{n}"][i])) for n in
                        ("cl1", "cl2", "cl3", "cl4", "for", "rev")]


def test_nominal_replay_reproduces_the_nominal_rig(nominal_run):
    """Replaying a run of the nominal model with the nominal model leaves sensor noise."""
    r = replay(nominal_run, Params())
    assert np.allclose(r.time_s, nominal_run.time_s)
    errs = {e.channel: e for e in compare(nominal_run, r)}
    assert errs["p_cl2_pa"].rms < 0.15e5  # noise 0.05 bar, plus the playback's 1 ms ZOH
    assert errs["p_line_pa"].rms < 0.15e5
    assert errs["w_out_rad_s"].rms < 0.5
    assert errs["tq_out_nm"].nccp > 0.99
    for e in errs.values():
        assert e.nrms >= 0 and e.max >= e.rms


def test_replay_refuses_a_run_without_set_points(nominal_run):
    from hmt_mj.io.measurement import MeasuredRun

    ch = {k: v for k, v in nominal_run.channels.items() if k != "tq_load_nm"}
    bad = MeasuredRun(name="bad", description=nominal_run.description, channels=ch)
    with pytest.raises(InputError, match="tq_load_nm"):
        replay(bad)


@pytest.mark.parametrize("name", SUBSHIFTS)
def test_bench_replay_errors(bench_dir: Path, name: str):
    """The nominal model replays every bench sub-shift; the error table is complete."""
    run = load_run(bench_dir / f"{name}.json")
    r = replay(run)
    errs = {e.channel: e for e in compare(run, r)}
    assert set(errs) >= {"p_cl1_pa", "p_cl2_pa", "p_line_pa", "tq_out_nm", "w_out_rad_s"}
    # the model is close where it should be (speeds) and misses the line sag (pressures)
    assert errs["w_out_rad_s"].nccp > 0.99
    assert errs["p_line_pa"].rms > 2e5  # the ~5 bar sag the nominal model lacks
    assert shift_time(run) == pytest.approx(0.5, abs=2e-3)


STROKE_NOISE = 0.002
"""Stroke sensor noise, 1 σ (shared/bench-cases/INDEX.md)."""


@pytest.mark.parametrize("case", ["bench", "bench-cases/none"])
@pytest.mark.parametrize("name", SUBSHIFTS)
def test_replay_starts_at_the_measured_stroke(shared_dir: Path, case: str, name: str):
    """Before the shift the replayed stroke follows the bench's to its sensor noise.

    The bench's history is unknown; its first valve command and stroke fix the hysteresis
    memory (MPIModel.state_at). Started as a monotone approach from 0 under the recorded
    command, the plate sat up to 7e-4 off (pre-shift RMS residual up to 0.0034), which a
    calibration then read as HSU leakage.
    """
    run = load_run(shared_dir / case / f"{name}.json")
    r = replay(run)
    before = np.asarray(run.time_s) < 0.45  # the command comes at 0.5 s
    e = np.asarray(r["istroke"])[before] - np.asarray(run["istroke"])[before]
    # white noise of σ has an RMS of σ; 450 samples estimate it to ~3 % (1.1 σ is 3 s.e.)
    assert float(np.sqrt(np.mean(e ** 2))) < 1.1 * STROKE_NOISE


def test_residual_analysis_of_the_bench_sag(bench_dir: Path):
    """The line-pressure residual is shift-locked, negative, not white."""
    run = load_run(bench_dir / "subshift-12-100nm.json")
    res = analyse(run, replay(run), ["p_line_pa", "p_cl2_pa"])
    a = res["p_line_pa"]
    assert a.shift_locked
    assert not a.ljung_box.white
    assert min(w["mean"] for w in a.windows.values()) < -3e5  # sag of several bar
    assert "p_line_pa" in a.signature()


def test_ljung_box_white_and_coloured():
    rng = np.random.default_rng(0)
    w = rng.normal(size=2000)
    assert ljung_box(w).white
    coloured = np.convolve(w, np.ones(20) / 20, mode="same")
    assert not ljung_box(coloured).white
    assert integrated_time(w) < 1.5
    assert integrated_time(coloured) > 10


def test_free_parameter_bounds():
    p = Params()
    f = free_parameter(p, "clutch.mu")
    assert f.lo == pytest.approx(0.05) and f.hi == pytest.approx(0.2)
    assert f.to_x(f.to_u(0.13)) == pytest.approx(0.13)
    with pytest.raises(InputError, match="no_such"):
        free_parameter(p, "clutch.no_such")
    with pytest.raises(InputError, match="section"):
        free_parameter(p, "mu")


@pytest.mark.slow
def test_calibration_recovers_perturbed_declared_parameters():
    """A rig with mu +8 % and fill time −6 %: calibration recovers both within its intervals
    (issue 6: "calibration of declared parameters with confidence intervals recovers perturbed
    parameters")."""
    from hmt_mj.diagnosis.calibrate import Objective
    from hmt_mj.experiments.scenarios import run_subshift

    mu, fill = 0.108, Params().clutch.fill_time_s * 0.94
    truth = synthetic.at_replay_step(Params().replace({"clutch": {"mu": mu,
                                                                   "fill_time_s": fill}}))
    run = synthetic.to_measured(run_subshift(truth, "cal"), "cal", seed=3, t_start_s=0.3,
                                t_end_s=1.4)
    keys = ["clutch.mu", "clutch.fill_time_s"]
    cal = calibrate(run, keys, Params(), max_nfev=8)
    v = cal.values()
    # the fit reaches the noise floor: its cost is that of the true parameters (same weights;
    # what is left is sensor noise and the playback's ZOH), far below the start's
    floor = Objective([run], Params(), [free_parameter(Params(), k) for k in keys])
    r_true = floor.residual([mu, fill])
    assert cal.cost <= 1.05 * float(np.dot(r_true, r_true))
    assert cal.cost < 0.3 * cal.cost0
    assert v["clutch.mu"] == pytest.approx(mu, rel=0.03)
    assert v["clutch.fill_time_s"] == pytest.approx(fill, rel=0.03)
    for row in cal.table():
        assert row["ci95_lo"] < row["value"] < row["ci95_hi"]
        # the true value lies in the 95 % interval (PHYSICS-independent: the interval is the
        # claim of the calibration)
    assert cal.ci95[0, 0] < mu < cal.ci95[0, 1]
    assert cal.ci95[1, 0] < fill < cal.ci95[1, 1]
    assert len(cal.cost_trace) == cal.n_sims


def test_replay_on_the_measured_plate(nominal_run):
    """``sim.replay_stroke_cutoff_hz`` > 0: the HSU strokes as measured, low-passed at that
    cutoff (``smooth_speed``, zero phase), and the valve command drives nothing; the rest of the
    rig replays as with the plate (the run is the nominal rig's, so the hydromechanical outputs
    keep the bounds of test_nominal_replay_reproduces_the_nominal_rig)."""
    from hmt_mj.io.measurement import MeasuredRun

    run = nominal_run
    p = with_paths(Params(), {"sim.replay_stroke_cutoff_hz": 2.0})
    r = replay(run, p)
    want = smooth_speed(np.asarray(run["istroke"]), run.sample_rate_hz, 2.0)
    # the plant period is the run's sample period: the prescribed stroke lands on the samples
    assert float(np.max(np.abs(np.asarray(r["istroke"]) - want))) < 1e-12
    errs = {e.channel: e for e in compare(run, r)}
    assert errs["p_cl2_pa"].rms < 0.15e5
    assert errs["w_out_rad_s"].rms < 0.5
    assert errs["tq_out_nm"].nccp > 0.99
    shifted = MeasuredRun(name="shifted-u", description=run.description,
                          channels={**run.channels, "u_stroke": np.asarray(run["u_stroke"]) + 0.2})
    assert np.array_equal(replay(shifted, p)["tq_out_nm"], r["tq_out_nm"])
    # a run without the stroke channel cannot be replayed on it: the error names run and field
    ch = {k: v for k, v in run.channels.items() if k != "istroke"}
    bad = MeasuredRun(name="no-stroke", description=run.description, channels=ch)
    with pytest.raises(InputError, match="'no-stroke'.*replay_stroke_cutoff_hz.*'istroke'"):
        replay(bad, p)


def test_prescribed_stroke_must_start_at_the_initial_stroke(nominal_run):
    """``simulate(..., istroke=)`` refuses a stroke profile that does not start where the
    initial state puts the plate (the steady state would be computed at another stroke)."""
    from hmt_mj.diagnosis.replay import initial_state
    from hmt_mj.sim.rig import run_rig

    init = initial_state(nominal_run)
    with pytest.raises(InputError, match="istroke: the prescribed stroke starts at"):
        run_rig(Params(), ReplayTcu(nominal_run, period_s=1e-3), duration_s=0.01, initial=init,
                w_in_rad_s=float(nominal_run["w_in_rad_s"][0]), tq_load_nm=100.0,
                istroke=init.istroke + 0.01)
