"""Headless batch sweeps: a TOML spec in, one Parquet table out, a row per run.

``hmt-mj sweep SPEC.toml`` runs a *target* (the 1→2 sub-shift test, or any named scenario) over
a set of parameter values, in a local process pool (``--workers N``, default) or on a Dask
cluster (``--dask-scheduler ADDRESS`` or ``--dask-local N``), and writes a table with the run's
parameters, its metrics, its wall time and its status. The rows do not depend on how the sweep
ran: they are built from the spec alone and sorted by run id.

The spec
--------
::

    [sweep]
    name = "clutch-monte-carlo"      # optional (default: the file's stem)
    description = "..."              # optional
    scenario = "subshift"            # the target: "subshift" or a name of hmt-mj scenarios
    metrics = ["1→2 min_torque_ratio", "balance_delay_s"]   # the metrics to keep
    seed = 2024                      # required with [random], refused without
    samples = 200                    # draws of [random], required with it

    [fixed]                          # the same value in every run
    scenario.load_nm = 300.0

    [grid]                           # every combination, in the order written
    scenario.delay = ["balance", "none"]
    # or: key = { start = 0.0, stop = 0.3, step = 0.01 }  (stop included)
    # or: key = { start = 50.0, stop = 500.0, num = 10 }  (like numpy.linspace)

    [random]                         # `samples` seeded draws, the same draws at every grid point
    clutch.mu = { dist = "relative", spread = 0.10 }       # nominal · U(1 − 0.1, 1 + 0.1)
    clutch.fill_time_s = { dist = "uniform", low = 0.24, high = 0.29 }
    clutch.a_dis_s = { dist = "normal", mean = 0.0728, std = 0.004 }

    [[analysis]]                     # optional post-processing, see below
    kind = "share"
    by = "scenario.delay"
    metric = "1→2 min_torque_ratio"
    below = 0.8

Parameter paths are ``section.field`` of :class:`hmt_mj.params.Params` (``clutch.mu``),
``effects.NAME.key`` of an effect table, and ``scenario.ARG`` for the target's arguments
(``subshift``: ``load_nm`` in N·m, ``delay`` = ``"balance"``/``"none"``/seconds, ``tcu`` =
``"actual"``/``"nominal"``). Values are SI, as in the parameter set. A path may appear in one of
``[fixed]``, ``[grid]``, ``[random]`` only. An unknown table, key, path, metric or distribution
is refused with an :class:`~hmt_mj.errors.InputError` naming the file and the key; ``[fixed]``
values are checked against the parameter set up front (they would fail every run), grid and
random values when each run builds its parameter set (a refused value fails that run only, with
the message in its row).

Runs and their order
--------------------
The grid points are the Cartesian product of ``[grid]`` in the order written (the last key
varies fastest). With ``[random]``, ``samples`` draws are made once and reused at every grid point
(common random numbers: the arms of a Monte Carlo see the same rigs). Run ``i`` is grid point
``i // samples``, draw ``i % samples``.

Draws are ``numpy.random.default_rng(SeedSequence([seed, crc32(path)]))``, one generator per
path, drawing ``samples`` values at once: a path's draws depend only on the seed and the path, so
adding a parameter leaves the others' draws alone. Distributions:

* ``uniform``: ``low``, ``high`` (``low < high``);
* ``normal``: ``mean``, ``std`` (``std > 0``), untruncated (a draw the parameter set refuses
  fails its run);
* ``relative``: ``nominal · (1 + U(−spread, spread))``, ``0 < spread < 1``; ``nominal`` is
  optional and defaults to the ``[fixed]`` value or the parameter set's default.

The ``subshift`` target
-----------------------
:func:`hmt_mj.experiments.scenarios.run_subshift` (1→2 at the synchronous stroke, command at 0.5 s, 2.5 s
simulated) and its :func:`~hmt_mj.experiments.scenarios.shift_summary`. With ``scenario.tcu = "nominal"``
the TCU is calibrated on the parameter set *without* the ``[random]`` draws (the rig varies, the
TCU's clutch-timing model does not); ``"actual"`` (default) gives it the rig's own parameters.
Its metrics are the keys of ``shift_summary`` (``"1→2 min_torque_ratio"``, ``"shift
t_delay_computed_s"``, …; ``->`` is accepted for ``→``) and ``balance_delay_s``, the
torque-balance delay (PHYSICS.md §1.6, :meth:`hmt_mj.controllers.shift.ShiftTiming.t_delay_s`) of the
TCU's parameter set at ``scenario.load_nm``. A named scenario's metrics are the keys of its
``Outcome.metrics`` (``label/key``, or ``key`` alone when the scenario has one run). Wall-clock
metrics are refused: they would make rows differ between identical runs.

The table
---------
Columns: ``run_id`` (int64), every parameter path (float64, int64, bool or string; a column
mixing strings and numbers, such as ``scenario.delay = ["none", 0.1]``, is a string column),
every metric (float64; a missing metric fails the run), ``wall_time_s`` (the run function's
wall time in the worker, s), ``status`` (``"ok"``/``"error"``) and ``error`` (``"Type:
message"``, empty when ok). The Parquet schema metadata ``hmt_mj.sweep.core`` holds the spec, its
hash and the column roles. Apart from ``wall_time_s`` the table is a function of the spec alone.

Resume
------
Each finished row is appended to ``FILE.parquet.journal.jsonl`` (one JSON line, flushed) as it
arrives; at the end the journal and any earlier table are merged, sorted and written atomically
(temporary file, then rename) and the journal is removed. Rerunning the same command resumes:
rows already in the table or the journal are not run again (an interrupt loses only the runs in
flight). A table or journal from a different spec (another hash of the runs) is refused unless
``--fresh`` is given.

Executors
---------
The local pool is a :class:`concurrent.futures.ProcessPoolExecutor` (``forkserver`` start
method where available, else ``spawn``: no MuJoCo state is ever forked; each run builds its
model inside the worker). Its workers ignore Ctrl-C: on an interrupt the queued runs are
dropped, the ones in flight finish and are journalled, and the command exits with status 130.
Dask (``pip install "hmt-mj[dask]"``) runs each run as one task (``pure=False``) on workers with
one thread each; the workers of an existing cluster need the same hmt-mj, MuJoCo and NumPy as
the client for the rows to be identical. A script that calls :func:`run_sweep` must guard its
entry point with ``if __name__ == "__main__":`` (the workers import the main module).

Analyses
--------
``[[analysis]]`` tables post-process the table (:func:`analyse`); ``hmt-mj sweep`` prints them
and writes ``FILE.analysis.json``:

* ``kind = "threshold-search"``: per value of ``by``, the smallest grid value of ``search``
  whose ``metric`` is ``>= at_least`` (or ``<= at_most``); optional ``compare`` (a metric, its
  mean over the group) and ``tolerance`` (``|found − compare| <= tolerance``), ``plot`` (a PNG
  path, relative to the table's folder).
* ``kind = "share"``: per value of ``by`` (a path or a list of paths, optional), the share of
  ok runs whose ``metric`` is ``< below`` (or ``> above``), with its 95 % Wilson interval.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import hashlib
import itertools
import json
import math
import os
import sys
import time
import tomllib
import uuid
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hmt_mj.errors import InputError

__all__ = [
    "Analysis",
    "Distribution",
    "RunTask",
    "SweepReport",
    "SweepSpec",
    "add_parser",
    "analyse",
    "cmd_sweep",
    "load_spec",
    "parse_spec",
    "read_table",
    "run_sweep",
    "run_task",
]

META_KEY = b"hmt_mj.sweep.core"
"""Parquet schema-metadata key of the sweep's description (JSON)."""

