"""Issue 14 points 3 and 4: the TCUs on many rigs (the ``launch`` sweep target, the Monte Carlo
example) and the pre-loading TCU's constants tuned by a sweep (the ``best`` analysis).

Numbers found when this was written (``examples/tcu-monte-carlo.toml``, 200 rigs: clutch μ,
fill and dump time ±10 %, HSU leakage ±20 %, load 50–400 N·m, both TCUs on the nominal rig):
sub-shifts holding more than 0.8 × load, paper's TCU 1→2 172/200 (0.86, Wilson 0.81–0.90),
2→3 0/200; pre-loading TCU 200/200 for each (0.981–1.000); its worst floor over the 400
shifts 0.934 × load (a 1→2 at 54 N·m; before the kiss matching measured its zero-slip point,
0.825 on a rig whose HSU is 19 % tighter than the TCU believes).
Tuning (``examples/preload-tuning.toml``, 30 candidates × 12 rigs): the winner's worst-rig
floor 0.941 (0.941 over its grid neighbourhood); full kiss matching with the 0.2 s ramp 0.65.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import pytest

from hmt_mj import sweep
from hmt_mj.errors import InputError
from hmt_mj.experiments.scenarios import launch_run, shift_summary
from hmt_mj.params import Params, path_field

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"

LAUNCH = '[sweep]\nscenario = "launch"\nmetrics = ["worst min_torque_ratio"]\n'


def _parse(text: str, name: str = "spec.toml") -> sweep.SweepSpec:
    return sweep.parse_spec(tomllib.loads(text), origin=name)


@pytest.mark.parametrize(("text", "needle"), [
    (LAUNCH + "[grid]\nscenario.controller = ['paper', 'fancy']\n",
     "grid.scenario.controller: expected one of 'paper', 'leakage-corrected', 'preload'"),
    (LAUNCH + "[fixed]\nscenario.duration_s = -1.0\n",
     "fixed.scenario.duration_s: must be a finite time > 0 s"),
    (LAUNCH + "[fixed]\nscenario.tcu = 'ideal'\n", "fixed.scenario.tcu: expected 'actual'"),
    (LAUNCH.replace("worst min_torque_ratio", "3→4 min_torque_ratio"),
     "unknown metric '3→4 min_torque_ratio' of target 'launch'"),
    (LAUNCH + "[grid]\nscenario.load_nm = [100.0, 200.0]\n[[analysis]]\nkind = 'best'\n"
     "by = 'scenario.load_nm'\nmetric = 'worst min_torque_ratio'\n",
     "needs exactly one of maximize = true, minimize = true"),
    (LAUNCH + "[grid]\nscenario.load_nm = [100.0, 200.0]\n[[analysis]]\nkind = 'best'\n"
     "by = 'scenario.load_nm'\nmetric = 'worst min_torque_ratio'\nmaximize = true\n"
     "stat = 'p95'\n", "analysis[0].stat: expected one of min, max, mean, median"),
    (LAUNCH + "[fixed]\nscenario.load_nm = 100.0\n[[analysis]]\nkind = 'best'\n"
     "by = 'scenario.load_nm'\nmetric = 'worst min_torque_ratio'\nmaximize = true\n",
     "analysis[0].by: a best analysis ranks [grid] points"),
])
def test_launch_target_and_best_analysis_errors_name_file_and_key(text, needle):
    with pytest.raises(InputError) as exc:
        _parse(text, "bad.toml")
    msg = str(exc.value)
    assert "bad.toml" in msg and needle in msg, msg


def test_launch_target_metrics_are_the_launch_runs():
    """One run of the target is ``launch_run`` with the same arguments: its metrics are that
    run's shift summary, the worse of the two shifts and the speed at the end."""
    spec = _parse(LAUNCH.replace('["worst min_torque_ratio"]', str(list(
        ("1→2 min_torque_ratio", "2→3 min_torque_ratio", "worst min_torque_ratio",
         "worst peak_to_peak_nm", "final_range", "final_speed_kmh"))).replace("'", '"'))
        + "[fixed]\nscenario.controller = 'preload'\nscenario.duration_s = 12.0\n"
        "scenario.load_nm = 200.0\n")
    (task,) = spec.tasks()
    row = sweep.run_task(task)
    assert row["status"] == "ok", row["error"]
    r = launch_run(Params(), load_nm=200.0, duration_s=12.0, preload=True)
    m = shift_summary(r)
    assert row["1→2 min_torque_ratio"] == m["1→2 min_torque_ratio"]
    assert row["2→3 min_torque_ratio"] == m["2→3 min_torque_ratio"]
    assert row["worst min_torque_ratio"] == min(m["1→2 min_torque_ratio"],
                                                m["2→3 min_torque_ratio"])
    assert row["worst peak_to_peak_nm"] == max(m["1→2 peak_to_peak_nm"],
                                               m["2→3 peak_to_peak_nm"])
    # the launch is in range 3 at 12 s, at the speed of its 15 s ramp to 15 km/h (less the
    # lag of the two stroke holds and the arrival at each shift point)
    assert row["final_range"] == 3
    assert 9.0 < row["final_speed_kmh"] < 11.5


