"""Analytic kinematics of the HMT: shaft speeds, speed-ratio lines and synchronous points.

These closed forms (PHYSICS.md §1.3, §4) are the check on the MuJoCo model: a lossless,
incompressible HSU gives motor speed = istroke·(D_p/D_m)·pump speed, the Willis relations give
the carrier and S2, and a locked range clutch k gives the sub-shift output speed as clutch-shaft
speed ÷ i_k.

The speed ratio SR is wheel speed ÷ input speed (PHYSICS.md eqs. 10–11), with the final drive
``VehicleParams.final_drive_ratio`` between the HMT output and the wheel.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from hmt_mj.errors import InputError
from hmt_mj.params import Params
from hmt_mj.units import M_S_TO_KMH

ODD_RANGES = (1, 3)
EVEN_RANGES = (2, 4)


@dataclass(frozen=True, kw_only=True)
class ShaftSpeeds:
    """Speeds of every shaft, in rad/s, for one operating point."""

    input: Any
    sun1: Any
    pump: Any
    motor: Any
    ring: Any
    carrier: Any
    sun2: Any
    odd_shaft: Any
    even_shaft: Any
    subshift_out: Any
    hmt_out: Any
    vehicle: Any


def shaft_speeds(p: Params, w_in_rad_s: Any, istroke: Any, rng: int,
                 direction: int = 1, motor_slip_rad_s: Any = 0.0) -> ShaftSpeeds:
    """Speeds of every shaft with range ``rng`` engaged (0 for none).

    Parameters
    ----------
    p
        Parameter set.
    w_in_rad_s
        Input (engine-side) speed, rad/s.
    istroke
        HSU stroke, dimensionless in [-1, 1].
    rng
        Engaged range 1–4, or 0 (neutral: the sub-shift output and everything after it at rest).
    direction
        +1 forward (FOR engaged), -1 reverse (REV), 0 neutral.
    motor_slip_rad_s
        Motor speed lost to leakage (positive values slow the motor in the pump's direction),
        rad/s; 0 for the ideal HSU.
    """
    g, h = p.gears, p.hsu
    w_in = np.asarray(w_in_rad_s, dtype=float)
    s = np.asarray(istroke, dtype=float)
    w_pump = g.i_ep * w_in
    w_motor = s * h.disp_pump_max_m3_rad / h.disp_motor_m3_rad * w_pump - motor_slip_rad_s
    w_ring = g.i_mr * w_motor
    w_carrier = (g.z_s1 * w_in + g.z_r * w_ring) / (g.z_s1 + g.z_r)
    w_sun2 = w_carrier + g.q * (w_in - w_carrier)
    if rng == 0:
        w_sub = np.zeros_like(w_in * s)
    elif rng in ODD_RANGES:
        w_sub = w_carrier / g.i_range(rng)
    elif rng in EVEN_RANGES:
        w_sub = w_sun2 / g.i_range(rng)
    else:
        raise InputError(f"range: must be 0-4, got {rng!r}")
    if direction not in (-1, 0, 1):
        raise InputError(f"direction: must be +1, -1 or 0, got {direction!r}")
    w_out = direction * w_sub
    return ShaftSpeeds(input=w_in, sun1=w_in, pump=w_pump, motor=w_motor, ring=w_ring,
                       carrier=w_carrier, sun2=w_sun2, odd_shaft=w_carrier, even_shaft=w_sun2,
                       subshift_out=w_sub, hmt_out=w_out, vehicle=w_out)


def speed_ratio(p: Params, istroke: Any, rng: int) -> Any:
    """Speed ratio SR = wheel speed ÷ input speed in range ``rng`` (PHYSICS.md eqs. 8–11)."""
    sp = shaft_speeds(p, 1.0, istroke, rng)
    return sp.subshift_out / p.vehicle.final_drive_ratio


def zero_stroke_odd(p: Params) -> float:
    """The stroke at which every odd range has zero output speed (the carrier at rest).

    PHYSICS.md §1.3: s0_C, 0.87 in the paper.
    """
    g, h = p.gears, p.hsu
    # carrier = 0  <=>  z_s1 + z_r·i_mr·s·(D_p/D_m)·i_ep = 0
    return -g.z_s1 / (g.z_r * g.i_mr * g.i_ep * h.disp_pump_max_m3_rad / h.disp_motor_m3_rad)


def zero_stroke_even(p: Params) -> float:
    """The stroke at which every even range has zero output speed (S2 at rest).

    PHYSICS.md §1.3: s0_S2 = s0_C·(1 − (1+a)·q/((q−1)·a)).
    """
    g = p.gears
    return zero_stroke_odd(p) * (1.0 - (1.0 + g.a) * g.q / ((g.q - 1.0) * g.a))


def sync_stroke(p: Params, lower: int, upper: int) -> float:
    """The stroke where ranges ``lower`` and ``upper`` (adjacent) have equal output speed.

    At this stroke the on-coming clutch of a sub-shift has no slip (PHYSICS.md §4).
    """
    if abs(upper - lower) != 1 or not {lower, upper} <= {1, 2, 3, 4}:
        raise InputError(f"ranges: a sub-shift joins adjacent ranges 1-4, got {lower}-{upper}")
    # SR is affine in the stroke: solve SR_lower(s) = SR_upper(s) from two points.
    s0, s1 = 0.0, 1.0
    d0 = speed_ratio(p, s0, lower) - speed_ratio(p, s0, upper)
    d1 = speed_ratio(p, s1, lower) - speed_ratio(p, s1, upper)
    return float(s0 - d0 * (s1 - s0) / (d1 - d0))


@dataclass(frozen=True, kw_only=True)
class SyncPoint:
    """A synchronous point between two adjacent ranges."""

    lower: int
    upper: int
    istroke: float
    speed_ratio: float


def sync_points(p: Params) -> tuple[SyncPoint, ...]:
    """The 1–2, 2–3 and 3–4 synchronous points."""
    out = []
    for k in (1, 2, 3):
        s = sync_stroke(p, k, k + 1)
        out.append(SyncPoint(lower=k, upper=k + 1, istroke=s,
                             speed_ratio=float(speed_ratio(p, s, k))))
    return tuple(out)


def leakage_motor_slip(p: Params, dp_pa: Any) -> Any:
    """Motor speed lost to HSU leakage at pressure difference ``dp_pa``: C_L·ΔP/D_m, in rad/s.

    PHYSICS.md §1.1, eq. (3) at steady state.
    """
    return p.hsu.leakage_m3_s_pa * np.asarray(dp_pa, dtype=float) / p.hsu.disp_motor_m3_rad


def leakage_stroke_offset(p: Params, dp_pa: Any, w_in_rad_s: Any) -> Any:
    """Stroke that makes up the HSU leakage at pressure difference ``dp_pa``, input ``w_in_rad_s``.

    ``C_L·ΔP/(D_p·ω_pump)``: the pump's extra flow that replaces the leak (PHYSICS.md §1.1,
    eq. (3) at steady state; :func:`leakage_motor_slip` is the same flow as motor speed). A
    stroke ``s_sync + offset`` turns the motor at the synchronous speed under ``ΔP``; with both
    range clutches closed it is the stroke at which the locked HSU holds ``ΔP``.
    """
    # plain arithmetic: floats stay floats (a TCU calls it every period), arrays work too
    return p.hsu.leakage_m3_s_pa * dp_pa / (p.hsu.disp_pump_max_m3_rad * p.gears.i_ep
                                            * w_in_rad_s)


def hsu_pressure_per_output_torque(p: Params, rng: int) -> float:
    """Static HSU pressure per N·m of output torque in range ``rng``, Pa/(N·m).

    By virtual power at a held input speed: the ring must react the output torque through the
    planetary, ``T_R = T_out·∂ω_out/∂ω_R``, and the motor carries it through its gear,
    ``D_m·ΔP = i_mR·T_R`` (lossless statics, PHYSICS.md §1.2). The sign flips between odd and
    even ranges: the HSU's high-pressure side swaps at every sub-shift (§5 item 5).
    """
    g = p.gears
    # output speed per motor speed at a fixed input: d w_out / d w_motor (linear kinematics)
    base = shaft_speeds(p, 1.0, 0.0, rng)
    pert = shaft_speeds(p, 1.0, 0.0, rng, motor_slip_rad_s=-1.0)  # motor 1 rad/s faster
    dwout_dwm = float(pert.hmt_out - base.hmt_out)
    dwout_dwr = dwout_dwm / g.i_mr
    t_ring_per_tout = dwout_dwr  # the ring torque that holds T_out (sign: the model's)
    return g.i_mr * t_ring_per_tout / p.hsu.disp_motor_m3_rad


def speed_ratio_line(p: Params, rng: int) -> tuple[float, float]:
    """The speed-ratio line of range ``rng``: ``(SR at stroke 0, dSR/d istroke)``.

    Every range's speed ratio is linear in the stroke (PHYSICS.md §1.3):
    ``SR = sr0 + dsr·istroke``.
    """
    sr0 = float(speed_ratio(p, 0.0, rng))
    return sr0, float(speed_ratio(p, 1.0, rng) - speed_ratio(p, 0.0, rng))


def stroke_for_speed(p: Params, v_kmh: float, rng: int, w_in_rad_s: float,
                     line: tuple[float, float] | None = None) -> float:
    """The stroke that gives vehicle speed ``v_kmh`` (km/h) in range ``rng`` at ``w_in_rad_s``.

    The range's speed-ratio line inverted (no leakage); ``line`` is
    :func:`speed_ratio_line`'s result, if the caller keeps it (the TCU, every period).
    """
    sr0, dsr = line if line is not None else speed_ratio_line(p, rng)
    sr = v_kmh / (w_in_rad_s * p.vehicle.tire_radius_m * M_S_TO_KMH)
    return (sr - sr0) / dsr


def operating_span(p: Params, k: int) -> tuple[float, float]:
    """The stroke interval over which range ``k`` is used (between its shift points)."""
    sp = {s.lower: s.istroke for s in sync_points(p)}
    s0 = zero_stroke_odd(p)
    spans = {1: (sp[1], s0), 2: (sp[1], sp[2]), 3: (sp[3], sp[2]), 4: (sp[3], 1.0)}
    lo, hi = spans[k]
    return (min(lo, hi), max(lo, hi))
