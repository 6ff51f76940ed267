"""Unit conversions used at the edges (tables, files, Rerun paths).

Inside hmt-mj everything is SI: rad/s, N·m, Pa, m³, m³/rad, s. Test engineers read r/min, bar,
cm³/rev and km/h: those appear only at the edges, converted with these named constants.
"""

from __future__ import annotations

import math

RPM_TO_RAD_S: float = 2.0 * math.pi / 60.0
"""Multiply r/min by this to get rad/s."""
RAD_S_TO_RPM: float = 60.0 / (2.0 * math.pi)
"""Multiply rad/s by this to get r/min."""
BAR_TO_PA: float = 1.0e5
"""Multiply bar by this to get Pa."""
PA_TO_BAR: float = 1.0e-5
"""Multiply Pa by this to get bar."""
MPA_TO_PA: float = 1.0e6
"""Multiply MPa by this to get Pa (MuJoCo activations carry pressure in MPa)."""
CC_PER_REV_TO_M3_RAD: float = 1.0e-6 / (2.0 * math.pi)
"""Multiply cm³/rev by this to get m³/rad."""
KMH_TO_M_S: float = 1.0 / 3.6
"""Multiply km/h by this to get m/s."""
M_S_TO_KMH: float = 3.6
"""Multiply m/s by this to get km/h."""
L_TO_M3: float = 1.0e-3
"""Multiply litres by this to get m³."""
CM2_TO_M2: float = 1.0e-4
"""Multiply cm² by this to get m²."""
MM_TO_M: float = 1.0e-3
"""Multiply mm by this to get m."""

DISPLAY_UNITS: tuple[tuple[str, str, str, float, str], ...] = (
    # (SI name suffix, SI unit, display unit, SI -> display factor, display name suffix)
    ("_rad_s", "rad/s", "r/min", RAD_S_TO_RPM, "_rpm"),
    ("_pa", "Pa", "bar", PA_TO_BAR, "_bar"),
    ("_m_s", "m/s", "km/h", M_S_TO_KMH, "_kmh"),
    ("_nm", "N·m", "N·m", 1.0, "_nm"),
)
"""The one table of how an SI quantity is shown to a test engineer (tables, reports, Rerun)."""


def display_unit(name: str) -> tuple[float, str]:
    """Factor and unit in which the SI signal ``name`` is shown, by its unit suffix.

    ``p_cl1_pa`` → ``(1e-5, "bar")``; a name without a known suffix → ``(1.0, "")``.
    """
    for suffix, _si, unit, factor, _new in DISPLAY_UNITS:
        if name.endswith(suffix):
            return factor, unit
    return 1.0, ""


def display_of_si_unit(si_unit: str) -> tuple[float, str]:
    """Factor and display unit for an SI unit (``"Pa"`` → ``(1e-5, "bar")``); others unchanged."""
    for _suffix, si, unit, factor, _new in DISPLAY_UNITS:
        if si_unit == si:
            return factor, unit
    return 1.0, si_unit


def display_name(name: str) -> tuple[str, float]:
    """The display name of SI signal ``name`` and its factor (``w_out_rad_s`` → ``w_out_rpm``)."""
    for suffix, _si, _unit, factor, new in DISPLAY_UNITS:
        if name.endswith(suffix):
            return name[: -len(suffix)] + new, factor
    return name, 1.0
