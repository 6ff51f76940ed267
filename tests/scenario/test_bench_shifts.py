"""Shift quality from bench channels (:mod:`hmt_mj.analysis.bench_shifts`).

The estimate of capacity and slip from what a bench measures is checked against the model's
own capacity and slip on the model's sub-shifts; the agreement check must catch a replay that
is off and a plant that carries what the nominal model lacks (the line sag of
``../shared/bench/``). Its use on the independent bench without effects is in
``test_bench_cases.py``.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import synthetic  # noqa: E402

from hmt_mj.analysis.bench_shifts import (  # noqa: E402
    TOLERANCES,
    bench_shift_metrics,
    bench_signals,
    shift_agreement,
)
from hmt_mj.analysis.metrics import find_shifts, shift_metrics  # noqa: E402
from hmt_mj.diagnosis.replay import replay  # noqa: E402
from hmt_mj.errors import InputError  # noqa: E402
from hmt_mj.experiments.scenarios import run_subshift  # noqa: E402
from hmt_mj.io.measurement import load_run  # noqa: E402
from hmt_mj.params import Params  # noqa: E402
from hmt_mj.sim.result import RunResult  # noqa: E402

P = Params()


@pytest.fixture(scope="module")
def subshifts():
    """The model's 1→2 sub-shifts at 100 and 300 N·m, with the balance delay and without."""
    return {(load, delay): run_subshift(P, "s", load_nm=load, delay=delay)
            for load in (100.0, 300.0) for delay in ("balance", "none")}


@pytest.mark.parametrize("load", [100.0, 300.0])
@pytest.mark.parametrize("delay", ["balance", "none"])
def test_estimate_finds_the_models_own_events(subshifts, load, delay):
    """On noise-free model signals the bench estimate uses the model's own laws (capacity from
    pressure, the HSU's flow balance for the motor speed), so its events are the model's: the
    lock-up and the off-going release to the 1 ms sample, the kiss at most 2 ms late (the
    0.5 bar margin at the clamp's ≥ 0.3 bar/ms, bench_shifts.KISS_MARGIN_PA)."""
    r = subshifts[(load, delay)]
    own = shift_metrics(r, find_shifts(r)[0])
    est = bench_shift_metrics({k: r[k] for k in r.signals}, P)[0]
    assert 0.0 <= est.t_kiss_s - own.t_kiss_s <= 0.002 + 1e-9
    assert est.t_lockup_s == pytest.approx(own.t_lockup_s, abs=1e-3 + 1e-9)
    assert est.t_off_release_s == pytest.approx(own.t_off_release_s, abs=1e-9)
    # the torque metrics read measured channels directly: identical
    assert est.min_torque_ratio == own.min_torque_ratio
    assert est.peak_to_peak_nm == own.peak_to_peak_nm


def test_estimated_slip_follows_the_model(subshifts):
    """The slip estimate's error, referred to the sub-shift output, stays below the 0.5 rad/s
    lock threshold of shift_metrics everywhere and is ≤ 0.02 rad/s RMS (measured 0.003–0.018)."""
    for r in subshifts.values():
        est = bench_signals({k: r[k] for k in r.signals}, P)
        for k in (1, 2):
            e = est[f"slip_cl{k}_rad_s"] - np.asarray(r[f"slip_cl{k}_rad_s"])
            assert np.max(np.abs(e)) < 0.5
            assert np.sqrt(np.mean(e ** 2)) <= 0.02


def test_agreement_catches_a_replay_that_is_off(subshifts):
    """A "replay" whose output torque swings 20 % more than the measured one around the load
    fails the 15 % peak-to-peak tolerance, and only that one."""
    r = subshifts[(100.0, "balance")]
    run = synthetic.to_measured(r, "meas", seed=2)
    sig = {k: np.asarray(run[k]) for k in run.channels}
    model = dict(sig)
    load = sig["tq_load_nm"]
    model["tq_out_nm"] = load + 1.2 * (sig["tq_out_nm"] - load)
    same = shift_agreement(run, RunResult(sig, {}), P)
    off = shift_agreement(run, RunResult(model, {}), P)
    assert len(same) == len(off) == 1 and same[0].ok
    assert same[0].differences["peak_to_peak_rel"] == 0.0
    assert off[0].differences["peak_to_peak_rel"] == pytest.approx(0.2, abs=0.01)
    assert len(off[0].failures) == 1 and "peak-to-peak" in off[0].failures[0]
    assert off[0].differences["shift_duration_s"] == 0.0


def test_missing_channel_is_named():
    r = run_subshift(P, "s", load_nm=100.0)
    sig = {k: r[k] for k in r.signals if k != "istroke"}
    with pytest.raises(InputError, match="istroke"):
        bench_signals(sig, P, where="run X")


def test_the_nominal_model_misses_the_bench_s_line_sag(bench_dir: Path):
    """``../shared/bench/`` carries the line sag (its INDEX / the diagnosis): the supply's
    shortfall softens the on-coming clutch's kiss, so the nominal model's kiss jolt is far
    larger than the bench's; the check reports it (the tolerance of 15 %, TOLERANCES) before
    any TCU is judged on this model."""
    run = load_run(bench_dir / "subshift-12-300nm.json")
    (a,) = shift_agreement(run, replay(run, P), P)
    assert not a.ok
    assert a.differences["peak_to_peak_rel"] > TOLERANCES["peak_to_peak_rel"]
    assert any("peak-to-peak" in f for f in a.failures)