def test_launch_without_both_subshifts_is_a_failed_row():
    """A launch cut before its 2→3 sub-shift cannot give that shift's metrics: the row fails
    and says which shift is missing (it is not a NaN that a share would count as passing)."""
    spec = _parse(LAUNCH + "[fixed]\nscenario.duration_s = 9.0\n")
    row = sweep.run_task(spec.tasks()[0])
    assert row["status"] == "error"
    assert "no 2→3 sub-shift" in row["error"] and "final range 2" in row["error"]
    assert math.isnan(row["worst min_torque_ratio"])


BEST = LAUNCH + """[grid]
preload.kiss_match = [0.25, 0.5]
preload.capacity_factor = [1.5, 2.0]
[[analysis]]
kind = "best"
by = ["preload.kiss_match", "preload.capacity_factor"]
metric = "worst min_torque_ratio"
stat = "min"
maximize = true
then = "worst peak_to_peak_nm"
"""


def _row(km, cf, ratio, p2p, status="ok"):
    return {"preload.kiss_match": km, "preload.capacity_factor": cf,
            "worst min_torque_ratio": ratio if status == "ok" else math.nan,
            "worst peak_to_peak_nm": p2p if status == "ok" else math.nan, "status": status}


def test_best_analysis_ranks_candidates_by_their_worst_rig():
    spec = _parse(BEST.replace('metrics = ["worst min_torque_ratio"]',
                               'metrics = ["worst min_torque_ratio", "worst peak_to_peak_nm"]'))
    rows = [  # two rigs per candidate
        _row(0.25, 1.5, 0.95, 100.0), _row(0.25, 1.5, 0.80, 90.0),    # worst rig 0.80
        _row(0.25, 2.0, 0.93, 120.0), _row(0.25, 2.0, 0.9300, 120.0),  # 0.930, p2p 120
        _row(0.5, 1.5, 0.9305, 80.0), _row(0.5, 1.5, 0.99, 80.0),      # 0.9305: tied, p2p 80
        _row(0.5, 2.0, 0.99, 50.0), _row(0.5, 2.0, 0.0, 0.0, "error"),  # a failed rig
    ]
    (res,) = sweep.analyse(spec, rows)
    order = [(r["preload.kiss_match"], r["preload.capacity_factor"]) for r in res["rows"]]
    # 0.9305 and 0.930 are within 1e-3: the smaller peak-to-peak wins the tie; the candidate
    # that failed a rig ranks last whatever its other rig did
    assert order == [(0.5, 1.5), (0.25, 2.0), (0.25, 1.5), (0.5, 2.0)]
    assert [r["rank"] for r in res["rows"]] == [1, 2, 3, 4]
    assert res["rows"][2]["min worst min_torque_ratio"] == 0.80
    assert res["rows"][3]["n_error"] == 1
    assert math.isnan(res["rows"][3]["min worst min_torque_ratio"])


def test_best_analysis_with_neighbours_keeps_away_from_a_cliff():
    """With ``neighbours = true`` a candidate scores the worst of itself and the candidates one
    grid step away: the best own floor beside a cliff loses to a plateau."""
    spec = _parse(BEST.replace('metrics = ["worst min_torque_ratio"]',
                               'metrics = ["worst min_torque_ratio", "worst peak_to_peak_nm"]')
                  .replace("[0.25, 0.5]", "[0.25, 0.5, 0.75]").replace("[1.5, 2.0]", "[2.0]")
                  + "neighbours = true\n")
    rows = [_row(0.25, 2.0, 0.93, 100.0), _row(0.5, 2.0, 0.95, 100.0),
            _row(0.75, 2.0, 0.40, 100.0)]
    (res,) = sweep.analyse(spec, rows)
    # 0.5 has the best own floor (0.95) but sits beside the cliff at 0.75 (0.40): 0.25 wins
    assert [r["preload.kiss_match"] for r in res["rows"]] == [0.25, 0.5, 0.75]
    assert res["rows"][0]["worst of neighbours min worst min_torque_ratio"] == 0.93
    assert res["rows"][1]["worst of neighbours min worst min_torque_ratio"] == 0.40


