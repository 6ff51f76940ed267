"""Commands on measured data and recordings.

``identify-hysteresis``, ``view``, ``replay`` and ``diagnose``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from hmt_mj.analysis.bench_shifts import TOLERANCES, shift_agreement
from hmt_mj.analysis.identify import identify_mpi
from hmt_mj.cli.options import add_json_arg
from hmt_mj.cli.output import dump_json, print_kv, print_table
from hmt_mj.diagnosis.diagnose import DECLARED, diagnose
from hmt_mj.diagnosis.replay import MEASURED_STROKE_CUTOFF_HZ, compare, error_rows, replay
from hmt_mj.diagnosis.report import write_report
from hmt_mj.errors import InputError
from hmt_mj.io import recording as record
from hmt_mj.io.measurement import MeasuredRun, UnknownColumnWarning, load_run
from hmt_mj.io.viewer import open_viewer
from hmt_mj.params import Params, load_params, path_field, with_paths
from hmt_mj.sim.result import RunResult


def cmd_identify(args: argparse.Namespace) -> int:
    """Identify the MPI hysteresis model from a measured open-loop record."""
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
        dump_json(d)
        return 0
    print_kv({k: v for k, v in d.items() if k != "model"},
             f"MPI identification from {args.run}")
    print_kv({"r": res.model.r, "w_h": res.model.w_h, "d": res.model.d, "w_s": res.model.w_s},
             "identified model")
    return 0


def cmd_view(args: argparse.Namespace) -> int:
    """Open a recording, a result or a measured run in the viewer."""
    target = Path(args.target)
    if target.suffix == ".rrd":
        open_viewer(target)
        return 0
    if target.suffix == ".npz":
        record.record_run(RunResult.load(target), None, spawn=True)
        return 0
    run = load_run(target)
    record.record_measured(run, None, spawn=True)
    return 0


def _load(paths: Sequence[str]) -> list[MeasuredRun]:
    runs = []
    for p in paths:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UnknownColumnWarning)
            runs.append(load_run(p))
    return runs


def _params_arg(args: Any) -> Params:
    """``--params FILE`` (default: the defaults), then ``--measured-stroke [HZ]`` if given."""
    p = load_params(getattr(args, "params", None))
    hz = getattr(args, "measured_stroke", None)
    if hz is not None:
        p = with_paths(p, {"sim.replay_stroke_cutoff_hz": hz}, origin="--measured-stroke")
    return p


def _add_measured_stroke_arg(sp: argparse.ArgumentParser) -> None:
    sp.add_argument("--measured-stroke", type=float, metavar="HZ", nargs="?",
                    const=MEASURED_STROKE_CUTOFF_HZ,
                    help="replay on the measured stroke, low-passed at HZ (default "
                         f"{MEASURED_STROKE_CUTOFF_HZ:g}), instead of the valve command "
                         "through the plate's hysteresis (sim.replay_stroke_cutoff_hz; "
                         "docs/diagnosis.md)")


def cmd_replay(args: Any) -> int:
    """``hmt-mj replay RUN``: per-channel error of the (nominal) model on a run."""
    p = _params_arg(args)
    out: dict[str, Any] = {}
    for run in _load(args.run):
        t0 = time.perf_counter()
        res = replay(run, p)
        errs = compare(run, res)
        wall = time.perf_counter() - t0
        out[run.name] = {"channels": [e.to_dict() for e in errs], "wall_s": wall,
                         "normalisation": "nrms = rms / (0.5-99.5 % range of measured, "
                                          "floored)"}
        if not args.json:
            print_table(error_rows(errs), title=f"replay of {run.name} ({wall:.2f} s); "
                        "r = measured - model, nrms = rms / span of measured")
        if args.shift_quality:
            agree = shift_agreement(run, res, p)
            out[run.name]["shift_quality"] = [a.to_dict() for a in agree]
            if not args.json:
                tol = TOLERANCES
                print_table([a.row() for a in agree],
                            title=f"shift quality of {run.name}, measured and replayed "
                                  "(both estimated from the bench's channels; tolerances "
                                  f"{tol['min_torque_ratio']:g}, "
                                  f"{1e3 * tol['shift_duration_s']:g} ms, "
                                  f"{100 * tol['peak_to_peak_rel']:g} %)")
                for a in agree:
                    for f in a.failures:
                        print(f"finding: {a.label}: {f}")
                if not agree:
                    print(f"{run.name}: no sub-shift in the run")
    if args.json:
        dump_json(out if len(out) > 1 else next(iter(out.values())))
    return 0


def cmd_diagnose(args: Any) -> int:
    """``hmt-mj diagnose RUN [RUN ...]``: rank the library's effects, accept one or none."""
    p = _params_arg(args)
    declared = tuple(DECLARED)
    if args.declare:
        extra = [k.strip() for k in args.declare.split(",")]
        for k in extra:
            if not k:
                raise InputError("--declare: an empty parameter name in "
                                 f"{args.declare!r}; give dotted keys, A,B")
            path_field(k, p, where="--declare")  # an unknown key: an InputError naming it
        declared += tuple(k for k in extra if k not in declared)
    runs = _load(args.run)

    def progress(s: str) -> None:
        print(s, file=sys.stderr)

    d = diagnose(runs, p, declared=declared, workers=args.workers, max_nfev=args.max_nfev,
                 candidates=args.candidates.split(",") if args.candidates else None,
                 channels=args.channels.split(",") if args.channels is not None else None,
                 progress=None if args.json else progress, lockup_timing=args.lockup_timing)
    paths: dict[str, Path] = {}
    if args.out:
        paths = write_report(d, args.out, record=not args.no_record)
    if args.json:
        obj = d.to_dict()
        obj["files"] = {k: str(v) for k, v in paths.items()}
        dump_json(obj)
        return 0
    for f in d.findings:
        print(f"finding: {f}")
    print_kv({"accepted": ", ".join(d.accepted) or "none", "wall_s": d.wall_s,
              "workers": d.workers}, "diagnosis")
    for st in d.steps:
        if not st.ranking:
            continue
        print_table([{"rank": i + 1, "effect": c.name,
                      "screen": c.screen.get("gain", math.nan),
                      "fitted": c.fitted, "gain_cv": c.gain_cv,
                      "delta_bic": c.delta_bic, "own_gain": c.output_gain, "cond": c.cond,
                      "inclusion": c.inclusion, "accepted": c.accepted,
                      "params": ", ".join(f"{q['key'].split('.')[-1]}={q['value']:.4g}"
                                          for q in c.parameters
                                          if q["key"].startswith(f"effects.{c.name}."))}
                     for i, c in enumerate(st.ranking)],
                    title=f"step {st.index + 1}: candidates against {st.baseline.name}")
    for m in d.masked:
        print(f"masking: {m['name']} dropped: {'; '.join(m['reasons'])}")
    print_table(d.channel_table(), title="channels")
    print(d.summary)
    for k, v in paths.items():
        print(f"{k}: {v}")
    return 0


