"""Where a sweep's rows go: one Parquet table, a resume journal, a lock.

The table
---------
Columns: ``run_id`` (int64), every parameter path (float64, int64, bool or string; a column
mixing strings and numbers, such as ``scenario.delay = ["none", 0.1]``, is a string column),
every metric (float64; a missing metric fails the run), ``wall_time_s`` (the run function's
wall time in the worker, s), ``status`` (``"ok"``/``"error"``) and ``error`` (``"Type:
message"``, empty when ok). The Parquet schema metadata ``hmt_mj.sweep`` (:data:`META_KEY`) holds
the spec, its hash and the column roles. Apart from ``wall_time_s`` the table is a
function of the spec alone.

Resume
------
Each finished row is appended to ``FILE.parquet.journal.jsonl`` (one JSON line, flushed) as it
arrives; at the end the journal and any earlier table are merged, sorted and written atomically
(temporary file, then rename) and the journal is removed. Rerunning the same command resumes:
rows already in the table or the journal are not run again (an interrupt loses only the runs in
flight). A table or journal from a different spec (another hash of the runs) is refused unless
``--fresh`` is given. While a sweep writes ``FILE.parquet`` it holds ``FILE.parquet.lock``
(:func:`lock`).
"""

from __future__ import annotations

import contextlib
import json
import os
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, TextIO

from hmt_mj.errors import InputError
from hmt_mj.sweep.spec import SweepSpec

__all__ = [
    "META_KEY",
    "Journal",
    "journal_path",
    "load_done",
    "lock",
    "open_journal",
    "read_journal",
    "read_table",
    "table_meta",
    "table_schema",
    "to_table",
    "write_table",
]

META_KEY = b"hmt_mj.sweep"
"""Parquet schema-metadata key of the sweep's description (JSON). Part of the table format: the
tables written so far carry it, whatever the module layout."""


def table_schema(spec: SweepSpec) -> Any:
    """The Arrow schema of the sweep's table, with its metadata (see the module docstring)."""
    import pyarrow as pa

    cols = [pa.field("run_id", pa.int64())]
    tasks = spec.tasks()
    for p in spec.paths:
        vals = [t.values[p] for t in tasks]
        if all(isinstance(v, bool) for v in vals):
            typ = pa.bool_()
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in vals):
            typ = pa.int64()
        elif all(isinstance(v, float | int) and not isinstance(v, bool) for v in vals):
            typ = pa.float64()
        else:
            typ = pa.string()
        cols.append(pa.field(p, typ))
    cols += [pa.field(m, pa.float64()) for m in spec.metrics]
    cols += [pa.field("wall_time_s", pa.float64()), pa.field("status", pa.string()),
             pa.field("error", pa.string())]
    meta = {"spec": spec.to_dict(), "spec_hash": spec.spec_hash, "params": list(spec.paths),
            "metrics": list(spec.metrics)}
    return pa.schema(cols, metadata={META_KEY: json.dumps(meta, allow_nan=True).encode()})


def to_table(rows: Sequence[Mapping[str, Any]], schema: Any) -> Any:
    """Rows (dicts) as a :class:`pyarrow.Table` of ``schema`` (string columns stringified)."""
    import pyarrow as pa

    cols: dict[str, list[Any]] = {f.name: [] for f in schema}
    strings = {f.name for f in schema if f.type == pa.string()}
    for r in rows:
        for name in cols:
            v = r.get(name)
            cols[name].append(str(v) if name in strings and not isinstance(v, str) else v)
    return pa.table({k: pa.array(v, type=schema.field(k).type) for k, v in cols.items()},
                    schema=schema)


def write_table(rows: Sequence[Mapping[str, Any]], schema: Any, out: Path) -> None:
    """Write ``rows`` to ``out`` atomically (a temporary file beside it, then a rename)."""
    import pyarrow.parquet as pq

    tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
    pq.write_table(to_table(rows, schema), tmp)
    os.replace(tmp, out)


def read_table(path: str | Path) -> Any:
    """Read a sweep's Parquet table (a :class:`pyarrow.Table` with the sweep's metadata)."""
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such sweep table")
    try:
        return pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - any unreadable file is bad input
        raise InputError(f"{path}: not a readable Parquet table ({exc})") from None


