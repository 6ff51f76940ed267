"""Strict reading of measured bench runs (hmt_mj.io.measurement), in CSV, Parquet and MDF 4."""

from __future__ import annotations

import csv
import json
import math
import sys
import tempfile
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from hmt_mj.errors import InputError
from hmt_mj.io.measurement import (
    CHANNELS,
    FORMS,
    ChannelSpec,
    InitialState,
    MeasuredRun,
    Rig,
    RunDescription,
    UnknownColumnWarning,
    load_run,
    save_run,
)
from hmt_mj.resources import shared_dir
from hmt_mj.units import BAR_TO_PA, RPM_TO_RAD_S

SHARED = shared_dir() or Path("shared-not-found")
BENCH = Path(SHARED) / "bench"
BENCH_RUNS = sorted(p.stem for p in BENCH.glob("*.json")) if BENCH.is_dir() else []
needs_bench = pytest.mark.skipif(
    not BENCH_RUNS, reason=f"bench datasets not found at {BENCH} (shared/bench is not checked out)"
)
BENCH_CASES = Path(SHARED) / "bench-cases"
BENCH_CASE_RUNS = sorted(
    str(p.relative_to(BENCH_CASES).with_suffix("")) for p in BENCH_CASES.glob("*/*.json")
)

asammdf = pytest.importorskip("asammdf", reason="asammdf (extra hmt-mj[mdf]) is not installed")


# ---------------------------------------------------------------------------------------------
# Writers for raw (possibly corrupt) runs: column name -> list of cells, in file units
# ---------------------------------------------------------------------------------------------

Columns = dict[str, list[Any]]

N_ROWS = 20
BASE_DOC: dict[str, Any] = {
    "format": "hmt-measurement/1",
    "experiment": "synthetic",
    "description": "small valid run for corruption tests",
    "sample_rate_hz": 1000,
    "rig": {"vehicle_inertia_kgm2": 4.068, "line_pressure_bar": 20.0},
    "initial": {"range": 1, "direction": "forward", "istroke": -0.72},
    "notes": "",
}


def base_columns() -> Columns:
    i = range(N_ROWS)
    return {
        "time_s": [round(k * 0.001, 3) for k in i],
        "w_in_rpm": [1600.0 + 0.1 * k for k in i],
        "tq_load_nm": [100.0] * N_ROWS,
        "u_stroke": [-0.74] * N_ROWS,
        "cmd_cl1": [1] * 10 + [0] * 10,
        "cmd_for": [1] * N_ROWS,
        "istroke": [-0.72 + 0.001 * k for k in i],
        "p_cl1_bar": [19.5 - 0.01 * k for k in i],
        "tq_out_nm": [98.5 + 0.1 * k for k in i],
    }


def _cell_text(v: Any) -> str:
    if isinstance(v, str):
        return v
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_data(stem: Path, form: str, cols: Columns) -> Path:
    path = stem.with_name(f"{stem.name}.{form}")
    names = list(cols)
    if form == "csv":
        lines = [",".join(names)]
        for r in range(len(next(iter(cols.values()))) if cols else 0):
            lines.append(",".join(_cell_text(cols[n][r]) for n in names))
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    elif form == "parquet":
        arrays = []
        for n in names:
            vals = cols[n]
            if any(isinstance(v, str) for v in vals):
                arrays.append(pa.array([_cell_text(v) for v in vals], pa.string()))
            else:
                arrays.append(pa.array([float(v) for v in vals], pa.float64()))
        pq.write_table(pa.Table.from_arrays(arrays, names=names), path)
    elif form == "mf4":
        master = "time_s"
        if "time_s" in cols:
            t = np.array(cols["time_s"], dtype=float)
        else:  # time_s dropped: the master channel carries another name
            t = np.arange(N_ROWS) * 0.001
            master = "t"
        sigs = []
        for n in names:
            if n == "time_s":
                continue
            vals = cols[n]
            if any(isinstance(v, str) for v in vals):
                samples = np.array([_cell_text(v).encode() for v in vals])
                sigs.append(
                    asammdf.Signal(
                        samples, t, name=n, encoding="utf-8", master_metadata=(master, 1)
                    )
                )
            else:
                samples = np.array([float(v) for v in vals])
                sigs.append(asammdf.Signal(samples, t, name=n, master_metadata=(master, 1)))
        mdf = asammdf.MDF(version="4.10")
        mdf.append(sigs, common_timebase=True)
        mdf.save(str(path), overwrite=True)
        mdf.close()
    else:
        raise AssertionError(form)
    return path


def write_json(stem: Path, doc: Any) -> Path:
    path = stem.with_name(stem.name + ".json")
    path.write_text(json.dumps(doc) if not isinstance(doc, str) else doc, encoding="utf-8")
    return path


def write_run(
    tmp: Path, form: str, cols: Columns | None = None, doc: Any = None, name: str = "run"
) -> Path:
    stem = tmp / name
    write_data(stem, form, base_columns() if cols is None else cols)
    write_json(stem, BASE_DOC if doc is None else doc)
    return stem