STATUS_OK, STATUS_ERROR = "ok", "error"

_SUBSHIFT_SUMMARY_KEYS = (
    "t_cmd_s", "load_nm", "torque_before_nm", "torque_min_nm", "min_torque_ratio", "dip_depth",
    "interruption_time_s", "torque_peak_nm", "shock", "peak_to_peak_nm", "peak_jerk_m_s3",
    "slip_energy_on_j", "slip_energy_off_j", "shift_duration_s", "t_kiss_s",
    "oncoming_slip_at_engagement_rad_s", "stroke_error_at_command", "off_delay_s",
)
SUBSHIFT_METRICS: tuple[str, ...] = (
    "n_shifts", *(f"1→2 {k}" for k in _SUBSHIFT_SUMMARY_KEYS), "shift t_stroke_hold_s",
    "shift t_delay_computed_s", "balance_delay_s",
)
"""The metrics the ``subshift`` target produces (``shift_summary`` keys + ``balance_delay_s``)."""

_WALL_CLOCK = ("wall_time_s", "real_time_factor")


# ---------------------------------------------------------------------------------------------
# targets
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class Target:
    """A sweepable target: what a run executes.

    ``kwargs`` maps each ``scenario.ARG`` to its default; ``metrics`` lists the metric names the
    target produces (``None``: known only after a run).
    """

    name: str
    kwargs: Mapping[str, Any]
    metrics: tuple[str, ...] | None


SUBSHIFT = Target(name="subshift",
                  kwargs={"load_nm": 100.0, "delay": "balance", "tcu": "actual"},
                  metrics=SUBSHIFT_METRICS)


def get_target(name: str, origin: str = "sweep") -> Target:
    """The target called ``name``: ``subshift`` or a scenario of :mod:`hmt_mj.experiments.scenarios`."""
    if name == SUBSHIFT.name:
        return SUBSHIFT
    from hmt_mj.experiments.scenarios import SCENARIOS

    if name in SCENARIOS:
        return Target(name=name, kwargs={}, metrics=None)
    raise InputError(f"{origin}: sweep.scenario: unknown target {name!r}; known: subshift, "
                     f"{', '.join(SCENARIOS)}")


