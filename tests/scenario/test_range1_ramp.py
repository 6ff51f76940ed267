"""The first HMT scenario: range 1, stroke ramp 0.87 -> 1-2 sync point, 120 N·m, 1600 r/min."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hmt_mj.cli.main import main
from hmt_mj.params import Params
from hmt_mj.physics.kinematics import sync_stroke
from hmt_mj.sim.result import RunResult

P = Params()


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("rec")
    return out


def test_run_prints_json_and_writes_result(cli_run, capsys):
    assert main(["run", "range1-ramp", "--json", "--out", str(cli_run)]) == 0
    d = json.loads(capsys.readouterr().out)
    m = d["metrics"]["range1-ramp"]
    # PHYSICS.md §4: the 1-2 point at 1600 r/min is 7.74 km/h; leakage loses ~0.4 %
    assert m["final_speed_kmh"] == pytest.approx(7.74, rel=0.01)
    assert m["final_istroke"] == pytest.approx(sync_stroke(P, 1, 2), abs=0.01)
    # accelerating 4.07 kg·m² (vehicle at the output) on top of the 120 N·m load
    assert m["tq_out_ramp_mean_nm"] > 120.0
    r = RunResult.load(d["files"]["range1-ramp"]["result"])
    assert r.meta["scenario"] == "range1-ramp"
    assert np.all(np.diff(r.time_s) > 0)
    assert r["v_vehicle_kmh"][-1] == pytest.approx(m["final_speed_kmh"], rel=0.01)


def test_run_table_and_no_record(tmp_path, capsys):
    assert main(["run", "range1-ramp", "--no-record", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "final_speed_kmh" in out
    assert not any(tmp_path.iterdir())


def test_unknown_scenario(capsys):
    assert main(["run", "no-such-thing"]) == 2
    assert "unknown scenario" in capsys.readouterr().err


def test_scenarios_list(capsys):
    assert main(["scenarios", "--json"]) == 0
    names = [s["scenario"] for s in json.loads(capsys.readouterr().out)]
    assert "range1-ramp" in names
