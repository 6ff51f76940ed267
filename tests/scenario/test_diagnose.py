"""Diagnosis on data with an undeclared effect, with none, with one outside the library, on
the bench.

Each "measured" run is simulated with the closed-loop TCU, one effect of the library switched
on that the nominal model lacks, a few per-cent deviations of declared parameters
(``synthetic.DEVIATIONS``) and white sensor noise (``synthetic.NOISE``). The runs are cut to
0.3–1.4 s (the shift command is at 0.5 s) to keep each diagnosis short.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

import synthetic  # noqa: E402

from hmt_mj.analysis.bench_shifts import shift_agreement  # noqa: E402
from hmt_mj.cli.data import add_parsers, cmd_diagnose, cmd_replay  # noqa: E402
from hmt_mj.diagnosis.diagnose import diagnose  # noqa: E402
from hmt_mj.diagnosis.replay import MEASURED_STROKE_CUTOFF_HZ, replay  # noqa: E402
from hmt_mj.diagnosis.report import write_params_toml, write_report  # noqa: E402
from hmt_mj.params import Params, load_params  # noqa: E402
from hmt_mj.plant.effects import effect_class, names  # noqa: E402

DECLARED = ("clutch.mu", "clutch.fill_time_s", "clutch.a_dis_s", "hsu.leakage_m3_s_pa")
"""Declared parameters fitted in the tests: the ones ``synthetic.DEVIATIONS`` deviates (a
deviation left out of the fit is an undeclared effect: with the leakage left out, a pressure-
dependent leakage explains its 3 %)."""

FAST = {"declared": DECLARED, "max_nfev": 4}

STROKE_EFFECTS = {"swash_rate_limit"}
"""Effects invisible at the constant stroke of a sub-shift: tested on stroke steps."""


def _reversal(t):
    """+100 N·m, then −100 N·m from 1.0 s (drive to coast after the 1→2 lock-up)."""
    return np.where(np.asarray(t) < 1.0, 100.0, -100.0)


TRUTH: dict[str, tuple[dict[str, float], object]] = {
    "hsu_leakage_pressure": ({"p_ref_pa": 1.0e7}, 300.0),
    "slip_friction": ({"static_ratio": 1.8}, 300.0),
    "gear_backlash": ({}, _reversal),
}
"""Effect values and load (N·m) of the "measured" rig where the defaults at 100 N·m are too
weak to see (the leakage rise needs HSU pressure; at 100 N·m the on-coming pack stops the slip
the leakage leaves within 2 ms of its kiss, too briefly for a slip-dependent friction to show:
at 300 N·m the tie-up slip lasts 10 ms). The backlash's play shows only where the transmitted
torque changes sign: the sub-shift's output torque dips but never crosses zero (81 N·m at its
minimum at 100 N·m), so the flanks never part in it and the lash is unidentified (its interval
infinite: not accepted, issue 12); the load reverses after the lock-up (PHYSICS.md §5 item 9:
drive ↔ coast)."""


def _run_for(effect: str | None, **kw):
    if effect in STROKE_EFFECTS:
        # the step up and back down (0.5 s and 2.0 s): each rate limit is identified
        return synthetic.stroke_steps_run(effect, duration_s=2.6, **kw)
    values, load = TRUTH.get(effect or "", ({}, 100.0))
    return synthetic.subshift_run(effect, values, load_nm=load, **kw)


def _affected_channel(d, effect: str) -> str:
    """The effect's output channel with the largest nominal error (relative to its span)."""
    outs = [c for c in effect_class(effect).outputs if c in d.channels]
    before = {e.channel: e for e in d.before[0]}
    return max(outs, key=lambda c: before[c].nrms)


@pytest.mark.slow
@pytest.mark.parametrize("effect", names())
def test_undeclared_effect_is_found(effect: str):
    """One effect on, noise and declared-parameter deviations: the whole library is offered."""
    run = _run_for(effect)
    d = diagnose(run, **FAST)
    ranking = [c.name for c in d.ranking]
    assert len(ranking) == len(names())  # issue 6: never the only candidate offered
    # issue 6: the right effect ranks first and is accepted (cross-validated gain, ΔBIC)
    assert ranking[0] == effect, f"ranking {ranking}: {d.summary}"
    assert d.accepted == (effect,), d.summary
    # issue 6: the error of the channel it affects (PHYSICS.md §5 signature) falls by ≥ 50 %
    ch = _affected_channel(d, effect)
    before = {e.channel: e.rms for e in d.before[0]}[ch]
    after = {e.channel: e.rms for e in d.after[0]}[ch]
    assert after <= 0.5 * before, f"{ch}: {before:.4g} -> {after:.4g}"