def _check_scenario_arg(origin: str, key: str, arg: str, value: Any) -> Any:
    """Check a ``scenario.ARG`` value of the subshift target; returns it normalised."""
    where = f"{origin}: {key}"
    if arg == "load_nm":
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{where}: expected a number (N·m), got {value!r}")
        if not (math.isfinite(value) and value > 0):
            raise InputError(f"{where}: must be a finite load > 0 N·m, got {value!r}")
        return float(value)
    if arg == "delay":
        if isinstance(value, str):
            if value not in ("balance", "none"):
                raise InputError(f"{where}: expected 'balance', 'none' or seconds, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(f"{where}: expected 'balance', 'none' or seconds, got {value!r}")
        if not (math.isfinite(value) and value >= 0):
            raise InputError(f"{where}: a delay must be finite and >= 0 s, got {value!r}")
        return float(value)
    if arg == "tcu":
        if value not in ("actual", "nominal"):
            raise InputError(f"{where}: expected 'actual' or 'nominal', got {value!r}")
        return value
    raise AssertionError(arg)  # pragma: no cover


# ---------------------------------------------------------------------------------------------
# the spec
# ---------------------------------------------------------------------------------------------

@dataclass(frozen=True, kw_only=True)
class Distribution:
    """A sampling distribution of a ``[random]`` parameter (see the module docstring)."""

    dist: str
    a: float
    """``low`` (uniform), ``mean`` (normal), ``nominal`` (relative)."""
    b: float
    """``high`` (uniform), ``std`` (normal), ``spread`` (relative)."""

    def draw(self, seed: int, path: str, n: int) -> list[float]:
        """``n`` draws for ``path`` from ``default_rng(SeedSequence([seed, crc32(path)]))``."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, zlib.crc32(path.encode())]))
        if self.dist == "uniform":
            x = rng.uniform(self.a, self.b, size=n)
        elif self.dist == "normal":
            x = rng.normal(self.a, self.b, size=n)
        else:
            x = self.a * (1.0 + rng.uniform(-self.b, self.b, size=n))
        return [float(v) for v in x]

    def to_dict(self) -> dict[str, Any]:
        """The distribution as its spec table."""
        names = {"uniform": ("low", "high"), "normal": ("mean", "std"),
                 "relative": ("nominal", "spread")}[self.dist]
        return {"dist": self.dist, names[0]: self.a, names[1]: self.b}


@dataclass(frozen=True, kw_only=True)
class Analysis:
    """One ``[[analysis]]`` table, validated (see the module docstring)."""

    kind: str
    name: str
    by: tuple[str, ...]
    metric: str
    search: str | None = None
    threshold: float = math.nan
    sense: str = "at_least"
    """``at_least``/``at_most`` (threshold-search), ``below``/``above`` (share)."""
    compare: str | None = None
    tolerance: float | None = None
    plot: str | None = None


@dataclass(frozen=True, kw_only=True)
class RunTask:
    """What a worker needs for one run: its id, target, parameter values and metrics.

    ``values`` maps every parameter path to its value for this run (SI); ``random_paths`` names
    those drawn from ``[random]`` (a ``"nominal"`` TCU does not see them).
    """

    run_id: int
    target: str
    values: Mapping[str, Any]
    random_paths: tuple[str, ...]
    metrics: tuple[str, ...]
    origin: str = "sweep"


@dataclass(frozen=True, kw_only=True)
class SweepSpec:
    """A validated sweep spec (:func:`load_spec`, :func:`parse_spec`)."""

    name: str
    description: str
    target: Target
    metrics: tuple[str, ...]
    fixed: Mapping[str, Any]
    grid: tuple[tuple[str, tuple[Any, ...]], ...]
    random: tuple[tuple[str, Distribution], ...]
    samples: int
    seed: int | None
    analyses: tuple[Analysis, ...] = ()
    origin: str = "sweep"
    _tasks: list[RunTask] = field(default_factory=list, repr=False, compare=False)

    @property
    def paths(self) -> tuple[str, ...]:
        """Every parameter column, in table order: grid, random, fixed, target defaults."""
        out = [p for p, _ in self.grid] + [p for p, _ in self.random] + list(self.fixed)
        out += [f"scenario.{k}" for k in self.target.kwargs if f"scenario.{k}" not in out]
        return tuple(out)

    @property
    def n_runs(self) -> int:
        """Number of runs: grid points × samples."""
        return math.prod(len(v) for _, v in self.grid) * self.samples

    def tasks(self) -> list[RunTask]:
        """Every run of the sweep, by run id."""
        if self._tasks:
            return list(self._tasks)
        draws = {p: d.draw(self.seed or 0, p, self.samples) for p, d in self.random}
        defaults = {f"scenario.{k}": v for k, v in self.target.kwargs.items()}
        grid_paths = [p for p, _ in self.grid]
        rand_paths = tuple(p for p, _ in self.random)
        out: list[RunTask] = []
        for point in itertools.product(*(v for _, v in self.grid)):
            for i in range(self.samples):
                vals: dict[str, Any] = {}
                for p in self.paths:
                    if p in grid_paths:
                        vals[p] = point[grid_paths.index(p)]
                    elif p in draws:
                        vals[p] = draws[p][i]
                    elif p in self.fixed:
                        vals[p] = self.fixed[p]
                    else:
                        vals[p] = defaults[p]
                out.append(RunTask(run_id=len(out), target=self.target.name, values=vals,
                                   random_paths=rand_paths, metrics=self.metrics,
                                   origin=self.origin))
        self._tasks.extend(out)
        return out

    @property
    def spec_hash(self) -> str:
        """SHA-256 of the runs (target, metrics, every run's values): what defines the rows."""
        runs = [[t.values[p] for p in self.paths] for t in self.tasks()]
        blob = json.dumps({"target": self.target.name, "metrics": self.metrics,
                           "paths": self.paths, "random": sorted(self.random_paths),
                           "runs": runs}, sort_keys=True, allow_nan=True)
        return hashlib.sha256(blob.encode()).hexdigest()

    @property
    def random_paths(self) -> tuple[str, ...]:
        """The ``[random]`` paths."""
        return tuple(p for p, _ in self.random)

    def to_dict(self) -> dict[str, Any]:
        """The spec as plain data (for the table's metadata and ``--json``)."""
        return {"name": self.name, "description": self.description,
                "scenario": self.target.name, "metrics": list(self.metrics),
                "fixed": dict(self.fixed), "grid": {p: list(v) for p, v in self.grid},
                "random": {p: d.to_dict() for p, d in self.random},
                "samples": self.samples, "seed": self.seed, "n_runs": self.n_runs,
                "analysis": [{k: v for k, v in dataclasses.asdict(a).items() if v is not None}
                             for a in self.analyses]}


_TOP_KEYS = ("sweep", "fixed", "grid", "random", "analysis")
_SWEEP_KEYS = ("name", "description", "scenario", "metrics", "seed", "samples")


def load_spec(path: str | Path) -> SweepSpec:
    """Read and validate a sweep spec file.

    Raises
    ------
    InputError
        The file is missing or not TOML, or holds an unknown table, key, parameter path, metric
        or distribution, or a value of the wrong type; the message names the file and the key.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot read sweep spec ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    return parse_spec(data, origin=str(path), default_name=path.stem)


def _flatten(origin: str, table: str, d: Any, prefix: str = "") -> dict[str, Any]:
    """``{"clutch": {"mu": v}}`` (dotted TOML keys) or ``{"clutch.mu": v}`` → ``{"clutch.mu": v}``.

    Leaves are non-tables, or (in ``[grid]``/``[random]``) the inline tables that describe a
    range or a distribution.
    """
    if not isinstance(d, dict):
        raise InputError(f"{origin}: [{table}] must be a table of path = value")
    out: dict[str, Any] = {}
    for k, v in d.items():
        p = f"{prefix}{k}"
        leaf = not isinstance(v, dict) or (
            table == "grid" and ("start" in v or "stop" in v)) or (
            table == "random" and "dist" in v)
        if leaf:
            if p.count(".") == 0:
                raise InputError(f"{origin}: {table}.{p}: a parameter path is section.field or "
                                 "scenario.ARG")
            if p in out:
                raise InputError(f"{origin}: {table}.{p}: given twice")
            out[p] = v
        else:
            for k2, v2 in _flatten(origin, table, v, p + ".").items():
                if k2 in out:
                    raise InputError(f"{origin}: {table}.{k2}: given twice")
                out[k2] = v2
    return out


def _param_default(origin: str, key: str, path: str, target: Target) -> tuple[str, Any]:
    """Resolve a path: its kind (``param``/``effect``/``scenario``) and its default value."""
    parts = path.split(".")
    where = f"{origin}: {key}"
    if parts[0] == "scenario":
        if len(parts) != 2 or parts[1] not in target.kwargs:
            known = ", ".join(f"scenario.{k}" for k in target.kwargs) or "none"
            raise InputError(f"{where}: unknown argument of target {target.name!r}; known: "
                             f"{known}")
        return "scenario", target.kwargs[parts[1]]
    from hmt_mj.params import Params

    p = Params()
    if parts[0] == "effects":
        from hmt_mj.plant.effects import effect_class

        if len(parts) != 3:
            raise InputError(f"{where}: an effect path is effects.NAME.key")
        cls = effect_class(parts[1], origin)
        if parts[2] == "enabled":
            return "effect", True
        fields = {f.name: f for f in dataclasses.fields(cls.Params)}
        if parts[2] not in fields:
            raise InputError(f"{where}: unknown key of effect {parts[1]!r}; known: enabled, "
                             f"{', '.join(fields)}")
        f = fields[parts[2]]
        default = f.default if f.default is not dataclasses.MISSING else None
        return "effect", default
    sections = [f.name for f in dataclasses.fields(p) if f.name != "effects"]
    if len(parts) != 2 or parts[0] not in sections:
        raise InputError(f"{where}: unknown parameter path {path!r}; a path is section.field "
                         f"with a section among {', '.join(sections)}, effects.NAME.key or "
                         f"scenario.ARG")
    sec = getattr(p, parts[0])
    fields = [f.name for f in dataclasses.fields(sec)]
    if parts[1] not in fields:
        raise InputError(f"{where}: unknown key of [{parts[0]}]; known: {', '.join(fields)}")
    default = getattr(sec, parts[1])
    if isinstance(default, tuple):
        raise InputError(f"{where}: {path} is an array parameter; sweeps vary scalars only")
    return "param", default


def _check_value(origin: str, key: str, path: str, kind: str, default: Any, value: Any) -> Any:
    """Type-check one value for ``path``; ranges are checked by the parameter set."""
    if kind == "scenario":
        return _check_scenario_arg(origin, key, path.split(".", 1)[1], value)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(f"{origin}: {key}: expected true or false, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{origin}: {key}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"{origin}: {key}: must be finite, got {value!r}")
    if isinstance(default, int):
        if float(value) != int(value):
            raise InputError(f"{origin}: {key}: must be a whole number, got {value!r}")
        return int(value)
    return float(value)


def _num(origin: str, key: str, v: Any) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise InputError(f"{origin}: {key}: expected a finite number, got {v!r}")
    return float(v)


def _grid_values(origin: str, key: str, v: Any) -> list[Any]:
    """A ``[grid]`` entry: a non-empty array, or ``{start, stop, step}``/``{start, stop, num}``."""
    if isinstance(v, list):
        if not v:
            raise InputError(f"{origin}: {key}: an empty grid")
        return v
    if not isinstance(v, dict):
        raise InputError(f"{origin}: {key}: expected an array of values or a table "
                         "{start, stop, step} / {start, stop, num}, got {v!r}")
    unknown = set(v) - {"start", "stop", "step", "num"}
    if unknown:
        raise InputError(f"{origin}: {key}.{sorted(unknown)[0]}: unknown key; a range is "
                         "{start, stop, step} or {start, stop, num}")
    if "start" not in v or "stop" not in v or ("step" in v) == ("num" in v):
        raise InputError(f"{origin}: {key}: a range needs start, stop and one of step, num")
    a, b = _num(origin, f"{key}.start", v["start"]), _num(origin, f"{key}.stop", v["stop"])
    if "num" in v:
        n = v["num"]
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InputError(f"{origin}: {key}.num: expected a whole number >= 1, got {n!r}")
        return [float(x) for x in np.linspace(a, b, n)]
    step = _num(origin, f"{key}.step", v["step"])
    if step <= 0 or b < a:
        raise InputError(f"{origin}: {key}: needs step > 0 and stop >= start")
    k = (b - a) / step
    if abs(k - round(k)) > 1e-9 * max(1.0, k):
        raise InputError(f"{origin}: {key}: (stop - start)/step = {k:g} is not a whole number")
    return [round(a + i * step, 12) for i in range(int(round(k)) + 1)]


def _distribution(origin: str, key: str, v: Any, nominal: Any) -> Distribution:
    if not isinstance(v, dict) or "dist" not in v:
        raise InputError(f"{origin}: {key}: expected a table {{dist = ..., ...}}")
    dist = v["dist"]
    allowed = {"uniform": ("low", "high"), "normal": ("mean", "std"),
               "relative": ("spread", "nominal")}
    if dist not in allowed:
        raise InputError(f"{origin}: {key}.dist: unknown distribution {dist!r}; known: "
                         f"{', '.join(allowed)}")
    for k in v:
        if k != "dist" and k not in allowed[dist]:
            raise InputError(f"{origin}: {key}.{k}: unknown key of a {dist} distribution; "
                             f"known: {', '.join(allowed[dist])}")
    if dist == "relative":
        if "spread" not in v:
            raise InputError(f"{origin}: {key}: a relative distribution needs spread")
        spread = _num(origin, f"{key}.spread", v["spread"])
        if not 0.0 < spread < 1.0:
            raise InputError(f"{origin}: {key}.spread: must be in (0, 1) (a fraction: 0.1 is "
                             f"±10 %), got {spread!r}")
        nom = v.get("nominal", nominal)
        if isinstance(nom, str) or nom is None:
            raise InputError(f"{origin}: {key}: a relative distribution needs a numeric "
                             f"nominal value, got {nom!r}")
        return Distribution(dist=dist, a=_num(origin, f"{key}.nominal", nom), b=spread)
    for k in allowed[dist]:
        if k not in v:
            raise InputError(f"{origin}: {key}: a {dist} distribution needs "
                             f"{' and '.join(allowed[dist])}")
    a = _num(origin, f"{key}.{allowed[dist][0]}", v[allowed[dist][0]])
    b = _num(origin, f"{key}.{allowed[dist][1]}", v[allowed[dist][1]])
    if dist == "uniform" and not a < b:
        raise InputError(f"{origin}: {key}: a uniform distribution needs low < high")
    if dist == "normal" and not b > 0:
        raise InputError(f"{origin}: {key}.std: must be > 0, got {b!r}")
    return Distribution(dist=dist, a=a, b=b)


def _canonical_metric(origin: str, m: Any, target: Target) -> str:
    if not isinstance(m, str) or not m:
        raise InputError(f"{origin}: sweep.metrics: expected metric names, got {m!r}")
    if m.split("/")[-1] in _WALL_CLOCK or m in _WALL_CLOCK:
        raise InputError(f"{origin}: sweep.metrics: {m!r} is a wall-clock measurement and would "
                         "make rows differ between identical runs; every row has wall_time_s")
    if target.metrics is None:
        return m
    if m in target.metrics:
        return m
    alt = m.replace("->", "→")
    if alt in target.metrics:
        return alt
    raise InputError(f"{origin}: sweep.metrics: unknown metric {m!r} of target "
                     f"{target.name!r}; known: {', '.join(target.metrics)}")


def parse_spec(data: Mapping[str, Any], *, origin: str = "sweep",
               default_name: str = "sweep") -> SweepSpec:
    """Validate a parsed sweep spec (the TOML's tables); see the module docstring.

    Parameters
    ----------
    data
        The spec's tables.
    origin
        Where the spec came from, used in error messages (the file name).
    default_name
        The sweep's name when ``sweep.name`` is absent.

    Raises
    ------
    InputError
        Naming ``origin`` and the key.
    """
    if not isinstance(data, Mapping):
        raise InputError(f"{origin}: expected a table")
    for k in data:
        if k not in _TOP_KEYS:
            raise InputError(f"{origin}: unknown table [{k}]; known: {', '.join(_TOP_KEYS)}")
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise InputError(f"{origin}: a [sweep] table with scenario and metrics is required")
    for k in sw:
        if k not in _SWEEP_KEYS:
            raise InputError(f"{origin}: sweep.{k}: unknown key; known: {', '.join(_SWEEP_KEYS)}")
    if "scenario" not in sw:
        raise InputError(f"{origin}: sweep.scenario: required (subshift or a scenario name)")
    if not isinstance(sw["scenario"], str):
        raise InputError(f"{origin}: sweep.scenario: expected a name, got {sw['scenario']!r}")
    target = get_target(sw["scenario"], origin)
    name = sw.get("name", default_name)
    desc = sw.get("description", "")
    for k, v in (("name", name), ("description", desc)):
        if not isinstance(v, str):
            raise InputError(f"{origin}: sweep.{k}: expected a string, got {v!r}")
    mets = sw.get("metrics")
    if not isinstance(mets, list) or not mets:
        raise InputError(f"{origin}: sweep.metrics: required, a non-empty array of metric names")
    metrics = tuple(_canonical_metric(origin, m, target) for m in mets)
    if len(set(metrics)) != len(metrics):
        raise InputError(f"{origin}: sweep.metrics: a metric is listed twice")

    seen: dict[str, str] = {}

    def resolve(table: str, flat: dict[str, Any]) -> dict[str, tuple[str, Any]]:
        out = {}
        for path, v in flat.items():
            key = f"{table}.{path}"
            if path in seen:
                raise InputError(f"{origin}: {key}: already given in [{seen[path]}]; a path "
                                 "goes in one of [fixed], [grid], [random]")
            seen[path] = table
            out[path] = (_param_default(origin, key, path, target), v)
        return out

    fixed_raw = resolve("fixed", _flatten(origin, "fixed", data.get("fixed", {})))
    grid_raw = resolve("grid", _flatten(origin, "grid", data.get("grid", {})))
    rand_raw = resolve("random", _flatten(origin, "random", data.get("random", {})))
    fixed: dict[str, Any] = {}
    for path, ((kind, default), v) in fixed_raw.items():
        fixed[path] = _check_value(origin, f"fixed.{path}", path, kind, default, v)
    grid: list[tuple[str, tuple[Any, ...]]] = []
    for path, ((kind, default), v) in grid_raw.items():
        key = f"grid.{path}"
        vals = [_check_value(origin, key, path, kind, default, x)
                for x in _grid_values(origin, key, v)]
        if len(set(map(repr, vals))) != len(vals):
            raise InputError(f"{origin}: {key}: a value is listed twice")
        grid.append((path, tuple(vals)))
    random: list[tuple[str, Distribution]] = []
    for path, ((kind, default), v) in rand_raw.items():
        key = f"random.{path}"
        if isinstance(default, bool) or (kind == "scenario" and path != "scenario.load_nm"
                                          and path != "scenario.delay"):
            raise InputError(f"{origin}: {key}: only numeric parameters can be sampled")
        if isinstance(default, int) and not isinstance(default, bool):
            raise InputError(f"{origin}: {key}: a whole-number parameter cannot be sampled "
                             "from a continuous distribution; use [grid]")
        nominal = fixed.get(path, default)
        random.append((path, _distribution(origin, key, v, nominal)))

    if random:
        for k in ("seed", "samples"):
            if k not in sw:
                raise InputError(f"{origin}: sweep.{k}: required with [random]")
        seed, samples = sw["seed"], sw["samples"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise InputError(f"{origin}: sweep.seed: expected a whole number >= 0, got {seed!r}")
        if isinstance(samples, bool) or not isinstance(samples, int) or samples < 1:
            raise InputError(f"{origin}: sweep.samples: expected a whole number >= 1, got "
                             f"{samples!r}")
    else:
        for k in ("seed", "samples"):
            if k in sw:
                raise InputError(f"{origin}: sweep.{k}: only meaningful with [random]")
        seed, samples = None, 1

    # [fixed] values go into every run: check them against the parameter set now.
    _build_params({p: v for p, v in fixed.items() if not p.startswith("scenario.")},
                  f"{origin}: [fixed]")

    spec = SweepSpec(name=name, description=desc, target=target, metrics=metrics,
                     fixed=fixed, grid=tuple(grid), random=tuple(random), samples=samples,
                     seed=seed, origin=origin)
    analyses = data.get("analysis", [])
    if not isinstance(analyses, list) or not all(isinstance(a, dict) for a in analyses):
        raise InputError(f"{origin}: analysis: expected [[analysis]] tables")
    parsed = tuple(_parse_analysis(origin, i, a, spec) for i, a in enumerate(analyses))
    return dataclasses.replace(spec, analyses=parsed, _tasks=[])


_ANALYSIS_KEYS = {
    "threshold-search": ("kind", "name", "by", "search", "metric", "at_least", "at_most",
                         "compare", "tolerance", "plot"),
    "share": ("kind", "name", "by", "metric", "below", "above"),
}


def _parse_analysis(origin: str, i: int, a: dict[str, Any], spec: SweepSpec) -> Analysis:
    w = f"{origin}: analysis[{i}]"
    kind = a.get("kind")
    if kind not in _ANALYSIS_KEYS:
        raise InputError(f"{w}.kind: expected one of {', '.join(_ANALYSIS_KEYS)}, got {kind!r}")
    for k in a:
        if k not in _ANALYSIS_KEYS[kind]:
            raise InputError(f"{w}.{k}: unknown key of a {kind} analysis; known: "
                             f"{', '.join(_ANALYSIS_KEYS[kind])}")
    by_raw = a.get("by", [])
    by = (by_raw,) if isinstance(by_raw, str) else by_raw
    if not isinstance(by, list | tuple) or not all(isinstance(b, str) for b in by):
        raise InputError(f"{w}.by: expected a parameter path or a list of them")
    for b in by:
        if b not in spec.paths:
            raise InputError(f"{w}.by: {b!r} is not a parameter of the sweep; known: "
                             f"{', '.join(spec.paths)}")
    metric = a.get("metric")
    if not isinstance(metric, str):
        raise InputError(f"{w}.metric: required, one of sweep.metrics")
    metric = _canonical_metric(origin, metric, spec.target)
    if metric not in spec.metrics:
        raise InputError(f"{w}.metric: {metric!r} is not in sweep.metrics")
    senses = ("at_least", "at_most") if kind == "threshold-search" else ("below", "above")
    given = [s for s in senses if s in a]
    if len(given) != 1:
        raise InputError(f"{w}: needs exactly one of {', '.join(senses)}")
    thr = _num(origin, f"analysis[{i}].{given[0]}", a[given[0]])
    name = a.get("name", kind)
    if not isinstance(name, str):
        raise InputError(f"{w}.name: expected a string")
    if kind == "share":
        return Analysis(kind=kind, name=name, by=tuple(by), metric=metric, threshold=thr,
                        sense=given[0])
    search = a.get("search")
    grid_paths = [p for p, _ in spec.grid]
    if search not in grid_paths:
        raise InputError(f"{w}.search: required, a [grid] path; known: {', '.join(grid_paths)}")
    vals = dict(spec.grid)[search]
    if not all(isinstance(v, float | int) for v in vals):
        raise InputError(f"{w}.search: {search} must have numeric grid values")
    if search in by:
        raise InputError(f"{w}.search: {search} is also in by")
    compare = a.get("compare")
    if compare is not None:
        compare = _canonical_metric(origin, compare, spec.target)
        if compare not in spec.metrics:
            raise InputError(f"{w}.compare: {compare!r} is not in sweep.metrics")
    tol = a.get("tolerance")
    if tol is not None:
        tol = _num(origin, f"analysis[{i}].tolerance", tol)
        if compare is None:
            raise InputError(f"{w}.tolerance: needs compare")
    plot = a.get("plot")
    if plot is not None and (not isinstance(plot, str) or not plot.endswith(".png")):
        raise InputError(f"{w}.plot: expected a .png file name, got {plot!r}")
    return Analysis(kind=kind, name=name, by=tuple(by), metric=metric, search=search,
                    threshold=thr, sense=given[0], compare=compare, tolerance=tol, plot=plot)


# ---------------------------------------------------------------------------------------------
# one run (executed by a worker)
# ---------------------------------------------------------------------------------------------

def _build_params(values: Mapping[str, Any], origin: str) -> Any:
    """``Params()`` with the ``section.field``/``effects.NAME.key`` values applied."""
    from hmt_mj.params import Params

    over: dict[str, dict[str, Any]] = {}
    for path, v in values.items():
        parts = path.split(".")
        if parts[0] == "effects":
            over.setdefault("effects", {}).setdefault(parts[1], {})[parts[2]] = v  # type: ignore[index]
        else:
            over.setdefault(parts[0], {})[parts[1]] = v
    return Params().replace(over, origin=origin) if over else Params()


def _subshift(p: Any, p_tcu: Any, load_nm: float, delay: str | float) -> Any:
    """The 1→2 sub-shift test with the TCU calibrated on ``p_tcu`` (``run_subshift`` if same)."""
    from hmt_mj.experiments import scenarios

    return scenarios.run_subshift(p, "subshift", load_nm=load_nm, delay=delay,
                                  tcu_params=None if p_tcu is p else p_tcu)


def _target_metrics(task: RunTask) -> dict[str, Any]:
    params = {p: v for p, v in task.values.items() if not p.startswith("scenario.")}
    p = _build_params(params, f"run {task.run_id}")
    if task.target == SUBSHIFT.name:
        from hmt_mj.controllers.shift import ShiftTiming
        from hmt_mj.experiments.scenarios import shift_summary

        kw = {k: task.values.get(f"scenario.{k}", d) for k, d in SUBSHIFT.kwargs.items()}
        if kw["tcu"] == "nominal" and task.random_paths:
            p_tcu = _build_params({k: v for k, v in params.items()
                                   if k not in task.random_paths}, f"run {task.run_id}")
        else:
            p_tcu = p
        r = _subshift(p, p_tcu, kw["load_nm"], kw["delay"])
        out = shift_summary(r)
        out["balance_delay_s"] = ShiftTiming.from_params(p_tcu).t_delay_s(kw["load_nm"])
        return out
    from hmt_mj.experiments.scenarios import SCENARIOS

    outcome = SCENARIOS[task.target].run(p)
    out = {}
    for label, m in outcome.metrics.items():
        for k, v in m.items():
            out[f"{label}/{k}"] = v
            if len(outcome.metrics) == 1:
                out[k] = v
    return out


def _as_float(name: str, v: Any) -> float:
    if v is None:
        return math.nan
    if isinstance(v, bool | int | float | np.integer | np.floating | np.bool_):
        return float(v)
    raise TypeError(f"metric {name!r} is not a number ({type(v).__name__} {v!r})")


def run_task(task: RunTask) -> dict[str, Any]:
    """Execute one run: build its parameter set, run the target, extract its metrics.

    This is what a worker executes; the MuJoCo model is built inside it. Any exception becomes
    a row with ``status = "error"`` and ``error = "Type: message"`` (metrics NaN).

    Returns
    -------
    dict
        The run's row: ``run_id``, its parameter values, its metrics, ``wall_time_s``,
        ``status`` and ``error``.
    """
    t0 = time.perf_counter()
    row: dict[str, Any] = {"run_id": task.run_id, **task.values}
    try:
        got = _target_metrics(task)
        mets = {}
        for m in task.metrics:
            if m not in got:
                avail = [k for k in got if k.split("/")[-1] not in _WALL_CLOCK]
                raise KeyError(f"the run produced no metric {m!r}; it produced: "
                               f"{', '.join(avail)}")
            mets[m] = _as_float(m, got[m])
        row.update(mets)
        status, err = STATUS_OK, ""
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the sweep goes on
        row.update({m: math.nan for m in task.metrics})
        msg = exc.args[0] if isinstance(exc, KeyError) and exc.args else str(exc)
        status, err = STATUS_ERROR, f"{type(exc).__name__}: {msg}"
    row["wall_time_s"] = time.perf_counter() - t0
    row["status"] = status
    row["error"] = err
    return row


def _init_local_worker() -> None:
    """Initialiser of a local pool's worker: leave Ctrl-C to the main process, then warm up."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    warm_worker()


def warm_worker() -> None:
    """Import the simulation stack once per worker (so a run's wall time is the run's)."""
    import hmt_mj.controllers.shift  # noqa: F401
    import hmt_mj.experiments.scenarios  # noqa: F401
    import hmt_mj.plant.model  # noqa: F401


# ---------------------------------------------------------------------------------------------
# table, journal, resume
# ---------------------------------------------------------------------------------------------

def _schema(spec: SweepSpec) -> Any:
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


def _to_table(rows: Sequence[Mapping[str, Any]], schema: Any) -> Any:
    import pyarrow as pa

    cols: dict[str, list[Any]] = {f.name: [] for f in schema}
    strings = {f.name for f in schema if f.type == pa.string()}
    for r in rows:
        for name in cols:
            v = r.get(name)
            cols[name].append(str(v) if name in strings and not isinstance(v, str) else v)
    return pa.table({k: pa.array(v, type=schema.field(k).type) for k, v in cols.items()},
                    schema=schema)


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
        raise InputError("the table has no hmt_mj.sweep.core metadata: not written by hmt-mj sweep")
    return json.loads(raw)


def journal_path(out: Path) -> Path:
    """Where a sweep writing ``out`` journals its finished rows."""
    return out.with_name(out.name + ".journal.jsonl")


def _read_journal(path: Path, spec_hash: str) -> list[dict[str, Any]]:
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


# ---------------------------------------------------------------------------------------------
# progress
# ---------------------------------------------------------------------------------------------

def _hms(s: float) -> str:
    if not math.isfinite(s):
        return "--:--"
    s = int(round(s))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}" if s >= 3600 else (
        f"{s // 60:02d}:{s % 60:02d}")


class Progress:
    """A one-line progress bar with an estimate of the time left, on a stream (stderr).

    On a terminal the line is redrawn at most every ``min_interval_s``; elsewhere (CI logs) a
    line is printed at each tenth of the work.
    """

    def __init__(self, total: int, *, skipped: int = 0, stream: TextIO | None = None,
                 enabled: bool = True, min_interval_s: float = 0.2, label: str = "sweep"):
        self.total, self.skipped = total, skipped
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.min_interval_s = min_interval_s
        self.label = label
        self.done = self.errors = 0
        self.t0 = time.perf_counter()
        self._last = -math.inf
        self._decile = -1

    def line(self) -> str:
        """The current progress line."""
        el = time.perf_counter() - self.t0
        frac = self.done / self.total if self.total else 1.0
        eta = el / self.done * (self.total - self.done) if self.done else math.nan
        w = 24
        bar = "#" * int(w * frac) + "." * (w - int(w * frac))
        skip = f", {self.skipped} resumed" if self.skipped else ""
        err = f", {self.errors} failed" if self.errors else ""
        return (f"{self.label} [{bar}] {self.done}/{self.total} {100 * frac:3.0f}% "
                f"{_hms(el)} elapsed, ETA {_hms(eta)}{err}{skip}")

    def update(self, *, error: bool = False) -> None:
        """Count one finished run."""
        self.done += 1
        self.errors += int(error)
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if now - self._last >= self.min_interval_s or self.done == self.total:
                self._last = now
                self.stream.write("\r" + self.line() + "\x1b[K")
                self.stream.flush()
        else:
            dec = 10 * self.done // self.total
            if dec != self._decile:
                self._decile = dec
                self.stream.write(self.line() + "\n")
                self.stream.flush()

    def close(self) -> None:
        """End the line."""
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


# ---------------------------------------------------------------------------------------------
# executors
# ---------------------------------------------------------------------------------------------

BLAS_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                    "BLIS_NUM_THREADS", "NUMEXPR_NUM_THREADS")
"""One run is one core's work: a worker whose numpy starts a BLAS thread per core
oversubscribes the machine (measured: each run 38 % slower with 2 workers busy, a speed-up of
1.48 instead of 2.3). Unless the user set them, workers get one BLAS thread."""


