"""Issue 7: headless batch sweeps (hmt_mj.sweep), local and on Dask, and the two examples.

Numbers found when this was written (defaults, 1→2 sub-shift, "no interruption" = the output
torque stays >= 80 % of the load, ``1→2 min_torque_ratio >= 0.8``):

* delay vs load, 50–500 N·m: the smallest delay found by simulation is 0.01–0.02 s below the
  torque-balance formula (largest gap 0.0196 s at 450 N·m); against the formula evaluated at
  80 % of the load (the same criterion as the simulation) it is within 0.007 s.
* Monte Carlo, 300 N·m, μ, fill time, dump time ±10 % uniform, TCU calibrated on the nominal
  clutch: interruption share without the delay 1.00 (200/200 in the shipped example, 60/60 in
  the test's reduced run); with the torque-balance delay 0.16 (32/200; 95 % Wilson interval
  0.12–0.22) and 10/60 = 0.17 in the test (its 60 rigs are the example's first 60).
"""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest

from hmt_mj import sweep
from hmt_mj.cli import sweep as sweep_cli
from hmt_mj.controllers.shift import ShiftTiming
from hmt_mj.errors import InputError
from hmt_mj.experiments.scenarios import run_subshift, shift_summary
from hmt_mj.params import Params
from hmt_mj.physics.timing import plant_balance_delay
from hmt_mj.sweep import runner

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

SMALL = """
[sweep]
name = "small"
scenario = "subshift"
metrics = ["1→2 min_torque_ratio", "1->2 off_delay_s", "balance_delay_s"]
seed = 7
samples = 2

[grid]
clutch.mu = [0.10, 1.5]          # 1.5 is refused by the parameter set: those runs fail
scenario.delay = ["balance", 0.05]

[random]
scenario.load_nm = { dist = "uniform", low = 80.0, high = 320.0 }
"""


def _spec(text: str, tmp_path: Path, name: str = "spec.toml") -> sweep.SweepSpec:
    f = tmp_path / name
    f.write_text(text, encoding="utf-8")
    return sweep.load_spec(f)


def _rows(table) -> list[dict]:
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in table.to_pylist()]


def _same(a: list[dict], b: list[dict]) -> bool:
    """Row-for-row equality, NaN equal to NaN."""
    if len(a) != len(b):
        return False
    for ra, rb in zip(a, b, strict=True):
        if ra.keys() != rb.keys():
            return False
        for k in ra:
            x, y = ra[k], rb[k]
            if isinstance(x, float) and isinstance(y, float) and math.isnan(x) and math.isnan(y):
                continue
            if x != y:
                return False
    return True


# ---------------------------------------------------------------------------------------------
# spec validation
# ---------------------------------------------------------------------------------------------

BASE = '[sweep]\nscenario = "subshift"\nmetrics = ["1→2 min_torque_ratio"]\n'