def refused(stem: Path, *needles: str) -> str:
    """Load, expect one InputError, check the message names every needle; return it."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", UnknownColumnWarning)
        with pytest.raises(InputError) as info:
            load_run(stem)
    msg = str(info.value)
    for needle in needles:
        assert needle in msg, f"{needle!r} not in message: {msg}"
    return msg


# ---------------------------------------------------------------------------------------------
# Bench runs
# ---------------------------------------------------------------------------------------------


@needs_bench
@pytest.mark.parametrize("name", BENCH_RUNS)
def test_every_bench_run_loads(name: str) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = load_run(BENCH / name)
    header = (BENCH / f"{name}.csv").read_text(encoding="utf-8").split("\n", 1)[0].split(",")
    by_col = {c.column: c for c in CHANNELS}
    assert set(run.channels) == {by_col[h].si_name for h in header}
    assert run.unknown_columns == {}
    assert run.name == name and run.form == "csv"
    assert run.description.experiment == name
    assert len(run) == run.time_s.shape[0] > 1000
    assert np.all(np.diff(run.time_s) > 0)
    for a in run.channels.values():
        assert a.dtype == np.float64 and not a.flags.writeable and a.shape == run.time_s.shape
    assert set(run.inputs) | set(run.outputs) | {"time_s"} == set(run.channels)
    assert "w_in_rad_s" in run.inputs and "istroke" in run.outputs
    assert run.description.rig.line_pressure_pa == pytest.approx(20.0 * BAR_TO_PA)


@pytest.mark.skipif(not BENCH_CASE_RUNS, reason=f"no bench cases at {BENCH_CASES}")
@pytest.mark.parametrize("name", BENCH_CASE_RUNS)
def test_every_bench_case_loads(name: str) -> None:
    # The physical-range check must not refuse a real bench file (the limits would be wrong).
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        run = load_run(BENCH_CASES / name)
    assert len(run) > 1000 and run.unknown_columns == {}


@needs_bench
def test_si_conversion_on_a_known_row() -> None:
    # launch-15kph.csv, line 2:
    # 0.000,1600.3,120.0,0.87319,0.86998,1,0,0,0,1,0.8705,19.64,-0.02,0.02,0.02,19.47,120.3,-1.7,...
    run = load_run(BENCH / "launch-15kph.csv")
    assert run["time_s"][0] == 0.0
    assert run["w_in_rad_s"][0] == pytest.approx(1600.3 * RPM_TO_RAD_S, rel=1e-15)
    assert run["w_in_rad_s"][0] == pytest.approx(167.58, abs=0.01)
    assert run["tq_load_nm"][0] == 120.0
    assert run["u_stroke"][0] == 0.87319
    assert run["istroke_cmd"][0] == 0.86998
    assert run["cmd_cl1"][0] == 1.0 and run["cmd_cl2"][0] == 0.0 and run["cmd_for"][0] == 1.0
    assert run["istroke"][0] == 0.8705
    assert run["p_cl1_pa"][0] == pytest.approx(19.64e5, rel=1e-15)
    assert run["p_cl2_pa"][0] == pytest.approx(-0.02e5, rel=1e-12)
    assert run["tq_out_nm"][0] == 120.3
    assert run["w_out_rad_s"][0] == pytest.approx(-1.7 * RPM_TO_RAD_S, rel=1e-15)
    d = run.description
    assert d.rig.input_speed_rad_s == pytest.approx(1600.0 * RPM_TO_RAD_S)
    assert d.rig.vehicle_inertia_kgm2 == 4.068 and d.rig.oil_temperature_c is None
    assert d.initial == InitialState(range=1, direction="forward", istroke=0.87)
    assert d.sample_rate_hz == 1000.0


@needs_bench
def test_every_column_of_a_row_matches_the_text() -> None:
    name, row = "subshift-12-300nm", 1234
    with (BENCH / f"{name}.csv").open(encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    header, cells = rows[0], rows[row + 1]
    run = load_run(BENCH / name)
    for spec in CHANNELS:
        if spec.column in header:
            text = float(cells[header.index(spec.column)])
            assert run[spec.si_name][row] == text * spec.factor, spec.column


@needs_bench
def test_large_csv_loads_whole() -> None:
    # (its load time is a benchmark: benchmarks/bench_measurement.py)
    run = load_run(BENCH / "hyst-ramp-40s.csv")
    assert len(run) == 150_001


@needs_bench
@pytest.mark.parametrize("name", ["subshift-12-100nm", "launch-15kph"])
def test_round_trip_csv_parquet_mf4_identical(name: str, tmp_path: Path) -> None:
    original = load_run(BENCH / name)
    run = original
    for form in ("parquet", "mf4", "csv", "mf4", "parquet"):
        d = tmp_path / f"{form}-{len(list(tmp_path.iterdir()))}"
        d.mkdir()
        json_path, data_path = save_run(run, d / name, form)
        assert json_path.name == f"{name}.json" and data_path.name == f"{name}.{form}"
        run = load_run(data_path)
        assert run.form == form
        assert list(run.channels) == list(original.channels)
        for k, a in original.channels.items():
            np.testing.assert_array_equal(run[k], a, err_msg=f"{form}: {k}")
        assert run.description == original.description


# ---------------------------------------------------------------------------------------------
# API
# ---------------------------------------------------------------------------------------------


def test_run_api(tmp_path: Path) -> None:
    run = load_run(write_run(tmp_path, "csv"))
    assert run.time_s is run["time_s"]
    assert run.has("w_in_rad_s") and not run.has("w_in_rpm") and not run.has("p_cl2_pa")
    assert list(run.inputs) == ["w_in_rad_s", "tq_load_nm", "u_stroke", "cmd_cl1", "cmd_for"]
    assert list(run.outputs) == ["istroke", "p_cl1_pa", "tq_out_nm"]
    with pytest.raises(KeyError, match="w_in_rad_s"):
        run["w_in_rpm"]
    with pytest.raises(ValueError):
        run["w_in_rad_s"][0] = 0.0
    with pytest.raises(TypeError):
        run.channels["x"] = np.zeros(3)  # type: ignore[index]
    with pytest.raises(AttributeError):
        run.name = "other"  # type: ignore[misc]
    part = run.slice(0.005, 0.010)
    np.testing.assert_array_equal(part.time_s, run.time_s[5:11])
    np.testing.assert_array_equal(part["p_cl1_pa"], run["p_cl1_pa"][5:11])
    with pytest.raises(InputError, match="at least 2"):
        run.slice(0.0051, 0.0059)
    with pytest.raises(InputError, match="t0_s"):
        run.slice(0.01, 0.005)
    assert "20 samples" in repr(run)


def test_path_forms_and_ambiguity(tmp_path: Path) -> None:
    stem = write_run(tmp_path, "parquet")
    for p in (stem, stem.with_suffix(".json"), stem.with_suffix(".parquet"), str(stem)):
        assert load_run(p).form == "parquet"
    write_data(stem, "csv", base_columns())
    refused(stem, "ambiguous", "run.csv", "run.parquet")
    with pytest.raises(InputError, match="ambiguous"):
        save_run(load_run(write_run(tmp_path, "mf4", name="other")), stem, "mf4")
    refused(tmp_path / "nothing", "nothing.json")
    (tmp_path / "lonely.json").write_text(json.dumps(BASE_DOC))
    refused(tmp_path / "lonely", "lonely", "no data file")
    refused(tmp_path / "run.mf4", "run.mf4", "not found")


def test_synthetic_run_in_memory_saves_in_every_form(tmp_path: Path) -> None:
    t = np.arange(100) * 0.01
    run = MeasuredRun(
        name="synthetic",
        description=RunDescription(
            experiment="synthetic",
            sample_rate_hz=100.0,
            rig=Rig(line_pressure_pa=2.0e6, input_speed_rad_s=1600 * RPM_TO_RAD_S),
        ),
        channels={"time_s": t, "w_out_rad_s": 10.0 * np.sin(t), "p_hsu_pa": 1e7 * np.cos(t)},
        unknown_columns={"oil_temp_raw": np.full(100, np.nan)},
    )
    for form in FORMS:
        d = tmp_path / form
        d.mkdir()
        save_run(run, d / "synthetic", form)
        with pytest.warns(UnknownColumnWarning, match="oil_temp_raw"):
            back = load_run(d / "synthetic")
        for k in run.channels:  # in-memory SI values: within 1 ulp (see save_run)
            np.testing.assert_array_max_ulp(back[k], run[k], maxulp=1)
        assert np.isnan(back.unknown_columns["oil_temp_raw"]).all()
        assert back.description == run.description
    doc = json.loads((tmp_path / "csv" / "synthetic.json").read_text())
    assert doc["rig"] == {"line_pressure_bar": 20.0, "input_speed_rpm": 1600.0}
    with pytest.raises(InputError, match="w_in_rpm"):
        MeasuredRun(
            name="x",
            description=RunDescription(experiment="x", sample_rate_hz=100.0),
            channels={"time_s": t, "w_in_rpm": t},
        )
    with pytest.raises(InputError, match="form"):
        save_run(run, tmp_path / "y", "xlsx")  # type: ignore[arg-type]


@pytest.mark.parametrize("form", FORMS)
def test_unknown_column_is_kept_with_a_warning(form: str, tmp_path: Path) -> None:
    cols = base_columns()
    cols["p_cl5_bar"] = [1.0] * N_ROWS
    cols["oil_temp_c"] = [40.0] * N_ROWS
    stem = write_run(tmp_path, form, cols)
    with pytest.warns(UnknownColumnWarning) as record:
        run = load_run(stem)
    msgs = [str(w.message) for w in record]
    assert any("p_cl5_bar" in m and f"run.{form}" in m for m in msgs)
    assert any("oil_temp_c" in m for m in msgs)
    assert set(run.unknown_columns) == {"p_cl5_bar", "oil_temp_c"}
    assert not run.has("p_cl5_bar")
    np.testing.assert_array_equal(run.unknown_columns["oil_temp_c"], 40.0)


def test_missing_asammdf_names_the_extra(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    stem = write_run(tmp_path, "mf4")
    monkeypatch.setitem(sys.modules, "asammdf", None)
    with pytest.raises(ImportError, match=r"hmt-mj\[mdf\]"):
        load_run(stem)


# ---------------------------------------------------------------------------------------------
# One explicit test per refused input
# ---------------------------------------------------------------------------------------------


def without(cols: Columns, name: str) -> Columns:
    return {k: v for k, v in cols.items() if k != name}


def with_cell(cols: Columns, name: str, row: int, value: Any) -> Columns:
    out = {k: list(v) for k, v in cols.items()}
    out[name][row] = value
    return out


def renamed(cols: Columns, old: str, new: str) -> Columns:
    return {new if k == old else k: v for k, v in cols.items()}


@pytest.mark.parametrize("form", FORMS)
def test_missing_time_s(form: str, tmp_path: Path) -> None:
    refused(write_run(tmp_path, form, without(base_columns(), "time_s")), f"run.{form}", "time_s")


@pytest.mark.parametrize("form", FORMS)
def test_time_not_strictly_increasing(form: str, tmp_path: Path) -> None:
    msg = refused(
        write_run(tmp_path, form, with_cell(base_columns(), "time_s", 7, 0.006)),
        f"run.{form}",
        "time_s",
        "row 8",
    )
    assert "0.006 s follows 0.006 s" in msg
    if form == "csv":
        assert "line 9" in msg


@pytest.mark.parametrize("form", FORMS)
def test_non_numeric_cell(form: str, tmp_path: Path) -> None:
    refused(
        write_run(tmp_path, form, with_cell(base_columns(), "p_cl1_bar", 4, "abc")),
        f"run.{form}",
        "p_cl1_bar",
        "'abc'",
        "row 5",
    )


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_nan_or_infinite(form: str, value: float, tmp_path: Path) -> None:
    refused(
        write_run(tmp_path, form, with_cell(base_columns(), "tq_out_nm", 11, value)),
        f"run.{form}",
        "tq_out_nm",
        "row 12",
        "finite",
    )


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize("value", [0.5, 2, -1])
def test_valve_command_not_0_or_1(form: str, value: float, tmp_path: Path) -> None:
    refused(
        write_run(tmp_path, form, with_cell(base_columns(), "cmd_cl1", 3, value)),
        f"run.{form}",
        "cmd_cl1",
        "row 4",
        "not 0 or 1",
    )


# Physical ranges (the channel table). Sources of the numbers below:
# - istroke, u_stroke, istroke_cmd are normalised to -1..1 (MEASUREMENT_FORMAT.md, Columns);
#   the sensor margin is 5 % of the span 2 (NORMALISED_SENSOR_MARGIN), so -1.1..1.1 is accepted;
# - a gauge pressure cannot be below absolute vacuum, about -1 bar (physics, VACUUM_GAUGE_BAR),
#   with a 0.5 bar sensor margin (PRESSURE_SENSOR_MARGIN_BAR): >= -1.5 bar is accepted;
# - speeds, torques and the HSU pressure difference have no physical bound.
# Row 4 of base_columns() holds time_s = 0.003 s (1 kHz from 0); in a CSV it is line 5.


def with_any_cell(cols: Columns, name: str, row: int, value: Any) -> Columns:
    """Like with_cell, adding the column (all 0.0, valid for every channel) if it is missing."""
    out = {k: list(v) for k, v in cols.items()}
    out.setdefault(name, [0.0] * N_ROWS)[row] = value
    return out


@pytest.mark.parametrize("form", FORMS)
def test_stroke_of_5_is_refused(form: str, tmp_path: Path) -> None:
    # The corrupted bench file of the issue: istroke = 5, normalised to -1..1 by the format.
    msg = refused(
        write_run(tmp_path, form, with_cell(base_columns(), "istroke", 3, 5.0)),
        f"run.{form}",
        "column 'istroke'",
        "5.0 at row 4",
        "time_s = 0.003 s",
        "physically be (-1 to 1;",
        "sensor margin of 0.1",
        "accepted: -1.1 to 1.1",
    )
    if form == "csv":
        assert "row 4 (line 5)" in msg


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize(
    ("column", "value", "needles"),
    [
        ("istroke", -1.1000001, ["-1.1000001 at row 4", "accepted: -1.1 to 1.1"]),
        ("u_stroke", 1.2, ["1.2 at row 4", "accepted: -1.1 to 1.1"]),
        ("istroke_cmd", -100.0, ["-100.0 at row 4", "accepted: -1.1 to 1.1"]),  # per cent
        ("p_cl1_bar", -1.6, ["-1.6 bar at row 4", "(>= -1 bar;", "accepted: >= -1.5 bar"]),
        ("p_line_bar", -20.0, ["-20.0 bar at row 4", "accepted: >= -1.5 bar"]),
    ],
)
def test_value_beyond_physical_range_and_margin_is_refused(
    form: str, column: str, value: float, needles: list[str], tmp_path: Path
) -> None:
    cols = with_any_cell(base_columns(), column, 3, value)
    stem = write_run(tmp_path, form, cols)
    refused(stem, f"run.{form}", f"column {column!r}", "time_s = 0.003 s", *needles)


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize(
    ("column", "value"),
    [
        ("istroke", 1.1),  # 1 + the margin, 5 % of the span 2: the last value accepted
        ("istroke", -1.1),
        ("istroke", 1.04),  # within the margin
        ("u_stroke", -1.08),
        ("istroke_cmd", 1.1),
        ("p_cl1_bar", -1.5),  # -1 bar (vacuum) - 0.5 bar margin: the last value accepted
        ("p_cl1_bar", -0.24),  # the lowest clutch pressure of the bench runs
        ("p_cl1_bar", 1.0e4),  # no upper bound on a pressure
        ("p_hsu_bar", -1.0e4),  # a pressure difference: no bound
        ("tq_out_nm", -1.0e6),  # torques and speeds: no physical bound
        ("w_in_rpm", -1.0e6),
    ],
)
def test_value_within_physical_range_or_margin_is_accepted(
    form: str, column: str, value: float, tmp_path: Path
) -> None:
    spec = {c.column: c for c in CHANNELS}[column]
    run = load_run(write_run(tmp_path, form, with_any_cell(base_columns(), column, 3, value)))
    assert run[spec.si_name][3] == value * spec.factor


def test_channel_table_states_every_range_and_its_reason() -> None:
    by_col = {c.column: c for c in CHANNELS}
    for c in CHANNELS:
        assert c.limits, c.column
        assert c.sensor_margin >= 0.0
    for name in ("istroke", "u_stroke", "istroke_cmd"):  # -1..1 +- 5 % of 2 (see above)
        c = by_col[name]
        assert (c.physical_min, c.physical_max, c.sensor_margin) == (-1.0, 1.0, 0.1)
        assert (c.accepted_min, c.accepted_max) == (-1.1, 1.1)
    for name in ("p_cl1_bar", "p_cl2_bar", "p_cl3_bar", "p_cl4_bar", "p_for_bar", "p_rev_bar"):
        c = by_col[name]  # vacuum, -1 bar gauge, - 0.5 bar margin (see above)
        assert (c.accepted_min, c.accepted_max) == (-1.5, None)
    assert by_col["p_line_bar"].accepted_min == -1.5
    for name in ("p_hsu_bar", "tq_out_nm", "tq_in_nm", "tq_load_nm", "w_in_rpm", "w_out_rpm"):
        c = by_col[name]
        assert c.accepted_min is None and c.accepted_max is None
        assert c.limits.startswith("no physical bound")
    for c in CHANNELS:
        if c.valve:  # on/off commands: 0 or 1, no margin
            assert (c.accepted_min, c.accepted_max) == (0.0, 1.0)


def test_in_memory_run_beyond_physical_range_is_refused_in_si() -> None:
    t = np.round(np.arange(N_ROWS) * 0.001, 3)
    desc = RunDescription(experiment="x", sample_rate_hz=1000.0)
    stroke = np.full(N_ROWS, 0.5)
    stroke[3] = 5.0
    with pytest.raises(InputError) as info:
        MeasuredRun(name="x", description=desc, channels={"time_s": t, "istroke": stroke})
    msg = str(info.value)
    for needle in ("'istroke'", "5.0 at row 4", "time_s = 0.003 s", "accepted: -1.1 to 1.1"):
        assert needle in msg, msg
    p = np.full(N_ROWS, 1.0e5)
    p[3] = -2.0e5  # -2 bar: below vacuum by more than the margin; shown in Pa (SI)
    with pytest.raises(InputError) as info:
        MeasuredRun(name="x", description=desc, channels={"time_s": t, "p_cl1_pa": p})
    msg = str(info.value)
    for needle in ("'p_cl1_pa'", "-200000.0 Pa at row 4", "accepted: >= -150000 Pa"):
        assert needle in msg, msg


@pytest.mark.parametrize("form", FORMS)
@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("w_in_rpm", "w_in_rads"),
        ("w_in_rpm", "w_in_rad_s"),
        ("w_in_rpm", "W_IN_RPM"),
        ("w_in_rpm", "w_in"),
        ("p_cl1_bar", "p_cl1_psi"),
        ("p_cl1_bar", "p_cl1_pa"),
        ("tq_out_nm", "tq_out_kNm"),
        ("u_stroke", "u_stroke_pct"),
        ("time_s", "time_ms"),
    ],
)
def test_unit_suffix_mismatch(form: str, old: str, new: str, tmp_path: Path) -> None:
    refused(write_run(tmp_path, form, renamed(base_columns(), old, new)), f"run.{form}", new)


def test_mdf_channel_unit_mismatch(tmp_path: Path) -> None:
    stem = tmp_path / "run"
    t = np.arange(N_ROWS) * 0.001
    mdf = asammdf.MDF(version="4.10")
    mdf.append(
        [
            asammdf.Signal(
                np.full(N_ROWS, 20.0),
                t,
                name="p_cl1_bar",
                unit="psi",
                master_metadata=("time_s", 1),
            ),
        ]
    )
    mdf.save(str(stem) + ".mf4")
    mdf.close()
    write_json(stem, BASE_DOC)
    refused(stem, "run.mf4", "p_cl1_bar", "'psi'")


def test_mdf_groups_on_different_time_bases(tmp_path: Path) -> None:
    stem = tmp_path / "run"
    mdf = asammdf.MDF(version="4.10")
    for name, n in (("w_in_rpm", N_ROWS), ("p_cl1_bar", N_ROWS // 2)):
        t = np.arange(n) * 0.001
        mdf.append([asammdf.Signal(np.ones(n), t, name=name, master_metadata=("time_s", 1))])
    mdf.save(str(stem) + ".mf4")
    mdf.close()
    write_json(stem, BASE_DOC)
    refused(stem, "run.mf4", "time base")


@pytest.mark.parametrize("form", FORMS)
def test_duplicate_columns(form: str, tmp_path: Path) -> None:
    if form == "mf4":
        stem = tmp_path / "run"
        t = np.arange(N_ROWS) * 0.001
        mdf = asammdf.MDF(version="4.10")
        for _ in range(2):
            mdf.append(
                [asammdf.Signal(np.ones(N_ROWS), t, name="w_in_rpm", master_metadata=("time_s", 1))]
            )
        mdf.save(str(stem) + ".mf4")
        mdf.close()
        write_json(stem, BASE_DOC)
    elif form == "parquet":
        stem = tmp_path / "run"
        cols = base_columns()
        table = pa.Table.from_arrays(
            [pa.array(cols["time_s"]), pa.array(cols["w_in_rpm"]), pa.array(cols["w_in_rpm"])],
            names=["time_s", "w_in_rpm", "w_in_rpm"],
        )
        pq.write_table(table, str(stem) + ".parquet")
        write_json(stem, BASE_DOC)
    else:
        stem = write_run(tmp_path, "csv")
        text = (tmp_path / "run.csv").read_text().splitlines()
        text = [line + "," + line.split(",")[1] for line in text]
        (tmp_path / "run.csv").write_text("\n".join(text) + "\n")
    refused(stem, f"run.{form}", "w_in_rpm", "more than once")


def test_comment_lines_in_csv(tmp_path: Path) -> None:
    stem = write_run(tmp_path, "csv")
    lines = (tmp_path / "run.csv").read_text().splitlines()
    lines.insert(3, "# operator paused the rig")
    (tmp_path / "run.csv").write_text("\n".join(lines) + "\n")
    refused(stem, "run.csv", "line 4", "'#'")
    (tmp_path / "run.csv").write_text("# header comment\n" + "\n".join(lines) + "\n")
    refused(stem, "run.csv", "line 1", "'#'")


@pytest.mark.parametrize(
    ("mutate", "needles"),
    [
        (lambda t: t.replace("\n", "\n\n", 1), ["line 2", "empty"]),
        (lambda t: t.replace("\n0.003,", "\n\r\n0.003,", 1), ["line 5", "empty"]),
        (lambda t: t.replace("\n0.002,", "\n0.002,1,", 1), ["line 4", "fields"]),
        (
            lambda t: t.replace("\n0.002,1600.2,", "\n0.002,,", 1),
            ["w_in_rpm", "empty cell", "row 3"],
        ),
        (lambda t: t.replace("\n0.002,1600.2,", "\n0.002,1_600,", 1), ["w_in_rpm", "row 3"]),
        (lambda t: t.replace("\n0.002,1600.2,", "\n0.002,\xff,", 1), ["w_in_rpm", "line 4"]),
    ],
)
def test_malformed_csv_rows(
    mutate: Callable[[str], str], needles: list[str], tmp_path: Path
) -> None:
    stem = write_run(tmp_path, "csv")
    path = tmp_path / "run.csv"
    path.write_text(mutate(path.read_text()), encoding="utf-8")
    if "\xff" in path.read_text():  # make the byte invalid UTF-8
        path.write_bytes(path.read_bytes().replace("\xff".encode(), b"\xff"))
    refused(stem, "run.csv", *needles)


@pytest.mark.parametrize("form", FORMS)
def test_empty_data(form: str, tmp_path: Path) -> None:
    cols = {k: [] for k in base_columns()}
    if form == "mf4":
        cols = {"time_s": [], "w_in_rpm": []}
    refused(write_run(tmp_path, form, cols), f"run.{form}", "no data rows")


def test_zero_byte_and_single_row_files(tmp_path: Path) -> None:
    stem = write_run(tmp_path, "csv")
    (tmp_path / "run.csv").write_bytes(b"")
    refused(stem, "run.csv", "empty file")
    write_data(stem, "csv", {k: v[:1] for k, v in base_columns().items()})
    refused(stem, "run.csv", "only 1 data row")


@pytest.mark.parametrize("form", ["parquet", "mf4"])
def test_garbage_binary_file(form: str, tmp_path: Path) -> None:
    stem = write_run(tmp_path, form)
    (tmp_path / f"run.{form}").write_bytes(b"not a binary table at all" * 10)
    refused(stem, f"run.{form}", "not a readable")


@pytest.mark.parametrize("form", FORMS)
def test_sample_rate_inconsistent(form: str, tmp_path: Path) -> None:
    doc = dict(BASE_DOC, sample_rate_hz=500)
    refused(write_run(tmp_path, form, doc=doc), "run.json", f"run.{form}", "sample_rate_hz")
    doc = dict(BASE_DOC, sample_rate_hz=1009.0)  # within 1 %: accepted
    load_run(write_run(tmp_path, form, doc=doc, name="ok"))


@pytest.mark.parametrize(
    ("change", "needles"),
    [
        ({"format": "hmt-measurement/2"}, ["format", "hmt-measurement/2"]),
        ({"format": None}, ["format"]),
        ({"rig": {"line_pressure_psi": 290.0}}, ["rig.line_pressure_psi", "unknown"]),
        ({"rig": {"line_pressure_pa": 2e6}}, ["rig.line_pressure_pa"]),
        ({"rig": {"vehicle_inertia_kgm2": -1.0}}, ["rig.vehicle_inertia_kgm2"]),
        ({"rig": {"vehicle_inertia_kgm2": "4"}}, ["rig.vehicle_inertia_kgm2"]),
        ({"rig": [1, 2]}, ["rig"]),
        ({"initial": {"range": 5}}, ["initial.range"]),
        ({"initial": {"range": 1.5}}, ["initial.range"]),
        ({"initial": {"range": True}}, ["initial.range"]),
        ({"initial": {"direction": "backwards"}}, ["initial.direction", "backwards"]),
        ({"initial": {"istroke": 1.5}}, ["initial.istroke"]),
        ({"initial": {"gear": 2}}, ["initial.gear"]),
        ({"sample_rate_hz": 0}, ["sample_rate_hz"]),
        ({"sample_rate_hz": "1000"}, ["sample_rate_hz"]),
        ({"experiment": ""}, ["experiment"]),
        ({"operator": "bob"}, ["operator", "unknown key"]),
    ],
)
def test_bad_description(change: dict[str, Any], needles: list[str], tmp_path: Path) -> None:
    doc = dict(BASE_DOC, **change)
    refused(write_run(tmp_path, "csv", doc=doc), "run.json", *needles)


@pytest.mark.parametrize(
    ("text", "needles"),
    [
        ('{"format": "hmt-measurement/1", ', ["malformed JSON", "line 1"]),
        ("", ["malformed JSON"]),
        ("[1, 2]", ["JSON object"]),
        ('{"format": "hmt-measurement/1", "format": "x"}', ["'format'", "more than once"]),
        (json.dumps(BASE_DOC).replace("4.068", "NaN"), ["NaN"]),
        (
            json.dumps({k: v for k, v in BASE_DOC.items() if k != "sample_rate_hz"}),
            ["sample_rate_hz", "missing"],
        ),
    ],
)
def test_malformed_json(text: str, needles: list[str], tmp_path: Path) -> None:
    refused(write_run(tmp_path, "csv", doc=text), "run.json", *needles)


def test_missing_json(tmp_path: Path) -> None:
    write_data(tmp_path / "run", "csv", base_columns())
    refused(tmp_path / "run.csv", "run.json", "not found")


# ---------------------------------------------------------------------------------------------
# Property-based: random corruption of a valid small run, in each form
# ---------------------------------------------------------------------------------------------

KNOWN = list(base_columns())
VALVES = [n for n in KNOWN if n.startswith("cmd_")]
WITH_UNIT = {n: n.rsplit("_", 1) for n in KNOWN if n.endswith(("_s", "_rpm", "_bar", "_nm"))}
DIMENSIONLESS = [n for n in KNOWN if n not in WITH_UNIT]
forms = st.sampled_from(FORMS)
rows = st.integers(0, N_ROWS - 1)
# Letters that can never spell a number (no n, a, i, f, e): always a non-numeric cell.
junk = st.text(alphabet="bcdghjklmopqrstuvwxyz#%$!?/", min_size=1, max_size=6)
bad_suffixes = st.sampled_from(
    ["rads", "rad_s", "psi", "kpa", "pa", "kNm", "Nm", "RPM", "ms", "min", "x", "raw", "1"]
)

SETTINGS = settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def assert_refused(
    form: str, cols: Columns, doc: Any, file_needle: str, key: str, *more: str
) -> None:
    with tempfile.TemporaryDirectory() as d:
        stem = write_run(Path(d), form, cols, doc)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnknownColumnWarning)
            try:
                load_run(stem)
            except InputError as e:
                msg = str(e)
            else:
                raise AssertionError(f"accepted a corrupt {form} run: {key}")
    assert file_needle in msg, msg
    assert key in msg, msg
    for needle in more:
        assert needle in msg, msg


@SETTINGS
@given(form=forms, data=st.data())
def test_property_time_corruption(form: str, data: st.DataObject) -> None:
    cols = base_columns()
    how = data.draw(st.sampled_from(["drop", "swap", "duplicate", "nonfinite"]))
    t = cols["time_s"]
    if how == "drop":
        del cols["time_s"]
    elif how == "swap":
        i, j = data.draw(st.lists(rows, min_size=2, max_size=2, unique=True))
        t[i], t[j] = t[j], t[i]
    elif how == "duplicate":
        i = data.draw(st.integers(1, N_ROWS - 1))
        t[i] = t[i - 1]
    else:
        t[data.draw(rows)] = data.draw(st.sampled_from([math.nan, math.inf, -math.inf]))
    assert_refused(form, cols, None, f"run.{form}", "time_s")


@SETTINGS
@given(form=forms, col=st.sampled_from(KNOWN), row=rows, token=junk)
def test_property_non_numeric_cell(form: str, col: str, row: int, token: str) -> None:
    assume(not (form == "mf4" and col == "time_s"))  # an MDF master channel is always numeric
    assert_refused(form, with_cell(base_columns(), col, row, token), None, f"run.{form}", col)


@SETTINGS
@given(
    form=forms,
    col=st.sampled_from(KNOWN),
    row=rows,
    value=st.sampled_from([math.nan, math.inf, -math.inf]),
)
def test_property_nan_inf(form: str, col: str, row: int, value: float) -> None:
    assert_refused(form, with_cell(base_columns(), col, row, value), None, f"run.{form}", col)


@SETTINGS
@given(
    form=forms,
    col=st.sampled_from(VALVES),
    row=rows,
    value=st.one_of(
        st.floats(allow_nan=False, allow_infinity=False, width=32).filter(
            lambda v: v not in (0.0, 1.0)
        ),
        st.sampled_from([0.5, 2.0, -1.0, 1e-9, 0.999]),
    ),
)
def test_property_bad_valve(form: str, col: str, row: int, value: float) -> None:
    assert_refused(form, with_cell(base_columns(), col, row, value), None, f"run.{form}", col)


BY_COLUMN = {c.column: c for c in CHANNELS}
# Columns of base_columns() with a physical range (u_stroke, istroke, p_cl1_bar); not the valves.
BOUNDED = [n for n in KNOWN if BY_COLUMN[n].accepted_min is not None and not BY_COLUMN[n].valve]


@SETTINGS
@given(
    form=forms,
    col=st.sampled_from(BOUNDED),
    row=rows,
    above=st.booleans(),
    beyond=st.floats(min_value=1e-6, max_value=1e6, allow_nan=False),
)
def test_property_beyond_physical_range(
    form: str, col: str, row: int, above: bool, beyond: float
) -> None:
    spec = BY_COLUMN[col]
    lo, hi = spec.accepted_min, spec.accepted_max
    assert lo is not None
    value = hi + beyond if above and hi is not None else lo - beyond
    assume(value != lo and value != hi)  # an offset lost in rounding lands on the bound
    unit = "" if spec.file_unit == "1" else f" {spec.file_unit}"
    cols = with_cell(base_columns(), col, row, value)
    key = f"column {col!r}: {value!r}{unit} at row {row + 1}"
    assert_refused(form, cols, None, f"run.{form}", key, f"time_s = {cols['time_s'][row]!r} s")


@SETTINGS
@given(form=forms, col=st.sampled_from(KNOWN), suffix=bad_suffixes, upper=st.booleans())
def test_property_bad_suffix(form: str, col: str, suffix: str, upper: bool) -> None:
    if col in WITH_UNIT:
        quantity, unit = WITH_UNIT[col]
        new = f"{quantity}_{suffix}"
        if new == col:
            new = f"{quantity}_{unit}x"
    else:
        new = f"{col}_{suffix}"
    if upper:
        new = new.upper()
    assert_refused(form, renamed(base_columns(), col, new), None, f"run.{form}", new)


@SETTINGS
@given(
    form=forms,
    value=st.one_of(
        st.text(max_size=20).filter(lambda s: s != "hmt-measurement/1"),
        st.sampled_from(["hmt-measurement/2", "HMT-MEASUREMENT/1", "hmt-measurement/1 ", ""]),
        st.integers(),
        st.none(),
        st.lists(st.integers(), max_size=2),
    ),
)
def test_property_bad_format(form: str, value: Any) -> None:
    assert_refused(form, base_columns(), dict(BASE_DOC, format=value), "run.json", "format")


@SETTINGS
@given(
    form=forms,
    key=st.one_of(
        st.from_regex(r"[a-z][a-z0-9_]{0,20}", fullmatch=True),
        st.sampled_from(["line_pressure_psi", "line_pressure_pa", "inertia", "Line_Pressure_Bar"]),
    ).filter(
        lambda k: (
            k
            not in (
                "vehicle_inertia_kgm2",
                "line_pressure_bar",
                "oil_temperature_c",
                "input_speed_rpm",
            )
        )
    ),
    value=st.one_of(st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=5)),
)
def test_property_unknown_rig_key(form: str, key: str, value: Any) -> None:
    doc = dict(BASE_DOC, rig=dict(BASE_DOC["rig"], **{key: value}))
    assert_refused(form, base_columns(), doc, "run.json", f"rig.{key}")


@SETTINGS
@given(
    form=forms,
    item=st.one_of(
        st.tuples(
            st.just("range"),
            st.one_of(
                st.integers().filter(lambda v: not 0 <= v <= 4),
                st.floats(allow_nan=False, allow_infinity=False).filter(lambda v: v != int(v)),
                st.sampled_from(["1", True, None, [1]]),
            ),
        ),
        st.tuples(
            st.just("direction"),
            st.one_of(
                st.text(max_size=10).filter(lambda s: s not in ("forward", "reverse", "neutral")),
                st.sampled_from([None, 1, "Forward"]),
            ),
        ),
        st.tuples(
            st.just("istroke"),
            st.one_of(
                st.floats(allow_nan=False, allow_infinity=False).filter(lambda v: abs(v) > 1),
                st.sampled_from(["0.5", None, True]),
            ),
        ),
        st.tuples(st.sampled_from(["gear", "speed", "Range"]), st.integers()),
    ),
)
def test_property_bad_initial(form: str, item: tuple[str, Any]) -> None:
    key, value = item
    doc = dict(BASE_DOC, initial=dict(BASE_DOC["initial"], **{key: value}))
    assert_refused(form, base_columns(), doc, "run.json", f"initial.{key}")


finite_file_values = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, width=64)


def accepted_values(spec: ChannelSpec) -> st.SearchStrategy[float]:
    """Finite file values the channel accepts: +-1e6, clipped to its physical range + margin."""
    lo, hi = spec.accepted_min, spec.accepted_max
    if lo is None and hi is None:
        return finite_file_values
    return st.floats(
        min_value=-1e6 if lo is None else lo,
        max_value=1e6 if hi is None else hi,
        allow_nan=False,
        width=64,
    )


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    data=st.data(),
    n=st.integers(2, 30),
    present=st.sets(st.sampled_from([c.column for c in CHANNELS if c.column != "time_s"])),
    line_bar=st.floats(min_value=0.1, max_value=1000.0),
    speed_rpm=st.floats(min_value=-3000.0, max_value=3000.0),
    chain=st.permutations(FORMS),
)
def test_property_loaded_runs_round_trip_exactly(
    data: st.DataObject,
    n: int,
    present: set[str],
    line_bar: float,
    speed_rpm: float,
    chain: list[str],
) -> None:
    by_col = {c.column: c for c in CHANNELS}
    cols: Columns = {"time_s": [round(k * 0.001, 3) for k in range(n)]}
    for c in sorted(present, key=[s.column for s in CHANNELS].index):
        values = st.sampled_from([0, 1]) if by_col[c].valve else accepted_values(by_col[c])
        cols[c] = data.draw(st.lists(values, min_size=n, max_size=n))
    doc = dict(BASE_DOC, rig={"line_pressure_bar": line_bar, "input_speed_rpm": speed_rpm})
    with tempfile.TemporaryDirectory() as d:
        first = load_run(write_run(Path(d), "csv", cols, doc))
        for c in present:
            spec = by_col[c]
            expected = np.array(cols[c], dtype=float) * spec.factor
            np.testing.assert_array_equal(first[spec.si_name], expected)
        run = first
        for i, form in enumerate(chain):
            sub = Path(d) / str(i)
            sub.mkdir()
            if form == "mf4" and not present:
                with pytest.raises(InputError, match="besides time_s"):
                    save_run(run, sub / "run", form)
                continue
            save_run(run, sub / "run", form)
            run = load_run(sub / "run")
            assert list(run.channels) == list(first.channels)
            for k, a in first.channels.items():
                np.testing.assert_array_equal(run[k], a, err_msg=f"{form}: {k}")
            assert run.description == first.description


def test_conversion_overflow_is_refused(tmp_path: Path) -> None:
    cols = with_cell(base_columns(), "p_cl1_bar", 2, 1e305)
    refused(write_run(tmp_path, "csv", cols), "run.csv", "p_cl1_bar", "overflows", "row 3")