def _single_threaded_workers() -> None:
    """Make worker processes started from now on use one BLAS/OpenMP thread each."""
    for var in BLAS_THREAD_VARS:
        os.environ.setdefault(var, "1")


def _mp_context() -> Any:
    import multiprocessing as mp

    _single_threaded_workers()
    methods = mp.get_all_start_methods()
    if "forkserver" in methods:
        ctx = mp.get_context("forkserver")
        ctx.set_forkserver_preload(["hmt_mj.sweep.core", "hmt_mj.experiments.scenarios"])
        return ctx
    return mp.get_context("spawn")


def _iter_local(tasks: Sequence[RunTask], workers: int) -> Iterator[dict[str, Any]]:
    """Rows as they finish, from a local process pool (forkserver, else spawn)."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    ex = ProcessPoolExecutor(max_workers=workers, mp_context=_mp_context(),
                             initializer=_init_local_worker)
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


def _iter_dask(tasks: Sequence[RunTask], *, scheduler: str | None,
               local: int | None) -> Iterator[dict[str, Any]]:
    """Rows as they finish, from a Dask cluster (an existing one, or a local one)."""
    try:
        import logging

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


# ---------------------------------------------------------------------------------------------
# the sweep
# ---------------------------------------------------------------------------------------------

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
        Show the progress bar on ``stream`` (stderr).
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
    schema = _schema(spec)
    h = spec.spec_hash
    jpath = journal_path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    with _lock(out):
        return _run_locked(spec, out, schema, h, jpath, workers=workers,
                           dask_scheduler=dask_scheduler, dask_local=dask_local, fresh=fresh,
                           progress=progress, stream=stream, limit=limit)


@contextlib.contextmanager
def _lock(out: Path) -> Iterator[None]:
    """Hold ``FILE.parquet.lock`` (our pid) while a sweep writes ``out``; a stale one is taken."""
    lock = out.with_name(out.name + ".lock")
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            try:
                pid = int(lock.read_text(encoding="utf-8").strip() or "0")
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
                                 f"or remove {lock}") from None
            lock.unlink(missing_ok=True)
            continue
        with os.fdopen(fd, "w") as f:
            f.write(str(os.getpid()))
        break
    try:
        yield
    finally:
        lock.unlink(missing_ok=True)


def _run_locked(spec: SweepSpec, out: Path, schema: Any, h: str, jpath: Path, *,
                workers: int, dask_scheduler: str | None, dask_local: int | None, fresh: bool,
                progress: bool, stream: TextIO | None, limit: int | None) -> SweepReport:
    done: dict[int, dict[str, Any]] = {}
    if fresh:
        jpath.unlink(missing_ok=True)
        out.unlink(missing_ok=True)
    if out.exists():
        old = read_table(out)
        if table_meta(old).get("spec_hash") != h:
            raise InputError(f"{out}: holds the table of a different sweep (the runs changed); "
                             "remove it, write elsewhere (--out) or pass --fresh")
        done.update({int(r["run_id"]): r for r in old.to_pylist()})
    if jpath.exists():
        done.update({int(r["run_id"]): r for r in _read_journal(jpath, h)})
    tasks = [t for t in spec.tasks() if t.run_id not in done]
    n_resumed = len(done)
    if limit is not None:
        tasks = tasks[:max(limit, 0)]
    executor = ("dask" if dask_scheduler is not None or dask_local is not None else "local")
    n_workers = dask_local or (0 if dask_scheduler else min(workers, max(len(tasks), 1)))
    bar = Progress(len(tasks), skipped=n_resumed, stream=stream, enabled=progress,
                   label=spec.name)
    t0 = time.perf_counter()
    run_time = 0.0
    n_ran = 0
    try:
        if tasks:
            new_journal = not jpath.exists()
            with jpath.open("a", encoding="utf-8") as jf:
                if new_journal:
                    jf.write(json.dumps({"hmt_mj_sweep_journal": 1, "spec_hash": h}) + "\n")
                    jf.flush()
                rows: Iterable[dict[str, Any]]
                if executor == "dask":
                    rows = _iter_dask(tasks, scheduler=dask_scheduler, local=dask_local)
                else:
                    rows = _iter_local(tasks, n_workers)
                for row in rows:
                    jf.write(json.dumps(row, allow_nan=True, ensure_ascii=False) + "\n")
                    jf.flush()
                    done[row["run_id"]] = row
                    run_time += row["wall_time_s"]
                    n_ran += 1
                    bar.update(error=row["status"] != STATUS_OK)
    finally:
        bar.close()
    complete = len(done) == spec.n_runs
    if complete:
        rows_sorted = [done[i] for i in sorted(done)]
        table = _to_table(rows_sorted, schema)
        import pyarrow.parquet as pq

        tmp = out.with_name(f".{out.name}.{os.getpid()}.tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, out)
        jpath.unlink(missing_ok=True)
    n_err = sum(1 for r in done.values() if r["status"] != STATUS_OK)
    return SweepReport(path=out, n_runs=spec.n_runs, n_ran=n_ran, n_resumed=n_resumed,
                       n_ok=len(done) - n_err, n_error=n_err, wall_s=time.perf_counter() - t0,
                       run_time_s=run_time, executor=executor, workers=n_workers,
                       complete=complete)


# ---------------------------------------------------------------------------------------------
# analyses
# ---------------------------------------------------------------------------------------------

def _wilson(k: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a binomial share k/n."""
    if n == 0:
        return math.nan, math.nan
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def _groups(rows: Sequence[Mapping[str, Any]], by: Sequence[str]) -> dict[tuple[Any, ...],
                                                                          list[Mapping[str, Any]]]:
    g: dict[tuple[Any, ...], list[Mapping[str, Any]]] = {}
    for r in rows:
        g.setdefault(tuple(r[b] for b in by), []).append(r)
    return g


