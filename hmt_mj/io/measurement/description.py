"""The run's description, ``NAME.json``: Rig, InitialState, RunDescription, and their JSON form.

The description carries the format identifier, the experiment, the sampling rate, what the bench
operator declares about the hardware (:class:`Rig`, in SI) and the state at ``time_s = 0``
(:class:`InitialState`). :func:`_read_json` reads it strictly (an unknown key is refused, never
ignored); :func:`_description_doc` writes it back in file units.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hmt_mj.errors import InputError
from hmt_mj.io.measurement.channels import _to_file_units
from hmt_mj.units import BAR_TO_PA, RPM_TO_RAD_S

__all__ = ["FORMAT_ID", "InitialState", "Rig", "RunDescription"]

FORMAT_ID: str = "hmt-measurement/1"
"""The only ``format`` value the reader accepts."""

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
