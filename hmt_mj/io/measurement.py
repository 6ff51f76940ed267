"""Measured test-bench runs: strict reading and writing of the measurement format, version 1.

A run is ``NAME.json`` (its description) plus exactly one data file, ``NAME.csv``,
``NAME.parquet`` or ``NAME.mf4`` (ASAM MDF 4), as defined in ``MEASUREMENT_FORMAT.md``. All three
forms go through the same validation. Columns arrive in the units test engineers read (r/min, bar,
N·m) and are converted to SI at load, under SI names that carry their unit suffix
(``w_in_rpm`` -> ``w_in_rad_s``, ``p_cl1_bar`` -> ``p_cl1_pa``). The one table that says how is
:data:`CHANNELS`.

Bad input is refused with one :class:`~hmt_mj.errors.InputError` whose message names the file,
the column or key and what is wrong; a refused file is never half-loaded.

Column-name rule
----------------
A column is *known* if its name is exactly a file column of :data:`CHANNELS`. Otherwise, if its
name (compared case-insensitively) equals a known quantity (``w_in``), or starts with a known
quantity followed by ``_`` (``w_in_rads``, ``w_in_rad_s``, ``p_cl1_psi``, ``tq_out_kNm``,
``u_stroke_pct``, ``TIME_S``), it is a *unit mismatch* and refused. The longest matching quantity
wins, so ``istroke_cmd_pct`` is a mismatch of ``istroke_cmd``. Every other name (``p_cl5_bar``,
``oil_temp_c``) is *unknown*: kept in :attr:`MeasuredRun.unknown_columns` as float64 in its file
values, ignored, and announced with an :class:`UnknownColumnWarning` naming the file and column.
Unknown columns must still hold numbers; NaN and infinities are allowed in them (they are not
used).

MDF 4 layout
------------
Every channel of every channel group is a column. A group's master channel is a column too and
must be the ``time_s`` column (a time master, unit ``s``); all groups must share one identical
time base. A channel's unit attribute, where not empty, must be a spelling of the table's unit.

References
----------
``shared/MEASUREMENT_FORMAT.md``, "Test-bench measurement format, version 1".
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import tempfile
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hmt_mj.errors import InputError
from hmt_mj.units import BAR_TO_PA, RPM_TO_RAD_S

__all__ = [
    "CHANNELS",
    "FORMAT_ID",
    "FORMS",
    "ChannelSpec",
    "InitialState",
    "MeasuredRun",
    "Rig",
    "RunDescription",
    "UnknownColumnWarning",
    "load_run",
    "save_run",
]

FORMAT_ID: str = "hmt-measurement/1"
"""The only ``format`` value the reader accepts."""

Form = Literal["csv", "parquet", "mf4"]
FORMS: tuple[Form, ...] = ("csv", "parquet", "mf4")
"""Data-file forms, which are also the file suffixes (``NAME.csv``, ...)."""

Role = Literal["time", "input", "output"]


class UnknownColumnWarning(UserWarning):
    """A data file carries a column that the measurement format does not define."""


# --------------------------------------------------------------------------------------------
# The channel table: the ONE place that maps file columns to SI names, units and factors.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ChannelSpec:
    """One column of the measurement format.

    Attributes
    ----------
    column : str
        Name in the data file, ``quantity_unit`` (``w_in_rpm``); dimensionless columns have no
        suffix (``u_stroke``).
    quantity : str
        The name without its unit suffix (``w_in``).
    file_unit : str
        Unit at the file edge, human spelling (``r/min``); ``1`` if dimensionless.
    si_name : str
        Name inside hmt-mj, with its SI suffix (``w_in_rad_s``).
    si_unit : str
        SI unit (``rad/s``).
    factor : float
        ``si_value = file_value * factor``.
    role : {"time", "input", "output"}
        ``input``: imposed by the bench (a replay feeds it to the model); ``output``: measured
        by a sensor (a replay compares with it).
    valve : bool
        On/off valve command: every sample must be exactly 0 or 1.
    meaning : str
        What the channel is.
    """

    column: str
    quantity: str
    file_unit: str
    si_name: str
    si_unit: str
    factor: float
    role: Role
    valve: bool = False
    meaning: str


# File-unit suffix -> (human spelling, SI suffix, SI unit, factor, MDF unit spellings accepted).
# An empty MDF unit attribute is always accepted: the column name carries the unit.
_UNITS: dict[str, tuple[str, str, str, float, frozenset[str]]] = {
    "s": ("s", "s", "s", 1.0, frozenset({"s"})),
    "rpm": ("r/min", "rad_s", "rad/s", RPM_TO_RAD_S, frozenset({"rpm", "r/min", "1/min", "U/min"})),
    "bar": ("bar", "pa", "Pa", BAR_TO_PA, frozenset({"bar"})),
    "nm": ("N·m", "nm", "N·m", 1.0, frozenset({"N·m", "Nm", "N m", "N.m", "N*m"})),
    "": ("1", "", "1", 1.0, frozenset({"1", "-"})),
}
# Unit attribute that save_run writes into MDF files, per file-unit suffix.
_MDF_UNIT_OUT: dict[str, str] = {"s": "s", "rpm": "rpm", "bar": "bar", "nm": "N·m", "": ""}


def _spec(
    quantity: str, suffix: str, role: Role, meaning: str, *, valve: bool = False
) -> ChannelSpec:
    human, si_suffix, si_unit, factor, _ = _UNITS[suffix]
    return ChannelSpec(
        column=f"{quantity}_{suffix}" if suffix else quantity,
        quantity=quantity,
        file_unit=human,
        si_name=f"{quantity}_{si_suffix}" if si_suffix else quantity,
        si_unit=si_unit,
        factor=factor,
        role=role,
        valve=valve,
        meaning=meaning,
    )


CHANNELS: tuple[ChannelSpec, ...] = (
    _spec("time", "s", "time", "time since the start of the run"),
    # Inputs: what the bench imposed.
    _spec("w_in", "rpm", "input", "HMT input-shaft speed, held by the traction motor"),
    _spec("tq_load", "nm", "input", "dynamometer load torque at the HMT output (set point)"),
    _spec("u_stroke", "", "input", "swash-plate valve command, normalised to -1..1"),
    _spec("istroke_cmd", "", "input", "stroke reference given to the stroke controller"),
    _spec("cmd_cl1", "", "input", "on/off valve command of range clutch CL1", valve=True),
    _spec("cmd_cl2", "", "input", "on/off valve command of range clutch CL2", valve=True),
    _spec("cmd_cl3", "", "input", "on/off valve command of range clutch CL3", valve=True),
    _spec("cmd_cl4", "", "input", "on/off valve command of range clutch CL4", valve=True),
    _spec("cmd_for", "", "input", "on/off valve command of the forward clutch", valve=True),
    _spec("cmd_rev", "", "input", "on/off valve command of the reverse clutch", valve=True),
    # Outputs: what the sensors measured.
    _spec("istroke", "", "output", "measured HSU stroke (swash-plate position), -1..1"),
    _spec("p_cl1", "bar", "output", "range-clutch CL1 piston pressure"),
    _spec("p_cl2", "bar", "output", "range-clutch CL2 piston pressure"),
    _spec("p_cl3", "bar", "output", "range-clutch CL3 piston pressure"),
    _spec("p_cl4", "bar", "output", "range-clutch CL4 piston pressure"),
    _spec("p_for", "bar", "output", "forward-clutch pressure"),
    _spec("p_rev", "bar", "output", "reverse-clutch pressure"),
    _spec("p_line", "bar", "output", "line (supply) pressure of the clutch circuit"),
    _spec("p_hsu", "bar", "output", "HSU pressure difference, port A minus port B"),
    _spec("tq_out", "nm", "output", "HMT output torque (output-shaft torque sensor)"),
    _spec("w_out", "rpm", "output", "HMT output-shaft speed"),
    _spec("tq_in", "nm", "output", "HMT input torque (input-shaft torque sensor)"),
    _spec("w_motor", "rpm", "output", "HSU motor speed"),
)
"""The measurement format's columns, in file order: file name -> SI name, unit, factor, role."""

