"""Rerun recordings of runs: columnar logging, a default blueprint, overlays, headless screenshots.

This is the only module of hmt-mj that imports :mod:`rerun` (the viewer *process* is started by
:mod:`hmt_mj.io.viewer`), and it does so lazily inside the functions (``import rerun`` costs ~0.5 s
and ~80 MB), so importing :mod:`hmt_mj.io.recording` is cheap.

Everything is sent as columns (``send_columns`` on the ``sim_time`` duration timeline), never
step by step, and converted to engineer units at the edge: shaft speeds in r/min, pressures in
bar, vehicle speed in km/h, torques in N·m.

Entity layout, under one root per run (``/model`` for the main result, ``/<label>`` for each
overlay, e.g. ``/measured``, ``/model_before``)::

    /<root>/speeds/<shaft>_rpm           w_<shaft>_rad_s        (r/min)
    /<root>/slip/<clutch>_rpm            slip_<clutch>_rad_s    (r/min)
    /<root>/pressure/<name>_bar          p_<name>_pa            (bar; clutches, line, hsu)
    /<root>/torque/{out,in,load}_nm      tq_{out,in,load}_nm    (N·m)
    /<root>/torque/clutch/<clutch>_nm    tq_<clutch>_nm         (N·m, transmitted)
    /<root>/torque/capacity/<clutch>_nm  cap_<clutch>_nm        (N·m, capacity)
    /<root>/command/<clutch>             cmd_<clutch>           (1)
    /<root>/stroke/{istroke,cmd,u_valve} istroke, istroke_cmd, u_stroke (1)
    /<root>/vehicle/speed_kmh            v_vehicle_kmh          (km/h)
    /<root>/signals/<name>               any other signal; ``_rad_s`` → ``_rpm``, ``_pa`` → ``_bar``
    /<root>/state/controller             state lane from ``ctrl_state`` (``meta["ctrl_states"]``)
    /<root>/state/range                  state lane from ``range``, else from ``cmd_cl1..4``
    /<root>/state/direction              state lane from ``direction``, else ``cmd_for/rev``
    /<root>/events                       text log of ``meta["events"]`` (level INFO)
    /<root>/violations                   text log of ``meta["violations"]`` (level WARN)
    /<root>/params                       static markdown document: run info and parameters
    /<root>/metrics                      static markdown document of the metrics

Setting ``RERUN=off`` in the environment disables Rerun: :func:`record_run` then warns and
returns ``None`` without writing anything.
"""

from __future__ import annotations

import json
import math
import os
import re
import uuid
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, is_dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hmt_mj.errors import InputError
from hmt_mj.interface import valve_on
from hmt_mj.io.viewer import spawn_loopback_viewer
from hmt_mj.units import M_S_TO_KMH, PA_TO_BAR, RAD_S_TO_RPM, display_name

if TYPE_CHECKING:
    import rerun.blueprint as rrb

__all__ = [
    "TIMELINE",
    "default_blueprint",
    "entity_paths",
    "record_measured",
    "record_run",
]

TIMELINE = "sim_time"
"""Name of the Rerun timeline (a duration, from the run's ``time_s``)."""

MAIN_LABEL = "model"
"""Root entity of the main result of :func:`record_run`."""



# ---------------------------------------------------------------------------------------------
# Signal → entity mapping


@dataclass(frozen=True)
class _Channel:
    """How one SI signal is recorded: entity path below the root, unit factor, legend name."""

    signal: str
    path: str  # below the root, e.g. "speeds/out_rpm"
    factor: float  # engineer value = SI value * factor (1.0: no conversion)
    legend: str  # series name in the legend (before the overlay suffix)
    color: tuple[int, int, int]