BENCH_LEAK_GROWTH = {"p_ref_pa": 150.0e5 / 0.6}
"""``shared/bench-cases/INDEX.md``'s ``hsu_leak_growth``: C_L·(1 + k·|ΔP|/P_ref) with k = 0.6 and
P_ref = 150 bar, i.e. this effect's ``p_ref`` = P_ref/k = 250 bar (exponent 1), 2.5 times
weaker than :data:`TRUTH`'s."""


@pytest.mark.slow
@pytest.mark.parametrize("motor_speed", [True, False], ids=["with-w_motor", "without-w_motor"])
def test_leak_growth_of_the_bench_strength(motor_speed: bool):
    """The bench case's leakage growth, on our own model as the plant, from sub-shifts at 100
    and 300 N·m: found if the HSU motor's speed is measured; without it, fitted and named
    first, with the true p_ref.

    Without ``w_motor_rpm`` (the bench cases do not record it; MEASUREMENT_FORMAT.md makes it
    optional) the growth shows only at each shift's kiss and lock-up: the on-coming pack's
    slip, set by the leakage on both sides of the HSU pressure swap. A baseline without the
    effect raises its constant coefficient to the runs' leakage; the diagnosis starts the
    effect from the coefficient that leaks as much at the runs' RMS pressure
    (``HsuLeakagePressure.compensated``): from the baseline's optimum it counted the leakage
    twice and its screen lost 0.5 % instead of gaining 19 %. Measured (2026-12-21): held-out
    gain 45 %, ΔBIC −1513, p_ref 257 bar; not accepted, because its evidence is one 0.1 s block
    per run (the lock-up) and 75 % of the time-block resamples select it, against the 80 % the
    rule asks. ``bench-cases/hsu_leak_growth`` is not diagnosed for another reason: there the
    effect gains at most 4 % (test_bench_cases.py, docs/diagnosis.md).
    """
    runs = [synthetic.subshift_run("hsu_leakage_pressure", BENCH_LEAK_GROWTH, load_nm=load,
                                   seed=k, t_end_s=2.6, name=f"leak-growth-{load:.0f}nm")
            for k, load in enumerate((100.0, 300.0))]
    if not motor_speed:
        runs = [dataclasses.replace(r, channels={c: v for c, v in r.channels.items()
                                                 if c != "w_motor_rad_s"}) for r in runs]
    d = diagnose(runs)
    # PHYSICS.md §5 item 4: the growth, fitted, recovers the bench's p_ref within 10 %
    # (measured: 259 / 257 bar for 250; the interval, ±2.5 %, does not carry the deviations of
    # the declared parameters)
    best = d.ranking[0]
    assert best.name == "hsu_leakage_pressure", d.summary
    p_ref = next(q for q in best.parameters if q["key"].endswith(".p_ref_pa"))
    assert p_ref["value"] == pytest.approx(BENCH_LEAK_GROWTH["p_ref_pa"], rel=0.10), p_ref
    if motor_speed:
        # the motor-speed residual −ΔC_L·ΔP/D_m is everywhere in the runs: accepted
        assert d.accepted == ("hsu_leakage_pressure",), d.summary
    else:
        # the baseline's constant coefficient absorbs the growth: at least the factor
        # 1 + |ΔP|/p_ref of the runs' lowest HSU pressure (30 bar at 100 N·m: 1.12) over the
        # rig's C_L0
        cl0 = Params().hsu.leakage_m3_s_pa * synthetic.DEVIATIONS["hsu"]["leakage_m3_s_pa"]
        cl = next(q for q in d.baseline.parameters if q["key"] == "hsu.leakage_m3_s_pa")
        assert cl["value"] > (1.0 + 30.0e5 / BENCH_LEAK_GROWTH["p_ref_pa"]) * cl0, cl
        # the report says which channel would show it
        assert any("w_motor_rpm, is not measured in these runs" in w for w in best.reasons), \
            best.reasons


@pytest.mark.slow
def test_no_effect_nothing_accepted(tmp_path: Path):
    run = synthetic.subshift_run(None)
    d = diagnose(run, **FAST)
    assert d.accepted == (), d.summary  # issue 6: a run with no effect: nothing accepted
    assert "no candidate" in d.summary.lower()
    paths = write_report(d, tmp_path, record=False)
    text = paths["report"].read_text()
    assert "Accepted effects, in order: **none**" in text
    assert not load_params(paths["params"]).effects