_BY_COLUMN: dict[str, ChannelSpec] = {s.column: s for s in CHANNELS}
_BY_SI: dict[str, ChannelSpec] = {s.si_name: s for s in CHANNELS}
_BY_QUANTITY: dict[str, ChannelSpec] = {s.quantity: s for s in CHANNELS}
_QUANTITIES_LONGEST_FIRST: tuple[str, ...] = tuple(sorted(_BY_QUANTITY, key=len, reverse=True))
_TIME = _BY_COLUMN["time_s"]

# The rig keys of the description: JSON key -> (SI field, factor, lower bound, bound inclusive).
_RIG_KEYS: dict[str, tuple[str, float, float | None, bool]] = {
    "vehicle_inertia_kgm2": ("vehicle_inertia_kgm2", 1.0, 0.0, False),
    "line_pressure_bar": ("line_pressure_pa", BAR_TO_PA, 0.0, False),
    "oil_temperature_c": ("oil_temperature_c", 1.0, -273.15, False),
    "input_speed_rpm": ("input_speed_rad_s", RPM_TO_RAD_S, None, False),
}
_TOP_KEYS = ("format", "experiment", "description", "sample_rate_hz", "rig", "initial", "notes")
_REQUIRED_TOP_KEYS = ("format", "experiment", "sample_rate_hz")
_INITIAL_KEYS = ("range", "direction", "istroke")
_DIRECTIONS = ("forward", "reverse", "neutral")

_RATE_TOLERANCE = 0.01
"""Largest relative difference between ``sample_rate_hz`` and 1 / median time step."""

# What counts as a number in a text cell (CSV, or Parquet/MDF text channels). Arrow's float
# parser accepts the same, after trimming blanks.
_NUMBER_RE = re.compile(
    r"\s*[+-]?(?:(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?|nan(?:\(\w*\))?|inf(?:inity)?)\s*",
    re.IGNORECASE,
)


# --------------------------------------------------------------------------------------------
# Description dataclasses
# --------------------------------------------------------------------------------------------


