"""Options shared by the commands."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_OUT = Path("recordings")
"""Where runs and recordings go unless ``--out`` says otherwise."""


def add_json_arg(sp: argparse.ArgumentParser) -> None:
    """The ``--json`` option every printing command has."""
    sp.add_argument("--json", action="store_true", help="print the result as JSON")


def add_params_arg(sp: argparse.ArgumentParser) -> None:
    """The ``--params FILE.toml`` option (parameter overrides)."""
    sp.add_argument("--params", metavar="FILE.toml", help="parameter overrides")
