"""HSU volumetric leakage growing with pressure (PHYSICS.md §5 item 4).

Physics
-------
The nominal HSU leaks C_L0·ΔP (laminar gap flow, C_L0 = ``hsu.leakage_m3_s_pa``). The gaps of
an axial piston unit (piston/bore, slipper/swash plate, barrel/valve plate) open as the parts
deform under pressure, so the leakage coefficient grows with the load:

    C_L(ΔP) = C_L0 · (1 + (|ΔP| / p_ref)^n)          (p_ref: C_L doubles there; n = 1 linear)

The leak joint ``hsu_leak`` of the model carries the leakage flow as its speed (cm³/s) with
damping 1/C_L (MPa·s/cm³): each plant period this effect writes

    model.dof_damping[leak] = (1/C_L0) / (1 + (|ΔP|/p_ref)^n)

from the HSU pressure of the last step. ``implicitfast`` treats the joint damping implicitly, so
the change is stable at any value; the leak joint's mass (set for a one-step time constant at
C_L0) gives a time constant of (1 + (|ΔP|/p_ref)^n) steps, still much faster than anything else.

Residual signature
------------------
At steady state the motor turns slower than the nominal model by the extra leakage,

    Δω_m = −(C_L(ΔP) − C_L0)·ΔP / D_m          (``w_motor_rad_s``; sign of ΔP)

quadratic in ΔP for n = 1 (the nominal residual −C_L0·ΔP/D_m is linear), so the stroke error
"follows the load" more than linearly (``istroke`` in closed loop, ``w_out_rad_s`` at a fixed
stroke); the sync stroke moves at a sub-shift where ΔP swaps side (§5 item 5).

Parameters and sources
----------------------
``p_ref_pa`` 200 bar and ``exponent`` 1: assumed (PHYSICS.md §5 item 4: leakage rising with
pressure): the leakage coefficient doubles at 200 bar, i.e. about 5 % volumetric loss at
300 bar becomes 12 %, typical of the efficiency maps of axial piston units.

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): 0.42 µs of
Python at dt=1e-3 s, 0.52 µs at 5e-4 s (the HSU pressure, a power and one damping write);
``mj_step`` −0.06 and −0.22 µs per step, within the noise.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from hmt_mj.params import HsuLeakagePressureParams
from hmt_mj.plant.effects import Effect, register


@register
class HsuLeakagePressure(Effect):
    """Leakage coefficient C_L0·(1 + (|ΔP|/p_ref)^n), written to the leak joint's damping."""

    name: ClassVar[str] = "hsu_leakage_pressure"
    Params: ClassVar[type] = HsuLeakagePressureParams
    outputs: ClassVar[tuple[str, ...]] = ("w_motor_rad_s", "w_out_rad_s", "istroke", "p_hsu_pa")
    fit_params: ClassVar[tuple[str, ...]] = ("p_ref_pa",)
    """Fitted in a diagnosis: ``p_ref`` alone (with the exponent it is an ill-conditioned pair
    on one run: both set how fast the leakage grows over the ΔP range covered)."""

    @classmethod
    def compensated(cls, params: Any, runs: Any) -> dict[str, float]:
        """C_L0 = C_L / (1 + (ΔP_rms/p_ref)^n): the leakage of the runs' RMS HSU pressure kept.

        Without this effect a calibration raises the constant coefficient to the leakage of the
        runs' pressures (on ``bench-cases/hsu_leak_growth``: 3.72e-12 for a true C_L0 of
        3.12e-12). ``ΔP_rms`` is the RMS of the measured ``p_hsu_pa`` over every run that has it.
        """
        sq, n = 0.0, 0
        for r in runs:
            if r.has("p_hsu_pa"):
                v = np.asarray(r["p_hsu_pa"], dtype=float)
                sq += float(v @ v)
                n += v.size
        cl = params.hsu.leakage_m3_s_pa
        if n == 0 or cl <= 0.0:
            return {}
        p = cls.params_from(params.effects.get(cls.name, {}))
        return {"hsu.leakage_m3_s_pa": cl / p.factor(math.sqrt(sq / n))}

    def attach(self, plant: Any) -> None:
        """Keep the nominal damping 1/C_L0 of the leak joint (restored into the model here)."""
        self._dof = plant.ids.leak_dof
        self._damp = memoryview(plant.model.dof_damping)  # written every period from a float
        # the model may be reused: start from the nominal value, not from the last run's
        cl0 = plant.params.hsu.leakage_m3_s_pa
        self._b0 = 1.0 / (cl0 * 1e12) if cl0 > 0.0 else 0.0  # MPa·s/cm³ = 1/(C_L in cm³/s/MPa)
        self._damp[self._dof] = self._b0
        self._hsu = plant.hsu
        self._data = plant.data
        self._pref = self.p.p_ref_pa
        self._n = self.p.exponent

    def before_step(self, t_s: float, plant: Any) -> None:
        """Write 1/C_L(ΔP) into the leak joint's damping."""
        if self._b0 == 0.0:
            return  # an HSU without leakage has no leak path to widen
        dp = self._hsu.pressure_pa(self._data)
        self._damp[self._dof] = self._b0 / (1.0 + (abs(dp) / self._pref) ** self._n)
