"""The ``hmt-mj`` command line.

Every command that prints a table accepts ``--json`` and then prints the same content as one
JSON object. Bad input ends the command with a one-line message naming the file, key or
argument, and exit status 2.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from hmt_mj.errors import HmtError, InputError

DEFAULT_OUT = Path("recordings")


def shared_dir() -> Path | None:
    """The project's ``shared/`` folder (bench runs, peer references), if it can be found.

    Looked up in ``$HMT_MJ_SHARED``, then ``../shared`` and ``./shared`` from the working
    directory.
    """
    env = os.environ.get("HMT_MJ_SHARED")
    cands = [Path(env)] if env else []
    cands += [Path.cwd().parent / "shared", Path.cwd() / "shared"]
    for c in cands:
        if c.is_dir():
            return c
    return None


# ---------------------------------------------------------------------------------------------
# output helpers
# ---------------------------------------------------------------------------------------------

def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        a = abs(v)
        if a != 0.0 and (a < 1e-3 or a >= 1e5):
            return f"{v:.4g}"
        return f"{v:.4f}".rstrip("0").rstrip(".") if a < 100 else f"{v:.2f}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def print_table(rows: Sequence[dict[str, Any]], title: str | None = None) -> None:
    """Print rows of dicts as an aligned text table (columns = union of keys)."""
    if title:
        print(title)
    if not rows:
        print("  (nothing)")
        return
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    cells = [[_fmt(r.get(c, "")) for c in cols] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    print("  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)))
    print("  ".join("-" * w for w in widths))
    for row in cells:
        print("  ".join(x.ljust(w) for x, w in zip(row, widths, strict=True)))


def print_kv(d: dict[str, Any], title: str | None = None) -> None:
    """Print a metric → value table."""
    print_table([{"metric": k, "value": v} for k, v in d.items()], title)


def _dump_json(obj: Any) -> None:
    def default(o: Any) -> Any:
        if hasattr(o, "to_dict"):
            return o.to_dict()
        if hasattr(o, "item"):
            return o.item()
        if hasattr(o, "tolist"):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(type(o).__name__)

    print(json.dumps(obj, indent=2, default=default, allow_nan=True))


# ---------------------------------------------------------------------------------------------
# commands
# ---------------------------------------------------------------------------------------------

def cmd_params(args: argparse.Namespace) -> int:
    """Print the resolved parameter set."""
    from hmt_mj.params import load_params

    p = load_params(args.params)
    d = p.to_dict()
    if args.json:
        _dump_json(d)
        return 0
    rows = []
    effects = d.pop("effects", {})
    for sec, fields in d.items():
        for name, f in fields.items():
            rows.append({"parameter": f"{sec}.{name}", "value": f["value"], "unit": f["unit"],
                         "source": f["source"]})
    print_table(rows, f"Resolved parameter set ({args.params or 'defaults'}), SI units")
    if effects:
        print_table([{"effect": k, **v} for k, v in effects.items()], "effects switched on")
    else:
        print("effects: none (the nominal model)")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    """List the scenarios."""
    from hmt_mj.experiments.scenarios import SCENARIOS

    rows = [{"scenario": s.name, "reference": s.reference, "description": s.description}
            for s in SCENARIOS.values()]
    if args.json:
        _dump_json(rows)
    else:
        print_table(rows)
    return 0


def _out_paths(out: Path, scenario: str, label: str | None, stamp: str) -> Path:
    stem = f"{scenario}-{stamp}" if not label or label == scenario else (
        f"{scenario}-{label}-{stamp}")
    return out / stem


def cmd_run(args: argparse.Namespace) -> int:
    """Run a scenario, save and record it, print its metrics."""
    from hmt_mj.experiments import scenarios
    from hmt_mj.params import load_params

    if args.name == "coupled-clutches":
        return _run_coupled_clutches(args)
    sc = scenarios.get(args.name)
    p = load_params(args.params)
    outcome = sc.run(p)
    outcome = dataclasses.replace(
        outcome, runs={k: scenarios.annotate(r) for k, r in outcome.runs.items()})
    out = Path(args.out)
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    files: dict[str, dict[str, str]] = {}
    if not args.no_record:
        for label, r in outcome.runs.items():
            stem = _out_paths(out, sc.name, label, stamp)
            entry = {"result": str(r.save(stem.with_suffix(".npz")))}
            rrd = _record(r, stem.with_suffix(".rrd"), args, outcome.metrics.get(label, {}))
            if rrd:
                entry["recording"] = str(rrd)
            files[label] = entry
    elif args.rerun or args.connect:
        for label, r in outcome.runs.items():
            _record(r, None, args, outcome.metrics.get(label, {}))
    shifts = outcome.shift_table()
    summary = {"scenario": sc.name, "reference": sc.reference, "description": sc.description,
               "metrics": outcome.metrics, "shifts": shifts, "files": files,
               "notes": outcome.notes}
    if args.json:
        _dump_json(summary)
        return 0
    print(f"{sc.name}: {sc.description} ({sc.reference})")
    if shifts:
        keep = ("run", "shift", "t_cmd_s", "off_delay_s", "t_stroke_hold_s", "min_torque_ratio",
                "dip_depth", "interruption_time_s", "shock", "peak_to_peak_nm",
                "peak_jerk_m_s3", "shift_duration_s", "slip_energy_on_j")
        print_table([{k: r.get(k) for k in keep} for r in shifts], "shift quality")
        print()
    labels = list(outcome.metrics)
    if len(labels) == 1:
        print_kv(outcome.metrics[labels[0]])
    else:
        keys: list[str] = []
        for m in outcome.metrics.values():
            keys += [k for k in m if k not in keys]
        print_table([{"metric": k, **{lab: outcome.metrics[lab].get(k, "") for lab in labels}}
                     for k in keys])
    for note in outcome.notes:
        print(f"note: {note}")
    for label, f in files.items():
        for kind, path in f.items():
            print(f"{kind} ({label}): {path}")
    return 0


def _record(result: Any, path: Path | None, args: argparse.Namespace,
            metrics: dict[str, Any]) -> Path | None:
    from hmt_mj.io import recording as record

    return record.record_run(result, path, spawn=bool(args.rerun), connect=args.connect,
                             metrics=metrics)


def _run_coupled_clutches(args: argparse.Namespace) -> int:
    from hmt_mj.experiments.peer import compare_with_reference, run_coupled_clutches

    ref = Path(args.reference) if args.reference else None
    if ref is None:
        sd = shared_dir()
        if sd is None:
            raise InputError("--reference: the SystemModeler reference CSV was not given and no "
                             "shared/ folder was found (set HMT_MJ_SHARED)")
        ref = sd / "peers" / "coupled-clutches" / "SystemModeler-5.0_ref.csv"
    if not ref.is_file():
        raise InputError(f"--reference: {ref}: no such file")
    res = run_coupled_clutches()
    cmp = compare_with_reference(res, ref)
    d = cmp.to_dict()
    if args.json:
        _dump_json({"scenario": "coupled-clutches", "run": res.to_dict(), "comparison": d})
        return 0
    print(f"coupled-clutches: Modelica CoupledClutches rebuilt with the hmt-mj clutch element, "
          f"dt = {res.dt:g} s, against {ref.name}")
    print_table([j.to_dict() for j in cmp.joints], "speed error, rad/s")
    print_table([{"reference_t_s": m.reference.time, "clutch": m.reference.clutch,
                  "kind": m.reference.kind,
                  "found_t_s": m.found.time if m.found else "missing",
                  "time_error_s": m.time_error if m.time_error is not None else "-"}
                 for m in cmp.matches], "lock/unlock events")
    print(f"unmatched simulated events: {len(cmp.unmatched)}; wall time {res.wall_time:.2f} s")
    return 0


def cmd_kinematics(args: argparse.Namespace) -> int:
    """Draw the speed-ratio lines and print the synchronous points."""
    from hmt_mj.analysis.plots import plot_speed_ratio_lines
    from hmt_mj.params import load_params
    from hmt_mj.physics import kinematics

    p = load_params(args.params)
    pts = kinematics.sync_points(p)
    model_points = None
    if args.overlay:
        from hmt_mj.experiments.steady import steady_state_points

        model_points = steady_state_points(p)
    out = plot_speed_ratio_lines(p, args.out, model_points=model_points)
    info = {
        "zero_stroke_odd": kinematics.zero_stroke_odd(p),
        "zero_stroke_even": kinematics.zero_stroke_even(p),
        "sync_points": [{"ranges": f"{s.lower}-{s.upper}", "istroke": s.istroke,
                         "speed_ratio": s.speed_ratio} for s in pts],
        "figure": str(out),
    }
    if model_points is not None:
        info["model_points"] = model_points
    if args.json:
        _dump_json(info)
        return 0
    print(f"zero output speed: odd ranges at istroke {info['zero_stroke_odd']:.4f}, even ranges "
          f"at {info['zero_stroke_even']:.4f}")
    print_table(info["sync_points"], "synchronous points")
    if model_points is not None:
        print_table(model_points, "MuJoCo steady-state points")
    print(f"figure: {out}")
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    """Identify the MPI hysteresis model from a measured open-loop record."""
    import numpy as np

    from hmt_mj.analysis.identify import identify_mpi
    from hmt_mj.io.measurement import load_run

    run = load_run(args.run)
    for ch in ("u_stroke", "istroke"):
        if not run.has(ch):
            raise InputError(f"{args.run}: column {ch!r} is required for identification")
    res = identify_mpi(np.asarray(run["u_stroke"]), np.asarray(run["istroke"]),
                       time_s=np.asarray(run.time_s))
    if args.save:
        res.model.save(args.save)
    d = {"run": str(args.run), "n_samples": res.n_samples,
         "nccp": res.nccp, "nccp_definition": "max_tau R_xy(tau) / max(R_xx(0), R_yy(0)) "
         "(PHYSICS.md 2.7; penalises gain errors)",
         "rms_error": res.rms_error, "rms_error_pct_full_stroke": 100.0 * res.rms_error,
         "max_error": res.max_error, "model": res.model.to_dict(),
         "saved_to": args.save}
    if args.json:
        _dump_json(d)
        return 0
    print_kv({k: v for k, v in d.items() if k != "model"},
             f"MPI identification from {args.run}")
    print_kv({"r": res.model.r, "w_h": res.model.w_h, "d": res.model.d, "w_s": res.model.w_s},
             "identified model")
    return 0


def cmd_export_mjcf(args: argparse.Namespace) -> int:
    """Write the resolved MJCF."""
    from hmt_mj.params import load_params
    from hmt_mj.plant.model import build_spec

    spec = build_spec(load_params(args.params))
    spec.compile()
    xml = spec.to_xml()
    Path(args.out).write_text(xml, encoding="utf-8")
    print(args.out)
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    """Open a recording, a result or a measured run in the viewer."""
    from hmt_mj.io import recording as record

    target = Path(args.target)
    if target.suffix == ".rrd":
        record.open_viewer(target)
        return 0
    if target.suffix == ".npz":
        from hmt_mj.sim.result import RunResult

        record.record_run(RunResult.load(target), None, spawn=True)
        return 0
    from hmt_mj.io.measurement import load_run

    run = load_run(target)
    record.record_measured(run, None, spawn=True)
    return 0


# ---------------------------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hmt-mj``."""
    ap = argparse.ArgumentParser(prog="hmt-mj", description="HMT simulator and control "
                                 "workbench on MuJoCo")
    sub = ap.add_subparsers(dest="command", required=True)

    def add_json(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--json", action="store_true", help="print the result as JSON")

    def add_params(sp: argparse.ArgumentParser) -> None:
        sp.add_argument("--params", metavar="FILE.toml", help="parameter overrides")

    sp = sub.add_parser("params", help="print the resolved parameter set with units and sources")
    add_params(sp)
    add_json(sp)
    sp.set_defaults(func=cmd_params)

    sp = sub.add_parser("scenarios", help="list the scenarios")
    add_json(sp)
    sp.set_defaults(func=cmd_scenarios)

    sp = sub.add_parser("run", help="run a scenario, record it and print its metrics")
    sp.add_argument("name", help="scenario name (see 'hmt-mj scenarios'), or coupled-clutches")
    add_params(sp)
    add_json(sp)
    sp.add_argument("--out", default=str(DEFAULT_OUT), metavar="DIR",
                    help="where results and recordings go (default: recordings/)")
    sp.add_argument("--no-record", action="store_true", help="write nothing (batch use)")
    sp.add_argument("--rerun", action="store_true", help="stream live to a spawned viewer")
    sp.add_argument("--connect", metavar="URL", help="stream live to a running viewer")
    sp.add_argument("--reference", metavar="CSV",
                    help="coupled-clutches only: the SystemModeler reference CSV")
    sp.set_defaults(func=cmd_run)

    sp = sub.add_parser("kinematics", help="draw the speed-ratio lines (the paper's Fig 3)")
    add_params(sp)
    add_json(sp)
    sp.add_argument("--out", default=str(DEFAULT_OUT / "kinematics.png"), metavar="PNG")
    sp.add_argument("--overlay", action="store_true",
                    help="overlay the MuJoCo model's steady-state points")
    sp.set_defaults(func=cmd_kinematics)

    sp = sub.add_parser("identify-hysteresis",
                        help="identify the swash-plate MPI model from an open-loop ramp record")
    sp.add_argument("run", help="a measured run (CSV/Parquet/MF4 + JSON)")
    sp.add_argument("--save", metavar="FILE.json", help="save the identified model")
    add_json(sp)
    sp.set_defaults(func=cmd_identify)

    sp = sub.add_parser("export-mjcf", help="write the resolved MJCF of the rig")
    add_params(sp)
    sp.add_argument("--out", default="hmt-resolved.xml")
    sp.set_defaults(func=cmd_export_mjcf)

    sp = sub.add_parser("view", help="open a recording (.rrd), a result (.npz) or a measured run")
    sp.add_argument("target")
    sp.set_defaults(func=cmd_view)

    from hmt_mj.diagnosis import diagnose
    from hmt_mj.sweep import core as sweep

    sweep.add_parser(sub)
    diagnose.add_parsers(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hmt-mj``."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except HmtError as exc:
        print(f"hmt-mj: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
