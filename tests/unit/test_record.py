"""Rerun recordings (hmt_mj.io.recording): round trip through a real .rrd file, chunk by chunk.

These tests write files and read them back with ``rr.chunk.RrdReader``; they run with
``RERUN_STRICT=1`` and fail, rather than pass vacuously, when ``RERUN=off`` disables Rerun.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hmt_mj.errors import InputError
from hmt_mj.io import recording as record
from hmt_mj.io import viewer
from hmt_mj.sim.result import RunResult
from hmt_mj.units import PA_TO_BAR, RAD_S_TO_RPM


def test_rerun_is_not_disabled() -> None:
    # RERUN=off turns every Rerun call into a no-op: the round trips below would then test
    # nothing. Fail loudly instead.
    assert os.environ.get("RERUN", "").lower() not in ("off", "0", "false", "no"), (
        "RERUN=off is set: the recording tests cannot run; unset it")


@pytest.fixture(autouse=True)
def _strict(monkeypatch: pytest.MonkeyPatch) -> Any:
    monkeypatch.setenv("RERUN_STRICT", "1")
    import rerun as rr

    prior = rr.strict_mode()
    rr.set_strict_mode(True)  # the env var is read once, when rerun is first imported
    yield rr
    rr.set_strict_mode(prior)


def _result(n: int = 2000, seed: int = 0) -> RunResult:
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 1e-3
    ctrl = np.zeros(n)
    ctrl[(t >= 0.5) & (t < 1.2)] = 1.0
    cmd1 = (t < 0.9).astype(float)
    signals = {
        "time_s": t,
        "w_in_rad_s": 167.0 + rng.normal(0, 0.1, n),
        "w_out_rad_s": 40.0 + 3.0 * np.sin(7.0 * t) + rng.normal(0, 1e-3, n),
        "p_cl1_pa": 2.0e6 * cmd1 + rng.normal(0, 10.0, n),
        "p_cl2_pa": 2.0e6 * (1.0 - cmd1),
        "p_line_pa": np.full(n, 2.02e6),
        "tq_out_nm": 120.0 + rng.normal(0, 1.0, n),
        "tq_cl1_nm": -100.0 * cmd1,
        "istroke": np.linspace(0.87, -0.72, n),
        "istroke_cmd": np.linspace(0.87, -0.72, n),
        "u_stroke": np.linspace(0.9, -0.7, n),
        "v_vehicle_kmh": np.linspace(0.0, 7.7, n),
        "ctrl_state": ctrl,
        "cmd_cl1": cmd1,
        "cmd_cl2": 1.0 - cmd1,
        "cmd_for": np.ones(n),
        "mystery_gain": rng.normal(0, 1, n),
    }
    meta = {
        "scenario": "synthetic",
        "params": {"gears": {"z_r": {"value": 80, "unit": "1", "source": "assumed"}},
                   "clutch": {"mu": {"value": 0.12, "unit": "1", "source": "paper | Tab. 2"}}},
        "ctrl_states": {"0": "cruise", "1": "fill"},
        "events": [{"t_s": 0.5, "kind": "shift_command", "text": "1->2"},
                   {"t_s": 1.2, "kind": "lock_up", "text": "cl2 locked"}],
        "violations": [{"t_s": 0.95, "metric": "torque_dip", "text": "dip 12 % > 10 %"}],
        "metrics": {"torque_dip_pct": 12.0},
    }
    return RunResult(signals, meta)


def _chunks(path: Path, entity: str, *, static: bool | None = False) -> list[Any]:
    import rerun as rr

    reader = rr.chunk.RrdReader(path)
    return [c.to_record_batch() for c in reader.stream().filter(content=entity, is_static=static)]


def _column(path: Path, entity: str, component: str) -> tuple[np.ndarray, list[Any]]:
    """Times (ns) and values of a temporal component, concatenated over the chunks."""
    times, values = [], []
    for rb in _chunks(path, entity):
        if component not in rb.schema.names:
            continue
        times.append(rb.column("sim_time").to_numpy().astype(np.int64))
        values += rb.column(component).to_pylist()
    assert times, f"no {component} on {entity} in {path}"
    ts = np.concatenate(times)
    order = np.argsort(ts, kind="stable")
    return ts[order], [values[i] for i in order]


def _scalars(path: Path, entity: str) -> tuple[np.ndarray, np.ndarray]:
    ts, vals = _column(path, entity, "Scalars:scalars")
    assert all(len(v) == 1 for v in vals)
    return ts, np.array([v[0] for v in vals], dtype=np.float64)


def test_signals_round_trip_bit_exact_after_unit_conversion(tmp_path: Path) -> None:
    r = _result()
    out = record.record_run(r, tmp_path / "sub" / "run.rrd")
    assert out == tmp_path / "sub" / "run.rrd" and out.is_file() and out.stat().st_size > 0
    for entity, signal, factor in (("/model/speeds/out_rpm", "w_out_rad_s", RAD_S_TO_RPM),
                                   ("/model/pressure/cl1_bar", "p_cl1_pa", PA_TO_BAR),
                                   ("/model/torque/out_nm", "tq_out_nm", None),
                                   ("/model/stroke/cmd", "istroke_cmd", None),
                                   ("/model/vehicle/speed_kmh", "v_vehicle_kmh", None)):
        ts, got = _scalars(out, entity)
        want = r[signal] * factor if factor is not None else np.asarray(r[signal])
        assert got.shape == want.shape
        assert np.array_equal(got.view(np.uint64), want.view(np.uint64)), entity
        assert np.all(np.abs(ts - r.time_s * 1e9) <= 1.0)  # the duration timeline, ns
    # unknown signals are kept under /signals
    _, got = _scalars(out, "/model/signals/mystery_gain")
    assert np.array_equal(got, r["mystery_gain"])


def test_blueprint_is_embedded(tmp_path: Path) -> None:
    import rerun as rr

    out = record.record_run(_result(), tmp_path / "run.rrd")
    reader = rr.chunk.RrdReader(out)
    (bp,) = reader.blueprints()
    names, queries = [], []
    for chunk in reader.stream(store=bp):
        rb = chunk.to_record_batch()
        if "ViewBlueprint:display_name" in rb.schema.names:
            names += [x[0] for x in rb.column("ViewBlueprint:display_name").to_pylist()]
        if "ViewContents:query" in rb.schema.names:
            queries += rb.column("ViewContents:query").to_pylist()
    for title in ("Torque (N·m)", "Clutch & line pressure (bar)", "Stroke (1)",
                  "Shaft speeds (r/min)", "States", "Events & violations", "Parameters"):
        assert title in names
    assert ["/model/torque/out_nm"] in queries or any("/model/torque/out_nm" in q
                                                     for q in queries)


def test_each_recording_has_its_own_id(tmp_path: Path) -> None:
    import rerun as rr

    r = _result(200)
    ids = [rr.chunk.RrdReader(record.record_run(r, tmp_path / f"{i}.rrd")).recordings()[0]
           .recording_id for i in range(2)]
    assert ids[0] != ids[1]
    given = rr.chunk.RrdReader(record.record_run(r, tmp_path / "x.rrd", recording_id="run-42"))
    assert given.recordings()[0].recording_id == "run-42"


def test_overlays_land_under_their_own_roots(tmp_path: Path) -> None:
    r = _result()
    before = _result(seed=1)
    t = np.arange(0.0, 2.0, 2e-3)  # measured: own time base, a subset of the signals
    measured = {"time_s": t, "w_out_rad_s": 40.0 + np.cos(t), "p_cl1_pa": 1.9e6 + 0.0 * t}
    out = record.record_run(r, tmp_path / "ov.rrd",
                            overlays=[("measured", measured), ("model_before", before)])
    ts, got = _scalars(out, "/measured/speeds/out_rpm")
    assert np.array_equal(got, measured["w_out_rad_s"] * RAD_S_TO_RPM)
    assert np.all(np.abs(ts - t * 1e9) <= 1.0)
    _, got = _scalars(out, "/model_before/pressure/cl1_bar")
    assert np.array_equal(got, before["p_cl1_pa"] * PA_TO_BAR)
    assert not _chunks(out, "/measured/torque/**")  # not in the overlay: nothing logged
    names = set()
    for root in ("model", "measured", "model_before"):
        (rb,) = _chunks(out, f"/{root}/speeds/out_rpm", static=True)
        names.add(rb.column("SeriesLines:names").to_pylist()[0][0])
    assert len(names) == 3  # distinct legend names: the legend merges identical ones
    paths = record.entity_paths(r, overlays=[("measured", measured)])
    assert "/measured/speeds/out_rpm" in paths and "/model/speeds/out_rpm" in paths


def test_events_violations_and_state_lanes(tmp_path: Path) -> None:
    out = record.record_run(_result(), tmp_path / "ev.rrd")
    ts, texts = _column(out, "/model/events", "TextLog:text")
    _, levels = _column(out, "/model/events", "TextLog:level")
    assert [x[0] for x in texts] == ["[shift_command] 1->2", "[lock_up] cl2 locked"]
    assert [x[0] for x in levels] == ["INFO", "INFO"]
    assert np.all(np.abs(ts - np.array([0.5e9, 1.2e9])) <= 1.0)
    _, texts = _column(out, "/model/violations", "TextLog:text")
    _, levels = _column(out, "/model/violations", "TextLog:level")
    assert texts == [["[torque_dip] dip 12 % > 10 %"]] and levels == [["WARN"]]
    ts, states = _column(out, "/model/state/controller", "StateChange:state")
    assert [s[0] for s in states] == ["cruise", "fill", "cruise"]
    assert np.all(np.abs(ts - np.array([0.0, 0.5e9, 1.2e9])) <= 1.0)
    _, states = _column(out, "/model/state/range", "StateChange:state")
    assert [s[0] for s in states] == ["range 1 (cmd)", "range 2 (cmd)"]


def test_parameter_and_metric_documents(tmp_path: Path) -> None:
    out = record.record_run(_result(), tmp_path / "doc.rrd", metrics={"shift_time_s": 0.7})
    (rb,) = _chunks(out, "/model/params", static=True)
    text = rb.column("TextDocument:text").to_pylist()[0][0]
    assert "| gears.z_r | 80 | 1 | assumed |" in text
    assert "paper \\| Tab. 2" in text  # pipes escaped in the markdown table
    (rb,) = _chunks(out, "/model/metrics", static=True)
    text = rb.column("TextDocument:text").to_pylist()[0][0]
    assert "torque_dip_pct" in text and "| shift_time_s | 0.7 | s |" in text


def test_record_measured_mapping(tmp_path: Path) -> None:
    t = np.arange(500) * 1e-3
    meas = {"time_s": t, "w_in_rad_s": np.full(500, 160.0), "tq_out_nm": 100.0 + t,
            "istroke": 0.5 + 0.0 * t}
    out = record.record_measured(meas, tmp_path / "m.rrd")
    _, got = _scalars(out, "/measured/torque/out_nm")
    assert np.array_equal(got, meas["tq_out_nm"])
    _, got = _scalars(out, "/measured/speeds/in_rpm")
    assert np.array_equal(got, meas["w_in_rad_s"] * RAD_S_TO_RPM)


def test_bad_input(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="nothing to record"):
        record.record_run(_result(10))
    with pytest.raises(InputError, match="time_s"):
        record.record_run({"w_in_rad_s": np.zeros(3)}, tmp_path / "a.rrd")
    with pytest.raises(InputError, match="twice"):
        record.record_run(_result(10), tmp_path / "a.rrd", overlays=[("model", _result(10))])
    with pytest.raises(InputError, match="root name"):
        record.record_run(_result(10), tmp_path / "a.rrd", overlays=[("a/b", _result(10))])


def test_rerun_off_records_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("RERUN", "off")
    with pytest.warns(RuntimeWarning, match="RERUN=off"):
        assert record.record_run(_result(10), tmp_path / "off.rrd") is None
    assert not (tmp_path / "off.rrd").exists()


def test_screenshot_without_xvfb(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = record.record_run(_result(10), tmp_path / "s.rrd")
    real = viewer.shutil.which
    monkeypatch.setattr(viewer.shutil, "which",
                        lambda name: None if name == "xvfb-run" else real(name))
    with pytest.raises(viewer.ViewerError, match="xvfb-run"):
        viewer.screenshot(out, tmp_path / "s.png")


def test_importing_record_does_not_import_rerun() -> None:
    code = "import sys, hmt_mj.io.recording; print('rerun' in sys.modules)"
    cp = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                        check=True)
    assert cp.stdout.strip() == "False"