@pytest.mark.parametrize(("text", "needle"), [
    (BASE + "[grids]\n", "unknown table [grids]"),
    (BASE.replace("metrics", "metric"), "sweep.metric: unknown key"),
    ('[sweep]\nscenario = "nope"\nmetrics = ["x"]\n', "sweep.scenario: unknown target 'nope'"),
    (BASE.replace('"1→2 min_torque_ratio"', '"1→2 min_torque"'),
     "sweep.metrics: unknown metric '1→2 min_torque'"),
    (BASE.replace('"1→2 min_torque_ratio"', '"wall_time_s"'), "wall-clock"),
    (BASE + "[grid]\nclutchh.mu = [0.1]\n", "grid.clutchh.mu: unknown parameter path"),
    (BASE + "[grid]\nclutch.muu = [0.1]\n", "grid.clutch.muu: unknown key of [clutch]"),
    (BASE + "[grid]\nscenario.load = [100]\n", "grid.scenario.load: unknown argument"),
    (BASE + "[grid]\nswash.mpi_r = [0.1]\n", "array parameter"),
    (BASE + "[grid]\nscenario.delay = ['soon']\n", "grid.scenario.delay: expected 'balance'"),
    (BASE + "[grid]\nclutch.mu = [0.1, 'x']\n", "grid.clutch.mu: expected a number"),
    (BASE + "[grid]\nclutch.mu = { start = 0.1, stop = 0.2, step = 0.03 }\n",
     "not a whole number"),
    (BASE + "[grid]\nclutch.mu = { start = 0.1, stop = 0.2, by = 0.05 }\n",
     "grid.clutch.mu.by: unknown key"),
    (BASE + "[fixed]\nclutch.mu = 1.5\n", "clutch.mu: must be <= 1.0"),
    (BASE + "[fixed]\nclutch.mu = 0.1\n[grid]\nclutch.mu = [0.1]\n",
     "grid.clutch.mu: already given in [fixed]"),
    (BASE + "seed = 1\n", "sweep.seed: only meaningful with [random]"),
    (BASE + "[random]\nclutch.mu = { dist = 'relative', spread = 0.1 }\n",
     "sweep.seed: required with [random]"),
    (BASE + "seed = 1\nsamples = 3\n[random]\nclutch.mu = { dist = 'lognormal', s = 1 }\n",
     "random.clutch.mu.dist: unknown distribution 'lognormal'"),
    (BASE + "seed = 1\nsamples = 3\n[random]\nclutch.mu = { dist = 'relative', spread = 10 }\n",
     "random.clutch.mu.spread: must be in (0, 1)"),
    (BASE + "seed = 1\nsamples = 3\n[random]\nclutch.mu = { dist = 'uniform', low = 0.1 }\n",
     "needs low and high"),
    (BASE + "seed = 1\nsamples = 3\n[random]\nclutch.mu = { dist = 'normal', mean = 0.1, "
     "std = 0.01, sigma = 2 }\n", "random.clutch.mu.sigma: unknown key"),
    (BASE + "seed = 1\nsamples = 3\n[random]\nclutch.faces = { dist = 'relative', "
     "spread = 0.1 }\n", "whole-number parameter"),
    (BASE + "[grid]\nscenario.load_nm = [1, 2]\n[[analysis]]\nkind = 'share'\n"
     "metric = '1→2 min_torque_ratio'\nbelow = 0.8\nby = 'clutch.mu'\n",
     "analysis[0].by: 'clutch.mu' is not a parameter of the sweep"),
    (BASE + "[grid]\nscenario.load_nm = [1, 2]\n[[analysis]]\nkind = 'share'\n"
     "metric = '1→2 min_torque_ratio'\nbelow = 0.8\nabove = 0.1\n", "needs exactly one of"),
    (BASE + "[[analysis]]\nkind = 'histogram'\n", "analysis[0].kind"),
])
def test_spec_errors_name_file_and_key(tmp_path, text, needle):
    with pytest.raises(InputError) as exc:
        _spec(text, tmp_path, "bad.toml")
    msg = str(exc.value)
    assert "bad.toml" in msg, msg
    assert needle in msg, msg


def test_spec_runs_order_and_seeded_draws(tmp_path):
    s = _spec(SMALL, tmp_path)
    assert s.n_runs == 8
    assert s.metrics == ("1→2 min_torque_ratio", "1→2 off_delay_s", "balance_delay_s")
    tasks = s.tasks()
    assert [t.run_id for t in tasks] == list(range(8))
    # grid point i // samples (last grid key fastest), draw i % samples
    assert [(t.values["clutch.mu"], t.values["scenario.delay"]) for t in tasks[::2]] == [
        (0.10, "balance"), (0.10, 0.05), (1.5, "balance"), (1.5, 0.05)]
    loads = [t.values["scenario.load_nm"] for t in tasks]
    assert loads[:2] == loads[2:4] == loads[4:6]  # the same draws at every grid point
    assert all(80.0 <= x <= 320.0 for x in loads)
    # the same spec gives the same draws; another path does not change them
    again = _spec(SMALL.replace("[random]", "[random]\nclutch.a_dis_s = { dist = 'normal', "
                                "mean = 0.07, std = 0.001 }"), tmp_path, "b.toml")
    assert [t.values["scenario.load_nm"] for t in again.tasks()] == loads
    assert _spec(SMALL, tmp_path, "c.toml").spec_hash == s.spec_hash


def test_relative_distribution_is_plus_minus_spread(tmp_path):
    s = _spec(BASE + "seed = 3\nsamples = 400\n[random]\nclutch.mu = { dist = 'relative', "
              "spread = 0.1 }\n", tmp_path)
    mu = [t.values["clutch.mu"] for t in s.tasks()]
    assert 0.09 <= min(mu) < 0.0905 and 0.1095 < max(mu) <= 0.11