def analyse(spec: SweepSpec, table: Any, *, out_dir: str | Path | None = None
            ) -> list[dict[str, Any]]:
    """Run the spec's ``[[analysis]]`` tables on a sweep table.

    Parameters
    ----------
    spec
        The sweep.
    table
        Its table (:func:`read_table`), or a list of row dicts.
    out_dir
        Where plots go (default: the current folder).

    Returns
    -------
    list of dict
        Per analysis: ``{"name", "kind", "definition", "rows": [...], "plot": path or None}``.
        A threshold-search row: the ``by`` values, ``found`` (the smallest passing ``search``
        value, NaN if none passes), ``monotone`` (every larger grid value passes too),
        ``compare`` (mean of that metric over the group), ``difference`` = found − compare,
        ``within_tolerance``. A share row: the ``by`` values, ``n`` (ok runs), ``n_event``,
        ``share``, ``ci95_low``, ``ci95_high``, ``n_error`` (failed runs, not counted).
    """
    rows = table if isinstance(table, list) else table.to_pylist()
    results = []
    for a in spec.analyses:
        groups = _groups(rows, a.by)
        res_rows: list[dict[str, Any]] = []
        plot = None
        if a.kind == "share":
            op = "<" if a.sense == "below" else ">"
            definition = f"share of ok runs with {a.metric} {op} {a.threshold:g}"
            for key, grp in groups.items():
                ok = [r for r in grp if r["status"] == STATUS_OK]
                ev = sum(1 for r in ok if (r[a.metric] < a.threshold if a.sense == "below"
                                           else r[a.metric] > a.threshold))
                lo, hi = _wilson(ev, len(ok))
                res_rows.append({**dict(zip(a.by, key, strict=True)), "n": len(ok),
                                 "n_event": ev, "share": ev / len(ok) if ok else math.nan,
                                 "ci95_low": lo, "ci95_high": hi,
                                 "n_error": len(grp) - len(ok)})
        else:
            op = ">=" if a.sense == "at_least" else "<="
            definition = (f"smallest {a.search} with {a.metric} {op} {a.threshold:g} "
                          f"(failed runs count as not passing)")

            def passes(r: Mapping[str, Any], a: Analysis = a) -> bool:
                v = r[a.metric]
                return r["status"] == STATUS_OK and (
                    v >= a.threshold if a.sense == "at_least" else v <= a.threshold)

            assert a.search is not None
            for key, grp in groups.items():
                srt = sorted(grp, key=lambda r, s=a.search: r[s])
                ok_idx = [i for i, r in enumerate(srt) if passes(r)]
                found = float(srt[ok_idx[0]][a.search]) if ok_idx else math.nan
                mono = bool(ok_idx) and all(passes(r) for r in srt[ok_idx[0]:])
                row = {**dict(zip(a.by, key, strict=True)), "found": found, "monotone": mono}
                if a.compare is not None:
                    vals = [r[a.compare] for r in grp if r["status"] == STATUS_OK]
                    cmp = float(np.mean(vals)) if vals else math.nan
                    row["compare"] = cmp
                    row["difference"] = found - cmp
                    if a.tolerance is not None:
                        row["within_tolerance"] = bool(abs(found - cmp) <= a.tolerance)
                res_rows.append(row)
            if a.plot is not None:
                plot = str(_plot_search(a, res_rows, Path(out_dir or ".") / a.plot))
        results.append({"name": a.name, "kind": a.kind, "definition": definition,
                        "rows": res_rows, "plot": plot})
    return results


