"""The channel table: the ONE place that maps file columns to SI names, units, factors and ranges.

:data:`CHANNELS` lists the columns of ``MEASUREMENT_FORMAT.md`` with their unit at the file edge,
their SI name and factor, their role (bench input or sensor output) and the range of values the
channel can physically take. This module also classifies a column name (known, unit mismatch,
unknown) and converts SI values back to file units exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from hmt_mj.errors import InputError
from hmt_mj.units import BAR_TO_PA, RPM_TO_RAD_S

__all__ = [
    "CHANNELS",
    "NORMALISED_SENSOR_MARGIN",
    "PRESSURE_SENSOR_MARGIN_BAR",
    "VACUUM_GAUGE_BAR",
    "ChannelSpec",
    "output_si_name",
]

Role = Literal["time", "input", "output"]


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
    physical_min, physical_max : float or None
        What the channel can physically be, in file units; None where physics gives no hard
        bound (speeds and torques of either sign, a pressure difference).
    sensor_margin : float
        How far beyond ``physical_min`` / ``physical_max`` a sensor (offset, noise, calibration)
        may still read, file units. A sample beyond the margin is refused.
    limits : str
        Why the range is what it is, or why there is none.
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
    physical_min: float | None = None
    physical_max: float | None = None
    sensor_margin: float = 0.0
    limits: str

    @property
    def accepted_min(self) -> float | None:
        """Smallest value a file may hold, file units (``physical_min - sensor_margin``)."""
        return None if self.physical_min is None else self.physical_min - self.sensor_margin

    @property
    def accepted_max(self) -> float | None:
        """Largest value a file may hold, file units (``physical_max + sensor_margin``)."""
        return None if self.physical_max is None else self.physical_max + self.sensor_margin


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

# --------------------------------------------------------------------------------------------
# Physical ranges. Only where physics gives a hard bound; each with its reason.
# --------------------------------------------------------------------------------------------

NORMALISED_SENSOR_MARGIN: float = 0.05
"""Sensor margin of a channel normalised to -1..1, as a fraction of its span (2): 0.1.

The format normalises stroke and stroke commands to -1..1 (``MEASUREMENT_FORMAT.md``), so
-1 and 1 are the swash plate's end stops. A position sensor's offset and gain error and a
command's calibration are a few per mille to 1 % of span; 5 % leaves room for a badly
calibrated rig while refusing a wrongly scaled column (per cent, degrees, mm). The bench runs
reach ±1 (commands) and ±0.967 (measured stroke)."""

VACUUM_GAUGE_BAR: float = -1.0
"""Lowest gauge pressure there is, bar: absolute vacuum at about 1 bar ambient.

A gauge pressure is absolute minus ambient, and absolute pressure cannot be negative: the
reading cannot go below minus the ambient pressure (-1.013 bar at standard atmosphere; the
sensor margin covers the difference). No upper bound: it is set by relief valves, not by
physics."""

PRESSURE_SENSOR_MARGIN_BAR: float = 0.5
"""Sensor margin of a gauge pressure channel, bar: refused below -1.5 bar.