def table_meta(table: Any) -> dict[str, Any]:
    """The sweep description stored in a table's schema metadata."""
    raw = (table.schema.metadata or {}).get(META_KEY)
    if raw is None:
        raise InputError("the table has no hmt_mj.sweep metadata: not written by hmt-mj sweep")
    return json.loads(raw)


def journal_path(out: Path) -> Path:
    """Where a sweep writing ``out`` journals its finished rows."""
    return out.with_name(out.name + ".journal.jsonl")


def read_journal(path: Path, spec_hash: str) -> list[dict[str, Any]]:
    """The rows of a journal; a torn last line (an interrupt) is dropped (that run is redone).

    Raises
    ------
    InputError
        The journal is of another sweep (``spec_hash``), or a line before the last is corrupt.
    """
    rows: list[dict[str, Any]] = []
    with path.open(encoding="utf-8") as f:
        lines = f.read().split("\n")
    if not lines or not lines[0]:
        return rows
    try:
        head = json.loads(lines[0])
    except json.JSONDecodeError:
        head = {}
    if head.get("spec_hash") != spec_hash:
        raise InputError(f"{path}: journal of a different sweep (the runs changed); remove it "
                         "or pass --fresh")
    for i, line in enumerate(lines[1:], start=2):
        if not line:
            continue
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if i < len(lines) - 1 and any(lines[i:]):
                raise InputError(f"{path}: line {i}: corrupt journal line") from None
            # a line torn by an interrupt: that run is redone
    return rows


class Journal:
    """An open journal: :meth:`append` writes one row as a JSON line and flushes it."""

    def __init__(self, f: TextIO):
        self._f = f

    def append(self, row: Mapping[str, Any]) -> None:
        """Journal one finished row."""
        self._f.write(json.dumps(row, allow_nan=True, ensure_ascii=False) + "\n")
        self._f.flush()


@contextlib.contextmanager
def open_journal(path: Path, spec_hash: str) -> Iterator[Journal]:
    """Append to the journal at ``path``, writing its header line if it is new."""
    new = not path.exists()
    with path.open("a", encoding="utf-8") as f:
        if new:
            f.write(json.dumps({"hmt_mj_sweep_journal": 1, "spec_hash": spec_hash}) + "\n")
            f.flush()
        yield Journal(f)


def load_done(out: Path, spec_hash: str, *, fresh: bool) -> dict[int, dict[str, Any]]:
    """The rows already finished for ``out``: its table's and its journal's, by run id.

    With ``fresh`` the table and the journal are removed first.

    Raises
    ------
    InputError
        The table or the journal is of another sweep.
    """
    jpath = journal_path(out)
    done: dict[int, dict[str, Any]] = {}
    if fresh:
        jpath.unlink(missing_ok=True)
        out.unlink(missing_ok=True)
    if out.exists():
        old = read_table(out)
        if table_meta(old).get("spec_hash") != spec_hash:
            raise InputError(f"{out}: holds the table of a different sweep (the runs changed); "
                             "remove it, write elsewhere (--out) or pass --fresh")
        done.update({int(r["run_id"]): r for r in old.to_pylist()})
    if jpath.exists():
        done.update({int(r["run_id"]): r for r in read_journal(jpath, spec_hash)})
    return done


@contextlib.contextmanager
def lock(out: Path) -> Iterator[None]:
    """Hold ``FILE.parquet.lock`` (our pid) while a sweep writes ``out``; a stale one is taken."""
    lockfile = out.with_name(out.name + ".lock")
    for _ in range(2):
        try:
            fd = os.open(lockfile, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(lockfile.read_text(encoding="utf-8").strip() or "0")
            except (OSError, ValueError):
                pid = 0
            alive = False
            if pid > 0:
                try:
                    os.kill(pid, 0)
                    alive = True
                except ProcessLookupError:
                    alive = False
                except PermissionError:
                    alive = True
            if alive:
                raise InputError(f"{out}: another sweep (pid {pid}) is writing it; wait for it "
                                 f"or remove {lockfile}") from None
            lockfile.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        break
    try:
        yield
    finally:
        lockfile.unlink(missing_ok=True)