def _plot_search(a: Analysis, rows: Sequence[Mapping[str, Any]], path: Path) -> Path:
    """Plot a threshold search: found (markers) and compare (line) against the first ``by``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    x = [r[a.by[0]] for r in rows] if a.by else list(range(len(rows)))
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(x, [r["found"] for r in rows], "o", label=f"simulated: smallest {a.search} with "
            f"{a.metric} {'≥' if a.sense == 'at_least' else '≤'} {a.threshold:g}")
    if a.compare is not None:
        ax.plot(x, [r["compare"] for r in rows], "-", label=a.compare)
        if a.tolerance is not None:
            c = np.asarray([r["compare"] for r in rows])
            ax.fill_between(x, c - a.tolerance, c + a.tolerance, alpha=0.15,
                            label=f"± {a.tolerance:g}")
    ax.set_xlabel(a.by[0] if a.by else "group")
    ax.set_ylabel(a.search or "")
    ax.set_title(a.name)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# command line
# ---------------------------------------------------------------------------------------------

def add_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``sweep`` to the ``hmt-mj`` subcommands; returns its parser."""
    sp = subparsers.add_parser(
        "sweep", help="run a parameter sweep headless, write a Parquet table (a row per run)",
        description="Run the sweep SPEC.toml in a local process pool or on a Dask cluster and "
        "write one Parquet table with a row per run. Rerunning the same command resumes an "
        "interrupted sweep.")
    sp.add_argument("spec", metavar="SPEC.toml", help="the sweep spec")
    sp.add_argument("--out", metavar="FILE.parquet",
                    help="the table to write (default: recordings/sweep-<name>.parquet)")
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
    sp.add_argument("--json", action="store_true", help="print the report as JSON")
    sp.set_defaults(func=cmd_sweep)
    return sp