@pytest.mark.slow
def test_torque_ripple_outside_the_library_is_unexplained(tmp_path: Path):
    """A 23 Hz torque ripple (no effect of the library makes one): nothing is accepted, and
    the report describes the residual (the ripple's frequency) as unexplained."""

    def ripple(sig: dict[str, np.ndarray]) -> None:
        t = np.arange(sig["tq_out_nm"].size) * 1e-3
        sig["tq_out_nm"] += 12.0 * np.sin(2 * np.pi * 23.0 * t)
        sig["tq_in_nm"] += 6.0 * np.sin(2 * np.pi * 23.0 * t + 0.5)

    run = synthetic.subshift_run(None, extra=ripple, name="ripple")
    d = diagnose(run, **FAST)
    # issue 6: a disturbance outside the library: nothing accepted, the report says unexplained
    assert d.accepted == (), d.summary
    assert "unexplained" in d.summary
    sig = d.residual_after[0]["tq_out_nm"]  # the residual's signature names the ripple
    assert sig.peaks and abs(sig.peaks[0]["f_hz"] - 23.0) < 3.0
    # issue 12 point 3a: the order analysis names it a line at a fixed frequency (23 Hz is no
    # simple order of any shaft at the sub-shift's speeds: 0.86 of the input, 2.30 of the
    # output), within its resolution (1/1.1 s, refined to ±0.1 Hz)
    line = next(x for x in d.lines if x["channel"] == "tq_out_nm")
    assert line["shaft"] == "fixed frequency" and abs(line["order"] - 23.0) < 0.1, d.summary
    assert line["amplitude"] == pytest.approx(12.0, rel=0.15)
    assert "Not in the library: " in d.summary
    paths = write_report(d, tmp_path, record=False)
    assert "unexplained" in paths["report"].read_text()
    obj = d.to_dict()
    json.dumps(obj)
    assert obj["accepted"] == []  # issue 12: the ordered list of accepted effects
    # issue 11: the baseline's findings are part of the result (a list, maybe empty)
    assert isinstance(obj["findings"], list) and obj["findings"] == list(d.findings)
    assert {"name", "parameters", "gain_cv", "delta_bic"} <= set(obj["ranking"][0])
    assert {"channel", "rms_before", "rms_after"} <= set(obj["channels"][0])


@pytest.mark.slow
def test_bench_runs_carry_line_sag(bench_dir: Path, tmp_path: Path):
    """The bench's sub-shift runs carry the line-pressure sag: the diagnosis names it."""
    from hmt_mj.io.measurement import load_run

    runs = [load_run(bench_dir / f"subshift-12-{n}.json") for n in ("100nm", "nodelay")]
    # the whole declared set, as hmt-mj diagnose runs it: with FAST's four clutch and leakage
    # parameters the losses' split is missing, open_clutch_drag stands in for it and its drag
    # in the open packs keeps the nodelay run's torque hole off zero (minimum torque ratio
    # model − measured +0.064, tolerance ±0.05)
    d = diagnose(runs)
    # issue 6 / shared/bench/INDEX.md: the bench runs carry the line-pressure sag
    assert d.accepted[:1] == ("line_sag",), d.summary
    # issue 12 point 4: the report states which effects the bench carries and with what
    # confidence (held-out gain, ΔBIC and the share of the resamples that select each)
    for st, name in zip(d.steps, d.accepted, strict=False):
        assert st.ranking[0].name == name and st.ranking[0].inclusion >= 0.8
        assert f"'{name}' (step {st.index + 1}: held-out error" in d.summary
    assert "% of the resamples" in d.summary
    paths = write_report(d, tmp_path)
    assert paths["report"].exists() and paths["params"].exists()
    p = load_params(paths["params"])
    assert p.effects["line_sag"]["enabled"] is True
    assert any(k.startswith("recording_") for k in paths)
    before = {r["channel"]: r for r in d.channel_table() if r["run"] == runs[0].name}
    # PHYSICS.md §5 item 1: the sag is a p_line residual; the accepted model reduces it
    assert before["p_line_pa"]["rms_after"] < 0.7 * before["p_line_pa"]["rms_before"]
    # issue 14 point 5, the loop closed: the nominal model misses the bench's shift quality
    # (test_bench_shifts.py); the diagnosed one reproduces every shift within the tolerances,
    # on the runs it was fitted to and on the 300 N·m sub-shift and the launch it was not
    for n in ("subshift-12-100nm", "subshift-12-nodelay", "subshift-12-300nm", "launch-15kph"):
        run = load_run(bench_dir / f"{n}.json")
        for a in shift_agreement(run, replay(run, p), p):
            assert a.ok, (n, a.label, a.failures)


