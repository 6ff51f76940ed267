"""The paper's stroke-control experiments (Figs 6, 8, 10, 11) and what it reports (issue 3)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hmt_mj.cli.main import main
from hmt_mj.experiments.scenarios import SCENARIOS
from hmt_mj.params import Params

P = Params()


@pytest.fixture(scope="module")
def steps():
    return SCENARIOS["stroke-steps"].run(P)


@pytest.fixture(scope="module")
def ramp10():
    return SCENARIOS["stroke-ramp-10s"].run(P)


def step_windows(r):
    """(start, end) sample indices of each full 3 s step of the Fig 10 reference."""
    t = r.time_s
    return [(np.searchsorted(t, t0), np.searchsorted(t, t0 + 3.0) - 1)
            for t0 in (2.0, 5.0, 8.0, 11.0, 14.0, 17.0)]


def test_without_compensator_plateau_near_0p016_for_about_1s(steps):
    # paper §3.1: without compensation istroke stays at 0.016 for about 1 s at command 0
    held = steps.metrics["without"]["plateau_s_after_down_steps"]
    assert len(held) == 3
    for h in held:
        assert 0.5 <= h <= 1.5
    r = steps.runs["without"]
    for i0, i1 in step_windows(r)[1::2]:  # the steps down to 0: held, not passing through
        near = np.flatnonzero(np.abs(r["istroke"][i0:i1] - 0.016) < 0.008)
        assert near[-1] - near[0] + 1 == near.size  # one contiguous stay near 0.016


def test_without_compensator_misses_the_command_both_ways(steps):
    # the paper's overshoot/undershoot: stroke stays below 0.5 and above 0 after the steps
    r = steps.runs["without"]
    for k, (i0, i1) in enumerate(step_windows(r)):
        y_end = r["istroke"][i1 - 500:i1]
        if k % 2 == 0:  # step to 0.5
            assert np.max(y_end) < 0.5 - 0.003
        else:  # step to 0: the plate is still held above 0 a second after the step
            assert r["istroke"][i0 + 1000] > 0.005


def test_with_compensator_settles_within_0p005(steps):
    # issue 3: with the compensator the stroke settles within 0.005 of the command
    r = steps.runs["with"]
    for _, i1 in step_windows(r):
        e = r["istroke"][i1 - 1500:i1] - r["istroke_cmd"][i1 - 1500:i1]
        assert np.max(np.abs(e)) < 0.005
    assert steps.metrics["with"]["mean_plateau_s"] < 0.05  # no plateau


@pytest.mark.slow  # 30 s simulated; the steps check the compensator fast
def test_ramp10_compensator_cuts_rms_to_a_third(ramp10):
    # issue 3: on the 10 s ramp the RMS error with the compensator is <= 1/3 of without
    with_, without = ramp10.metrics["with"], ramp10.metrics["without"]
    assert with_["rms_error"] <= without["rms_error"] / 3.0


@pytest.mark.slow  # 30 s simulated; the steps check the compensator fast
def test_ramp10_error_grows_at_the_reversals(ramp10):
    # paper Fig 11: the error grows where the command reverses at ±1 (the dead band): the
    # compensated RMS error within 0.5 s of a reversal is several times that elsewhere
    m = ramp10.metrics["with"]
    assert m["rms_error_near_reversals"] > 3.0 * m["rms_error_elsewhere"]


@pytest.mark.slow  # 150 s simulated; the identification is also checked on the bench record
def test_hysteresis_ramp_features_and_identification():
    # paper §3.1: dead band 0.04 from zero, branch gap 0.05; model fit NCCP 0.99 over 0-150 s
    m = SCENARIOS["hyst-ramp-40s"].run(P).metrics["hyst-ramp-40s"]
    assert m["dead_band"] == pytest.approx(0.04, abs=0.01)
    assert m["branch_gap_at_0p5"] == pytest.approx(0.05, abs=0.01)
    assert m["max_istroke"] < 1.0  # "lower than the command" at full command
    assert m["identified_nccp"] >= 0.99 and m["identified_rms"] <= 0.025  # issue 3


@pytest.mark.slow  # 150 s simulated; the compensator is checked fast by the steps and 10 s ramp
def test_compensated_40s_ramp_tracks():
    m = SCENARIOS["stroke-ramp-40s"].run(P).metrics["compensated"]
    assert m["nccp"] >= 0.99  # paper Fig 8: compensated stroke follows the command
    assert m["rms_error"] < 0.01


@pytest.mark.slow  # the identification of test_identify_bench_record, through the command line
def test_identify_cli_on_bench_run(bench_dir, capsys, tmp_path):
    out = tmp_path / "mpi.json"
    assert main(["identify-hysteresis", str(bench_dir / "hyst-ramp-40s"), "--json",
                 "--save", str(out)]) == 0
    d = json.loads(capsys.readouterr().out)
    # issue 3: NCCP >= 0.99 and RMS <= 2.5 % of full stroke on the bench record
    assert d["nccp"] >= 0.99 and d["rms_error"] <= 0.025
    assert "max_tau" in d["nccp_definition"]
    assert out.is_file()


def test_identify_cli_refuses_bad_records(tmp_path, capsys, bench_dir):
    from hmt_mj.io.measurement import load_run, save_run

    run = load_run(bench_dir / "hyst-ramp-40s")
    short = run.slice(0.0, 0.05)  # 51 samples: too short to identify
    save_run(short, tmp_path / "short", form="csv")
    assert main(["identify-hysteresis", str(tmp_path / "short")]) == 2
    assert "short" in capsys.readouterr().err
    mono = run.slice(0.0, 15.0)  # the first up-ramp only: no reversal
    save_run(mono, tmp_path / "mono", form="csv")
    assert main(["identify-hysteresis", str(tmp_path / "mono")]) == 2
    assert "reversal" in capsys.readouterr().err
