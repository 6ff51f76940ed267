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
