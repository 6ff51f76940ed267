"""Run a sweep: its spec's remaining runs on an executor, journalled, into its table.

:func:`run_sweep` takes a validated spec (:mod:`.spec`), skips the runs already in the table or
the journal at ``out`` (:mod:`.store`), runs the others in a local process pool or on Dask
(:mod:`.executors`, one run: :mod:`.runner`), journals each row as it arrives, shows a progress
bar on stderr, and when every run is done writes the table. The rows do not depend on how the
sweep ran: they are built from the spec alone and sorted by run id.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from tqdm import tqdm

from hmt_mj.errors import InputError
from hmt_mj.sweep.executors import iter_dask, iter_local
from hmt_mj.sweep.runner import STATUS_OK
from hmt_mj.sweep.spec import SweepSpec
from hmt_mj.sweep.store import (
    journal_path,
    load_done,
    lock,
    open_journal,
    table_schema,
    write_table,
)

__all__ = ["SweepProgress", "SweepReport", "run_sweep"]


class SweepProgress(tqdm):
    """The sweep's progress bar (:class:`tqdm.tqdm`): runs done/total, %, elapsed, ETA, failures.

    On a terminal the line is redrawn at most every 0.2 s; elsewhere (a CI log) a line is
    printed at each tenth of the work instead. Disabled when ``enabled`` is false or there is
    nothing to run.
    """

    monitor_interval = 0  # no monitor thread: the bar is updated at every finished run
    _decile = -1

    def __init__(self, total: int, *, resumed: int = 0, stream: TextIO | None = None,
                 enabled: bool = True, label: str = "sweep"):
        stream = stream if stream is not None else sys.stderr
        self.failed = 0
        self.resumed = resumed
        self.tty = bool(getattr(stream, "isatty", lambda: False)())
        super().__init__(
            total=total, desc=label, file=stream, disable=not enabled or total <= 0,
            unit="run", leave=self.tty, mininterval=0.2 if self.tty else 0.0,
            bar_format="{desc} [{bar:24}] {n_fmt}/{total_fmt} {percentage:3.0f}% "
                       "{elapsed} elapsed, ETA {remaining}{postfix}",
            postfix=self._note())

    def _note(self) -> str:
        parts = ([f"{self.failed} failed"] if self.failed else []) + (
            [f"{self.resumed} resumed"] if self.resumed else [])
        return ", ".join(parts)

    def run_done(self, *, error: bool = False) -> None:
        """Count one finished run (``error``: it failed)."""
        self.failed += int(error)
        self.set_postfix_str(self._note(), refresh=False)
        self.update()

    def display(self, msg: str | None = None, pos: int | None = None) -> bool:
        """Redraw the line on a terminal; elsewhere print a line at each tenth of the work."""
        if self.tty:
            return bool(super().display(msg, pos))
        if msg is not None:  # clearing the line (close): a log has nothing to clear
            return False
        decile = 10 * self.n // self.total if self.total else 10
        if decile != self._decile:
            self._decile = decile
            self.fp.write(str(self) + "\n")
            self.fp.flush()
        return True


@dataclass(frozen=True, kw_only=True)
class SweepReport:
    """What a sweep did."""

    path: Path
    n_runs: int
    n_ran: int
    n_resumed: int
    n_ok: int
    n_error: int
    wall_s: float
    """Wall time of this invocation (pool start to table written), s."""
    run_time_s: float
    """Sum of the runs' ``wall_time_s`` of this invocation, s."""
    executor: str
    workers: int
    complete: bool

    def to_dict(self) -> dict[str, Any]:
        """The report as plain data."""
        d = dataclasses.asdict(self)
        d["path"] = str(self.path)
        return d


def run_sweep(spec: SweepSpec, out: str | Path, *, workers: int = 1,
              dask_scheduler: str | None = None, dask_local: int | None = None,
              fresh: bool = False, progress: bool = True, stream: TextIO | None = None,
              limit: int | None = None) -> SweepReport:
    """Run a sweep and write its table; resume from an earlier table or journal.

    Parameters
    ----------
    spec
        The sweep.
    out
        The Parquet table to write (``.parquet``).
    workers
        Processes of the local pool (ignored with Dask).
    dask_scheduler, dask_local
        Run on the Dask cluster at this address, or on a new local cluster of this many worker
        processes (one thread each).
    fresh
        Discard an existing table or journal at ``out`` instead of resuming.
    progress
        Show the progress bar on ``stream`` (default stderr).
    limit
        Run at most this many of the remaining runs, then stop (the table is left partial, as
        after an interrupt, and is resumed by the next call).

    Returns
    -------
    SweepReport

    Raises
    ------
    InputError
        Bad executor arguments, or ``out`` holds a different sweep (without ``fresh``).
    """
    out = Path(out)
    if out.suffix != ".parquet":
        raise InputError(f"--out: {out}: expected a .parquet file")
    if dask_scheduler is not None and dask_local is not None:
        raise InputError("--dask-scheduler and --dask-local: give one of them")
    if dask_local is not None and dask_local < 1:
        raise InputError(f"--dask-local: expected a number of workers >= 1, got {dask_local}")
    if workers < 1:
        raise InputError(f"--workers: expected a number >= 1, got {workers}")
    schema = table_schema(spec)
    out.parent.mkdir(parents=True, exist_ok=True)
    with lock(out):
        return _run_locked(spec, out, schema, workers=workers, dask_scheduler=dask_scheduler,
                           dask_local=dask_local, fresh=fresh, progress=progress,
                           stream=stream, limit=limit)


def _run_locked(spec: SweepSpec, out: Path, schema: Any, *, workers: int,
                dask_scheduler: str | None, dask_local: int | None, fresh: bool,
                progress: bool, stream: TextIO | None, limit: int | None) -> SweepReport:
    h = spec.spec_hash
    done = load_done(out, h, fresh=fresh)
    tasks = [t for t in spec.tasks() if t.run_id not in done]
    n_resumed = len(done)
    if limit is not None:
        tasks = tasks[:max(limit, 0)]
    executor = ("dask" if dask_scheduler is not None or dask_local is not None else "local")
    n_workers = dask_local or (0 if dask_scheduler else min(workers, max(len(tasks), 1)))
    bar = SweepProgress(len(tasks), resumed=n_resumed, stream=stream, enabled=progress,
                        label=spec.name)
    t0 = time.perf_counter()
    run_time = 0.0
    n_ran = 0
    try:
        if tasks:
            with open_journal(journal_path(out), h) as journal:
                rows: Iterable[dict[str, Any]]
                if executor == "dask":
                    rows = iter_dask(tasks, scheduler=dask_scheduler, local=dask_local)
                else:
                    rows = iter_local(tasks, n_workers)
                for row in rows:
                    journal.append(row)
                    done[row["run_id"]] = row
                    run_time += row["wall_time_s"]
                    n_ran += 1
                    bar.run_done(error=row["status"] != STATUS_OK)
    finally:
        bar.close()
    complete = len(done) == spec.n_runs
    if complete:
        write_table([done[i] for i in sorted(done)], schema, out)
        journal_path(out).unlink(missing_ok=True)
    n_err = sum(1 for r in done.values() if r["status"] != STATUS_OK)
    return SweepReport(path=out, n_runs=spec.n_runs, n_ran=n_ran, n_resumed=n_resumed,
                       n_ok=len(done) - n_err, n_error=n_err, wall_s=time.perf_counter() - t0,
                       run_time_s=run_time, executor=executor, workers=n_workers,
                       complete=complete)
