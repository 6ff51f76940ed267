"""A measured run: its files, the checks every sample passes, and :class:`MeasuredRun`.

A run is ``NAME.json`` plus exactly one data file in one of :data:`FORMS`. Whatever the form,
and for a run built in memory too, the samples go through :func:`_check_samples`: time finite
and strictly increasing, every known channel finite, valve commands exactly 0 or 1, every
value within its channel's physical range plus sensor margin (:data:`~.channels.CHANNELS`),
and the declared sampling rate consistent with the time column.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from hmt_mj.errors import InputError
from hmt_mj.io.measurement.channels import (
    _BY_COLUMN,
    _BY_SI,
    _TIME,
    CHANNELS,
    ChannelSpec,
    Role,
    _classify,
)
from hmt_mj.io.measurement.description import RunDescription, _check_number, _check_str

__all__ = ["FORMS", "MeasuredRun"]

# --------------------------------------------------------------------------------------------
# A run's files
# --------------------------------------------------------------------------------------------

Form = Literal["csv", "parquet", "mf4"]
FORMS: tuple[Form, ...] = ("csv", "parquet", "mf4")
"""Data-file forms, which are also the file suffixes (``NAME.csv``, ...)."""


def _split_path(path: str | os.PathLike[str]) -> tuple[Path, str | None]:
    """Return (stem path, form or "json" named by the suffix, or None)."""
    p = Path(path)
    suffix = p.suffix[1:] if p.suffix else ""
    if suffix in FORMS or suffix == "json":
        return p.with_suffix(""), suffix
    return p, None


def _import_asammdf() -> Any:
    """Return the optional asammdf module (MDF 4 form), or raise naming the extra."""
    try:
        import asammdf
    except ImportError as e:
        raise ImportError(
            'reading or writing MDF 4 (.mf4) runs needs asammdf: pip install "hmt-mj[mdf]"'
        ) from e
    return asammdf


# --------------------------------------------------------------------------------------------
# Sample validation, shared by every form and by MeasuredRun itself
# --------------------------------------------------------------------------------------------

_RATE_TOLERANCE = 0.01
"""Largest relative difference between ``sample_rate_hz`` and 1 / median time step."""

RowLabel = Callable[[int], str]


def _row_label(form: str | None) -> RowLabel:
    """Return how a 0-based sample index is named in messages (CSV adds the file line)."""
    if form == "csv":
        return lambda i: f"row {i + 1} (line {i + 2})"
    return lambda i: f"row {i + 1}"


def _fmt(v: float) -> str:
    return repr(float(v))


def _range_text(lo: float | None, hi: float | None, unit: str) -> str:
    """Return ``-1 to 1`` / ``>= -1 bar`` for a range with optional ends."""
    u = "" if unit == "1" else f" {unit}"
    if lo is not None and hi is not None:
        return f"{lo:g} to {hi:g}{u}"
    if lo is not None:
        return f">= {lo:g}{u}"
    return f"<= {hi:g}{u}"


def _check_range(
    label: str, spec: ChannelSpec, shown: str, a: NDArray[np.float64], at: RowLabel, si: bool
) -> None:
    """Refuse the first sample beyond the channel's physical range plus its sensor margin."""
    if spec.physical_min is None and spec.physical_max is None:
        return
    f = spec.factor if si else 1.0
    unit = spec.si_unit if si else spec.file_unit

    def scaled(v: float | None) -> float | None:
        return None if v is None else v * f

    lo, hi = scaled(spec.accepted_min), scaled(spec.accepted_max)
    bad = np.zeros(a.shape, dtype=bool)
    if lo is not None:
        bad |= a < lo
    if hi is not None:
        bad |= a > hi
    if not bad.any():
        return
    i = int(np.argmax(bad))
    u = "" if unit == "1" else f" {unit}"
    physical = _range_text(scaled(spec.physical_min), scaled(spec.physical_max), unit)
    margin = f"{spec.sensor_margin * f:g}{u}"
    raise InputError(
        f"{label}: column {shown!r}: {_fmt(a[i])}{u} at {at(i)} is outside what the channel can "
        f"physically be ({physical}; {spec.limits}) by more than the sensor margin of "
        f"{margin}; accepted: {_range_text(lo, hi, unit)}"
    )


def _check_samples(
    *,
    label: str,
    columns: Iterable[tuple[ChannelSpec, str, NDArray[np.float64]]],
    row: RowLabel,
    sample_rate_hz: float,
    rate_label: str,
    si: bool,
) -> None:
    """Validate the known columns of one run.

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
    si : bool
        Whether the samples are in SI units (a :class:`MeasuredRun`) or in file units (a data
        file); only the physical-range check depends on it.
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
        _check_range(label, spec, shown, a, at, si)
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
            si=True,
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
