"""The ``hmt-mj`` command line: the parser and the dispatch.

Every command that prints a table accepts ``--json`` and then prints the same content as one
JSON object (:mod:`hmt_mj.cli.output`). Bad input ends the command with a one-line message
naming the file, key or argument, and exit status 2. A new command goes into the module of its
family (:mod:`.model`, :mod:`.run`, :mod:`.data`, :mod:`.sweep`) with an ``add_parsers``
entry.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from hmt_mj.cli import data, model, run
from hmt_mj.cli import sweep as sweep_cmd
from hmt_mj.errors import HmtError


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``hmt-mj``."""
    ap = argparse.ArgumentParser(prog="hmt-mj", description="HMT simulator and control "
                                 "workbench on MuJoCo")
    sub = ap.add_subparsers(dest="command", required=True)
    model.add_parsers(sub)
    run.add_parsers(sub)
    data.add_parsers(sub)
    sweep_cmd.add_parser(sub)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``hmt-mj``."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except HmtError as exc:
        print(f"hmt-mj: error: {exc}", file=sys.stderr)
        return 2
