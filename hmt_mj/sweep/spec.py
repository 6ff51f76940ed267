"""The sweep spec language: a TOML file in, the validated runs of a sweep out.

The spec
--------
::

    [sweep]
    name = "clutch-monte-carlo"      # optional (default: the file's stem)
    description = "..."              # optional
    scenario = "subshift"            # the target: "subshift", "launch" or a scenario name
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
    clutch.fill_time_s = { dist = "uniform", low = 0.16, high = 0.19 }
    clutch.a_dis_s = { dist = "normal", mean = 0.0728, std = 0.004 }

    [[analysis]]                     # optional post-processing (hmt_mj.sweep.stats)
    kind = "share"
    by = "scenario.delay"
    metric = "1→2 min_torque_ratio"
    below = 0.8

Parameter paths are the dotted paths of :mod:`hmt_mj.params` (:func:`~hmt_mj.params.path_field`:
``section.field`` such as ``clutch.mu``, ``effects.NAME.key``) and ``scenario.ARG`` for the
target's arguments (``subshift``: ``load_nm`` in N·m, ``delay`` = ``"balance"``/``"none"``/seconds,
``tcu`` = ``"actual"``/``"nominal"``). Sweeps vary scalars only: an array parameter is refused.
Values are SI, as in the parameter set. A path may appear in one of ``[fixed]``, ``[grid]``,
``[random]`` only. An unknown table, key, path, metric or distribution is refused with an
:class:`~hmt_mj.errors.InputError` naming the file and the key; ``[fixed]`` values are checked
against the parameter set up front (they would fail every run), grid and random values when each
run builds its parameter set (a refused value fails that run only, with the message in its row).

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
:func:`hmt_mj.experiments.scenarios.run_subshift` (1→2 at the synchronous stroke, command at
0.5 s, 2.5 s simulated) and its :func:`~hmt_mj.experiments.scenarios.shift_summary`. With
``scenario.tcu = "nominal"`` the TCU is calibrated on the parameter set *without* the
``[random]`` draws (the rig varies, the TCU's clutch-timing model does not); ``"actual"``
(default) gives it the rig's own parameters. Its metrics are the keys of ``shift_summary``
(``"1→2 min_torque_ratio"``, ``"shift t_delay_computed_s"``, …; ``->`` is accepted for ``→``)
and ``balance_delay_s``, the torque-balance delay (PHYSICS.md §1.6,
:meth:`hmt_mj.controllers.shift.ShiftTiming.t_delay_s`) of the TCU's parameter set at
``scenario.load_nm``, and ``plant_balance_delay_s``, the delay the rig itself needs by the
same balance on its own clutch (net clamp law, its kissing time;
:func:`hmt_mj.physics.timing.plant_balance_delay`). 

The ``launch`` target
---------------------
:func:`hmt_mj.experiments.scenarios.launch_run`: the paper's launch (0 → 15 km/h in 15 s,
1600 r/min, automatic 1→2 and 2→3). Arguments: ``load_nm`` (N·m, default the paper's 120),
``controller`` (a TCU of :data:`hmt_mj.experiments.scenarios.TCUS`: ``"paper"``,
``"leakage-corrected"``, ``"preload"``), ``tcu`` (``"actual"``/``"nominal"`` as for
``subshift``), ``delay`` (as for ``subshift``), ``duration_s`` (default 20 s; the sub-shifts
are over by 12 s). Its metrics are the ``shift_summary`` keys of ``1→2`` and ``2→3``,
``worst min_torque_ratio`` (the lower of the two), ``worst peak_to_peak_nm`` and ``worst
peak_jerk_m_s3`` (the larger), ``final_speed_kmh`` (mean of the last
second), ``final_range``; a run without both sub-shifts fails (its row says which is missing).
A named scenario's metrics are the keys
of its ``Outcome.metrics`` (``label/key``, or ``key`` alone when the scenario has one run).
Wall-clock metrics are refused: they would make rows differ between identical runs.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hmt_mj.errors import InputError
from hmt_mj.experiments.scenarios import SCENARIOS, TCUS
from hmt_mj.params import Params, coerce_path_value, path_field, read_toml, with_paths

__all__ = [
    "LAUNCH",
    "LAUNCH_METRICS",
    "SUBSHIFT",
    "SUBSHIFT_METRICS",
    "TARGETS",
    "WALL_CLOCK",
    "Analysis",
    "Distribution",
    "RunTask",
    "SweepSpec",
    "Target",
    "get_target",
    "load_spec",
    "parse_spec",
]

_SUBSHIFT_SUMMARY_KEYS = (
    "t_cmd_s", "load_nm", "torque_before_nm", "torque_min_nm", "min_torque_ratio", "dip_depth",
    "interruption_time_s", "torque_peak_nm", "shock", "peak_to_peak_nm", "peak_jerk_m_s3",
    "slip_energy_on_j", "slip_energy_off_j", "shift_duration_s", "t_kiss_s",
    "oncoming_slip_at_engagement_rad_s", "stroke_error_at_command", "off_delay_s",
)
SUBSHIFT_METRICS: tuple[str, ...] = (
    "n_shifts", *(f"1→2 {k}" for k in _SUBSHIFT_SUMMARY_KEYS), "shift t_stroke_hold_s",
    "shift t_delay_computed_s", "balance_delay_s", "plant_balance_delay_s",
)
"""The metrics the ``subshift`` target produces (``shift_summary`` keys and the two balance
delays)."""

LAUNCH_SHIFTS = ("1→2", "2→3")
"""The launch's sub-shifts whose metrics the ``launch`` target lists (it ends in range 3)."""
LAUNCH_METRICS: tuple[str, ...] = (
    "n_shifts", *(f"{s} {k}" for s in LAUNCH_SHIFTS for k in _SUBSHIFT_SUMMARY_KEYS),
    *(f"{s.replace('→', '->')} {k}" for s in LAUNCH_SHIFTS
      for k in ("t_stroke_hold_s", "t_delay_computed_s")),
    "worst min_torque_ratio", "worst peak_to_peak_nm", "worst peak_jerk_m_s3",
    "final_speed_kmh", "final_range",
)
"""The metrics the ``launch`` target produces (``shift_summary`` keys of its two sub-shifts,
the worse of the two shifts' torque floor, peak-to-peak and jerk, the speed and range at the
end)."""