def _check_number(
    label: str,
    value: object,
    *,
    lo: float | None = None,
    lo_inclusive: bool = True,
    hi: float | None = None,
    integer: bool = False,
) -> float:
    """Return ``value`` as a float, or raise :class:`InputError` naming ``label``."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        kind = "an integer" if integer else "a number"
        raise InputError(f"{label}: must be {kind}, got {value!r}")
    if integer and not isinstance(value, int):
        raise InputError(f"{label}: must be an integer, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(f"{label}: must be finite, got {value!r}")
    if lo is not None and (v < lo or (v == lo and not lo_inclusive)):
        op = ">=" if lo_inclusive else ">"
        raise InputError(f"{label}: must be {op} {lo:g}, got {value!r}")
    if hi is not None and v > hi:
        raise InputError(f"{label}: must be <= {hi:g}, got {value!r}")
    return v


def _check_str(label: str, value: object, *, nonempty: bool = False) -> str:
    if not isinstance(value, str):
        raise InputError(f"{label}: must be a string, got {value!r}")
    if nonempty and not value.strip():
        raise InputError(f"{label}: must not be empty")
    return value


@dataclass(frozen=True, kw_only=True)
class Rig:
    """What the bench operator declares about the hardware, in SI. Every field is optional.

    Attributes
    ----------
    vehicle_inertia_kgm2 : float or None
        Inertia the dynamometer emulates, referred to the HMT output shaft, kg·m² (> 0).
    line_pressure_pa : float or None
        Line pressure of the clutch circuit, Pa (> 0). JSON key ``line_pressure_bar``.
    oil_temperature_c : float or None
        Oil temperature, °C.
    input_speed_rad_s : float or None
        Nominal input speed, rad/s. JSON key ``input_speed_rpm``.
    """

    vehicle_inertia_kgm2: float | None = None
    line_pressure_pa: float | None = None
    oil_temperature_c: float | None = None
    input_speed_rad_s: float | None = None

    def __post_init__(self) -> None:
        for _key, (name, _factor, lo, lo_incl) in _RIG_KEYS.items():
            v = getattr(self, name)
            if v is not None:
                v = _check_number(f"rig.{name}", v, lo=lo, lo_inclusive=lo_incl)
                object.__setattr__(self, name, v)


@dataclass(frozen=True, kw_only=True)
class InitialState:
    """State at ``time_s = 0``, where the experiment needs one. Every field is optional.

    Attributes
    ----------
    range : int or None
        Engaged range clutch, 1-4, or 0 for none.
    direction : {"forward", "reverse", "neutral"} or None
        Engaged direction clutch.
    istroke : float or None
        HSU stroke, normalised to -1..1.
    """

    range: int | None = None
    direction: Literal["forward", "reverse", "neutral"] | None = None
    istroke: float | None = None

    def __post_init__(self) -> None:
        if self.range is not None:
            _check_number("initial.range", self.range, lo=0, hi=4, integer=True)
        if self.direction is not None and self.direction not in _DIRECTIONS:
            raise InputError(
                f"initial.direction: must be one of {', '.join(_DIRECTIONS)}, "
                f"got {self.direction!r}"
            )
        if self.istroke is not None:
            v = _check_number("initial.istroke", self.istroke, lo=-1.0, hi=1.0)
            object.__setattr__(self, "istroke", v)


@dataclass(frozen=True, kw_only=True)
class RunDescription:
    """The contents of ``NAME.json``, with rig values in SI.

    Attributes
    ----------
    experiment : str
        Experiment identifier (``subshift-1-2``).
    sample_rate_hz : float
        Sampling rate of the data-acquisition unit, Hz (> 0); must agree with the time column
        within 1 %.
    description : str
        One-line description.
    rig : Rig
        Declared hardware values.
    initial : InitialState
        State at ``time_s = 0``.
    notes : str
        Free text.
    """

    experiment: str
    sample_rate_hz: float
    description: str = ""
    rig: Rig = field(default_factory=Rig)
    initial: InitialState = field(default_factory=InitialState)
    notes: str = ""

    def __post_init__(self) -> None:
        _check_str("experiment", self.experiment, nonempty=True)
        _check_str("description", self.description)
        _check_str("notes", self.notes)
        v = _check_number("sample_rate_hz", self.sample_rate_hz, lo=0.0, lo_inclusive=False)
        object.__setattr__(self, "sample_rate_hz", v)
        if not isinstance(self.rig, Rig):
            raise InputError(f"rig: must be a Rig, got {type(self.rig).__name__}")
        if not isinstance(self.initial, InitialState):
            raise InputError(f"initial: must be an InitialState, got {type(self.initial).__name__}")


# --------------------------------------------------------------------------------------------
# Sample validation, shared by every form and by MeasuredRun itself
# --------------------------------------------------------------------------------------------

RowLabel = Callable[[int], str]


def _row_label(form: str | None) -> RowLabel:
    """Return how a 0-based sample index is named in messages (CSV adds the file line)."""
    if form == "csv":
        return lambda i: f"row {i + 1} (line {i + 2})"
    return lambda i: f"row {i + 1}"


def _classify(label: str, name: str) -> ChannelSpec | None:
    """Return the spec of a known file column, None for an unknown one; refuse a mismatch."""
    spec = _BY_COLUMN.get(name)
    if spec is not None:
        return spec
    if not name:
        raise InputError(f"{label}: a column has an empty name")
    if name != name.strip():
        raise InputError(f"{label}: column {name!r}: name has leading or trailing blanks")
    low = name.lower()
    if low in _BY_COLUMN:
        raise InputError(f"{label}: column {name!r}: names are case-sensitive; expected {low!r}")
    for q in _QUANTITIES_LONGEST_FIRST:
        spec = _BY_QUANTITY[q]
        if low == q:
            raise InputError(
                f"{label}: column {name!r}: unit suffix missing; the format names this "
                f"quantity {spec.column!r} (unit {spec.file_unit})"
            )
        if low.startswith(q + "_"):
            suffix = name[len(q) + 1 :]
            if spec.column == spec.quantity:
                what = f"{q} is dimensionless and takes no unit suffix"
            else:
                what = f"{q} is in {spec.file_unit}, suffix {spec.column[len(q) + 1 :]!r}"
            raise InputError(
                f"{label}: column {name!r}: unit suffix {suffix!r} does not match the format "
                f"({what}); expected column {spec.column!r}"
            )
    return None


def _check_names(label: str, names: list[str]) -> tuple[list[ChannelSpec | None], list[str]]:
    """Check column names: duplicates, mismatches, ``time_s``. Return specs and unknown names."""
    seen: set[str] = set()
    for n in names:
        if n in seen:
            raise InputError(f"{label}: column {n!r} appears more than once")
        seen.add(n)
    specs = [_classify(label, n) for n in names]
    if "time_s" not in seen:
        raise InputError(f"{label}: required column 'time_s' is missing")
    unknown = [n for n, s in zip(names, specs, strict=True) if s is None]
    return specs, unknown


def _fmt(v: float) -> str:
    return repr(float(v))


def _check_samples(
    *,
    label: str,
    columns: Iterable[tuple[ChannelSpec, str, NDArray[np.float64]]],
    row: RowLabel,
    sample_rate_hz: float,
    rate_label: str,
) -> None:
    """Validate the known columns of one run (unit-independent checks).

    Parameters
    ----------
    label : str
        Prefix of every message (the data file).
    columns : iterable of (ChannelSpec, str, ndarray)
        Spec, name to show in messages, samples; the time column among them.
    row : callable
        Names a 0-based sample index.
    sample_rate_hz : float
        Declared sampling rate, Hz.
    rate_label : str
        Where ``sample_rate_hz`` was declared (the JSON file), for the rate message.
    """
    cols = list(columns)
    by_spec = {spec.column: (shown, a) for spec, shown, a in cols}
    t_shown, t = by_spec["time_s"]
    n = t.shape[0]
    for _spec, shown, a in cols:
        if a.ndim != 1 or a.shape[0] != n:
            raise InputError(
                f"{label}: column {shown!r}: has shape {a.shape}, expected ({n},) like time_s"
            )
    if n == 0:
        raise InputError(f"{label}: no data rows (empty data)")
    if n < 2:
        raise InputError(
            f"{label}: only 1 data row; at least 2 are needed (the time step must be known)"
        )

    def bad_finite(shown: str, a: NDArray[np.float64], at: Callable[[int], str]) -> None:
        bad = ~np.isfinite(a)
        if bad.any():
            i = int(np.argmax(bad))
            raise InputError(
                f"{label}: column {shown!r}: {_fmt(a[i])} at {at(i)}; values must be finite"
            )

    bad_finite(t_shown, t, row)
    dt = np.diff(t)
    nonpos = dt <= 0.0
    if nonpos.any():
        i = int(np.argmax(nonpos)) + 1
        raise InputError(
            f"{label}: column {t_shown!r}: time not strictly increasing at {row(i)}: "
            f"{_fmt(t[i])} s follows {_fmt(t[i - 1])} s"
        )

    def at(i: int) -> str:
        return f"{row(i)}, time_s = {_fmt(t[i])} s"

    for spec, shown, a in cols:
        if spec is _TIME:
            continue
        bad_finite(shown, a, at)
        if spec.valve:
            bad = (a != 0.0) & (a != 1.0)
            if bad.any():
                i = int(np.argmax(bad))
                raise InputError(
                    f"{label}: column {shown!r}: valve command {_fmt(a[i])} at {at(i)} "
                    "is not 0 or 1"
                )
    step = float(np.median(dt))
    rate = 1.0 / step
    if abs(rate - sample_rate_hz) > _RATE_TOLERANCE * sample_rate_hz:
        raise InputError(
            f"{rate_label}: sample_rate_hz = {sample_rate_hz:g} Hz is inconsistent with "
            f"{label}: column {t_shown!r} has a median step of {step:.6g} s ({rate:.6g} Hz); "
            f"they must agree within {_RATE_TOLERANCE:.0%}"
        )


# --------------------------------------------------------------------------------------------
# MeasuredRun
# --------------------------------------------------------------------------------------------


def _frozen_array(values: ArrayLike, label: str) -> NDArray[np.float64]:
    try:
        a = np.array(values, dtype=np.float64, copy=True)
    except (TypeError, ValueError) as e:
        raise InputError(f"{label}: not convertible to float64 ({e})") from None
    a.setflags(write=False)
    return a


@dataclass(frozen=True, kw_only=True, eq=False, repr=False)
class MeasuredRun:
    """One measured (or synthetic "measured") bench run, validated, in SI.

    Construct it with :func:`load_run`, or directly from SI channels (synthetic runs); both
    paths validate the same way. Arrays are read-only float64 copies.

    Attributes
    ----------
    name : str
        Run name (the file stem).
    description : RunDescription
        The run's description.
    channels : Mapping[str, ndarray]
        SI name (``w_in_rad_s``, see :data:`CHANNELS`) -> samples in SI units; must contain
        ``time_s`` (s), strictly increasing.
    unknown_columns : Mapping[str, ndarray]
        File columns the format does not define, kept as read (not converted) and ignored.
    json_path, data_path : Path or None
        Where the run was read from (None for a run built in memory).
    """

    name: str
    description: RunDescription
    channels: Mapping[str, NDArray[np.float64]]
    unknown_columns: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)
    json_path: Path | None = None
    data_path: Path | None = None

    def __post_init__(self) -> None:
        label = f"MeasuredRun {self.name!r}"
        _check_str(f"{label}: name", self.name, nonempty=True)
        if not isinstance(self.description, RunDescription):
            raise InputError(f"{label}: description must be a RunDescription")
        chans: dict[str, NDArray[np.float64]] = {}
        for si_name in self.channels:
            if si_name not in _BY_SI:
                hint = ""
                if si_name in _BY_COLUMN:
                    hint = (
                        f" (that is a file column; its SI name is {_BY_COLUMN[si_name].si_name!r})"
                    )
                raise InputError(f"{label}: channel {si_name!r} is not an SI channel name{hint}")
        if "time_s" not in self.channels:
            raise InputError(f"{label}: channel 'time_s' is missing")
        for spec in CHANNELS:  # table order
            if spec.si_name in self.channels:
                chans[spec.si_name] = _frozen_array(
                    self.channels[spec.si_name], f"{label}: channel {spec.si_name!r}"
                )
        unknown: dict[str, NDArray[np.float64]] = {}
        for uname, values in self.unknown_columns.items():
            if not isinstance(uname, str) or _BY_COLUMN.get(uname) or uname in _BY_SI:
                raise InputError(f"{label}: unknown column {uname!r} is a format name")
            _classify(label, uname)
            unknown[uname] = _frozen_array(values, f"{label}: unknown column {uname!r}")
        n = chans["time_s"].shape
        for uname, a in unknown.items():
            if a.shape != n:
                raise InputError(
                    f"{label}: unknown column {uname!r}: has shape {a.shape}, expected {n}"
                )
        _check_samples(
            label=label,
            columns=[(_BY_SI[k], k, a) for k, a in chans.items()],
            row=_row_label(None),
            sample_rate_hz=self.description.sample_rate_hz,
            rate_label=f"{label}: description",
        )
        object.__setattr__(self, "channels", MappingProxyType(chans))
        object.__setattr__(self, "unknown_columns", MappingProxyType(unknown))

    # -- access -------------------------------------------------------------------------------

    @property
    def time_s(self) -> NDArray[np.float64]:
        """Sample times, s (read-only)."""
        return self.channels["time_s"]

    @property
    def form(self) -> str | None:
        """Form of the data file the run was read from (``csv``, ``parquet``, ``mf4``)."""
        return None if self.data_path is None else self.data_path.suffix[1:]

    @property
    def sample_rate_hz(self) -> float:
        """Declared sampling rate, Hz."""
        return self.description.sample_rate_hz

    @property
    def duration_s(self) -> float:
        """Last sample time minus first, s."""
        t = self.time_s
        return float(t[-1] - t[0])

    def __len__(self) -> int:
        """Return the number of samples."""
        return int(self.time_s.shape[0])

    def __getitem__(self, name: str) -> NDArray[np.float64]:
        """Return the SI channel ``name`` (``w_in_rad_s``, ``p_cl1_pa``, ``cmd_cl1``...)."""
        try:
            return self.channels[name]
        except KeyError:
            hint = ""
            if name in _BY_COLUMN and _BY_COLUMN[name].si_name != name:
                hint = f"; {name!r} is the file column, its SI name is {_BY_COLUMN[name].si_name!r}"
            elif name in self.unknown_columns:
                hint = "; it is an unknown column, see run.unknown_columns"
            raise KeyError(
                f"run {self.name!r} has no channel {name!r}{hint}; "
                f"it has {', '.join(self.channels)}"
            ) from None

    def has(self, name: str) -> bool:
        """Return whether the run carries SI channel ``name``."""
        return name in self.channels

    def _role(self, role: Role) -> Mapping[str, NDArray[np.float64]]:
        return MappingProxyType({k: a for k, a in self.channels.items() if _BY_SI[k].role == role})

    @property
    def inputs(self) -> Mapping[str, NDArray[np.float64]]:
        """Channels the bench imposed (SI name -> samples), in table order; no ``time_s``."""
        return self._role("input")

    @property
    def outputs(self) -> Mapping[str, NDArray[np.float64]]:
        """Channels the sensors measured (SI name -> samples), in table order."""
        return self._role("output")

    def slice(self, t0_s: float, t1_s: float) -> MeasuredRun:
        """Return the samples with ``t0_s <= time_s <= t1_s`` as a new run.

        Time is not shifted: ``time_s`` keeps its values, so ``description.initial`` still
        refers to ``time_s = 0`` of the original run.

        Parameters
        ----------
        t0_s, t1_s : float
            Closed time interval, s, with ``t0_s < t1_s``.

        Raises
        ------
        InputError
            If the bounds are not finite and increasing, or fewer than 2 samples fall inside.
        """
        lo = _check_number("slice: t0_s", t0_s)
        hi = _check_number("slice: t1_s", t1_s)
        if not lo < hi:
            raise InputError(f"slice: t0_s = {lo!r} must be < t1_s = {hi!r}")
        t = self.time_s
        i0 = int(np.searchsorted(t, lo, side="left"))
        i1 = int(np.searchsorted(t, hi, side="right"))
        if i1 - i0 < 2:
            raise InputError(
                f"run {self.name!r}: slice [{lo!r}, {hi!r}] s holds {max(i1 - i0, 0)} samples; "
                "at least 2 are needed"
            )
        return MeasuredRun(
            name=self.name,
            description=self.description,
            channels={k: a[i0:i1] for k, a in self.channels.items()},
            unknown_columns={k: a[i0:i1] for k, a in self.unknown_columns.items()},
            json_path=self.json_path,
            data_path=self.data_path,
        )

    def __repr__(self) -> str:
        """Return a short summary (no sample values)."""
        src = f", from {str(self.data_path)!r}" if self.data_path is not None else ""
        return (
            f"MeasuredRun({self.name!r}, {len(self)} samples, {self.duration_s:g} s, "
            f"channels={list(self.channels)}, unknown={list(self.unknown_columns)}{src})"
        )


# --------------------------------------------------------------------------------------------
# JSON description
# --------------------------------------------------------------------------------------------


def _read_json(path: Path) -> RunDescription:
    label = str(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{label}: description file not found") from None
    except OSError as e:
        raise InputError(f"{label}: cannot read description file ({e.strerror})") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise InputError(f"{label}: not UTF-8 (byte {e.start})") from None

    def pairs(items: list[tuple[str, Any]]) -> dict[str, Any]:
        d: dict[str, Any] = {}
        for k, v in items:
            if k in d:
                raise InputError(f"{label}: key {k!r} appears more than once")
            d[k] = v
        return d

    def no_constant(name: str) -> Any:
        raise InputError(f"{label}: {name} is not valid JSON (values must be finite numbers)")

    try:
        doc = json.loads(text, object_pairs_hook=pairs, parse_constant=no_constant)
    except json.JSONDecodeError as e:
        raise InputError(
            f"{label}: malformed JSON at line {e.lineno} column {e.colno}: {e.msg}"
        ) from None
    if not isinstance(doc, dict):
        raise InputError(f"{label}: must hold a JSON object, got {type(doc).__name__}")
    for k in doc:
        if k not in _TOP_KEYS:
            raise InputError(f"{label}: unknown key {k!r}; allowed: {', '.join(_TOP_KEYS)}")
    for k in _REQUIRED_TOP_KEYS:
        if k not in doc:
            raise InputError(f"{label}: required key {k!r} is missing")
    fmt = doc["format"]
    if fmt != FORMAT_ID:
        raise InputError(
            f"{label}: format: unknown format {fmt!r}; this reader reads {FORMAT_ID!r}"
        )

    rig_doc = doc.get("rig", {})
    if not isinstance(rig_doc, dict):
        raise InputError(f"{label}: rig: must be an object, got {rig_doc!r}")
    rig: dict[str, float] = {}
    for k, v in rig_doc.items():
        if k not in _RIG_KEYS:
            raise InputError(f"{label}: rig.{k}: unknown rig key; allowed: {', '.join(_RIG_KEYS)}")
        si_name, factor, lo, lo_incl = _RIG_KEYS[k]
        rig[si_name] = _check_number(f"{label}: rig.{k}", v, lo=lo, lo_inclusive=lo_incl) * factor

    init_doc = doc.get("initial", {})
    if not isinstance(init_doc, dict):
        raise InputError(f"{label}: initial: must be an object, got {init_doc!r}")
    for k in init_doc:
        if k not in _INITIAL_KEYS:
            raise InputError(
                f"{label}: initial.{k}: unknown key; allowed: {', '.join(_INITIAL_KEYS)}"
            )
    if "range" in init_doc:
        _check_number(f"{label}: initial.range", init_doc["range"], lo=0, hi=4, integer=True)
    if "direction" in init_doc and init_doc["direction"] not in _DIRECTIONS:
        raise InputError(
            f"{label}: initial.direction: must be one of {', '.join(_DIRECTIONS)}, "
            f"got {init_doc['direction']!r}"
        )
    if "istroke" in init_doc:
        _check_number(f"{label}: initial.istroke", init_doc["istroke"], lo=-1.0, hi=1.0)

    try:
        return RunDescription(
            experiment=doc["experiment"],
            sample_rate_hz=doc["sample_rate_hz"],
            description=doc.get("description", ""),
            rig=Rig(**rig),
            initial=InitialState(**init_doc),
            notes=doc.get("notes", ""),
        )
    except InputError as e:
        raise InputError(f"{label}: {e}") from None


def _description_doc(d: RunDescription) -> dict[str, Any]:
    rig: dict[str, float] = {}
    for key, (si_name, factor, _lo, _incl) in _RIG_KEYS.items():
        v = getattr(d.rig, si_name)
        if v is not None:
            rig[key] = float(_to_file_units(np.array([v]), factor)[0])
    initial = {k: getattr(d.initial, k) for k in _INITIAL_KEYS if getattr(d.initial, k) is not None}
    doc: dict[str, Any] = {
        "format": FORMAT_ID,
        "experiment": d.experiment,
        "description": d.description,
        "sample_rate_hz": d.sample_rate_hz,
    }
    if rig:
        doc["rig"] = rig
    if initial:
        doc["initial"] = initial
    doc["notes"] = d.notes
    return doc


# --------------------------------------------------------------------------------------------
# Data files: each reader returns (names, arrays in file units, row label); names are checked
# (duplicates, unit mismatches, time_s) before any value is converted.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class _Table:
    names: list[str]
    specs: list[ChannelSpec | None]
    unknown: list[str]
    arrays: list[NDArray[np.float64]]


def _first_non_numeric(cells: Iterable[object]) -> tuple[int, object] | None:
    for i, c in enumerate(cells):
        s = c.decode("utf-8", "replace") if isinstance(c, bytes) else c
        if not isinstance(s, str) or not _NUMBER_RE.fullmatch(s):
            return i, s
    return None


def _read_csv(path: Path) -> _Table:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    label = str(path)
    try:
        data = path.read_bytes()
    except OSError as e:
        raise InputError(f"{label}: cannot read data file ({e.strerror})") from None
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    if not data.strip():
        raise InputError(f"{label}: empty file (no header, no data)")
    for blank in (b"\n\n", b"\n\r\n"):
        pos = data.rstrip(b"\r\n").find(blank)
        if pos >= 0:
            line = data.count(b"\n", 0, pos) + 2
            raise InputError(f"{label}: line {line} is empty; blank lines are not allowed")
    if data.startswith(b"#"):
        raise InputError(f"{label}: line 1 is a '#' comment line; the format allows none")
    end = data.find(b"\n")
    header_bytes = data if end < 0 else data[:end]
    try:
        header_text = header_bytes.rstrip(b"\r").decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{label}: header (line 1) is not UTF-8") from None
    names = next(csv.reader([header_text]), [])
    if len(names) == 1 and any(sep in names[0] for sep in ";\t|"):
        raise InputError(
            f"{label}: header (line 1) {names[0][:40]!r}... is not comma-separated; the format "
            "separates columns with ','"
        )
    specs, unknown = _check_names(label, names)
    if b"\n#" in data:
        line = data.count(b"\n", 0, data.index(b"\n#") + 1) + 1
        raise InputError(
            f"{label}: line {line} starts with '#' (column {names[0]!r}): '#' comment lines "
            "are not allowed"
        )
    body = data.rstrip(b"\r\n") + b"\n"
    try:
        table = pacsv.read_csv(
            io.BytesIO(body),
            read_options=pacsv.ReadOptions(column_names=names, skip_rows=1),
            parse_options=pacsv.ParseOptions(delimiter=",", ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                column_types={n: pa.float64() for n in names},
                null_values=[""],
                strings_can_be_null=True,
                quoted_strings_can_be_null=True,
            ),
        )
    except pa.ArrowInvalid as e:
        _diagnose_csv(label, body, names, str(e))
        raise AssertionError("unreachable") from None  # _diagnose_csv always raises
    row = _row_label("csv")
    arrays: list[NDArray[np.float64]] = []
    for n in names:
        col = table.column(n)
        if col.null_count:
            i = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
            raise InputError(f"{label}: column {n!r}: empty cell at {row(i)}")
        arrays.append(np.asarray(col.to_numpy(), dtype=np.float64))
    return _Table(names=names, specs=specs, unknown=unknown, arrays=arrays)


def _diagnose_csv(label: str, body: bytes, names: list[str], arrow_msg: str) -> None:
    """Locate what Arrow refused, slowly, and raise one InputError naming line and column."""
    row = _row_label("csv")
    try:
        text = body.decode("utf-8")
    except UnicodeDecodeError as e:
        line_no = body.count(b"\n", 0, e.start) + 1
        line_start = body.rfind(b"\n", 0, e.start) + 1
        col = body.count(b",", line_start, e.start)
        where = f"column {names[col]!r}: " if col < len(names) else ""
        raise InputError(f"{label}: {where}line {line_no} is not valid UTF-8") from None
    reader = csv.reader(io.StringIO(text))
    next(reader, None)
    for i, cells in enumerate(reader):
        line = i + 2
        if not cells:
            raise InputError(f"{label}: line {line} is empty")
        if len(cells) != len(names):
            raise InputError(
                f"{label}: line {line} has {len(cells)} fields but the header has {len(names)}"
            )
        for name, cell in zip(names, cells, strict=True):
            if cell.strip() and not _NUMBER_RE.fullmatch(cell):
                raise InputError(f"{label}: column {name!r}: non-numeric cell {cell!r} at {row(i)}")
    m = re.search(r"column #(\d+)", arrow_msg)
    where = f"column {names[int(m.group(1))]!r}: " if m and int(m.group(1)) < len(names) else ""
    raise InputError(f"{label}: {where}cannot be parsed as numbers ({arrow_msg})")


def _read_parquet(path: Path) -> _Table:
    import pyarrow as pa
    import pyarrow.parquet as pq

    label = str(path)
    try:
        pfile = pq.ParquetFile(path)
    except (pa.ArrowException, OSError) as e:
        raise InputError(f"{label}: not a readable Parquet file ({e})") from None
    with pfile:
        names = [str(n) for n in pfile.schema_arrow.names]
        specs, unknown = _check_names(label, names)
        try:
            table = pfile.read()
        except (pa.ArrowException, OSError) as e:
            raise InputError(f"{label}: Parquet data cannot be read ({e})") from None
    row = _row_label("parquet")
    arrays: list[NDArray[np.float64]] = []
    for i_col, n in enumerate(names):
        col = table.column(i_col)
        typ = col.type
        if pa.types.is_string(typ) or pa.types.is_large_string(typ):
            cells = col.to_pylist()
            bad = _first_non_numeric(cells)
            if bad is None:
                raise InputError(
                    f"{label}: column {n!r}: stored as text ({typ}); numbers are required"
                )
            raise InputError(f"{label}: column {n!r}: non-numeric cell {bad[1]!r} at {row(bad[0])}")
        if not (pa.types.is_integer(typ) or pa.types.is_floating(typ)):
            raise InputError(f"{label}: column {n!r}: type {typ} is not numeric")
        if col.null_count:
            i = int(np.flatnonzero(col.is_null().to_numpy(zero_copy_only=False))[0])
            raise InputError(f"{label}: column {n!r}: missing value (null) at {row(i)}")
        arrays.append(np.asarray(col.to_numpy(), dtype=np.float64))
    return _Table(names=names, specs=specs, unknown=unknown, arrays=arrays)


def _import_asammdf() -> Any:
    try:
        import asammdf
    except ImportError as e:
        raise ImportError(
            'reading or writing MDF 4 (.mf4) runs needs asammdf: pip install "hmt-mj[mdf]"'
        ) from e
    return asammdf


def _read_mf4(path: Path) -> _Table:
    asammdf = _import_asammdf()
    label = str(path)
    try:
        mdf = asammdf.MDF(str(path))
    except Exception as e:  # asammdf raises many types for a bad file
        raise InputError(f"{label}: not a readable MDF 4 file ({e})") from None
    try:
        if not str(mdf.version).startswith("4"):
            raise InputError(f"{label}: MDF version {mdf.version}; MDF 4 is required")
        names: list[str] = []
        raw: list[Any] = []
        units: list[str] = []
        time_base: NDArray[np.float64] | None = None
        time_name: str | None = None
        for gi, group in enumerate(mdf.groups):
            chans = list(group.channels)
            if not chans:
                continue
            mi = mdf.masters_db.get(gi)
            if mi is None:
                raise InputError(
                    f"{label}: channel group {gi} has no master channel; 'time_s' must be the "
                    "master (time) channel of every group"
                )
            try:
                sigs = mdf.select([(None, gi, ci) for ci in range(len(chans))])
            except Exception as e:
                raise InputError(f"{label}: channel group {gi} cannot be read ({e})") from None
            master = chans[mi]
            if master.name == "time_s" and master.sync_type != 1:
                raise InputError(
                    f"{label}: column 'time_s': master channel of group {gi} is not "
                    f"time-synchronised (sync type {master.sync_type})"
                )
            t = np.asarray(sigs[mi].timestamps, dtype=np.float64)
            if time_base is None:
                time_base, time_name = t, master.name
                names.append(master.name)
                raw.append(sigs[mi].samples)
                units.append(sigs[mi].unit or "")
            elif (
                master.name != time_name
                or t.shape != time_base.shape
                or not np.array_equal(t, time_base, equal_nan=True)
            ):
                raise InputError(
                    f"{label}: channel group {gi} (master {master.name!r}, {t.shape[0]} samples) "
                    f"is not on the time base of the first group (master {time_name!r}, "
                    f"{time_base.shape[0]} samples); all channels must share one time_s"
                )
            for ci, sig in enumerate(sigs):
                if ci == mi:
                    continue
                names.append(chans[ci].name)
                raw.append(sig)
                units.append(sig.unit or "")
        if time_base is None:
            raise InputError(f"{label}: no channels (empty data); required column 'time_s'")
        specs, unknown = _check_names(label, names)
        row = _row_label("mf4")
        arrays: list[NDArray[np.float64]] = []
        for n, spec, item, unit in zip(names, specs, raw, units, strict=True):
            if spec is not None and unit and unit not in _UNITS[_suffix(spec)][4]:
                raise InputError(
                    f"{label}: column {n!r}: channel unit {unit!r} does not match the format "
                    f"(unit {spec.file_unit})"
                )
            sig_inval = getattr(item, "invalidation_bits", None)
            samples = item.samples if hasattr(item, "samples") else item
            samples = np.asarray(samples)
            if sig_inval is not None and np.any(sig_inval):
                i = int(np.argmax(np.asarray(sig_inval)))
                raise InputError(f"{label}: column {n!r}: sample marked invalid at {row(i)}")
            arrays.append(_mdf_samples(label, n, samples, row))
        return _Table(names=names, specs=specs, unknown=unknown, arrays=arrays)
    finally:
        mdf.close()


def _suffix(spec: ChannelSpec) -> str:
    return spec.column[len(spec.quantity) + 1 :]


def _mdf_samples(label: str, name: str, samples: np.ndarray, row: RowLabel) -> NDArray[np.float64]:
    if samples.ndim != 1:
        raise InputError(f"{label}: column {name!r}: array channel of shape {samples.shape}")
    kind = samples.dtype.kind
    if kind in "iuf":
        return np.asarray(samples, dtype=np.float64)
    if kind in "SUO":
        bad = _first_non_numeric(samples.tolist())
        if bad is None:
            raise InputError(
                f"{label}: column {name!r}: stored as text ({samples.dtype}); numbers are required"
            )
        raise InputError(f"{label}: column {name!r}: non-numeric cell {bad[1]!r} at {row(bad[0])}")
    raise InputError(f"{label}: column {name!r}: type {samples.dtype} is not numeric")


_READERS: dict[str, Callable[[Path], _Table]] = {
    "csv": _read_csv,
    "parquet": _read_parquet,
    "mf4": _read_mf4,
}


# --------------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------------


def _split_path(path: str | os.PathLike[str]) -> tuple[Path, str | None]:
    """Return (stem path, form or "json" named by the suffix, or None)."""
    p = Path(path)
    suffix = p.suffix[1:] if p.suffix else ""
    if suffix in FORMS or suffix == "json":
        return p.with_suffix(""), suffix
    return p, None


def load_run(path: str | os.PathLike[str]) -> MeasuredRun:
    """Read, validate and convert one measured run.

    Parameters
    ----------
    path : str or PathLike
        The run's stem (``bench/launch-15kph``), its ``.json``, or its data file. ``NAME.json``
        and exactly one of ``NAME.csv``, ``NAME.parquet``, ``NAME.mf4`` must exist.

    Returns
    -------
    MeasuredRun
        Channels in SI (see :data:`CHANNELS`), description with rig values in SI.

    Raises
    ------
    InputError
        For any file that cannot be used; the message names the file, the column or key, and
        what is wrong. Nothing is returned half-loaded.
    ImportError
        For an ``.mf4`` run when asammdf is not installed (extra ``hmt-mj[mdf]``).

    Warns
    -----
    UnknownColumnWarning
        Once per column the format does not define (kept in ``run.unknown_columns``).
    """
    stem, named = _split_path(path)
    json_path = stem.with_name(stem.name + ".json")
    if named in FORMS and not stem.with_name(f"{stem.name}.{named}").is_file():
        raise InputError(f"{stem.name}.{named}: data file not found (in {stem.parent})")
    if not json_path.is_file():
        raise InputError(f"{json_path}: description file not found")
    found = [f for f in FORMS if stem.with_name(f"{stem.name}.{f}").is_file()]
    if not found:
        tried = ", ".join(f"{stem.name}.{f}" for f in FORMS)
        raise InputError(f"{stem}: no data file found next to {json_path.name} (tried {tried})")
    if len(found) > 1:
        both = ", ".join(f"{stem.name}.{f}" for f in found)
        raise InputError(f"{stem}: ambiguous run, several data files exist: {both}; keep one")
    form = found[0]
    data_path = stem.with_name(f"{stem.name}.{form}")
    description = _read_json(json_path)
    table = _READERS[form](data_path)

    label = str(data_path)
    row = _row_label(form)
    known = [
        (spec, n, a)
        for n, spec, a in zip(table.names, table.specs, table.arrays, strict=True)
        if spec is not None
    ]
    n_rows = table.arrays[table.names.index("time_s")].shape[0]
    for n, a in zip(table.names, table.arrays, strict=True):
        if a.shape[0] != n_rows:
            raise InputError(f"{label}: column {n!r}: {a.shape[0]} samples, time_s has {n_rows}")
    _check_samples(
        label=label,
        columns=known,
        row=row,
        sample_rate_hz=description.sample_rate_hz,
        rate_label=str(json_path),
    )
    channels: dict[str, NDArray[np.float64]] = {}
    for spec, n, a in known:
        with np.errstate(over="ignore"):
            si = a * spec.factor if spec.factor != 1.0 else a
        over = ~np.isfinite(si)
        if over.any():
            i = int(np.argmax(over))
            raise InputError(
                f"{label}: column {n!r}: {_fmt(a[i])} {spec.file_unit} at {row(i)} overflows "
                f"when converted to {spec.si_unit}"
            )
        channels[spec.si_name] = si
    unknown = {
        n: a for n, a, s in zip(table.names, table.arrays, table.specs, strict=True) if s is None
    }
    run = MeasuredRun(
        name=stem.name,
        description=description,
        channels=channels,
        unknown_columns=unknown,
        json_path=json_path,
        data_path=data_path,
    )
    for n in table.unknown:
        warnings.warn(
            f"{label}: column {n!r} is not in the measurement format; kept in "
            "run.unknown_columns and ignored",
            UnknownColumnWarning,
            stacklevel=2,
        )
    return run


def _to_file_units(si: NDArray[np.float64], factor: float) -> NDArray[np.float64]:
    """Return file-unit values ``y`` with ``y * factor == si`` exactly wherever possible.

    Dividing by the factor can be one ulp off the value that reproduces ``si`` on reload;
    the neighbours are tried so that ``load_run(save_run(run))`` returns identical SI arrays.
    """
    if factor == 1.0:
        return si
    with np.errstate(over="ignore"):
        y = si / factor
    # Prefer the value with at most 15 significant digits (-1.7, not -1.6999999999999997)
    # where it reproduces si exactly: the files stay readable.
    with np.errstate(all="ignore"):
        mag = np.floor(np.log10(np.abs(y)))
        digits = np.clip(14.0 - np.where(np.isfinite(mag), mag, 0.0), -300.0, 300.0)
        scale = 10.0**digits
        short = np.round(y * scale) / scale
    ok = np.isfinite(short) & (short * factor == si)
    y = np.where(ok, short, y)
    for direction in (np.inf, -np.inf):
        off = y * factor != si
        if not off.any():
            break
        cand = np.nextafter(y[off], direction)
        hit = cand * factor == si[off]
        idx = np.flatnonzero(off)[hit]
        y[idx] = cand[hit]
    return y


def _file_columns(run: MeasuredRun) -> Iterator[tuple[str, ChannelSpec | None, NDArray[Any]]]:
    for si_name, a in run.channels.items():
        spec = _BY_SI[si_name]
        values: NDArray[Any] = _to_file_units(a, spec.factor)
        if not np.isfinite(values).all():
            i = int(np.argmax(~np.isfinite(values)))
            raise InputError(
                f"save_run: run {run.name!r}: channel {si_name!r}: {_fmt(a[i])} {spec.si_unit} "
                f"at row {i + 1} overflows in {spec.file_unit}"
            )
        if spec.valve:
            values = values.astype(np.uint8)
        yield spec.column, spec, values
    for n, a in run.unknown_columns.items():
        yield n, None, a


def _atomic_write(path: Path, write: Callable[[Path], None]) -> None:
    # The temporary name keeps the real suffix: asammdf replaces any other suffix by .mf4.
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.stem}.tmp", suffix=path.suffix, dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _write_csv(run: MeasuredRun, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.csv as pacsv

    cols = list(_file_columns(run))
    table = pa.table({n: v for n, _s, v in cols})
    buf = io.BytesIO()
    buf.write((",".join(n for n, _s, _v in cols) + "\n").encode("utf-8"))
    pacsv.write_csv(table, buf, pacsv.WriteOptions(include_header=False, quoting_style="none"))
    path.write_bytes(buf.getvalue())


def _write_parquet(run: MeasuredRun, path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({n: v for n, _s, v in _file_columns(run)})
    pq.write_table(table, path)


def _write_mf4(run: MeasuredRun, path: Path) -> None:
    asammdf = _import_asammdf()
    cols = list(_file_columns(run))
    t = run.time_s
    signals = [
        asammdf.Signal(
            np.ascontiguousarray(v),
            t,
            name=n,
            unit=_MDF_UNIT_OUT[_suffix(s)] if s is not None else "",
            comment=s.meaning if s is not None else "not in the measurement format",
            master_metadata=("time_s", 1),
        )
        for n, s, v in cols
        if n != "time_s"
    ]
    if not signals:
        raise InputError(f"{path}: an MDF 4 run needs at least one channel besides time_s")
    mdf = asammdf.MDF(version="4.10")
    try:
        mdf.append(signals, comment=f"{FORMAT_ID} run {run.name}", common_timebase=True)
        written = Path(mdf.save(str(path), overwrite=True))
        if written.resolve() != path.resolve():
            raise RuntimeError(f"asammdf wrote {written} instead of {path}")
    finally:
        mdf.close()


_WRITERS: dict[str, Callable[[MeasuredRun, Path], None]] = {
    "csv": _write_csv,
    "parquet": _write_parquet,
    "mf4": _write_mf4,
}


def save_run(
    run: MeasuredRun, path: str | os.PathLike[str], form: Form = "csv"
) -> tuple[Path, Path]:
    """Write a run in the measurement format (file-edge units), plus its ``NAME.json``.

    SI channels are converted back to r/min, bar, N·m; valve commands are written as integers;
    unknown columns are written as they are. Each file is written to a temporary name and then
    renamed into place.

    For a run that was loaded from a file, :func:`load_run` of the result returns identical
    arrays, in every form. For SI values made in memory, a converted channel comes back within
    1 ulp: not every double in Pa is ``x * BAR_TO_PA`` for a double ``x`` in bar.

    Parameters
    ----------
    run : MeasuredRun
        The run to write.
    path : str or PathLike
        Stem of the files, or the ``.json``, or the data file of the chosen form.
    form : {"csv", "parquet", "mf4"}
        Data-file form.

    Returns
    -------
    (Path, Path)
        The JSON path and the data path.

    Raises
    ------
    InputError
        For an unknown form, a suffix that contradicts it, or when a data file of another form
        already exists for the stem (the run would become ambiguous).
    """
    if form not in FORMS:
        raise InputError(f"save_run: form {form!r} is unknown; use one of {', '.join(FORMS)}")
    if not isinstance(run, MeasuredRun):
        raise InputError(f"save_run: run must be a MeasuredRun, got {type(run).__name__}")
    stem, named = _split_path(path)
    if named is not None and named not in ("json", form):
        raise InputError(f"save_run: {path}: suffix .{named} contradicts form {form!r}")
    others = [f for f in FORMS if f != form and stem.with_name(f"{stem.name}.{f}").exists()]
    if others:
        raise InputError(
            f"save_run: {stem}.{others[0]} exists; writing {stem.name}.{form} would make the "
            "run ambiguous"
        )
    json_path = stem.with_name(stem.name + ".json")
    data_path = stem.with_name(f"{stem.name}.{form}")
    writer = _WRITERS[form]
    _atomic_write(data_path, lambda p: writer(run, p))
    text = json.dumps(_description_doc(run.description), indent=2, ensure_ascii=False) + "\n"
    _atomic_write(json_path, lambda p: p.write_text(text, encoding="utf-8"))
    return json_path, data_path
