"""Commands that run the simulated bench: ``scenarios`` and ``run``."""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
from pathlib import Path
from typing import Any

from hmt_mj.cli.options import DEFAULT_OUT, add_json_arg, add_params_arg
from hmt_mj.cli.output import dump_json, print_kv, print_table
from hmt_mj.errors import InputError
from hmt_mj.experiments import scenarios
from hmt_mj.experiments.peer import compare_with_reference, run_coupled_clutches
from hmt_mj.io import recording as record
from hmt_mj.params import load_params
from hmt_mj.resources import shared_dir


def cmd_scenarios(args: argparse.Namespace) -> int:
    """List the scenarios."""
    rows = [{"scenario": s.name, "reference": s.reference, "description": s.description}
            for s in scenarios.SCENARIOS.values()]
    if args.json:
        dump_json(rows)
    else:
        print_table(rows)
    return 0


def _out_paths(out: Path, scenario: str, label: str | None, stamp: str) -> Path:
    stem = f"{scenario}-{stamp}" if not label or label == scenario else (
        f"{scenario}-{label}-{stamp}")
    return out / stem


def cmd_run(args: argparse.Namespace) -> int:
    """Run a scenario, save and record it, print its metrics."""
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
        dump_json(summary)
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
    return record.record_run(result, path, spawn=bool(args.rerun), connect=args.connect,
                             metrics=metrics)


def _run_coupled_clutches(args: argparse.Namespace) -> int:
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
        dump_json({"scenario": "coupled-clutches", "run": res.to_dict(), "comparison": d})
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


def add_parsers(sub: Any) -> None:
    """Add ``scenarios`` and ``run`` to ``hmt-mj``'s subparsers."""
    sp = sub.add_parser("scenarios", help="list the scenarios")
    add_json_arg(sp)
    sp.set_defaults(func=cmd_scenarios)
    sp = sub.add_parser("run", help="run a scenario, record it and print its metrics")
    sp.add_argument("name", help="scenario name (see 'hmt-mj scenarios'), or coupled-clutches")
    add_params_arg(sp)
    add_json_arg(sp)
    sp.add_argument("--out", default=str(DEFAULT_OUT), metavar="DIR",
                    help="where results and recordings go (default: recordings/)")
    sp.add_argument("--no-record", action="store_true", help="write nothing (batch use)")
    sp.add_argument("--rerun", action="store_true", help="stream live to a spawned viewer")
    sp.add_argument("--connect", metavar="URL", help="stream live to a running viewer")
    sp.add_argument("--reference", metavar="CSV",
                    help="coupled-clutches only: the SystemModeler reference CSV")
    sp.set_defaults(func=cmd_run)
