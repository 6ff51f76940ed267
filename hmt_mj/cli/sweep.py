"""The ``hmt-mj sweep`` command: run a sweep spec headless, print its report and analyses.

``hmt-mj sweep SPEC.toml`` runs the spec (:mod:`hmt_mj.sweep`) in a local process pool
(``--workers N``, default) or on a Dask cluster (``--dask-scheduler ADDRESS`` or
``--dask-local N``), writes the Parquet table (``--out``, default
``recordings/sweep-<name>.parquet``) and, when the sweep is complete and its spec has
``[[analysis]]`` tables, ``FILE.analysis.json`` beside it. Rerunning the same command resumes an
interrupted sweep; Ctrl-C keeps the finished runs and exits with status 130. The exit status is
1 when a run failed.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from hmt_mj.cli.options import DEFAULT_OUT, add_json_arg
from hmt_mj.cli.output import Printer, dump_json, table_lines
from hmt_mj.sweep import (
    SweepReport,
    SweepSpec,
    analyse,
    journal_path,
    load_spec,
    read_table,
    run_sweep,
)

__all__ = ["add_parser", "cmd_sweep", "print_report"]


def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to the ``hmt-mj`` subcommands; returns its parser."""
    sp = subparsers.add_parser(
        "sweep", help="run a parameter sweep headless, write a Parquet table (a row per run)",
        description="Run the sweep SPEC.toml in a local process pool or on a Dask cluster and "
        "write one Parquet table with a row per run. Rerunning the same command resumes an "
        "interrupted sweep.")
    sp.add_argument("spec", metavar="SPEC.toml", help="the sweep spec")
    sp.add_argument("--out", metavar="FILE.parquet",
                    help=f"the table to write (default: {DEFAULT_OUT}/sweep-<name>.parquet)")
    sp.add_argument("--workers", type=int, default=os.cpu_count() or 1, metavar="N",
                    help="local worker processes (default: the CPU count)")
    g = sp.add_mutually_exclusive_group()
    g.add_argument("--dask-scheduler", metavar="ADDRESS",
                   help="run on an existing Dask cluster (needs hmt-mj[dask])")
    g.add_argument("--dask-local", type=int, metavar="N",
                   help="run on a new local Dask cluster of N worker processes")
    sp.add_argument("--fresh", action="store_true",
                    help="discard an existing table or journal instead of resuming")
    sp.add_argument("--limit", type=int, metavar="N",
                    help="run at most N of the remaining runs (resume later)")
    sp.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_json_arg(sp)
    sp.set_defaults(func=cmd_sweep)
    return sp


def cmd_sweep(args: argparse.Namespace) -> int:
    """``hmt-mj sweep``: run the sweep, print the report and the analyses."""
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else DEFAULT_OUT / f"sweep-{spec.name}.parquet"
    try:
        rep = run_sweep(spec, out, workers=args.workers, dask_scheduler=args.dask_scheduler,
                        dask_local=args.dask_local, fresh=args.fresh,
                        progress=not args.no_progress, limit=args.limit)
    except KeyboardInterrupt:
        print(f"hmt-mj: sweep interrupted; finished runs are kept in {journal_path(out)}; "
              "run the same command again to resume", file=sys.stderr)
        return 130
    analyses: list[dict[str, Any]] = []
    if rep.complete and spec.analyses:
        analyses = analyse(spec, read_table(out), out_dir=out.parent)
        apath = out.with_name(out.stem + ".analysis.json")
        apath.write_text(json.dumps(analyses, indent=2, allow_nan=True, ensure_ascii=False),
                         encoding="utf-8")
    if args.json:
        dump_json({"report": rep.to_dict(), "analysis": analyses})
    else:
        print_report(spec, rep, analyses)
    return 0 if rep.n_error == 0 else 1


def print_report(spec: SweepSpec, rep: SweepReport, analyses: list[dict[str, Any]],
                 printer: Printer = print) -> None:
    """Print a sweep's summary, every line through ``printer`` (default: stdout).

    The report, the table (or journal) written, each analysis as a text table
    (:func:`hmt_mj.cli.output.table_lines`) and its plot.
    """
    state = "complete" if rep.complete else f"partial ({rep.n_ok + rep.n_error}/{rep.n_runs})"
    printer(f"{spec.name}: {rep.n_runs} runs of {spec.target.name}, {state}: {rep.n_ok} ok, "
            f"{rep.n_error} failed; ran {rep.n_ran} ({rep.n_resumed} resumed) in "
            f"{rep.wall_s:.1f} s on {rep.executor} ({rep.workers or '?'} worker"
            f"{'' if rep.workers == 1 else 's'})")
    printer(f"table: {rep.path}" if rep.complete else
            f"journal: {journal_path(rep.path)} (run again to finish)")
    for a in analyses:
        for line in table_lines(a["rows"], f"{a['name']}: {a['definition']}"):
            printer(line)
        if a["plot"]:
            printer(f"plot: {a['plot']}")