# Colours readable on the viewer's dark background; one per clutch and per quantity.
_CLUTCH_COLORS = {
    "cl1": (255, 99, 99), "cl2": (90, 170, 255), "cl3": (110, 220, 110), "cl4": (200, 140, 255),
    "for": (240, 180, 80), "rev": (255, 130, 210),
}
_COLORS = {
    "torque/out_nm": (255, 165, 50), "torque/in_nm": (90, 170, 255),
    "torque/load_nm": (180, 180, 180),
    "pressure/line_bar": (200, 200, 200), "pressure/hsu_bar": (80, 220, 220),
    "stroke/istroke": (255, 165, 50), "stroke/cmd": (200, 200, 200),
    "stroke/u_valve": (110, 220, 110),
    "vehicle/speed_kmh": (255, 165, 50),
}
_SHAFT_COLORS = {
    "in": (90, 170, 255), "in_target": (150, 150, 150), "sun1": (120, 120, 255),
    "pump": (80, 220, 220), "motor": (110, 220, 110), "ring": (220, 220, 90),
    "carrier": (240, 180, 80), "sun2": (255, 130, 210), "odd_shaft": (255, 99, 99),
    "even_shaft": (200, 140, 255), "subshift_out": (110, 220, 110), "out": (255, 165, 50),
    "vehicle": (180, 180, 180),
}
_FALLBACK = [(255, 99, 99), (90, 170, 255), (110, 220, 110), (200, 140, 255), (240, 180, 80),
             (80, 220, 220), (255, 130, 210), (220, 220, 90), (180, 180, 180)]
_STATE_SIGNALS = ("ctrl_state", "range", "direction")


def _color(key: str, table: Mapping[str, tuple[int, int, int]]) -> tuple[int, int, int]:
    if key in table:
        return table[key]
    return _FALLBACK[sum(map(ord, key)) % len(_FALLBACK)]


def _classify(name: str) -> _Channel | None:
    """Return the channel of signal ``name``; ``None`` for ``time_s`` and the state signals."""
    if name == "time_s" or name in _STATE_SIGNALS:
        return None
    fixed = {
        "istroke": ("stroke/istroke", "istroke"),
        "istroke_cmd": ("stroke/cmd", "istroke cmd"),
        "u_stroke": ("stroke/u_valve", "u valve"),
        "tq_out_nm": ("torque/out_nm", "tq out"),
        "tq_in_nm": ("torque/in_nm", "tq in"),
        "tq_load_nm": ("torque/load_nm", "tq load"),
        "v_vehicle_kmh": ("vehicle/speed_kmh", "v vehicle"),
    }
    if name in fixed:
        path, legend = fixed[name]
        return _Channel(name, path, 1.0, legend, _color(path, _COLORS))
    if name == "v_vehicle_m_s":
        return _Channel(name, "vehicle/speed_kmh", M_S_TO_KMH, "v vehicle",
                        _COLORS["vehicle/speed_kmh"])
    if m := re.fullmatch(r"w_(\w+)_rad_s", name):
        x = m[1]
        return _Channel(name, f"speeds/{x}_rpm", RAD_S_TO_RPM, x, _color(x, _SHAFT_COLORS))
    if m := re.fullmatch(r"slip_(\w+)_rad_s", name):
        x = m[1]
        return _Channel(name, f"slip/{x}_rpm", RAD_S_TO_RPM, f"slip {x}",
                        _color(x, _CLUTCH_COLORS))
    if m := re.fullmatch(r"p_(\w+)_pa", name):
        x = m[1]
        path = f"pressure/{x}_bar"
        table = _CLUTCH_COLORS if x in _CLUTCH_COLORS else _COLORS
        return _Channel(name, path, PA_TO_BAR, f"p {x}",
                        _color(x if x in _CLUTCH_COLORS else path, table))
    if m := re.fullmatch(r"tq_(\w+)_nm", name):
        x = m[1]
        return _Channel(name, f"torque/clutch/{x}_nm", 1.0, f"tq {x}", _color(x, _CLUTCH_COLORS))
    if m := re.fullmatch(r"cap_(\w+)_nm", name):
        x = m[1]
        return _Channel(name, f"torque/capacity/{x}_nm", 1.0, f"cap {x}",
                        _color(x, _CLUTCH_COLORS))
    if m := re.fullmatch(r"cmd_(\w+)", name):
        x = m[1]
        return _Channel(name, f"command/{x}", 1.0, f"cmd {x}", _color(x, _CLUTCH_COLORS))
    # Unknown: keep it, converted by its unit suffix, under a generic path.
    leaf, factor = display_name(_safe_component(name))
    return _Channel(name, f"signals/{leaf}", factor, leaf, _color(leaf, {}))