def test_subshift_metric_names_match_shift_summary():
    keys = set(shift_summary(run_subshift(Params(), load_nm=100.0))) - {"wall_time_s"}
    assert keys | {"balance_delay_s", "plant_balance_delay_s"} == set(sweep.SUBSHIFT_METRICS)


# ---------------------------------------------------------------------------------------------
# running: local pool with 1 and 2 workers, Dask, failures, resume
# ---------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def small_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("small")
    s = _spec(SMALL, d)
    out = {}
    for label, kw in (("w1", {"workers": 1}), ("w2", {"workers": 2})):
        rep = sweep.run_sweep(s, d / f"{label}.parquet", progress=False, **kw)
        out[label] = (rep, sweep.read_table(rep.path))
    return s, d, out


def test_rows_identical_with_1_and_2_workers(small_runs):
    s, _, out = small_runs
    (r1, t1), (r2, t2) = out["w1"], out["w2"]
    assert r1.complete and r2.complete and r2.workers == 2
    assert t1.column_names == ["run_id", "clutch.mu", "scenario.delay", "scenario.load_nm",
                               "scenario.tcu", *s.metrics, "wall_time_s", "status", "error"]
    assert t1.column("run_id").to_pylist() == list(range(8))
    assert _same(_rows(t1), _rows(t2))
    meta = sweep.table_meta(t1)
    assert meta["spec_hash"] == s.spec_hash and meta["spec"]["n_runs"] == 8


def test_failed_run_recorded_and_sweep_goes_on(small_runs):
    _, _, out = small_runs
    rep, t = out["w1"]
    rows = t.to_pylist()
    bad = [r for r in rows if r["clutch.mu"] == 1.5]
    good = [r for r in rows if r["clutch.mu"] == 0.10]
    assert rep.n_error == 4 and rep.n_ok == 4
    assert all(r["status"] == "error" and "clutch.mu" in r["error"] and "must be <= 1.0"
               in r["error"] and math.isnan(r["1→2 min_torque_ratio"]) for r in bad)
    assert all(r["status"] == "ok" and r["error"] == "" for r in good)
    # the fixed delay is what the TCU used; the balance runs hold the TCU's formula delay
    for r in good:
        if r["scenario.delay"] == "0.05":
            assert r["1→2 off_delay_s"] == pytest.approx(0.05)
            assert r["1→2 min_torque_ratio"] < 0.8
        else:
            assert abs(r["1→2 off_delay_s"] - r["balance_delay_s"]) <= 0.005 + 1e-9
            assert r["1→2 min_torque_ratio"] >= 0.8


@pytest.mark.slow  # a Dask cluster's start-up; the local pool is checked fast
def test_dask_local_cluster_gives_identical_rows(small_runs):
    pytest.importorskip("distributed")
    s, d, out = small_runs
    rep = sweep.run_sweep(s, d / "dask.parquet", dask_local=2, progress=False)
    assert rep.executor == "dask" and rep.complete
    assert _same(_rows(sweep.read_table(rep.path)), _rows(out["w1"][1]))


def test_resume_skips_finished_runs(small_runs, tmp_path):
    s, _, out = small_runs
    path = tmp_path / "resume.parquet"
    part = sweep.run_sweep(s, path, workers=1, progress=False, limit=3)
    assert not part.complete and part.n_ran == 3 and not path.exists()
    journal = sweep.journal_path(path)
    first = {json.loads(x)["run_id"]: json.loads(x)
             for x in journal.read_text(encoding="utf-8").splitlines()[1:]}
    with journal.open("a", encoding="utf-8") as f:  # a line torn by an interrupt
        f.write('{"run_id": 5, "clutch.mu": 1.')
    rest = sweep.run_sweep(s, path, workers=2, progress=False)
    assert rest.complete and rest.n_resumed == 3 and rest.n_ran == 5
    assert not journal.exists()
    t = sweep.read_table(path)
    assert _same(_rows(t), _rows(out["w1"][1]))
    for r in t.to_pylist():  # the resumed rows are the journal's, not re-run
        if r["run_id"] in first:
            assert r["wall_time_s"] == first[r["run_id"]]["wall_time_s"]
    again = sweep.run_sweep(s, path, workers=2, progress=False)
    assert again.n_ran == 0 and again.n_resumed == 8 and again.complete
    other = _spec(SMALL.replace("seed = 7", "seed = 8"), tmp_path, "other.toml")
    with pytest.raises(InputError, match="different sweep"):
        sweep.run_sweep(other, path, progress=False)
    assert sweep.run_sweep(other, path, progress=False, fresh=True, limit=1).n_ran == 1


