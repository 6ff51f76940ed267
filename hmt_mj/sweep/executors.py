"""Where a sweep's runs execute: a local process pool or a Dask cluster; rows as they finish.

The local pool is a :class:`concurrent.futures.ProcessPoolExecutor` (``forkserver`` start
method where available, else ``spawn``: no MuJoCo state is ever forked; each run builds its
model inside the worker). Its workers ignore Ctrl-C: on an interrupt the queued runs are
dropped, the ones in flight finish and are yielded, and the interrupt is raised again.
Dask (``pip install "hmt-mj[dask]"``) runs each run as one task (``pure=False``) on workers with
one thread each; the workers of an existing cluster need the same hmt-mj, MuJoCo and NumPy as
the client for the rows to be identical. A script that runs a sweep must guard its entry point
with ``if __name__ == "__main__":`` (the workers import the main module).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
import uuid
from collections.abc import Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from multiprocessing import forkserver
from typing import Any

from hmt_mj.errors import InputError
from hmt_mj.sweep.runner import init_local_worker, run_task, warm_worker
from hmt_mj.sweep.spec import RunTask

__all__ = ["BLAS_THREAD_VARS", "iter_dask", "iter_local"]

BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS", "NUMEXPR_NUM_THREADS")
"""One run is one core's work: a worker whose numpy starts a BLAS thread per core
oversubscribes the machine (measured: each run 38 % slower with 2 workers busy, a speed-up of
1.48 instead of 2.3). Unless the user set them, workers get one BLAS thread."""

FORKSERVER_PRELOAD = ("hmt_mj.sweep.runner", "hmt_mj.experiments.scenarios")
"""Modules the forkserver imports once, before it forks the workers."""


def _single_threaded_workers() -> None:
    """Make worker processes started from now on use one BLAS/OpenMP thread each."""
    for var in BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")


def _start_forkserver() -> None:
    """Start the forkserver with the parent's import path, not the working directory.

    Python 3.11's forkserver runs as ``python -c ...`` and ignores the parent's ``sys.path``
    (``forkserver.main`` drops its ``sys_path`` argument), so its workers would import a
    ``hmt_mj`` lying in the working directory (a source checkout, where the TCUs are the
    top-level ``controllers/`` folder and ``hmt_mj.controllers`` does not exist) instead of
    the installed one the parent runs. ``PYTHONSAFEPATH=1`` (Python >= 3.11) keeps the
    working directory off the server's path; it is set only while the server starts.
    """
    old = os.environ.get("PYTHONSAFEPATH")
    os.environ["PYTHONSAFEPATH"] = "1"
    try:
        forkserver.ensure_running()
    finally:
        if old is None:
            del os.environ["PYTHONSAFEPATH"]
        else:
            os.environ["PYTHONSAFEPATH"] = old


def _mp_context() -> Any:
    _single_threaded_workers()
    methods = mp.get_all_start_methods()
    if "forkserver" in methods:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(list(FORKSERVER_PRELOAD))
        _start_forkserver()
        return ctx
    return mp.get_context("spawn")  # spawned children take the parent's sys.path


def iter_local(tasks: Sequence[RunTask], workers: int) -> Iterator[dict[str, Any]]:
    """Rows as they finish, from a local process pool (forkserver, else spawn)."""
    ex = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(),
                             initializer=init_local_worker)
    try:
        pending = {ex.submit(run_task, t) for t in tasks}
        try:
            while pending:
                done, pending = wait(pending, return_when=FIRST_COMPLETED)
                for f in done:
                    yield f.result()
        except KeyboardInterrupt:
            # Ctrl-C: drop the queued runs, keep the ones in flight (the workers ignore SIGINT)
            for f in pending:
                f.cancel()
            for f in wait(pending).done:
                if not f.cancelled() and f.exception() is None:
                    yield f.result()
            raise
    finally:
        ex.shutdown(wait=True, cancel_futures=True)


def iter_dask(tasks: Sequence[RunTask], *, scheduler: str | None,
              local: int | None) -> Iterator[dict[str, Any]]:
    """Rows as they finish, from a Dask cluster (an existing one, or a local one)."""
    try:
        from distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise InputError("--dask-scheduler/--dask-local: Dask is not installed; "
                         "pip install \"hmt-mj[dask]\"") from None
    cluster = None
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise InputError(f"--dask-scheduler: cannot reach {scheduler!r} ({exc})") from None
    else:
        _single_threaded_workers()
        cluster = LocalCluster(n_workers=local, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
    try:
        client.run(warm_worker)
        tag = uuid.uuid4().hex[:12]
        futs = client.map(run_task, list(tasks), pure=False,
                          key=[f"hmt-sweep-{tag}-{t.run_id}" for t in tasks])
        try:
            for fut in as_completed(futs):
                yield fut.result()
        finally:
            client.cancel(futs)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