def cmd_sweep(args: argparse.Namespace) -> int:
    """``hmt-mj sweep``: run the sweep, print the report and the analyses."""
    spec = load_spec(args.spec)
    out = Path(args.out) if args.out else Path("recordings") / f"sweep-{spec.name}.parquet"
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
        print(json.dumps({"report": rep.to_dict(), "analysis": analyses}, indent=2,
                         allow_nan=True, ensure_ascii=False))
        return 0 if rep.n_error == 0 else 1
    _print_report(spec, rep, analyses)
    return 0 if rep.n_error == 0 else 1


def _print_report(spec: SweepSpec, rep: SweepReport, analyses: list[dict[str, Any]],
                  printer: Callable[..., None] = print) -> None:
    from hmt_mj.cli.main import print_table

    state = "complete" if rep.complete else f"partial ({rep.n_ok + rep.n_error}/{rep.n_runs})"
    printer(f"{spec.name}: {rep.n_runs} runs of {spec.target.name}, {state}: {rep.n_ok} ok, "
            f"{rep.n_error} failed; ran {rep.n_ran} ({rep.n_resumed} resumed) in "
            f"{rep.wall_s:.1f} s on {rep.executor} ({rep.workers or '?'} worker"
            f"{'' if rep.workers == 1 else 's'})")
    printer(f"table: {rep.path}" if rep.complete else
            f"journal: {journal_path(rep.path)} (run again to finish)")
    for a in analyses:
        print_table(a["rows"], f"{a['name']}: {a['definition']}")
        if a["plot"]:
            printer(f"plot: {a['plot']}")