def add_parsers(sub: Any) -> None:
    """Add ``identify-hysteresis``, ``view``, ``replay`` and ``diagnose`` to the subparsers."""
    sp = sub.add_parser("identify-hysteresis",
                        help="identify the swash-plate MPI model from an open-loop ramp record")
    sp.add_argument("run", help="a measured run (CSV/Parquet/MF4 + JSON)")
    sp.add_argument("--save", metavar="FILE.json", help="save the identified model")
    add_json_arg(sp)
    sp.set_defaults(func=cmd_identify)
    sp = sub.add_parser("view", help="open a recording (.rrd), a result (.npz) or a measured run")
    sp.add_argument("target")
    sp.set_defaults(func=cmd_view)
    sp = sub.add_parser("replay", help="replay a measured run open-loop and print the "
                               "per-channel error")
    sp.add_argument("run", nargs="+", help="measured run(s) (CSV/Parquet/MF4 + JSON)")
    sp.add_argument("--params", metavar="FILE.toml", help="parameter overrides")
    sp.add_argument("--json", action="store_true", help="print the result as JSON")
    sp.add_argument("--shift-quality", action="store_true",
                    help="also score every sub-shift, measured against replayed (minimum "
                         "torque ratio, duration, peak-to-peak; docs/shift-quality.md)")
    _add_measured_stroke_arg(sp)
    sp.set_defaults(func=cmd_replay)
    sp = sub.add_parser("diagnose", help="find which effect of the library explains "
                               "the residual; write a report")
    sp.add_argument("run", nargs="+", help="measured run(s)")
    sp.add_argument("--params", metavar="FILE.toml", help="the nominal model's overrides")
    sp.add_argument("--out", metavar="DIR", help="write report.md, PNGs, calibrated.toml and "
                    "the Rerun recording here")
    sp.add_argument("--json", action="store_true", help="print one JSON object")
    sp.add_argument("--workers", type=int, default=2, help="processes (default 2)")
    sp.add_argument("--max-nfev", type=int, default=6, help="solver evaluations per fit")
    sp.add_argument("--candidates", metavar="A,B", help="only these effects")
    sp.add_argument("--channels", metavar="A,B",
                    help="fit and score these output channels, by file column (w_out_rpm) or "
                         "SI name, and the input speed w_in_rpm, which the replay's speed loop "
                         "makes the model's own (default: the informative or misfit outputs)")
    sp.add_argument("--no-record", action="store_true", help="no Rerun recording")
    sp.add_argument("--lockup-timing", action="store_true",
                    help="fit each clutch lock-up's timing instead of the torque samples at it "
                         "(docs/diagnosis.md)")
    _add_measured_stroke_arg(sp)
    sp.add_argument("--declare", metavar="A,B",
                    help="calibrate these parameters (dotted keys, e.g. inertia.motor_kgm2) "
                         "with the declared set")
    sp.set_defaults(func=cmd_diagnose)