WALL_CLOCK = ("wall_time_s", "real_time_factor")
"""Metric names that are wall-clock measurements (refused as sweep metrics)."""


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
LAUNCH = Target(name="launch",
                kwargs={"load_nm": 120.0, "delay": "balance", "tcu": "actual",
                        "controller": "paper", "duration_s": 20.0},
                metrics=LAUNCH_METRICS)
TARGETS = {t.name: t for t in (SUBSHIFT, LAUNCH)}
"""The sweep's own targets (besides the named scenarios)."""


def get_target(name: str, origin: str = "sweep") -> Target:
    """The target ``name``: ``subshift``, ``launch`` or a scenario (experiments.scenarios)."""
    if name in TARGETS:
        return TARGETS[name]
    if name in SCENARIOS:
        return Target(name=name, kwargs={}, metrics=None)
    raise InputError(f"{origin}: sweep.scenario: unknown target {name!r}; known: "
                     f"{', '.join(TARGETS)}, {', '.join(SCENARIOS)}")


def _positive(where: str, value: Any, unit: str, what: str) -> float:
    """A finite number > 0 (a load, a time), or an InputError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where}: expected a number ({unit}), got {value!r}")
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{where}: must be a finite {what} > 0 {unit}, got {value!r}")
    return float(value)


def _check_scenario_arg(origin: str, key: str, arg: str, value: Any) -> Any:
    """Check a ``scenario.ARG`` value of the subshift or launch target (normalised)."""
    where = f"{origin}: {key}"
    if arg == "load_nm":
        return _positive(where, value, "N·m", "load")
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
    if arg == "controller":
        if value not in TCUS:
            raise InputError(f"{where}: expected one of {', '.join(map(repr, TCUS))}, got "
                             f"{value!r}")
        return value
    if arg == "duration_s":
        return _positive(where, value, "s", "time")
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
    """One ``[[analysis]]`` table, validated (see :mod:`hmt_mj.sweep.stats`)."""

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
    stat: str = "mean"
    """``best``: how the metric is aggregated over a candidate's runs (``BEST_STATS``)."""
    then: str | None = None
    """``best``: a cost metric (smaller mean is better) that breaks ties within 1e-3."""
    neighbours: bool = False
    """``best``: score a candidate by the worst of its own and its grid neighbours' aggregate."""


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
    return parse_spec(read_toml(path, "sweep spec"), origin=str(path), default_name=path.stem)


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


def _path_default(origin: str, key: str, path: str, target: Target) -> tuple[str, Any]:
    """Resolve a path: its kind (``param``/``scenario``) and its default value.

    A parameter path is resolved by :func:`hmt_mj.params.path_field`; the sweep adds the
    target's ``scenario.ARG`` and refuses array parameters.
    """
    parts = path.split(".")
    where = f"{origin}: {key}"
    if parts[0] == "scenario":
        if len(parts) != 2 or parts[1] not in target.kwargs:
            known = ", ".join(f"scenario.{k}" for k in target.kwargs) or "none"
            raise InputError(f"{where}: unknown argument of target {target.name!r}; known: "
                             f"{known}")
        return "scenario", target.kwargs[parts[1]]
    default, _meta = path_field(path, where=where)
    if isinstance(default, tuple):
        raise InputError(f"{where}: {path} is an array parameter; sweeps vary scalars only")
    return "param", default