def _safe_component(s: str) -> str:
    out = re.sub(r"[^A-Za-z0-9_\-]", "_", str(s))
    return out or "_"


def _state_lanes(signals: Mapping[str, Any]) -> list[str]:
    """State lanes (``state/<lane>``) that ``signals`` can feed."""
    lanes = []
    if "ctrl_state" in signals:
        lanes.append("controller")
    if "range" in signals or any(f"cmd_cl{i}" in signals for i in range(1, 5)):
        lanes.append("range")
    if "direction" in signals or "cmd_for" in signals or "cmd_rev" in signals:
        lanes.append("direction")
    return lanes


# ---------------------------------------------------------------------------------------------
# Inputs


@dataclass(frozen=True)
class _Run:
    """One run to record: its root label, SI signals (with ``time_s``) and metadata."""

    label: str
    signals: Mapping[str, np.ndarray]
    meta: Mapping[str, Any]


def _as_run(label: str, obj: Any, what: str) -> _Run:
    """Accept a RunResult, a MeasuredRun-like object (``.channels``) or a mapping of signals."""
    meta: Mapping[str, Any] = {}
    if hasattr(obj, "signals") and isinstance(obj.signals, Mapping):
        signals, meta = obj.signals, getattr(obj, "meta", {}) or {}
    elif hasattr(obj, "channels") and isinstance(obj.channels, Mapping):
        signals = obj.channels
        m: dict[str, Any] = {}
        if getattr(obj, "name", None):
            m["scenario"] = str(obj.name)
        desc = getattr(obj, "description", None)
        if desc is not None and is_dataclass(desc) and not isinstance(desc, type):
            m["description"] = asdict(desc)
        meta = m
    elif isinstance(obj, Mapping):
        signals = obj
    else:
        raise InputError(f"{what}: expected a RunResult, a MeasuredRun or a mapping of signals, "
                         f"got {type(obj).__name__}")
    if "time_s" not in signals:
        raise InputError(f"{what}: signals: 'time_s' is required")
    n = len(signals["time_s"])
    for k, v in signals.items():
        if np.ndim(v) != 1 or len(v) != n:
            raise InputError(f"{what}: signal {k!r}: expected shape ({n},), got {np.shape(v)}")
    return _Run(label, signals, meta)


def _runs(result: Any, overlays: Sequence[tuple[str, Any]], label: str) -> list[_Run]:
    runs = [_as_run(_check_label(label, "label"), result, "record_run: result")]
    for i, item in enumerate(overlays):
        try:
            lab, obj = item
        except (TypeError, ValueError):
            raise InputError(f"record_run: overlays[{i}]: expected a (label, run) pair") from None
        runs.append(_as_run(_check_label(lab, f"overlays[{i}]"), obj,
                            f"record_run: overlays[{i}] ({lab!r})"))
    seen: set[str] = set()
    for r in runs:
        if r.label in seen:
            raise InputError(f"record_run: overlay label {r.label!r} is used twice")
        seen.add(r.label)
    return runs


def _check_label(label: Any, what: str) -> str:
    if not isinstance(label, str) or not re.fullmatch(r"[A-Za-z0-9_\-]+", label):
        raise InputError(f"record_run: {what}: {label!r} is not a valid root name "
                         "(letters, digits, '_' or '-')")
    return label


# ---------------------------------------------------------------------------------------------
# Blueprint


def entity_paths(result: Any, *, overlays: Sequence[tuple[str, Any]] = (),
                 label: str = MAIN_LABEL) -> list[str]:
    """List the time-series and state entity paths a recording of ``result`` holds.

    Parameters
    ----------
    result, overlays, label
        As for :func:`record_run`.

    Returns
    -------
    list of str
        Absolute entity paths, e.g. ``/model/speeds/out_rpm``, ``/measured/pressure/cl1_bar``.
    """
    out = []
    for run in _runs(result, overlays, label):
        out += [f"/{run.label}/{p}" for p in _paths_of(run.signals)]
    return out


