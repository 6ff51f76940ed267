"""The parameter set of the default rig: every physical number lives here once.

Each subsystem is a frozen, keyword-only dataclass. Every field is declared with
:func:`sourced`, which records its unit, where the value comes from and its physically valid
range. Values are SI inside (rad/s, N·m, Pa, m³, m³/rad, s); the field name carries the unit.

Sources are written as

* ``paper``: stated in the source paper (doi 10.1177/1687814016676943), as listed in
  ``PHYSICS.md`` §3.1;
* ``PHYSICS.md §3.3/§4 (assumed)``: a proposed value; the paper does not give it;
* ``derived: ...``: computed from other values, with the derivation.

A TOML file overrides values by section and field name::

    [clutch]
    mu = 0.11

    [hsu]
    leakage_m3_s_pa = 4e-12

An unknown section or key, a value of the wrong type or a physically invalid value is refused
with an :class:`~hmt_mj.errors.InputError` naming the file and the key.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from hmt_mj.errors import InputError
from hmt_mj.units import BAR_TO_PA, CC_PER_REV_TO_M3_RAD, L_TO_M3, MM_TO_M

PAPER = "paper (PHYSICS.md §3.1)"
ASSUMED = "PHYSICS.md §3.3 (assumed)"


def sourced(
    default: Any,
    source: str,
    unit: str,
    *,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    integer: bool = False,
) -> Any:
    """Declare a parameter field with its unit, source and valid range.

    Parameters
    ----------
    default
        The default value (SI).
    source
        Where the value comes from.
    unit
        The SI unit of the value, ``"1"`` for dimensionless.
    lo, hi
        Inclusive bounds of the physically valid range (``None``: unbounded).
    lo_open
        Whether ``lo`` itself is excluded (a strictly positive quantity).
    integer
        Whether the value must be a whole number (a teeth count).
    """
    meta = {"source": source, "unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open,
            "integer": integer}
    if isinstance(default, (list, tuple)):
        return field(default=tuple(default), metadata=meta)
    return field(default=default, metadata=meta)


class ParamsBase:
    """Validation shared by every parameter dataclass."""

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            _check_value(type(self).__name__, f, getattr(self, f.name))


def _check_value(owner: str, f: dataclasses.Field[Any], value: Any) -> None:
    meta = f.metadata
    if not meta:
        return
    values = value if isinstance(value, tuple) else (value,)
    for v in values:
        where = f"{owner}.{f.name}"
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{where}: expected a number, got {v!r}")
        if not math.isfinite(v):
            raise InputError(f"{where}: must be finite, got {v!r}")
        if meta["integer"] and float(v) != int(v):
            raise InputError(f"{where}: must be a whole number, got {v!r}")
        lo, hi = meta["lo"], meta["hi"]
        if lo is not None and (v < lo or (meta["lo_open"] and v == lo)):
            rel = ">" if meta["lo_open"] else ">="
            raise InputError(f"{where}: must be {rel} {lo} {meta['unit']}, got {v!r}")
        if hi is not None and v > hi:
            raise InputError(f"{where}: must be <= {hi} {meta['unit']}, got {v!r}")


@dataclass(frozen=True, kw_only=True)
class SimParams(ParamsBase):
    """Numerical settings of the simulation."""

    dt_s: float = sourced(
        1.25e-4, "chosen by convergence (docs/timestep.md, benchmarks/bench_timestep.py): the "
        "largest divisor of the 1 ms plant period that keeps every shift metric within 0.5 % "
        "of dt = 1e-4 and every constraint bound of the tests; 2e-4 moves three slip-energy/"
        "jerk metrics by 0.6-0.7 % and the gear-ratio error past 1e-6", "s", lo=1e-6, hi=1e-2)
    replay_dt_s: float = sourced(
        2.5e-4, "chosen by convergence (docs/timestep.md, benchmarks/bench_timestep.py): the "
        "timestep of bench replays (hmt-mj replay, calibrate, diagnose), the largest divisor "
        "of the 1 ms plant period that keeps every channel's replay residual RMS on the "
        "../shared/bench runs within 2 % of dt = 1e-4 (1.64 %; 5e-4 moves it 3.6 %); the "
        "declared calibration of bench-cases/none moves by at most 0.22 of a 95 % half-"
        "interval against dt_s = 1.25e-4", "s", lo=1e-6, hi=1e-2)
    noslip_iterations: int = sourced(
        5, "measured: without the noslip pass a locked clutch creeps at (1-dmax)·A·T·dt, "
        "1.9e-4 rad/s at 150 N·m and dt 2e-4; with 5 iterations it creeps < 1e-6 rad/s "
        "(tests/model/test_constraints.py)", "1", lo=0, hi=1000, integer=True)
    replay_noslip_iterations: int = sourced(
        0, "measured (benchmarks/bench_period.py, docs/timestep.md): the noslip pass of bench "
        "replays; without it every channel's replay residual RMS on the ../shared/bench and "
        "bench-cases/none sub-shift runs moves by at most 0.03 % (the locked-clutch creep it "
        "removes, ~1e-4 rad/s, is a thousandth of the 1 r/min speed sensor's noise) and a "
        "replay is about 12 % faster", "1", lo=0, hi=1000, integer=True)
    replay_stroke_cutoff_hz: float = sourced(
        0.0, "chosen: 0, a bench replay feeds the recorded valve command u_stroke through the "
        "plate's hysteresis and servo (the default); > 0, it imposes the measured istroke, "
        "zero-phase low-passed at this cutoff, as the HSU stroke (hmt-mj diagnose "
        "--measured-stroke; hmt_mj.diagnosis.replay.MEASURED_STROKE_CUTOFF_HZ: the open-loop "
        "plate drifts by up to 1.3e-3 over a run, and the leakage coefficient reads it, "
        "docs/diagnosis.md)", "Hz", lo=0.0, hi=100.0)
    plant_dt_s: float = sourced(
        1.0e-3, "chosen: update period of the Python-side plant (clutch hydraulics, swash-plate "
        "servo), a whole multiple of dt_s; PHYSICS.md §3.3 proposes 1 ms for the plant", "s",
        lo=1e-6, hi=1e-1)
    constraint_tc_steps: float = sourced(
        2.0, "MUJOCO_NOTES.md: solref time constant of 2·dt (the smallest MuJoCo accepts)", "1",
        lo=2.0, hi=100.0)
    constraint_impedance: float = sourced(
        0.9999, "MUJOCO_NOTES.md: solimp 0.9999 holds gear ratios to ~1e-8", "1",
        lo=0.9, hi=0.9999)


@dataclass(frozen=True, kw_only=True)
class GearParams(ParamsBase):
    """Teeth counts and fixed ratios of the gear train (PHYSICS.md §1.2, §3.3, §4).

    Ratios ``i_range*`` are clutch-shaft speed ÷ sub-shift output speed; ``i_ep`` is pump speed ÷
    input speed and ``i_mr`` ring speed ÷ motor speed.
    """

    z_s1: int = sourced(40, ASSUMED, "1", lo=1, integer=True)
    z_p1: int = sourced(20, ASSUMED, "1", lo=1, integer=True)
    z_r: int = sourced(80, ASSUMED, "1", lo=1, integer=True)
    z_s2: int = sourced(30, ASSUMED, "1", lo=1, integer=True)
    z_p2: int = sourced(30, ASSUMED, "1", lo=1, integer=True)
    i_ep: float = sourced(1.25, ASSUMED + ": 2000 r/min engine -> 2500 r/min pump", "1",
                          lo=0.0, lo_open=True)
    i_mr: float = sourced(
        -0.5 / (0.87 * 1.25),
        "derived: carrier at rest at istroke 0.87 (paper) needs w_R = -(z_s1/z_r)·w_e = "
        "i_mr·0.87·i_ep·w_e, so i_mr = -0.5/(0.87·1.25) = -0.4598 (PHYSICS.md §3.3)", "1")
    i_range1: float = sourced(1.619, "PHYSICS.md §3.3/§4 (assumed; SR 0.0171 at -0.72)", "1",
                              lo=0.0, lo_open=True)
    i_range2: float = sourced(3.697, "PHYSICS.md §3.3/§4 (assumed; line 2 meets line 1 at -0.72)",
                              "1", lo=0.0, lo_open=True)
    i_range3: float = sourced(0.709, "PHYSICS.md §3.3/§4 (assumed; line 3 meets line 2 at +0.03)",
                              "1", lo=0.0, lo_open=True)
    i_range4: float = sourced(1.619, "PHYSICS.md §3.3/§4 (assumed; same step as 1-2)", "1",
                              lo=0.0, lo_open=True)

    @property
    def a(self) -> float:
        """Lever position of the ring, Z_S1/Z_R (PHYSICS.md §1.2)."""
        return self.z_s1 / self.z_r

    @property
    def q(self) -> float:
        """Lever position of S2, Z_S1·Z_P2/(Z_P1·Z_S2) (PHYSICS.md §1.2)."""
        return self.z_s1 * self.z_p2 / (self.z_p1 * self.z_s2)

    def i_range(self, k: int) -> float:
        """Ratio of range ``k`` (1–4): clutch-shaft speed ÷ sub-shift output speed."""
        if k not in (1, 2, 3, 4):
            raise InputError(f"range: must be 1, 2, 3 or 4, got {k!r}")
        return (self.i_range1, self.i_range2, self.i_range3, self.i_range4)[k - 1]


@dataclass(frozen=True, kw_only=True)
class InertiaParams(ParamsBase):
    """Rotational inertias of the shafts, each about its own axis.

    All assumed: PHYSICS.md §3.2 says the paper gives none. The vehicle's inertia is in
    :class:`VehicleParams`.
    """

    input_kgm2: float = sourced(
        0.05, ASSUMED + ": HMT input shaft with the sun S1 carrier hub, on the HMT side of the "
        "input torque sensor (the traction motor's rotor is DriveParams.rotor_inertia_kgm2; "
        "together 0.40 kg·m² as before)", "kg·m²", lo=0.0, lo_open=True)
    pump_kgm2: float = sourced(0.010, ASSUMED + ": 45 cm³/rev axial piston unit", "kg·m²",
                               lo=0.0, lo_open=True)
    motor_kgm2: float = sourced(0.010, ASSUMED + ": 45 cm³/rev axial piston unit", "kg·m²",
                                lo=0.0, lo_open=True)
    ring_kgm2: float = sourced(0.060, ASSUMED, "kg·m²", lo=0.0, lo_open=True)
    sun1_kgm2: float = sourced(0.015, ASSUMED, "kg·m²", lo=0.0, lo_open=True)
    carrier_kgm2: float = sourced(0.080, ASSUMED + ": carrier with stepped pinions", "kg·m²",
                                  lo=0.0, lo_open=True)
    sun2_kgm2: float = sourced(0.012, ASSUMED, "kg·m²", lo=0.0, lo_open=True)
    odd_shaft_kgm2: float = sourced(0.030, ASSUMED + ": CL1/CL3 shaft with clutch drums",
                                    "kg·m²", lo=0.0, lo_open=True)
    even_shaft_kgm2: float = sourced(0.030, ASSUMED + ": CL2/CL4 shaft with clutch drums",
                                     "kg·m²", lo=0.0, lo_open=True)
    subshift_out_kgm2: float = sourced(0.050, ASSUMED + ": sub-shift output with range gears",
                                       "kg·m²", lo=0.0, lo_open=True)
    hmt_out_kgm2: float = sourced(0.030, ASSUMED + ": HMT output shaft to the dynamometer",
                                  "kg·m²", lo=0.0, lo_open=True)


@dataclass(frozen=True, kw_only=True)
class HsuParams(ParamsBase):
    """Hydrostatic unit: variable pump, fixed motor, one high-pressure line (PHYSICS.md §1.1)."""

    disp_pump_max_m3_rad: float = sourced(
        45.0 * CC_PER_REV_TO_M3_RAD, ASSUMED + ": 45 cm³/rev", "m³/rad", lo=0.0, lo_open=True)
    disp_motor_m3_rad: float = sourced(
        45.0 * CC_PER_REV_TO_M3_RAD, ASSUMED + ": 45 cm³/rev, D_p,max = D_m since the pump-to-"
        "motor speed ratio spans ±1 (paper)", "m³/rad", lo=0.0, lo_open=True)
    line_volume_m3: float = sourced(0.1 * L_TO_M3, ASSUMED + ": 0.1 L, short lines of an "
                                    "integrated HSU", "m³", lo=0.0, lo_open=True)
    bulk_modulus_pa: float = sourced(1.2e9, ASSUMED + ": effective bulk modulus 1.2 GPa", "Pa",
                                     lo=0.0, lo_open=True)
    leakage_m3_s_pa: float = sourced(3.0e-12, ASSUMED + ": about 5 % leakage at 300 bar",
                                     "m³/(s·Pa)", lo=0.0)
    relief_pa: float = sourced(450.0 * BAR_TO_PA, "assumed: HSU high-pressure relief valve 450 bar",
                               "Pa", lo=0.0, lo_open=True)


@dataclass(frozen=True, kw_only=True)
class SwashParams(ParamsBase):
    """Swash-plate servo and its hysteresis (PHYSICS.md §1.4, §2.6).

    The modified Prandtl–Ishlinskii model maps the normalised valve command ``u`` to a static
    stroke; a second-order servo lag follows it.
    """

    servo_wn_rad_s: float = sourced(
        2.0 * math.pi * 6.0, "assumed: spring-centred servo piston, bandwidth about 6 Hz "
        "(PHYSICS.md §1.4 gives no time constant)", "rad/s", lo=0.0, lo_open=True)
    servo_zeta: float = sourced(0.8, "assumed: well-damped servo (PHYSICS.md §1.4)", "1",
                                lo=0.0, lo_open=True)
    mpi_r: tuple[float, ...] = sourced(
        (0.0, 0.01, 0.02, 0.03, 0.04), "PHYSICS.md §2.6 paper-like set (assumed)", "1", lo=0.0)
    mpi_w_h: tuple[float, ...] = sourced(
        (0.05, 0.10, 0.35, 0.35, 0.15), "PHYSICS.md §2.6 paper-like set (assumed)", "1")
    mpi_d: tuple[float, ...] = sourced(
        (-0.9, -0.012, 0.0, 0.012, 0.9), "PHYSICS.md §2.6 paper-like set (assumed)", "1")
    mpi_w_s: tuple[float, ...] = sourced(
        (-0.05, 0.85, 0.15, 0.85, -0.05), "PHYSICS.md §2.6 paper-like set (assumed)", "1")

    def __post_init__(self) -> None:
        super().__post_init__()
        if len(self.mpi_r) != len(self.mpi_w_h):
            raise InputError("swash.mpi_w_h: needs one weight per play threshold in swash.mpi_r")
        if len(self.mpi_d) != len(self.mpi_w_s):
            raise InputError("swash.mpi_w_s: needs one weight per dead-zone threshold in "
                             "swash.mpi_d")


@dataclass(frozen=True, kw_only=True)
class ClutchParams(ParamsBase):
    """Wet multi-plate clutch pack and its on/off valve (PHYSICS.md §1.6, §3.3).

    One pack design serves CL1–CL4 and FOR/REV. Torque capacity once the pack is clamped is
    N·μ·R_eff·A·(P − P_kiss) (PHYSICS.md eq. 22 on the net clamp pressure, §3.3).
    """

    faces: int = sourced(8, ASSUMED, "1", lo=1, integer=True)
    mu: float = sourced(0.10, ASSUMED + ": wet friction coefficient in oil", "1",
                        lo=0.0, lo_open=True, hi=1.0)
    r_outer_m: float = sourced(85.0 * MM_TO_M, ASSUMED, "m", lo=0.0, lo_open=True)
    r_inner_m: float = sourced(65.0 * MM_TO_M, ASSUMED, "m", lo=0.0, lo_open=True)
    piston_area_m2: float = sourced(
        math.pi * (0.090**2 - 0.060**2), ASSUMED + ": piston 90/60 mm, 141 cm²", "m²",
        lo=0.0, lo_open=True)
    spring_preload_pa: float = sourced(
        0.6 * BAR_TO_PA, ASSUMED + ": return spring preload 0.6-1.0 bar, the piston's pressure "
        "as it leaves its seat (the bench runs' fill plateau starts at about 0.7 bar)", "Pa",
        lo=0.0)
    kiss_pressure_pa: float = sourced(
        1.0 * BAR_TO_PA, "measured: the return spring's pressure at full stroke, the kissing "
        "point (the fill plateau of the bench runs rises to 0.92-0.98 bar before the kiss, "
        "shared/bench-cases/none/subshift-12-*; PHYSICS.md §3.3: preload 0.6-1.0 bar). Only the "
        "pressure above it clamps the plates (net clamp pressure P - P_kiss), and a dumping "
        "pack opens when it falls to it, a_dis·ln(20/1.0) = 0.218 s after its release", "Pa",
        lo=0.0)
    clearance_m: float = sourced(1.75 * MM_TO_M, ASSUMED + ": pack clearance 1.5-2 mm, fill "
                                 "volume about 25 cm³", "m", lo=0.0, lo_open=True)
    td_on_s: float = sourced(0.07, PAPER + ": on-coming valve delay (piston fill start)", "s",
                             lo=0.0)
    td_off_s: float = sourced(0.02, PAPER + ": off-going valve delay", "s", lo=0.0)
    fill_time_s: float = sourced(
        0.175, "measured: on the independent bench's labelled runs without line sag "
        "(shared/bench-cases/{none,clutch_drag,shaft_compliance,hsu_leak_growth}/subshift-12-*) "
        "the on-coming pressure leaves the return spring's plateau 0.241-0.249 s after the "
        "command: td_on 0.07 s + fill 0.175 s. The paper's bench runs (shared/bench/), which "
        "carry line sag, kiss at 0.27 s: the sagging line slows the orifice fill. (PHYSICS.md "
        "§1.6's t_S = 0.34 s is what the paper's t_delay pair implies through the gross law: "
        "the TCU's belief, TcuParams.kiss_time_s)", "s", lo=0.0, lo_open=True)
    a_dis_s: float = sourced(0.0728, "PHYSICS.md §3.3: 72.8 ms (derived there, §1.6, 0.08 s / "
                             "ln 3 from the paper's t_delay pair)", "s", lo=0.0, lo_open=True)
    a_eng_s: float = sourced(0.050, ASSUMED + ": engagement pressure rise time constant", "s",
                             lo=0.0, lo_open=True)
    ring_time_s: float = sourced(
        0.0, "measured: lag of the piston pressure behind the valve side's after the kissing "
        "point (a seal ring or plate compliance taking up the first clamp force would make it). "
        "None on the independent bench: on shared/bench-cases/none/subshift-12-* the on-coming "
        "pressure leaves the spring plateau with its full slope (P_l - P)/a_eng, 0.33-0.37 "
        "bar/ms, in the first millisecond, and the output torque ramps from the kiss with a "
        "kink; a 15 ms lag made the calibration move mu +15 % to make up for the slow start. "
        "Kept as a parameter for a pack whose pressure rounds off at the kiss", "s", lo=0.0)

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.r_inner_m >= self.r_outer_m:
            raise InputError("clutch.r_inner_m: must be smaller than clutch.r_outer_m")
        if self.spring_preload_pa > self.kiss_pressure_pa:
            raise InputError("clutch.spring_preload_pa: must not exceed clutch.kiss_pressure_pa "
                             "(the spring's pressure rises from its preload to the kiss)")

    @property
    def r_eff_m(self) -> float:
        """Effective friction radius 2(Ro³−Ri³)/(3(Ro²−Ri²)), uniform pressure (PHYSICS §1.6)."""
        ro, ri = self.r_outer_m, self.r_inner_m
        return 2.0 * (ro**3 - ri**3) / (3.0 * (ro**2 - ri**2))

    @property
    def fill_volume_m3(self) -> float:
        """Oil volume that fills the piston up to the kissing point, clearance·A, in m³."""
        return self.clearance_m * self.piston_area_m2

    @property
    def torque_per_pa(self) -> float:
        """Torque capacity per Pa of clamp pressure, N·μ·R_eff·A, in N·m/Pa."""
        return self.faces * self.mu * self.r_eff_m * self.piston_area_m2

    def capacity_nm(self, p_pa: Any) -> Any:
        """Torque capacity of a clamped pack at piston pressure ``p_pa``, N·m.

        ``N·μ·R_eff·A·max(P − P_kiss, 0)``: only the pressure above the return spring's preload
        clamps the plates (PHYSICS.md eq. 22 on the net clamp pressure, §3.3). Works on floats
        and arrays.
        """
        return self.torque_per_pa * np.maximum(np.asarray(p_pa) - self.kiss_pressure_pa, 0.0)


@dataclass(frozen=True, kw_only=True)
class SupplyParams(ParamsBase):
    """Clutch supply: a charge pump on the input shaft, a line volume and a relief valve."""

    line_pressure_pa: float = sourced(20.0 * BAR_TO_PA, PAPER + ": line pressure 20 bar", "Pa",
                                      lo=0.0, lo_open=True)
    pump_disp_m3_rad: float = sourced(
        16.0 * CC_PER_REV_TO_M3_RAD, "assumed: 16 cm³/rev charge pump on the input shaft", "m³/rad",
        lo=0.0, lo_open=True)
    line_volume_m3: float = sourced(0.5 * L_TO_M3, "assumed: 0.5 L of clutch supply lines",
                                    "m³", lo=0.0, lo_open=True)
    bulk_modulus_pa: float = sourced(1.0e9, "assumed: effective bulk modulus of the supply with "
                                     "some air", "Pa", lo=0.0, lo_open=True)
    relief_gain_m3_s_pa: float = sourced(
        2.0e-8, "assumed: relief-valve flow gain above its cracking pressure", "m³/(s·Pa)",
        lo=0.0, lo_open=True)


@dataclass(frozen=True, kw_only=True)
class DriveParams(ParamsBase):
    """The bench's traction motor: a PI speed loop with finite torque on the input shaft.

    The drive torque is ``k_v·(w_set − w) + k_i·∫(w_set − w) dt``, limited to ``torque_limit_nm``;
    the proportional part is a MuJoCo velocity actuator (every step), the integral is updated
    once per plant period (:func:`hmt_mj.sim.loop.simulate`).
    """

    speed_gain_nm_s_rad: float = sourced(
        50.0, "assumed: proportional gain of the speed loop; with integral_gain_nm_rad and the "
        "rotor a load step is recovered in about 60 ms without droop, as the input speed of "
        "the bench runs in shared/bench recovers after each sub-shift", "N·m·s/rad",
        lo=0.0, lo_open=True)
    integral_gain_nm_rad: float = sourced(
        1000.0, "assumed: integral gain of the speed loop (PI: no droop at steady state; 0 makes "
        "it proportional only); with the rotor and the HMT input about 7 Hz at a damping ratio "
        "about 1 (docs/diagnosis.md, the replay's drive)", "N·m/rad", lo=0.0)
    torque_limit_nm: float = sourced(1500.0, "assumed: traction motor peak torque", "N·m",
                                     lo=0.0, lo_open=True)
    rotor_inertia_kgm2: float = sourced(
        0.35, "assumed: traction motor's rotor, on the motor side of the input torque sensor "
        "(MEASUREMENT_FORMAT.md: the sensor sits on the input shaft between the rotor and the "
        "HMT); lumped with InertiaParams.input_kgm2 into the input joint", "kg·m²", lo=0.0)

    @property
    def droops(self) -> bool:
        """Whether the loop is proportional only (no integral): its speed droops by T/k_v."""
        return self.integral_gain_nm_rad == 0.0


@dataclass(frozen=True, kw_only=True)
class VehicleParams(ParamsBase):
    """The tractor the dynamometer emulates (PHYSICS.md §1.1 eq. 5, §3.3)."""

    mass_kg: float = sourced(3500.0, ASSUMED, "kg", lo=0.0, lo_open=True)
    tire_radius_m: float = sourced(0.75, ASSUMED, "m", lo=0.0, lo_open=True)
    final_drive_ratio: float = sourced(22.0, ASSUMED + ": i_FOR·i_RGs, bevel and final drive",
                                       "1", lo=0.0, lo_open=True)
    wheel_inertia_kgm2: float = sourced(0.0, "assumed: included in the mass", "kg·m²", lo=0.0)
    rig_inertia_scale: float = sourced(
        1.0, "assumed: 1, the dynamometer emulates exactly the vehicle inertia its run declares "
        "(`rig.vehicle_inertia_kgm2`); a real rig does so to within its own tolerance (INDEX.md "
        "of shared/bench-cases: J_veh_scale, 2-5 %), which a calibration may declare. A replay "
        "of a bench run emulates that run's declared inertia times this; a simulation of our "
        "own rig ignores it",
        "1", lo=0.0, lo_open=True)

    @property
    def inertia_at_output_kgm2(self) -> float:
        """Vehicle inertia referred to the HMT output, (J_wh + m·R²)/i², in kg·m².

        With the defaults this is 4.068 kg·m², the value the bench runs declare.
        """
        return (self.wheel_inertia_kgm2 + self.mass_kg * self.tire_radius_m**2) / (
            self.final_drive_ratio**2)

    def speed_kmh(self, w_out_rad_s: Any) -> Any:
        """Vehicle speed in km/h from the HMT output speed in rad/s."""
        return w_out_rad_s / self.final_drive_ratio * self.tire_radius_m * 3.6



# ---------------------------------------------------------------------------------------------
# Parameters of the physical effects (their physics: hmt_mj/plant/effects/NAME.py)
# ---------------------------------------------------------------------------------------------
# Each effect's parameters live here, with the nominal ones, so that one module validates
# every parameter and a parameter file's [effects.NAME] table is checked on loading; the
# effect's module (found by the same name) holds its physics and refers to its class here.

@dataclass(frozen=True, kw_only=True)
class DrivelineComplianceParams(ParamsBase):
    """Parameters of the compliant HMT output coupling."""

    stiffness_nm_rad: float = sourced(
        1.0e4, "PHYSICS.md §5 item 8 (assumed): bench output cardan shaft, torque flange and dyno "
        "coupling referred to the HMT output; mode sqrt(k/J_veh)/2π = 7.9 Hz",
        "N·m/rad", lo=0.0, lo_open=True)
    damping_ratio: float = sourced(
        0.05, "PHYSICS.md §5 item 8 (assumed): low end of the damping ratio 0.05-0.2",
        "1", lo=0.0, hi=2.0)

    def damping_nm_s_rad(self, vehicle_inertia_kgm2: float) -> float:
        """Damping c = 2ζ·sqrt(k·J_veh), N·m·s/rad."""
        return 2.0 * self.damping_ratio * math.sqrt(self.stiffness_nm_rad * vehicle_inertia_kgm2)


@dataclass(frozen=True, kw_only=True)
class GearBacklashParams(ParamsBase):
    """Parameters of the backlash in the HMT output coupling."""

    lash_rad: float = sourced(
        0.02, "PHYSICS.md §5 item 9 (assumed): total play of the final meshes and couplings seen "
        "from the HMT output (1.15°)", "rad", lo=0.0, hi=0.5)
    contact_stiffness_nm_rad: float = sourced(
        1.0e5, "PHYSICS.md §5 item 9 (assumed): mesh and shaft stiffness referred to the HMT "
        "output (contact mode 25 Hz on the vehicle inertia)", "N·m/rad", lo=0.0, lo_open=True)
    contact_damping_ratio: float = sourced(
        0.1, "PHYSICS.md §5 item 8 (assumed): damping ratio 0.05-0.2", "1", lo=0.0, hi=2.0)


@dataclass(frozen=True, kw_only=True)
class HsuLeakagePressureParams(ParamsBase):
    """Parameters of the pressure-dependent leakage coefficient."""

    p_ref_pa: float = sourced(
        200.0 * BAR_TO_PA, "PHYSICS.md §5 item 4 (assumed): pressure at which the leakage "
        "coefficient has doubled", "Pa", lo=0.0, lo_open=True)
    exponent: float = sourced(
        1.0, "PHYSICS.md §5 item 4 (assumed): 1 = linear growth C_L0·(1 + |ΔP|/p_ref)",
        "1", lo=0.0, lo_open=True, hi=4.0)

    def factor(self, dp_pa: float) -> float:
        """C_L(ΔP)/C_L0 for a pressure difference ``dp_pa`` (Pa)."""
        return 1.0 + (abs(dp_pa) / self.p_ref_pa) ** self.exponent


@dataclass(frozen=True, kw_only=True)
class LineSagParams(ParamsBase):
    """Parameters of the flow-limited clutch supply and the lubrication circuit A."""

    plateau_pressure_pa: float = sourced(
        5.0 * BAR_TO_PA, "PHYSICS.md §3.3 P_SV (assumed); shared/bench/INDEX.md: ~5 bar plateau "
        "after the kissing point", "Pa", lo=0.0)
    supply_flow_m3_s: float = sourced(
        124.0e-6, "PHYSICS.md §5 item 1 (assumed): flow left for the clutch line after the "
        "priority consumers; sag p_nom·(q/q_fill)² = 15.4 bar as on the bench (19.6 -> 15.4 "
        "bar), with the nominal fill flow q_fill = 24.7 cm³ / 0.175 s = 141 cm³/s (the bench's "
        "sagging fill is 0.199/0.175 = 1.14 = sqrt(20/15.4) times slower, consistent)",
        "m³/s", lo=0.0, lo_open=True)
    lube_fill_volume_m3: float = sourced(
        18.6e-6, "PHYSICS.md §5 item 2 (assumed): circuit A volume; plateau V_A/q = 0.15 s (bench "
        "~0.15 s, PHYSICS.md 0.1-0.2 s)", "m³", lo=0.0)


@dataclass(frozen=True, kw_only=True)
class OpenClutchDragParams(ParamsBase):
    """Parameters of the open-pack drag."""

    drag_nm_s_rad: float = sourced(
        0.086, "PHYSICS.md §5 item 10 (estimate, assumed): 4.5/13.6/27 N·m at 500/1500/3000 r/min "
        "of slip, torque and slip referred to the sub-shift output (the form the independent "
        "bench declares its drag in, shared/bench-cases/INDEX.md)", "N·m·s/rad", lo=0.0)


@dataclass(frozen=True, kw_only=True)
class SensorLagParams(ParamsBase):
    """Dead time and first-order time constant per sensor group."""

    torque_dead_time_s: float = sourced(
        0.001, "PHYSICS.md §5 item 17 (assumed): one DAQ sample at 1 kHz", "s", lo=0.0, hi=1.0)
    torque_time_constant_s: float = sourced(
        0.005, "PHYSICS.md §5 item 17 (assumed): torque-sensor amplifier low-pass, about 32 Hz",
        "s", lo=0.0, hi=1.0)
    speed_dead_time_s: float = sourced(
        0.010, "PHYSICS.md §5 item 17 (assumed): speed calculated over a 10 ms pulse-count "
        "window, published one window late", "s", lo=0.0, hi=1.0)
    speed_time_constant_s: float = sourced(
        0.0, "PHYSICS.md §5 item 17 (assumed): none by default", "s", lo=0.0, hi=1.0)
    pressure_dead_time_s: float = sourced(
        0.0, "PHYSICS.md §5 item 17 (assumed): none by default", "s", lo=0.0, hi=1.0)
    pressure_time_constant_s: float = sourced(
        0.0, "PHYSICS.md §5 item 17 (assumed): none by default", "s", lo=0.0, hi=1.0)
    stroke_dead_time_s: float = sourced(
        0.0, "PHYSICS.md §5 item 17 (assumed): none by default", "s", lo=0.0, hi=1.0)
    stroke_time_constant_s: float = sourced(
        0.0, "PHYSICS.md §5 item 17 (assumed): none by default", "s", lo=0.0, hi=1.0)


@dataclass(frozen=True, kw_only=True)
class SlipFrictionParams(ParamsBase):
    """Parameters of the slip-speed dependent friction coefficient."""

    static_ratio: float = sourced(
        1.3, "PHYSICS.md §5 item 11 (assumed): μ_s/μ_k of wet paper-based pairs 1.1-1.4",
        "1", lo=0.0, lo_open=True, hi=3.0)
    stribeck_speed_rad_s: float = sourced(
        2.0, "PHYSICS.md §5 item 11 (assumed): Stribeck speed 0.15 m/s at R_eff 75 mm (0.05-0.5 "
        "m/s)", "rad/s", lo=0.0, lo_open=True)
    slope_per_rad_s: float = sourced(
        0.0, "PHYSICS.md §5 item 11 (assumed): relative μ-v slope of the hydrodynamic part, none "
        "by default", "1/(rad/s)", lo=-0.1, hi=0.1)

    def mu_ratio(self, v_rad_s: float) -> float:
        """μ(v)/μ_k at pack slip speed ``v_rad_s`` (rad/s)."""
        v = abs(v_rad_s)
        return max(0.0, 1.0 + (self.static_ratio - 1.0) * math.exp(-v / self.stribeck_speed_rad_s)
                   + self.slope_per_rad_s * v)


@dataclass(frozen=True, kw_only=True)
class SwashRateLimitParams(ParamsBase):
    """Stroke-rate bounds of the servo."""

    rate_up_1_s: float = sourced(
        2.0, "PHYSICS.md §5 item 12 (assumed): servo flow 12 cm³/s with A_pis 4 cm², x_max 15 mm "
        "(§1.4)", "1/s", lo=0.0, lo_open=True)
    rate_down_1_s: float = sourced(
        2.0, "PHYSICS.md §5 item 12 (assumed): same as up (symmetric) by default",
        "1/s", lo=0.0, lo_open=True)


EFFECT_PARAMS: Mapping[str, type[ParamsBase]] = MappingProxyType({
    "driveline_compliance": DrivelineComplianceParams,
    "gear_backlash": GearBacklashParams,
    "hsu_leakage_pressure": HsuLeakagePressureParams,
    "line_sag": LineSagParams,
    "open_clutch_drag": OpenClutchDragParams,
    "sensor_lag": SensorLagParams,
    "slip_friction": SlipFrictionParams,
    "swash_rate_limit": SwashRateLimitParams,
})
"""Effect name -> its parameter class (the name of its module in :mod:`hmt_mj.plant.effects`)."""


def validate_effect(name: str, values: Mapping[str, Any],
                    origin: str = "effects") -> dict[str, Any]:
    """Check one ``[effects.NAME]`` table; returns the validated values (``enabled`` included).

    Raises
    ------
    InputError
        Naming the file, effect and key for an unknown effect or key, a wrong type or an invalid
        value.
    """
    if name not in EFFECT_PARAMS:
        raise InputError(f"{origin}: unknown effect [effects.{name}]; known: "
                         f"{', '.join(sorted(EFFECT_PARAMS))}")
    cls = EFFECT_PARAMS[name]
    if not isinstance(values, Mapping):
        raise InputError(f"{origin}: [effects.{name}] must be a table of key = value")
    vals = dict(values)
    enabled = vals.pop("enabled", True)
    if not isinstance(enabled, bool):
        raise InputError(f"{origin}: effects.{name}.enabled: expected true or false, got "
                         f"{enabled!r}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    for key in vals:
        if key not in fields:
            raise InputError(f"{origin}: effects.{name}.{key}: unknown key; known keys: "
                             f"{', '.join(fields)}")
    try:
        cls(**vals)
    except InputError as exc:
        raise InputError(f"{origin}: effects.{name}.{str(exc).split('.', 1)[-1]}") from None
    except TypeError as exc:
        raise InputError(f"{origin}: [effects.{name}]: {exc}") from None
    return {"enabled": enabled, **vals}


@dataclass(frozen=True, kw_only=True)
class TcuParams(ParamsBase):
    """The paper's TCU's model of its clutches: the constants of its torque balance and hold.

    The paper computes the off-going delay from its eqs (23)–(25), which carry the gross
    capacity law N·μ·R_eff·A·P. Its two published delays (0.11 s at 100 N·m, 0.19 s at
    300 N·m) fix that balance's two constants (PHYSICS.md §1.6): the dump time constant and the
    on-coming kissing time; its eq. (26) and published 1–2 stroke hold fix the time it allows
    the off-going pack to open. They are the TCU's calibration, what the controller believes; the
    plant has its own (:class:`ClutchParams`: the net clamp law, its measured fill). The valve
    delays, the pack's capacity and its spring preload are the design's, read from
    :class:`ClutchParams` and :class:`SupplyParams` (``controllers/shift.py``).
    """

    kiss_time_s: float = sourced(
        0.3366, "derived: PHYSICS.md §1.6, t_S = t_delay + td_off + a_dis·ln(T_cap/T_load) "
        "through the paper's t_delay pair with a_dis 72.8 ms and T_cap 1706.5 N·m", "s",
        lo=0.0, lo_open=True)
    a_dis_s: float = sourced(0.0728, "derived: PHYSICS.md §1.6, 0.08 s / ln 3 from the paper's "
                             "t_delay pair", "s", lo=0.0, lo_open=True)
    t_zero_s: float = sourced(
        0.29, "derived: paper eq. (26), t_stroke_d = t_delay + td_off + t_zero with its 1-2 "
        "stroke hold 0.42 s, delay 0.11 s and td_off 0.02 s (PHYSICS.md §1.6: implied t_zero "
        "0.25-0.32 s)", "s", lo=0.0)
    kiss_detect_ratio: float = sourced(
        0.9, "assumed: the launch TCU's leakage correction stops following the pressure when "
        "the on-coming pressure reaches this share of the spring preload (the fill's pressure "
        "rises to the preload at the kiss; 0.9 is about one TCU period before it)", "1",
        lo=0.0, lo_open=True, hi=1.0)


@dataclass(frozen=True, kw_only=True)
class PreloadParams(ParamsBase):
    """The pre-loading TCU's constants (``controllers/preload.py``; not the paper's TCU).

    During the clutch overlap the stroke moves to the point at which the locked HSU holds the
    pressure of the range being engaged, and the off-going clutch is released once the
    pressure is there. Its hold and its stroke control are the paper's.
    """

    capacity_factor: float = sourced(
        2.0, "chosen: the stroke moves once the on-coming pack's capacity (from its measured "
        "pressure) is this multiple of the load observer's torque: the pack must hold the "
        "tie-up's torque while the HSU's pressure changes; at the clamp's 22 N·m/ms it is 5-10 "
        "ms after the kiss at 120 N·m; 1.5-3 moved the worst-rig floor by < 0.001 in a first "
        "tuning grid (docs/preload.md)", "1", lo=1.0)
    release_tolerance: float = sourced(
        0.10, "chosen: the off-going valve opens once the HSU pressure is within this share of "
        "its swing (pre-shift to predicted post-shift) of the predicted value", "1",
        lo=0.0, lo_open=True, hi=1.0)
    release_timeout_s: float = sourced(
        0.30, "chosen: at the latest this long after the paper's balance time the off-going "
        "valve opens whatever the pressure (the nominal shifts release 0.19-0.21 s after it)",
        "s", lo=0.0)
    kiss_match: float = sourced(
        0.9, "tuned: examples/preload-tuning.toml (hmt-mj sweep, 30 candidates x 12 rigs, the "
        "largest worst-rig torque floor over the candidate and its grid neighbours, ties by "
        "peak-to-peak; docs/preload.md): share of the way from the leakage-corrected hold to "
        "the measured zero-slip point of the on-coming pack; 0.6-0.9 give the same floor "
        "(0.940-0.942) and 0.9 the smallest peak-to-peak, full matching with the 0.2 s ramp "
        "falls to 0.65", "1", lo=0.0, hi=1.0)
    rejoin_rate_kmh_s: float = sourced(
        0.45, "chosen on the deceleration 12 -> 2 km/h (docs/preload.md): the largest torque "
        "floor at which the vehicle still ends on the target (0.3 km/h/s: floors 0.661/0.669 "
        "but 3.09 km/h at the end; 0.45: 0.653/0.666 and 2.00; 0.6: 0.645/0.647): after the "
        "stroke hold a gap the vehicle must lose speed to close closes at this rate on top of "
        "the target's own; the paper's TCU closes it at up to 1.5 km/h/s, whose extra "
        "deceleration takes 0.27 × load per km/h/s off the output torque at 120 N·m",
        "km/h/s", lo=0.0, lo_open=True)
    kiss_match_ramp_s: float = sourced(
        0.15, "tuned: examples/preload-tuning.toml (of 0.15, 0.2 s; docs/preload.md): the "
        "kiss-matching stroke is ramped in over this time from the command (a step of the stroke "
        "steps the vehicle's speed and its inertia torque rings the driveline); it must end "
        "before the kiss (0.245 s after the command on the nominal clutch)", "s",
        lo=0.0, lo_open=True)
    pressure_ki_1_s: float = sourced(
        10.0, "chosen: integral gain on the HSU pressure error during the overlap, 1/s (the "
        "pre-load point's feed-forward rests on the leakage coefficient; ±20 % of it moves the "
        "held pressure by ∓17-20 %); 10/s settles in about 0.1 s against the locked HSU's "
        "V/(β·C_L) = 28 ms (docs/preload.md)", "1/s", lo=0.0)
    arrival_accel_kmh_s: float = sourced(
        0.025, "tuned: examples/preload-tuning.toml (of 0.025, 0.05, 0.1 km/h/s; docs/preload.md): "
        "the speed reference's acceleration left when it reaches the synchronous speed and the "
        "shift is commanded (the reference approaches the shift point instead of running into "
        "the stroke limit): the stroke hold then stops the vehicle from this acceleration, not "
        "from the launch's 1 km/h/s, and the inertia torque it removes no longer rings the "
        "driveline", "km/h/s", lo=0.0, lo_open=True)


MESH = ("assumed: one external spur/helical mesh at load, 0.98-0.995 (typical range for "
        "ground, oil-lubricated gears, e.g. Niemann/Winter, Maschinenelemente II; ISO/TR 14179)")


@dataclass(frozen=True, kw_only=True)
class LossParams(ParamsBase):
    """Mechanical losses of the nominal model (PHYSICS.md eqs (1)–(5) and §5 item 6).

    They are declared physics, always on (:mod:`hmt_mj.plant.losses` puts each into MuJoCo):

    * the HSU's mechanical-hydraulic efficiencies η_pm, η_mm (eqs (2), (4)), applied by the
      direction of power flow: a unit that pumps needs ``|T_ideal|/η`` on its shaft, one that
      motors delivers ``η·|T_ideal|``; the loss always takes power out;
    * gear-mesh efficiencies of the input→pump gear (η_ep, eq. (1)), motor→ring gear (η_mR,
      eq. (4)), each mesh of the compound planetary (S1–P1, R–P1, S2–P2, on the speed relative
      to the carrier), the range gears and the FOR/REV gears (REV through an idler: two meshes);
    * viscous drag (bearings, seals, churning; joint damping) on every shaft;
    * the charge pump driven by the input shaft, ``D_cp·p_line/η_cp``
      (its displacement is :attr:`SupplyParams.pump_disp_m3_rad`).

    The final reductions i_FOR·i_RGs (bevel and final drive) lie beyond the HMT output, where
    the dynamometer loads the bench: the load and inertia it emulates are referred to the HMT
    output, so their efficiency is part of that load, not of the rig.
    """

    hsu_pump_eta_hm: float = sourced(
        0.94, "PHYSICS.md §3.3: η_pm 0.93-0.95 (assumed: mid value)", "1", lo=0.80, hi=1.0)
    hsu_motor_eta_hm: float = sourced(
        0.94, "PHYSICS.md §3.3: η_mm 0.93-0.95 (assumed: mid value)", "1", lo=0.80, hi=1.0)
    mesh_eta_ep: float = sourced(0.99, MESH + "; input -> pump gear e_p", "1", lo=0.9, hi=1.0)
    mesh_eta_mr: float = sourced(0.99, MESH + "; motor -> ring gear m_R", "1", lo=0.9, hi=1.0)
    mesh_eta_planetary: float = sourced(
        0.99, MESH + "; each planetary mesh (S1-P1, R-P1, S2-P2), on the speed relative to the "
        "carrier", "1", lo=0.9, hi=1.0)
    mesh_eta_range: float = sourced(0.99, MESH + "; range gear of CL1-CL4", "1", lo=0.9, hi=1.0)
    mesh_eta_direction: float = sourced(
        0.99, MESH + "; FOR gear pair (REV: two meshes through the idler)", "1", lo=0.9, hi=1.0)
    drag_input_nm_s_rad: float = sourced(
        0.003, "assumed: input shaft bearings and seal plus the sun S1, about 0.5 N·m at "
        "1600 r/min (rolling-bearing drag torques 0.05-0.3 N·m each at this speed, SKF "
        "friction model orders of magnitude)", "N·m·s/rad", lo=0.0, hi=0.05)
    drag_pump_nm_s_rad: float = sourced(
        0.005, "assumed: axial piston unit's viscous (barrel/case-oil) drag, about 1 N·m at "
        "2000 r/min, i.e. a no-load torque of ~1 % of the 45 cm³/rev unit's rated torque",
        "N·m·s/rad", lo=0.0, hi=0.05)
    drag_motor_nm_s_rad: float = sourced(
        0.005, "assumed: as the pump (same 45 cm³/rev unit)", "N·m·s/rad", lo=0.0, hi=0.05)
    drag_gear_shaft_nm_s_rad: float = sourced(
        0.002, "assumed: bearings and oil churning of each other gear shaft (ring, carrier, "
        "S2, clutch shafts, sub-shift and HMT output), about 0.2-0.6 N·m at 100-300 rad/s",
        "N·m·s/rad", lo=0.0, hi=0.05)
    charge_pump_eta_hm: float = sourced(
        0.85, "assumed: hydro-mechanical efficiency of a gear-type charge pump, 0.8-0.9",
        "1", lo=0.5, hi=1.0)

    @property
    def clutch_load_factor(self) -> float:
        """Range-clutch torque per output torque, ``1/(η_range·η_FOR)``: the gears between."""
        return 1.0 / (self.mesh_eta_range * self.mesh_eta_direction)


@dataclass(frozen=True, kw_only=True)
class Params:
    """The complete, resolved parameter set of one rig."""

    sim: SimParams = field(default_factory=SimParams)
    gears: GearParams = field(default_factory=GearParams)
    inertia: InertiaParams = field(default_factory=InertiaParams)
    hsu: HsuParams = field(default_factory=HsuParams)
    swash: SwashParams = field(default_factory=SwashParams)
    clutch: ClutchParams = field(default_factory=ClutchParams)
    supply: SupplyParams = field(default_factory=SupplyParams)
    drive: DriveParams = field(default_factory=DriveParams)
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    losses: LossParams = field(default_factory=LossParams)
    tcu: TcuParams = field(default_factory=TcuParams)
    preload: PreloadParams = field(default_factory=PreloadParams)
    effects: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    """Physical effects switched on (``[effects.NAME]`` tables, see :mod:`hmt_mj.plant.effects`);
    empty for the nominal model."""

    def replace(self, overrides: dict[str, dict[str, Any]], *, origin: str = "overrides") -> Params:
        """Return a copy with ``{section: {field: value}}`` applied, validated.

        Parameters
        ----------
        overrides
            Values by section and field name, SI units.
        origin
            Name of where the overrides came from, used in error messages (a file name).
        """
        if not isinstance(overrides, dict):
            raise InputError(f"{origin}: expected a table of sections, got {type(overrides)}")
        sections = {f.name: f for f in dataclasses.fields(self)}
        new: dict[str, Any] = {}
        for sec_name, values in overrides.items():
            if sec_name == "effects":
                if not isinstance(values, dict):
                    raise InputError(f"{origin}: [effects] must hold [effects.NAME] tables")
                eff = {k: dict(v) for k, v in self.effects.items()}
                for name, vals in values.items():
                    eff[name] = validate_effect(name, vals, origin)
                new["effects"] = MappingProxyType(eff)
                continue
            if sec_name not in sections:
                raise InputError(f"{origin}: unknown section [{sec_name}]; known: "
                                 f"{', '.join(sections)}")
            if not isinstance(values, dict):
                raise InputError(f"{origin}: [{sec_name}] must be a table of key = value")
            current = getattr(self, sec_name)
            fields = {f.name: f for f in dataclasses.fields(current)}
            kwargs: dict[str, Any] = {}
            for key, value in values.items():
                where = f"{origin}: {sec_name}.{key}"
                if key not in fields:
                    raise InputError(f"{where}: unknown key; known keys of [{sec_name}]: "
                                     f"{', '.join(fields)}")
                default = getattr(current, key)
                kwargs[key] = _coerce(where, default, value)
            try:
                new[sec_name] = dataclasses.replace(current, **kwargs)
            except InputError as exc:
                raise InputError(f"{origin}: {sec_name}.{str(exc).split('.', 1)[-1]}") from None
        return dataclasses.replace(self, **new)

    def to_dict(self) -> dict[str, dict[str, dict[str, Any]]]:
        """Every parameter with its value, unit and source, by section."""
        out: dict[str, dict[str, dict[str, Any]]] = {}
        for sec in dataclasses.fields(self):
            if sec.name == "effects":
                out["effects"] = {k: dict(v) for k, v in self.effects.items()}
                continue
            obj = getattr(self, sec.name)
            out[sec.name] = {
                f.name: {"value": list(v) if isinstance(v := getattr(obj, f.name), tuple) else v,
                         "unit": f.metadata["unit"], "source": f.metadata["source"]}
                for f in dataclasses.fields(obj)
            }
        return out


def _coerce(where: str, default: Any, value: Any) -> Any:
    """Check a TOML value against the type of the default it replaces."""
    if isinstance(default, tuple):
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise InputError(f"{where}: expected an array of numbers, got {value!r}")
        return tuple(float(v) for v in value)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise InputError(f"{where}: expected a number, got {type(value).__name__} {value!r}")
    if isinstance(default, int) and not isinstance(default, bool):
        if float(value) != int(value):
            raise InputError(f"{where}: must be a whole number, got {value!r}")
        return int(value)
    return float(value)


def load_params(path: str | Path | None = None, base: Params | None = None) -> Params:
    """Resolve the parameter set: the defaults, overridden by a TOML file if given.

    Parameters
    ----------
    path
        A TOML file of overrides, or ``None`` for the defaults.
    base
        The set to override (default: the default rig).

    Raises
    ------
    InputError
        If the file is missing, is not valid TOML, or holds an unknown section or key, a value
        of the wrong type or a physically invalid value. The message names the file and key.
    """
    base = base or Params()
    if path is None:
        return base
    return base.replace(read_toml(path, "parameter file"), origin=str(Path(path)))


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The TOML document at ``path``; ``what`` names it in the error (``"parameter file"``).

    Raises
    ------
    InputError
        Naming the file if it cannot be read or is not valid TOML.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror})") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None




# ---------------------------------------------------------------------------------------------
# Parameter paths: one parameter by a dotted name (calibration, sweeps, diagnosis)
# ---------------------------------------------------------------------------------------------
# ``section.field`` names a nominal parameter (``clutch.mu``), ``effects.NAME.field`` an effect's
# (``effects.line_sag.supply_flow_m3_s``) and ``effects.NAME.enabled`` whether it is on.

_ENABLED_META: Mapping[str, Any] = MappingProxyType(
    {"source": "switch", "unit": "", "lo": None, "hi": None, "lo_open": False, "integer": False})


def path_field(path: str, params: Params | None = None, *,
               where: str = "params") -> tuple[Any, Mapping[str, Any]]:
    """The value of parameter ``path`` in ``params`` (default: the default set) and its metadata.

    The metadata is the field's ``source``, ``unit``, ``lo``, ``hi``, ``lo_open``, ``integer``
    (:func:`sourced`). An effect parameter that the set does not override has its default value.

    Raises
    ------
    InputError
        ``where``, then what is wrong with the path: not a known section, field or effect.
    """
    p = params if params is not None else Params()
    parts = path.split(".")
    sections = [f.name for f in dataclasses.fields(Params) if f.name != "effects"]
    if parts[0] == "effects":
        if len(parts) != 3:
            raise InputError(f"{where}: {path!r}: an effect parameter path is effects.NAME.key")
        name, key = parts[1], parts[2]
        if name not in EFFECT_PARAMS:
            raise InputError(f"{where}: unknown effect {name!r} in {path!r}; known: "
                             f"{', '.join(sorted(EFFECT_PARAMS))}")
        table = p.effects.get(name, {})
        if key == "enabled":
            return bool(table.get("enabled", False)), _ENABLED_META
        fields = {f.name: f for f in dataclasses.fields(EFFECT_PARAMS[name])}
        if key not in fields:
            raise InputError(f"{where}: unknown key of effect {name!r}: {key!r}; known: enabled, "
                             f"{', '.join(fields)}")
        f = fields[key]
        return table.get(key, f.default), f.metadata
    if len(parts) != 2 or parts[0] not in sections:
        raise InputError(f"{where}: unknown parameter path {path!r}; a path is section.field "
                         f"with a section among {', '.join(sections)}, or effects.NAME.key")
    sec = getattr(p, parts[0])
    fields = {f.name: f for f in dataclasses.fields(sec)}
    if parts[1] not in fields:
        raise InputError(f"{where}: unknown key of [{parts[0]}]: {parts[1]!r}; known: "
                         f"{', '.join(fields)}")
    return getattr(sec, parts[1]), fields[parts[1]].metadata


def get_path(params: Params, path: str, *, where: str = "params") -> Any:
    """The value of parameter ``path`` (SI) in ``params`` (:func:`path_field`)."""
    return path_field(path, params, where=where)[0]


def coerce_path_value(path: str, value: Any, *, where: str = "params") -> Any:
    """Type-check ``value`` for parameter ``path`` (by the type of its default); returns it.

    Ranges are checked when the value is applied (:func:`with_paths`); this only refuses what
    cannot be the parameter at all: a string for a number, a fraction for a whole number, a
    number for a switch.
    """
    default, _meta = path_field(path, None, where=where)
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise InputError(f"{where}: expected true or false, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(f"{where}: expected a number, got {value!r}")
    if not math.isfinite(value):
        raise InputError(f"{where}: must be finite, got {value!r}")
    return _coerce(where, default, value)


def with_paths(params: Params, values: Mapping[str, Any], *, enable: tuple[str, ...] = (),
               origin: str = "params") -> Params:
    """``params`` with ``values`` (parameter paths → SI values) applied and validated.

    An effect parameter switches its effect on (its table keeps the values already set) unless
    the same ``values`` set ``effects.NAME.enabled``; the effects named in ``enable`` are
    switched on too.

    Raises
    ------
    InputError
        Naming ``origin`` and the parameter for an unknown path or an invalid value.
    """
    over: dict[str, dict[str, Any]] = {}
    eff: dict[str, dict[str, Any]] = {}
    explicit: set[str] = set()
    for name in enable:
        path_field(f"effects.{name}.enabled", params, where=origin)
        eff.setdefault(name, dict(params.effects.get(name, {})))
    for path, v in values.items():
        path_field(path, params, where=origin)
        parts = path.split(".")
        if parts[0] == "effects":
            tab = eff.setdefault(parts[1], dict(params.effects.get(parts[1], {})))
            tab[parts[2]] = v
            if parts[2] == "enabled":
                explicit.add(parts[1])
        else:
            over.setdefault(parts[0], {})[parts[1]] = v
    for name, tab in eff.items():
        if name not in explicit:
            tab["enabled"] = True
    if eff:
        over["effects"] = eff
    return params.replace(over, origin=origin) if over else params