0.5 bar is 1 % of the full scale of a 50 bar transducer, the class that reads a 20 bar clutch
circuit, and covers the ambient pressure above 1 bar. The bench runs reach -0.24 bar (a
vented clutch's offset)."""

_NORMALISED = {
    "physical_min": -1.0,
    "physical_max": 1.0,
    "sensor_margin": NORMALISED_SENSOR_MARGIN * 2.0,
}
_GAUGE = {"physical_min": VACUUM_GAUGE_BAR, "sensor_margin": PRESSURE_SENSOR_MARGIN_BAR}
_VALVE = {"physical_min": 0.0, "physical_max": 1.0}

_STROKE_WHY = "normalised by MEASUREMENT_FORMAT.md; -1 and 1 are the swash plate's end stops"
_STROKE_CMD_WHY = "a stroke reference, normalised like the stroke (MEASUREMENT_FORMAT.md)"
_VALVE_CMD_WHY = "normalised by MEASUREMENT_FORMAT.md; -1 and 1 are the valve fully open"
_GAUGE_WHY = "a gauge pressure cannot be below absolute vacuum; no upper bound"
_VALVE_WHY = "on/off command: exactly 0 or 1 (the valve check)"
_NO_BOUND_SPEED = "no physical bound: either sign; the top speed is the machine's, not physics'"
_NO_BOUND_TORQUE = "no physical bound: either sign; the largest is the machine's rating"


def _spec(
    quantity: str,
    suffix: str,
    role: Role,
    meaning: str,
    limits: str,
    *,
    valve: bool = False,
    physical_min: float | None = None,
    physical_max: float | None = None,
    sensor_margin: float = 0.0,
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
        physical_min=physical_min,
        physical_max=physical_max,
        sensor_margin=sensor_margin,
        limits=limits,
    )


def _valve(quantity: str, meaning: str) -> ChannelSpec:
    return _spec(quantity, "", "input", meaning, _VALVE_WHY, valve=True, **_VALVE)


def _gauge(quantity: str, meaning: str) -> ChannelSpec:
    return _spec(quantity, "bar", "output", meaning, _GAUGE_WHY, **_GAUGE)


CHANNELS: tuple[ChannelSpec, ...] = (
    _spec(
        "time", "s", "time", "time since the start of the run",
        "no bound on the values; strictly increasing (the time check)",
    ),
    # Inputs: what the bench imposed.
    _spec(
        "w_in", "rpm", "input", "HMT input-shaft speed, held by the traction motor",
        _NO_BOUND_SPEED,
    ),
    _spec(
        "tq_load", "nm", "input", "dynamometer load torque at the HMT output (set point)",
        _NO_BOUND_TORQUE,
    ),
    _spec(
        "u_stroke", "", "input", "swash-plate valve command, normalised to -1..1",
        _VALVE_CMD_WHY, **_NORMALISED,
    ),
    _spec(
        "istroke_cmd", "", "input", "stroke reference given to the stroke controller",
        _STROKE_CMD_WHY, **_NORMALISED,
    ),
    _valve("cmd_cl1", "on/off valve command of range clutch CL1"),
    _valve("cmd_cl2", "on/off valve command of range clutch CL2"),
    _valve("cmd_cl3", "on/off valve command of range clutch CL3"),
    _valve("cmd_cl4", "on/off valve command of range clutch CL4"),
    _valve("cmd_for", "on/off valve command of the forward clutch"),
    _valve("cmd_rev", "on/off valve command of the reverse clutch"),
    # Outputs: what the sensors measured.
    _spec(
        "istroke", "", "output", "measured HSU stroke (swash-plate position), -1..1",
        _STROKE_WHY, **_NORMALISED,
    ),
    _gauge("p_cl1", "range-clutch CL1 piston pressure"),
    _gauge("p_cl2", "range-clutch CL2 piston pressure"),
    _gauge("p_cl3", "range-clutch CL3 piston pressure"),
    _gauge("p_cl4", "range-clutch CL4 piston pressure"),
    _gauge("p_for", "forward-clutch pressure"),
    _gauge("p_rev", "reverse-clutch pressure"),
    _gauge("p_line", "line (supply) pressure of the clutch circuit"),
    _spec(
        "p_hsu", "bar", "output", "HSU pressure difference, port A minus port B",
        "no physical bound: a difference of two port pressures, of either sign",
    ),
    _spec(
        "tq_out", "nm", "output", "HMT output torque (output-shaft torque sensor)",
        _NO_BOUND_TORQUE,
    ),
    _spec("w_out", "rpm", "output", "HMT output-shaft speed", _NO_BOUND_SPEED),
    _spec(
        "tq_in", "nm", "output", "HMT input torque (input-shaft torque sensor)",
        _NO_BOUND_TORQUE,
    ),
    _spec("w_motor", "rpm", "output", "HSU motor speed", _NO_BOUND_SPEED),
)
"""The measurement format's columns, in file order: file name -> SI name, unit, factor, role,
physical range."""

_BY_COLUMN: dict[str, ChannelSpec] = {s.column: s for s in CHANNELS}
_BY_SI: dict[str, ChannelSpec] = {s.si_name: s for s in CHANNELS}
_BY_QUANTITY: dict[str, ChannelSpec] = {s.quantity: s for s in CHANNELS}
_QUANTITIES_LONGEST_FIRST: tuple[str, ...] = tuple(sorted(_BY_QUANTITY, key=len, reverse=True))
_TIME = _BY_COLUMN["time_s"]


def output_si_name(name: str, label: str) -> str:
    """Return the SI name of the measured output ``name``.

    ``name`` is its file column (``w_out_rpm``) or its SI name (``w_out_rad_s``); anything else
    is refused with a message that starts with ``label``.
    """
    spec = _BY_COLUMN.get(name) or _BY_SI.get(name)
    if spec is not None and spec.role == "output":
        return spec.si_name
    what = ("is not a channel of the measurement format" if spec is None
            else f"is a{'n' if spec.role == 'input' else ''} {spec.role} channel, not a measured "
                 "output")
    outs = ", ".join(s.column for s in CHANNELS if s.role == "output")
    raise InputError(f"{label}: {name!r} {what}; the outputs are {outs} (or their SI names)")


def _suffix(spec: ChannelSpec) -> str:
    """Return the file-unit suffix of ``spec`` (``rpm``; empty if dimensionless)."""
    return spec.column[len(spec.quantity) + 1 :]


# --------------------------------------------------------------------------------------------
# Column names
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# SI -> file units
# --------------------------------------------------------------------------------------------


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