def _paths_of(signals: Mapping[str, Any]) -> list[str]:
    paths = []
    for name in signals:
        ch = _classify(name)
        if ch is not None and ch.path not in paths:
            paths.append(ch.path)
    return paths + [f"state/{lane}" for lane in _state_lanes(signals)]


_SUBSHIFT_SPEEDS = ("in", "odd_shaft", "even_shaft", "subshift_out", "out")
_CLUTCH_P = ("pressure/cl1_bar", "pressure/cl2_bar", "pressure/cl3_bar", "pressure/cl4_bar",
             "pressure/line_bar")


def default_blueprint(result: Any, *, overlays: Sequence[tuple[str, Any]] = (),
                      label: str = MAIN_LABEL) -> rrb.Blueprint:
    """Build the default layout of a recording: the sub-shift story, nothing to arrange.

    Left (~72 % of the width), tab "Sub-shift": a vertical stack of time-series views with
    linked time axes: output/input/load torque; clutch cl1-cl4 and line pressures; stroke
    actual, command and valve; the shafts of the sub-shift (input, odd, even, sub-shift output,
    output); vehicle speed; state lanes (controller state, engaged range, direction). Tab
    "Hydrostat & clutches": HSU pressure, direction-clutch pressures, all shaft speeds, clutch
    torques, capacities, slips and commands. Tab "Other signals" (only if there are any).
    Right: the event/violation log above tabs with the parameter and metric documents (and an
    info document per overlay). Every view lists the main run and all overlays. The blueprint,
    selection and time panels start collapsed.

    Parameters
    ----------
    result, overlays, label
        As for :func:`record_run`.

    Returns
    -------
    rerun.blueprint.Blueprint
    """
    import rerun.blueprint as rrb

    runs = _runs(result, overlays, label)
    present = {r.label: set(_paths_of(r.signals)) for r in runs}
    roots = [r.label for r in runs]
    link = rrb.TimeAxis(link=rrb.components.LinkAxis.LinkToGlobal)
    legend = rrb.PlotLegend(corner=rrb.Corner2D.LeftTop, visible=True)

    def exact(title: str, leaves: Sequence[str]) -> rrb.TimeSeriesView | None:
        contents = [f"/{root}/{leaf}" for leaf in leaves for root in roots
                    if leaf in present[root]]
        if not contents:
            return None
        return rrb.TimeSeriesView(origin="/", contents=contents, name=title, axis_x=link,
                                  plot_legend=legend)

    def subtree(title: str, sub: str) -> rrb.TimeSeriesView | None:
        if not any(p.startswith(sub + "/") for root in roots for p in present[root]):
            return None
        return rrb.TimeSeriesView(origin="/", contents=[f"/{root}/{sub}/**" for root in roots],
                                  name=title, axis_x=link, plot_legend=legend)

    def stack(name: str, items: list[tuple[Any, float]]) -> rrb.Vertical | None:
        kept = [(v, s) for v, s in items if v is not None]
        if not kept:
            return None
        return rrb.Vertical(*[v for v, _ in kept], row_shares=[s for _, s in kept], name=name)

    states = None
    n_lanes = sum(p.startswith("state/") for root in roots for p in present[root])
    if n_lanes:
        states = rrb.StateTimelineView(origin="/", contents=[f"/{r}/state/**" for r in roots],
                                       name="States", time_view=link)
    main = stack("Sub-shift", [
        (exact("Torque (N·m)", ["torque/out_nm", "torque/in_nm", "torque/load_nm"]), 1.3),
        (exact("Clutch & line pressure (bar)", _CLUTCH_P), 1.3),
        (exact("Stroke (1)", ["stroke/istroke", "stroke/cmd", "stroke/u_valve"]), 1.0),
        (exact("Shaft speeds (r/min)", [f"speeds/{s}_rpm" for s in _SUBSHIFT_SPEEDS]), 1.2),
        (exact("Vehicle speed (km/h)", ["vehicle/speed_kmh"]), 0.6),
        (states, min(2.0, 0.25 + 0.33 * n_lanes)),
    ])
    hydro = stack("Hydrostat & clutches", [
        (exact("HSU pressure (bar)", ["pressure/hsu_bar"]), 1.0),
        (exact("Direction clutch pressure (bar)", ["pressure/for_bar", "pressure/rev_bar"]), 1.0),
        (subtree("All shaft speeds (r/min)", "speeds"), 1.4),
        (subtree("Clutch torque (N·m)", "torque/clutch"), 1.0),
        (subtree("Clutch capacity (N·m)", "torque/capacity"), 1.0),
        (subtree("Clutch slip (r/min)", "slip"), 1.0),
        (subtree("Clutch command (1)", "command"), 1.0),
    ])
    other = subtree("Other signals", "signals")
    tabs = [t for t in (main, hydro, other) if t is not None]
    main_tabs = rrb.Tabs(*tabs, active_tab=0) if tabs else None
    docs = [rrb.TextDocumentView(origin=f"/{label}/params", name="Parameters"),
            rrb.TextDocumentView(origin=f"/{label}/metrics", name="Metrics")]
    for r in runs[1:]:
        docs.append(rrb.TextDocumentView(origin=f"/{r.label}/params", name=f"{r.label} info"))
    enc = rrb.encodings
    kind = enc.TextLogColumnKind
    log_columns = rrb.TextLogColumns(
        timeline_columns=[enc.TimelineColumn(TIMELINE)],
        text_log_columns=[enc.TextLogColumn(kind.LogLevel), enc.TextLogColumn(kind.Body),
                          enc.TextLogColumn(kind.EntityPath, visible=len(runs) > 1)])
    side = rrb.Vertical(
        rrb.TextLogView(origin="/", contents=[f"/{r}/events" for r in roots]
                        + [f"/{r}/violations" for r in roots], name="Events & violations",
                        columns=log_columns),
        rrb.Tabs(*docs, active_tab=0),
        row_shares=[1.0, 1.6],
    )
    body = rrb.Horizontal(main_tabs, side, column_shares=[2.6, 1.0]) if main_tabs else side
    return rrb.Blueprint(
        body,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=TIMELINE, play_state="following"),
        auto_views=False,
    )