def _check_value(origin: str, key: str, path: str, kind: str, value: Any) -> Any:
    """Type-check one value for ``path``; ranges are checked by the parameter set."""
    if kind == "scenario":
        return _check_scenario_arg(origin, key, path.split(".", 1)[1], value)
    return coerce_path_value(path, value, where=f"{origin}: {key}")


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
    if m.split("/")[-1] in WALL_CLOCK or m in WALL_CLOCK:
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

    def resolve(table: str, flat: dict[str, Any]) -> dict[str, tuple[tuple[str, Any], Any]]:
        out = {}
        for path, v in flat.items():
            key = f"{table}.{path}"
            if path in seen:
                raise InputError(f"{origin}: {key}: already given in [{seen[path]}]; a path "
                                 "goes in one of [fixed], [grid], [random]")
            seen[path] = table
            out[path] = (_path_default(origin, key, path, target), v)
        return out

    fixed_raw = resolve("fixed", _flatten(origin, "fixed", data.get("fixed", {})))
    grid_raw = resolve("grid", _flatten(origin, "grid", data.get("grid", {})))
    rand_raw = resolve("random", _flatten(origin, "random", data.get("random", {})))
    fixed: dict[str, Any] = {}
    for path, ((kind, _default), v) in fixed_raw.items():
        fixed[path] = _check_value(origin, f"fixed.{path}", path, kind, v)
    grid: list[tuple[str, tuple[Any, ...]]] = []
    for path, ((kind, _default), v) in grid_raw.items():
        key = f"grid.{path}"
        vals = [_check_value(origin, key, path, kind, x) for x in _grid_values(origin, key, v)]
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
    with_paths(Params(), {p: v for p, v in fixed.items() if not p.startswith("scenario.")},
               origin=f"{origin}: [fixed]")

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
    "share": ("kind", "name", "by", "metric", "below", "above", "plot"),
    "best": ("kind", "name", "by", "metric", "stat", "maximize", "minimize", "then",
             "neighbours"),
}
BEST_STATS = ("min", "max", "mean", "median")
"""How a ``best`` analysis aggregates a metric over the runs of one candidate."""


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
    name = a.get("name", kind)
    if not isinstance(name, str):
        raise InputError(f"{w}.name: expected a string")
    if kind == "best":
        return _parse_best(origin, w, a, spec, name, tuple(by), metric)
    senses = ("at_least", "at_most") if kind == "threshold-search" else ("below", "above")
    given = [s for s in senses if s in a]
    if len(given) != 1:
        raise InputError(f"{w}: needs exactly one of {', '.join(senses)}")
    thr = _num(origin, f"analysis[{i}].{given[0]}", a[given[0]])
    plot = a.get("plot")
    if plot is not None and (not isinstance(plot, str) or not plot.endswith(".png")):
        raise InputError(f"{w}.plot: expected a .png file name, got {plot!r}")
    if kind == "share":
        return Analysis(kind=kind, name=name, by=tuple(by), metric=metric, threshold=thr,
                        sense=given[0], plot=plot)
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
    return Analysis(kind=kind, name=name, by=tuple(by), metric=metric, search=search,
                    threshold=thr, sense=given[0], compare=compare, tolerance=tol, plot=plot)


def _parse_best(origin: str, w: str, a: dict[str, Any], spec: SweepSpec, name: str,
                by: tuple[str, ...], metric: str) -> Analysis:
    """A ``best`` analysis: the candidates are the ``by`` groups, which must be [grid] paths."""
    grid_paths = [p for p, _ in spec.grid]
    if not by or any(b not in grid_paths for b in by):
        raise InputError(f"{w}.by: a best analysis ranks [grid] points: by must name [grid] "
                         f"paths; known: {', '.join(grid_paths) or 'none'}")
    given = [s for s in ("maximize", "minimize") if s in a]
    if len(given) != 1 or a[given[0]] is not True:
        raise InputError(f"{w}: needs exactly one of maximize = true, minimize = true")
    stat = a.get("stat", "mean")
    if stat not in BEST_STATS:
        raise InputError(f"{w}.stat: expected one of {', '.join(BEST_STATS)}, got {stat!r}")
    then = a.get("then")
    if then is not None:
        then = _canonical_metric(origin, then, spec.target)
        if then not in spec.metrics:
            raise InputError(f"{w}.then: {then!r} is not in sweep.metrics")
    nb = a.get("neighbours", False)
    if not isinstance(nb, bool):
        raise InputError(f"{w}.neighbours: expected true or false, got {nb!r}")
    return Analysis(kind="best", name=name, by=by, metric=metric, sense=given[0], stat=stat,
                    then=then, neighbours=nb)