def test_params_toml_round_trip(tmp_path: Path):
    p = Params().replace({"clutch": {"mu": 0.111}, "effects": {names()[0]: {"enabled": True}}})
    path = write_params_toml(p, tmp_path / "p.toml", header="test")
    tomllib.loads(path.read_text())
    q = load_params(path)
    assert q.clutch.mu == pytest.approx(0.111)
    assert q.effects[names()[0]]["enabled"] is True


def test_cli_parsers_register():
    ap = argparse.ArgumentParser()
    add_parsers(ap.add_subparsers(dest="command"))
    a = ap.parse_args(["replay", "x.json", "--json"])
    assert a.func is cmd_replay and a.json and a.measured_stroke is None
    assert ap.parse_args(["replay", "x.json", "--measured-stroke", "3"]).measured_stroke == 3.0
    a = ap.parse_args(["diagnose", "a.json", "b.json", "--out", "d", "--json"])
    assert a.func is cmd_diagnose and a.run == ["a.json", "b.json"] and a.out == "d"
    a = ap.parse_args(["diagnose", "a.json", "--channels", "tq_out_nm,w_out_rpm"])
    assert a.channels == "tq_out_nm,w_out_rpm"
    a = ap.parse_args(["diagnose", "a.json", "--measured-stroke", "5", "--declare",
                       "inertia.motor_kgm2"])
    assert a.measured_stroke == 5.0 and a.declare == "inertia.motor_kgm2"
    a = ap.parse_args(["diagnose", "a.json", "--measured-stroke"])
    assert a.measured_stroke == MEASURED_STROKE_CUTOFF_HZ
    assert ap.parse_args(["diagnose", "a.json"]).measured_stroke is None


@pytest.mark.parametrize("args, needle", [
    (["--measured-stroke", "-1"], "--measured-stroke: sim.replay_stroke_cutoff_hz: must be >= 0"),
    (["--declare", "inertia.motr"], "--declare: unknown key of [inertia]: 'motr'"),
    (["--declare", "inertia.motor_kgm2,"], "--declare: an empty parameter name"),
])
def test_cli_diagnose_option_errors(bench_cases_dir: Path, capsys: pytest.CaptureFixture[str],
                                    args: list[str], needle: str):
    """The stroke cutoff and the added declared parameters are checked before any replay; the
    message names the option (exit status 2, hmt-mj's for an HmtError)."""
    from hmt_mj.cli.main import main
    run = bench_cases_dir / "none" / "subshift-12-100nm.json"
    assert main(["diagnose", str(run), "--no-record", *args]) == 2
    assert needle in capsys.readouterr().err


@pytest.mark.parametrize("channels, needle", [
    (["tq_load_nm"], "diagnose: channels: 'tq_load_nm' is an input channel, not a measured "
                     "output; the outputs are "),
    (["u_stroke"], "of the inputs, w_in_rpm can be fitted too"),
    (["tq_out_Nm"], "diagnose: channels: 'tq_out_Nm' is not a channel of the measurement format"),
    ([], "diagnose: channels: empty"),
    (["tq_out_nm", "w_motor_rpm"], "diagnose: channels: run 'subshift-12-100nm' ("),
])
def test_channels_argument_errors(bench_cases_dir: Path, channels: list[str], needle: str):
    """A channel the user names is fitted or refused before any replay, never dropped in
    silence: an unknown name, an input other than the input speed (the load's set point, the
    stroke valve's command: the replay plays them back), an empty list, or one a run lacks (the
    bench-case runs record no HSU motor speed) each stop the diagnosis with a message naming the
    argument."""
    from hmt_mj.errors import InputError
    from hmt_mj.io.measurement import load_run
    run = load_run(bench_cases_dir / "none" / "subshift-12-100nm.json")
    with pytest.raises(InputError) as e:
        diagnose([run], channels=channels)
    assert needle in str(e.value)
    if channels and channels[-1] == "w_motor_rpm":  # the file, then what it lacks
        assert f"({run.data_path}) has no channel w_motor_rpm" in str(e.value)