# ---------------------------------------------------------------------------------------------
# Documents


def _cell(v: Any) -> str:
    if isinstance(v, float):
        s = f"{v:.6g}"
    elif isinstance(v, str):
        s = v
    else:
        try:
            s = json.dumps(v, default=str, ensure_ascii=False)
        except (TypeError, ValueError):
            s = str(v)
    s = s.replace("|", "\\|").replace("\n", " ")
    return s if len(s) <= 300 else s[:297] + "..."


def _params_doc(run: _Run, recording_id: str) -> str:
    meta, t = run.meta, np.asarray(run.signals["time_s"], dtype=float)
    name = meta.get("scenario") or meta.get("name") or run.label
    lines = [f"# {run.label}: {_cell(name)}", "", "| item | value |", "|---|---|"]
    info: list[tuple[str, Any]] = [("recording id", recording_id)]
    if t.size:
        dt = float(np.median(np.diff(t))) if t.size > 1 else float("nan")
        info.append(("samples", f"{t.size} over {t[0]:.6g}–{t[-1]:.6g} s"
                     + (f" (dt {dt * 1e3:.6g} ms)" if math.isfinite(dt) else "")))
    skip = {"params", "events", "violations", "metrics", "ctrl_states", "scenario"}
    info += [(k, v) for k, v in meta.items() if k not in skip]
    lines += [f"| {_cell(k)} | {_cell(v)} |" for k, v in info]
    params = meta.get("params")
    if isinstance(params, Mapping) and params:
        lines += ["", "## Parameters", "", "| parameter | value | unit | source |",
                  "|---|---|---|---|"]
        for section, fields in params.items():
            if not isinstance(fields, Mapping):
                lines.append(f"| {_cell(section)} | {_cell(fields)} | | |")
                continue
            for fname, entry in fields.items():
                if isinstance(entry, Mapping) and "value" in entry:
                    lines.append(f"| {_cell(section)}.{_cell(fname)} | {_cell(entry['value'])} "
                                 f"| {_cell(entry.get('unit', ''))} "
                                 f"| {_cell(entry.get('source', ''))} |")
                else:
                    lines.append(f"| {_cell(section)}.{_cell(fname)} | {_cell(entry)} | | |")
    return "\n".join(lines) + "\n"