def test_cli_sweep_json(tmp_path, capsys):
    spec = tmp_path / "cli.toml"
    spec.write_text(BASE + "[grid]\nscenario.load_nm = [150.0]\n", encoding="utf-8")
    ap = argparse.ArgumentParser()
    sweep_cli.add_parser(ap.add_subparsers())
    args = ap.parse_args(["sweep", str(spec), "--out", str(tmp_path / "cli.parquet"),
                          "--workers", "1", "--json"])
    assert sweep_cli.cmd_sweep(args) == 0
    rep = json.loads(capsys.readouterr().out)["report"]
    assert rep["complete"] and rep["n_ok"] == 1
    bad = ap.parse_args(["sweep", str(spec), "--out", str(tmp_path / "x.csv")])
    with pytest.raises(InputError, match="--out"):
        sweep_cli.cmd_sweep(bad)


def test_progress_line_has_eta_and_failures():
    buf = io.StringIO()  # not a terminal: a line at each tenth of the work, no redraws
    bar = sweep.SweepProgress(10, resumed=2, stream=buf, label="small")
    for i in range(5):
        bar.run_done(error=i == 0)
    bar.close()
    lines = buf.getvalue().splitlines()
    assert "\r" not in buf.getvalue() and len(lines) == 6, lines  # 0/10 .. 5/10
    assert lines[-1].startswith("small") and "5/10" in lines[-1] and "ETA" in lines[-1]
    assert "1 failed" in lines[-1] and "2 resumed" in lines[-1]
    quiet = io.StringIO()
    bar = sweep.SweepProgress(10, stream=quiet, enabled=False)
    bar.run_done()
    bar.close()
    assert quiet.getvalue() == ""


def test_report_prints_everything_through_its_printer(tmp_path, capsys):
    """The summary, the analysis tables included, goes to the printer it is given, not stdout.

    (The tables used to go through the command line's print_table, straight to stdout.)
    """
    s = _spec(BASE + "[grid]\nscenario.load_nm = [150.0, 300.0]\n", tmp_path)
    rep = sweep.SweepReport(path=tmp_path / "t.parquet", n_runs=2, n_ran=2, n_resumed=0, n_ok=2,
                            n_error=0, wall_s=1.0, run_time_s=1.5, executor="local", workers=1,
                            complete=True)
    analyses = [{"name": "interruptions", "kind": "share",
                 "definition": "share of ok runs with 1→2 min_torque_ratio < 0.8",
                 "rows": [{"scenario.load_nm": 150.0, "n": 1, "share": 0.0},
                          {"scenario.load_nm": 300.0, "n": 1, "share": 1.0}],
                 "plot": "share.png"}]
    lines: list[str] = []
    sweep_cli.print_report(s, rep, analyses, printer=lines.append)
    assert capsys.readouterr().out == ""
    assert len(lines) == 2 + 5 + 1, lines  # report, table (title, head, rule, 2 rows), plot
    assert lines[1] == f"table: {tmp_path / 't.parquet'}"
    assert lines[2] == "interruptions: share of ok runs with 1→2 min_torque_ratio < 0.8"
    assert lines[3].split() == ["scenario.load_nm", "n", "share"]
    assert lines[5].split() == ["150.00", "1", "0"] and lines[6].split() == ["300.00", "1", "1"]
    assert lines[-1] == "plot: share.png"


# ---------------------------------------------------------------------------------------------
# the shipped examples
# ---------------------------------------------------------------------------------------------