def test_share_analysis_plots_both_distributions(tmp_path):
    spec = _parse(LAUNCH + "[grid]\nscenario.controller = ['paper', 'preload']\n"
                  "[[analysis]]\nkind = 'share'\nby = 'scenario.controller'\n"
                  "metric = 'worst min_torque_ratio'\nabove = 0.8\nplot = 'mc.png'\n")
    rows = [{"scenario.controller": c, "worst min_torque_ratio": x, "status": "ok"}
            for c, xs in (("paper", (0.3, 0.5, 0.85)), ("preload", (0.93, 0.97, 0.99)))
            for x in xs]
    (res,) = sweep.analyse(spec, rows, out_dir=tmp_path)
    assert [(r["scenario.controller"], r["n_event"], r["n"]) for r in res["rows"]] == [
        ("paper", 1, 3), ("preload", 3, 3)]
    assert Path(res["plot"]) == tmp_path / "mc.png"
    assert Path(res["plot"]).stat().st_size > 10_000


@pytest.mark.slow
def test_example_tcu_monte_carlo_preload_holds_the_load_on_every_rig(tmp_path):
    """Issue 14 point 3, reduced: the example's first 16 rigs (of 200), both TCUs. On these
    rigs every one of the pre-loading TCU's sub-shifts holds more than 0.8 × load, and its
    share of rigs whose both shifts do is above the paper TCU's by more than the two
    shares' 95 % intervals (the example: 200/200 against 0/200)."""
    data = tomllib.loads((EXAMPLES / "tcu-monte-carlo.toml").read_text(encoding="utf-8"))
    assert data["sweep"]["samples"] == 200
    rnd = data["random"]
    assert rnd["scenario"]["load_nm"] == {"dist": "uniform", "low": 50.0, "high": 400.0}
    assert rnd["hsu"]["leakage_m3_s_pa"]["spread"] == 0.20
    assert all(rnd["clutch"][k]["spread"] == 0.10 for k in ("mu", "fill_time_s", "a_dis_s"))
    data["sweep"]["samples"] = 16
    spec = sweep.parse_spec(data, origin="tcu-monte-carlo.toml")
    rep = sweep.run_sweep(spec, tmp_path / "mc.parquet", workers=2, progress=False)
    assert rep.n_error == 0
    res = {a["name"]: {r["scenario.controller"]: r for r in a["rows"]}
           for a in sweep.analyse(spec, sweep.read_table(rep.path), out_dir=tmp_path)}
    worst = res["share of rigs whose both sub-shifts hold 80 % of the load"]
    assert worst["preload"]["n"] == worst["paper"]["n"] == 16
    assert worst["preload"]["share"] == 1.0
    assert worst["preload"]["ci95_low"] > worst["paper"]["ci95_high"]


def test_tuned_preload_constants_come_from_the_tuning_sweep():
    """Issue 14 point 4: the tuned [preload] constants are candidates of the tuning example
    (the grid they were picked from) and their sources name it."""
    data = tomllib.loads((EXAMPLES / "preload-tuning.toml").read_text(encoding="utf-8"))
    spec = sweep.parse_spec(data, origin="preload-tuning.toml")
    (best,) = spec.analyses
    assert best.kind == "best" and best.stat == "min" and best.sense == "maximize"
    assert best.neighbours
    grid = dict(spec.grid)
    for path in best.by:
        value, meta = path_field(path)
        assert value in grid[path], path
        assert meta["source"].startswith("tuned: examples/preload-tuning.toml"), path
    # the Monte Carlo checks the tuning on rigs it was not tuned on
    mc = tomllib.loads((EXAMPLES / "tcu-monte-carlo.toml").read_text(encoding="utf-8"))
    assert mc["sweep"]["seed"] != data["sweep"]["seed"]
    assert mc["random"] == data["random"]
