"""Headless batch sweeps (layer 10): a TOML spec in, one Parquet table out, a row per run.

A sweep is a TOML spec (:mod:`.spec`: the spec language, its targets and its runs) expanded
into runs, each executed by a worker (:mod:`.runner`) in a local process pool or on Dask
(:mod:`.executors`), stored as one Parquet table with a resume journal and a lock
(:mod:`.store`) and analysed (:mod:`.stats`: shares with Wilson intervals, threshold searches,
the best of a grid of candidates, their plots). :mod:`.core` ties them together
(:func:`run_sweep`). The command line (``hmt-mj sweep``) is :mod:`hmt_mj.cli.sweep`.

The names callers use are re-exported here::

    from hmt_mj import sweep

    spec = sweep.load_spec("examples/delay-vs-load.toml")
    rep = sweep.run_sweep(spec, "recordings/dvl.parquet", workers=2)
    results = sweep.analyse(spec, sweep.read_table(rep.path))
"""

from hmt_mj.sweep.core import SweepProgress, SweepReport, run_sweep
from hmt_mj.sweep.runner import STATUS_ERROR, STATUS_OK, run_task, warm_worker
from hmt_mj.sweep.spec import (
    LAUNCH_METRICS,
    SUBSHIFT_METRICS,
    Analysis,
    Distribution,
    RunTask,
    SweepSpec,
    Target,
    load_spec,
    parse_spec,
)
from hmt_mj.sweep.stats import analyse, wilson
from hmt_mj.sweep.store import journal_path, read_table, table_meta

__all__ = [
    "LAUNCH_METRICS",
    "STATUS_ERROR",
    "STATUS_OK",
    "SUBSHIFT_METRICS",
    "Analysis",
    "Distribution",
    "RunTask",
    "SweepProgress",
    "SweepReport",
    "SweepSpec",
    "Target",
    "analyse",
    "journal_path",
    "load_spec",
    "parse_spec",
    "read_table",
    "run_sweep",
    "run_task",
    "table_meta",
    "warm_worker",
    "wilson",
]