@pytest.mark.slow
def test_example_delay_vs_load_matches_torque_balance(tmp_path):
    spec = sweep.load_spec(EXAMPLES / "delay-vs-load.toml")
    assert spec.n_runs == 310
    rep = sweep.run_sweep(spec, tmp_path / "dvl.parquet", workers=2, progress=False)
    assert rep.n_error == 0
    (res,) = sweep.analyse(spec, sweep.read_table(rep.path), out_dir=tmp_path)
    rows = res["rows"]
    assert [r["scenario.load_nm"] for r in rows] == [50.0 * k for k in range(1, 11)]
    p = Params()
    table = sweep.read_table(rep.path)
    for r in rows:
        load = r["scenario.load_nm"]
        # the balance on the rig's own clutch (PHYSICS.md §1.6 with the net clamp law, §3.3)
        assert r["compare"] == pytest.approx(plant_balance_delay(p, load), abs=1e-12)
        assert abs(r["difference"]) <= 0.02, r  # the bound
        assert r["within_tolerance"]
        # the formula for the same criterion (T_out >= 0.8·T_load) is closer still
        f08 = plant_balance_delay(p, 0.8 * load)
        assert abs(r["found"] - f08) <= 0.01, (r, f08)
        if load >= 100.0:
            assert r["monotone"], r  # every longer delay passes too
        else:
            # at 50 N·m the HSU pressure swap after the handover (PHYSICS.md §5 item 5) dips
            # the torque below 0.8 of the load whatever the delay: the no-load losses (drag,
            # charge pump) make the swap a larger share of a small load. Long delays all end
            # at the same floor, so the dip is not the off-going clutch's.
            col = {k: table.column(k).to_numpy() for k in
                   ("scenario.load_nm", "scenario.delay", "1→2 min_torque_ratio")}
            floor = col["1→2 min_torque_ratio"][(col["scenario.load_nm"] == load)
                                                & (col["scenario.delay"] >= 0.1)]
            # (across 0.2 s of delay it moves by < 0.05 of the load; the release itself moves
            # the floor by 0.2 of the load between 0.02 s and 0.04 s)
            assert floor.size == 21 and np.ptp(floor) < 0.05 and floor.max() < 0.8
    assert Path(res["plot"]).is_file() and Path(res["plot"]).stat().st_size > 10_000


@pytest.mark.slow
def test_example_monte_carlo_delay_lowers_interruption_share(tmp_path):
    data = tomllib.loads((EXAMPLES / "clutch-monte-carlo.toml").read_text(encoding="utf-8"))
    assert data["sweep"]["samples"] == 200
    data["sweep"]["samples"] = 60  # the shipped 400 runs reduced to 120 for the test
    spec = sweep.parse_spec(data, origin="clutch-monte-carlo.toml")
    rep = sweep.run_sweep(spec, tmp_path / "mc.parquet", workers=2, progress=False)
    assert rep.n_error == 0
    (res,) = sweep.analyse(spec, sweep.read_table(rep.path))
    share = {r["scenario.delay"]: r for r in res["rows"]}
    assert share["none"]["n"] == share["balance"]["n"] == 60
    assert share["none"]["share"] == 1.0
    assert share["balance"]["share"] < share["none"]["share"]
    assert share["balance"]["ci95_high"] < share["none"]["ci95_low"]
    # the TCU's balance (the paper's constants, [tcu]) asks for a longer delay than the worst
    # corner of the ±10 % box needs on the rig's own clutch (slow fill, weak friction, fast
    # dump: PHYSICS.md §1.6 with the net clamp law): no rig can interrupt
    p = Params()
    c = p.clutch
    worst = p.replace({"clutch": {"mu": 0.9 * c.mu, "fill_time_s": 1.1 * c.fill_time_s,
                                  "a_dis_s": 0.9 * c.a_dis_s}})
    assert plant_balance_delay(worst, 300.0) < ShiftTiming.from_params(p).t_delay_s(300.0)
    assert share["balance"]["share"] == 0.0


def test_a_second_sweep_on_the_same_table_is_refused(tmp_path):
    s = _spec(BASE + "[grid]\nscenario.load_nm = [150.0]\n", tmp_path)
    out = tmp_path / "locked.parquet"
    lock = out.with_name(out.name + ".lock")
    lock.write_text(str(os.getpid()), encoding="utf-8")  # a live writer
    with pytest.raises(InputError, match="another sweep"):
        sweep.run_sweep(s, out, progress=False, limit=0)
    lock.write_text("999999999", encoding="utf-8")  # a stale lock is taken over
    assert not sweep.run_sweep(s, out, progress=False, limit=0).complete
    assert not lock.exists()


def test_nominal_tcu_path_is_run_subshift_when_the_rig_is_nominal():
    p = Params()
    a = shift_summary(runner._subshift(p, Params(), 300.0, "balance"))  # the TCU built apart
    b = shift_summary(run_subshift(p, load_nm=300.0, delay="balance"))
    a.pop("wall_time_s"), b.pop("wall_time_s")
    assert a == b