def _metrics_doc(run: _Run, metrics: Mapping[str, Any]) -> str:
    if not metrics:
        return f"# Metrics: {run.label}\n\n_No metrics were computed for this run._\n"
    lines = [f"# Metrics: {run.label}", "", "| metric | value | unit |", "|---|---|---|"]
    for k, v in metrics.items():
        if isinstance(v, Mapping) and "value" in v:
            lines.append(f"| {_cell(k)} | {_cell(v['value'])} | {_cell(v.get('unit', ''))} |")
        else:
            unit = next((u for s, u in (("_s", "s"), ("_nm", "N·m"), ("_bar", "bar"),
                                        ("_pa", "Pa"), ("_rpm", "r/min"), ("_pct", "%"))
                         if str(k).endswith(s)), "")
            lines.append(f"| {_cell(k)} | {_cell(v)} | {unit} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------------------------
# Logging


def _tint(color: tuple[int, int, int], k: int) -> tuple[int, int, int]:
    """Colour variant for the k-th run: 0 as is, then alternately lighter and darker."""
    if k == 0:
        return color
    f = 0.45 if k % 2 else -0.4
    target = 255 if f > 0 else 0
    a = abs(f)
    return tuple(int(round(c + (target - c) * a)) for c in color)  # type: ignore[return-value]


def _transitions(values: np.ndarray) -> np.ndarray:
    """Return the indices where an integer-valued signal changes (NaN is its own value)."""
    v = np.where(np.isnan(values), np.inf, values)
    if v.size == 0:
        return np.zeros(0, dtype=np.intp)
    return np.concatenate(([0], np.flatnonzero(v[1:] != v[:-1]) + 1))


def _state_columns(run: _Run) -> dict[str, tuple[np.ndarray, list[str]]]:
    """Lane → (times of changes, state names)."""
    s, t = run.signals, np.asarray(run.signals["time_s"], dtype=float)
    out: dict[str, tuple[np.ndarray, list[str]]] = {}

    def lane(name: str, codes: np.ndarray, label: Any) -> None:
        idx = _transitions(codes)
        out[name] = (t[idx], [label(codes[i]) for i in idx])

    if "ctrl_state" in s:
        names = {str(k): str(v) for k, v in dict(run.meta.get("ctrl_states", {}) or {}).items()}

        def ctrl(c: float) -> str:
            if not math.isfinite(c):
                return "n/a"
            key = str(int(c)) if float(c).is_integer() else f"{c:g}"
            return names.get(key, f"state {key}")

        lane("controller", np.asarray(s["ctrl_state"], dtype=float), ctrl)
    if "range" in s:
        def rng(c: float) -> str:
            if not math.isfinite(c) or c == 0:
                return "neutral"
            return f"range {int(c) if float(c).is_integer() else f'{c:g}'}"

        lane("range", np.round(np.asarray(s["range"], dtype=float)), rng)
    elif any(f"cmd_cl{i}" in s for i in range(1, 5)):
        n = len(t)
        cmds = np.stack([np.asarray(s.get(f"cmd_cl{i}", np.zeros(n)), dtype=float)
                         for i in range(1, 5)])
        code = np.where(valve_on(np.nanmax(np.nan_to_num(cmds, nan=0.0), axis=0)),
                        np.argmax(np.nan_to_num(cmds, nan=0.0), axis=0) + 1, 0).astype(float)
        lane("range", code, lambda c: "neutral" if c == 0 else f"range {int(c)} (cmd)")
    if "direction" in s:
        def drn(c: float) -> str:
            return {1.0: "forward", -1.0: "reverse"}.get(float(c), "neutral")

        lane("direction", np.sign(np.asarray(s["direction"], dtype=float)), drn)
    elif "cmd_for" in s or "cmd_rev" in s:
        n = len(t)
        fwd = valve_on(np.nan_to_num(np.asarray(s.get("cmd_for", np.zeros(n)), dtype=float)))
        rev = valve_on(np.nan_to_num(np.asarray(s.get("cmd_rev", np.zeros(n)), dtype=float)))
        code = np.where(fwd & ~rev, 1.0, np.where(rev & ~fwd, -1.0,
                                                   np.where(fwd & rev, 2.0, 0.0)))
        lane("direction", code, lambda c: {1.0: "forward (cmd)", -1.0: "reverse (cmd)",
                                           2.0: "tie-up (cmd)"}.get(float(c), "neutral (cmd)"))
    return out


def _events(items: Any, what: str) -> tuple[np.ndarray, list[str]]:
    times, texts = [], []
    for i, e in enumerate(items or ()):
        if not isinstance(e, Mapping) or "t_s" not in e:
            raise InputError(f"record_run: meta[{what!r}][{i}]: expected a mapping with 't_s'")
        kind = e.get("kind", e.get("metric", ""))
        text = str(e.get("text", ""))
        times.append(float(e["t_s"]))
        texts.append(f"[{kind}] {text}" if kind else text)
    order = np.argsort(np.asarray(times), kind="stable")
    return np.asarray(times, dtype=float)[order], [texts[i] for i in order]


def _log_run(rec: Any, run: _Run, k: int, suffix: bool, recording_id: str,
             metrics: Mapping[str, Any] | None) -> None:
    import rerun as rr

    root = f"/{run.label}"
    t = np.asarray(run.signals["time_s"], dtype=np.float64)
    index = [rr.TimeColumn(TIMELINE, duration=t)]
    width = 1.5 if k == 0 else 2.5
    done: set[str] = set()
    for name, values in run.signals.items():
        ch = _classify(name)
        if ch is None:
            continue
        path = ch.path
        if path in done:  # e.g. v_vehicle_kmh and v_vehicle_m_s: keep the first
            continue
        done.add(path)
        v = np.asarray(values, dtype=np.float64)
        if ch.factor != 1.0:
            v = v * ch.factor
        legend = f"{ch.legend} ({run.label})" if suffix else ch.legend
        r_, g_, b_ = _tint(ch.color, k)
        rgba = np.array([(r_ << 24) | (g_ << 16) | (b_ << 8) | 0xFF], dtype=np.uint32)
        rec.log(f"{root}/{path}", rr.SeriesLines(names=[legend], colors=rgba, widths=[width]),
                static=True)
        rec.send_columns(f"{root}/{path}", indexes=index, columns=rr.Scalars.columns(scalars=v))
    for lane, (ts, states) in _state_columns(run).items():
        rec.send_columns(f"{root}/state/{lane}",
                         indexes=[rr.TimeColumn(TIMELINE, duration=ts)],
                         columns=rr.StateChange.columns(state=states))
    for key, level in (("events", rr.TextLogLevel.INFO), ("violations", rr.TextLogLevel.WARN)):
        ts, texts = _events(run.meta.get(key), key)
        if ts.size:
            rec.send_columns(f"{root}/{key}", indexes=[rr.TimeColumn(TIMELINE, duration=ts)],
                             columns=rr.TextLog.columns(text=texts, level=[level] * len(texts)))
    rec.log(f"{root}/params", rr.TextDocument(_params_doc(run, recording_id),
                                              media_type=rr.MediaType.MARKDOWN), static=True)
    m = dict(run.meta.get("metrics") or {})
    if metrics:
        m.update(metrics)
    if m or k == 0:
        rec.log(f"{root}/metrics", rr.TextDocument(_metrics_doc(run, m),
                                                   media_type=rr.MediaType.MARKDOWN), static=True)


def record_run(result: Any, path: str | os.PathLike[str] | None = None, *,
               overlays: Sequence[tuple[str, Any]] = (), spawn: bool = False,
               connect: str | None = None, application_id: str = "hmt-mj",
               recording_id: str | None = None, label: str = MAIN_LABEL,
               metrics: Mapping[str, Any] | None = None) -> Path | None:
    """Record a run (and overlays) to a ``.rrd`` file and/or a live viewer.

    Parameters
    ----------
    result
        The main run: a :class:`~hmt_mj.sim.result.RunResult`, a measured run (an object with
        ``channels``) or a mapping of SI signals with ``time_s`` (s). Recorded under
        ``/<label>`` (default ``/model``).
    path
        Where to write the ``.rrd`` (with the default blueprint embedded); parent folders are
        created. ``None``: no file.
    overlays
        ``(label, run)`` pairs recorded in the same recording under ``/<label>``, e.g.
        ``[("measured", measured_signals), ("model_before", r0)]``. Each may carry a subset of
        the signals and its own time base. Series names then carry the label.
    spawn
        Start a viewer (listening on 127.0.0.1 only, on a free port) and stream to it.
    connect
        URL of a running viewer to stream to, e.g. ``rerun+http://127.0.0.1:9876/proxy``.
    application_id
        Rerun application id.
    recording_id
        Recording id; a fresh uuid4 when ``None`` (every call is its own recording).
    label
        Root entity of the main run.
    metrics
        Metric name → value (or ``{"value", "unit"}``), merged over ``meta["metrics"]`` and
        shown as a static document.

    Returns
    -------
    Path or None
        The file written, or ``None`` when ``path`` is ``None`` or Rerun is disabled
        (``RERUN=off``, with a warning).

    Raises
    ------
    InputError
        No sink (no ``path``, ``spawn`` or ``connect``), or a malformed run or overlay.
    ViewerError
        The viewer could not be spawned.
    """
    if path is None and not spawn and not connect:
        raise InputError("record_run: nothing to record to: give a path, spawn=True or connect")
    runs = _runs(result, overlays, label)
    import rerun as rr

    rid = recording_id or str(uuid.uuid4())
    rec = rr.RecordingStream(application_id, recording_id=rid)
    if not rec.is_enabled():
        warnings.warn("record_run: Rerun is disabled (RERUN=off): nothing recorded",
                      RuntimeWarning, stacklevel=2)
        return None
    bp = default_blueprint(result, overlays=overlays, label=label)
    out = Path(path) if path is not None else None
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
    if out is not None and not spawn and not connect:
        rec.save(out, default_blueprint=bp)
    else:
        sinks: list[Any] = [rr.FileSink(str(out))] if out is not None else []
        if spawn:
            sinks.append(rr.GrpcSink(spawn_loopback_viewer()))
        if connect:
            sinks.append(rr.GrpcSink(connect))
        rec.set_sinks(*sinks, default_blueprint=bp)
    try:
        for k, run in enumerate(runs):
            _log_run(rec, run, k, len(runs) > 1, rid, metrics if k == 0 else None)
    finally:
        rec.disconnect()  # flushes, and writes the file's footer
    return out


def record_measured(run: Any, path: str | os.PathLike[str] | None = None, *,
                    label: str = "measured", **kwargs: Any) -> Path | None:
    """Record a measured run on its own (root ``/measured``).

    Parameters
    ----------
    run
        A :class:`~hmt_mj.io.measurement.MeasuredRun` (its ``channels``) or a mapping of SI
        signals with ``time_s`` (s), named as the simulation's (``w_in_rad_s``, ``p_cl1_pa``,
        ``tq_out_nm``, ``istroke``...).
    path, kwargs
        As for :func:`record_run` (``overlays``, ``spawn``, ``connect``...).
    label
        Root entity.

    Returns
    -------
    Path or None
        As for :func:`record_run`.
    """
    return record_run(run, path, label=label, **kwargs)


# ---------------------------------------------------------------------------------------------
# Viewer and screenshots
