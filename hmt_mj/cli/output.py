"""How the command line prints: aligned text tables, metric tables and JSON.

Every command prints through these functions, so that ``--json`` and the text tables carry the
same content and a caller that captures output (a sweep's printer, a test) gets all of it.
Numbers are SI unless the row says otherwise; :mod:`hmt_mj.units` converts for display before.
"""

from __future__ import annotations

import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import IO, Any

Printer = Callable[[str], None]
"""Something that takes one line of output (``print``, ``list.append``, a logger)."""


def fmt(v: Any) -> str:
    """One cell: floats to 4 significant places (``nan`` as such), sequences bracketed."""
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        a = abs(v)
        if a != 0.0 and (a < 1e-3 or a >= 1e5):
            return f"{v:.4g}"
        return f"{v:.4f}".rstrip("0").rstrip(".") if a < 100 else f"{v:.2f}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


def table_lines(rows: Sequence[dict[str, Any]], title: str | None = None) -> list[str]:
    """Rows of dicts as the lines of an aligned text table (columns = union of keys)."""
    lines = [title] if title else []
    if not rows:
        return [*lines, "  (nothing)"]
    cols: list[str] = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    cells = [[fmt(r.get(c, "")) for c in cols] for r in rows]
    widths = [max(len(c), *(len(row[i]) for row in cells)) for i, c in enumerate(cols)]
    lines.append("  ".join(c.ljust(w) for c, w in zip(cols, widths, strict=True)))
    lines.append("  ".join("-" * w for w in widths))
    lines += ["  ".join(x.ljust(w) for x, w in zip(row, widths, strict=True)) for row in cells]
    return lines



def print_table(rows: Sequence[dict[str, Any]], title: str | None = None, *,
                file: IO[str] | None = None) -> None:
    """Print rows of dicts as an aligned text table (to ``file``, default stdout)."""
    out = file if file is not None else sys.stdout
    for line in table_lines(rows, title):
        print(line, file=out)


def print_kv(d: dict[str, Any], title: str | None = None, *, file: IO[str] | None = None) -> None:
    """Print a metric → value table."""
    print_table([{"metric": k, "value": v} for k, v in d.items()], title, file=file)


def _json_default(o: Any) -> Any:
    if hasattr(o, "to_dict"):
        return o.to_dict()
    if hasattr(o, "item"):
        return o.item()
    if hasattr(o, "tolist"):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(type(o).__name__)


def json_text(obj: Any) -> str:
    """``obj`` as indented JSON (numpy values, paths and ``to_dict`` objects converted)."""
    return json.dumps(obj, indent=2, default=_json_default, allow_nan=True)


def dump_json(obj: Any, *, file: IO[str] | None = None) -> None:
    """Print ``obj`` as JSON (:func:`json_text`)."""
    print(json_text(obj), file=file if file is not None else sys.stdout)
