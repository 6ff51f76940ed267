"""Sensor dynamics on the measured outputs: dead time and first-order lag (PHYSICS.md §5 17).

Physics
-------
What the bench records is not the shaft state but a sensor's view of it: the torque flanges
low-pass their signal (strain-gauge amplifier filter), the speeds come from pulse counting over
a window (the value is the window's mean, published one window late), pressure transducers and
the stroke sensor have their own bandwidth. Per sensor group (torque, speed, pressure, stroke)
this effect applies, in :meth:`SensorLag.measure` after the run and **only to the recorded
channels** (never to the physics, nor to what the TCU saw during the run):

    y(t) = x(t − T_d)                                              (dead time, held at x(0) before)
    τ·dz/dt = y − z,  exact ZOH:  z_k = a·z_(k−1) + (1 − a)·y_k,   a = exp(−Δt/τ)   (first order)

starting at rest (z_0 = x_0). The group delay at low frequency is T_d + τ; a ringing at f is
attenuated by 1/sqrt(1 + (2πfτ)²).

Channels: torque ``tq_out_nm``, ``tq_in_nm``; speed ``w_in_rad_s``, ``w_out_rad_s``,
``w_motor_rad_s``; pressure ``p_hsu_pa``, ``p_line_pa``, ``p_cl1_pa`` … ``p_rev_pa``; stroke
``istroke``.

Residual signature
------------------
A constant lag found by cross-correlation at every operating point (T_d + τ), independent of
the load and the range; attenuated high-frequency ringing in the measured torque; a fixed delay
of the speed signals. Derived channels (slip speeds, vehicle speed, the other shafts) are not
sensors and stay as simulated.

Parameters and sources
----------------------
``torque_time_constant_s`` 5 ms (≈ 32 Hz): assumed (PHYSICS.md §5 item 17, torque-sensor
low-pass); ``torque_dead_time_s`` 1 ms: assumed, one DAQ sample (MicroAutoBox at 1 kHz, PHYSICS
§3.1); ``speed_dead_time_s`` 10 ms: assumed (§5 item 17: speed-calculation delay of one window,
10 ms, the TCU period); ``speed_time_constant_s`` 0; pressure and stroke 0 (off unless
configured; §5 item 15 is the valve's own dead time, already in the model's td_on/td_off). A
dead time between two samples of the record interpolates linearly between them (a rounded dead
time is a staircase in the parameter, which a calibration's finite differences cannot see:
its interval would be infinite).

Cost per step (one plant period; ``benchmarks/bench_period.py``, the 20 s launch with this
effect alone, defaults, paper TCU; trimmed means on the shared 2-core machine): none during the
run; the post-processing of the record (array shifts and ``scipy.signal.lfilter``) costs 0.03
µs per period of the run (0.6 ms for the 20 s launch).
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np
from scipy.signal import lfilter

from hmt_mj.params import SensorLagParams
from hmt_mj.plant.effects import Effect, register

GROUPS: dict[str, tuple[str, ...]] = {
    "torque": ("tq_out_nm", "tq_in_nm"),
    "speed": ("w_in_rad_s", "w_out_rad_s", "w_motor_rad_s"),
    "pressure": ("p_hsu_pa", "p_line_pa", "p_cl1_pa", "p_cl2_pa", "p_cl3_pa", "p_cl4_pa",
                 "p_for_pa", "p_rev_pa"),
    "stroke": ("istroke",),
}
"""The recorded channels of each sensor group."""


def _shift(y: np.ndarray, m: int) -> np.ndarray:
    """``y`` delayed by ``m`` samples, held at ``y[0]`` before the start."""
    if m <= 0:
        return y
    return np.concatenate([np.full(min(m, y.size), y[0]), y[:-m]])[: y.size]


def delay_and_lag(x: np.ndarray, dt_s: float, dead_time_s: float,
                  time_constant_s: float) -> np.ndarray:
    """A sampled signal seen through a dead time and a first-order lag (starting at rest).

    Parameters
    ----------
    x
        The signal, uniformly sampled.
    dt_s
        Sample period, s.
    dead_time_s
        Dead time, s (between samples, the signal is interpolated linearly).
    time_constant_s
        First-order time constant, s (0: none).
    """
    y = np.asarray(x, dtype=float)
    d = max(dead_time_s / dt_s, 0.0)
    n, frac = int(math.floor(d)), d - math.floor(d)
    if frac < 1e-9:  # a whole number of samples: a plain shift
        frac = 0.0
    if (n > 0 or frac > 0.0) and y.size:
        # y_k = (1 − f)·x_(k−n) + f·x_(k−n−1): the delayed signal interpolated linearly
        # between samples, so that the record moves continuously with the dead time (a
        # calibration's finite differences see it); x held at x_0 before the start
        lo = _shift(y, n)
        y = (1.0 - frac) * lo + frac * _shift(y, n + 1) if frac > 0.0 else lo
    if time_constant_s > 0.0 and y.size:
        a = math.exp(-dt_s / time_constant_s)
        # z_k = a·z_(k−1) + (1 − a)·y_k with z_(−1) = y_0 (at rest)
        y = lfilter([1.0 - a], [1.0, -a], y, zi=[a * float(y[0])])[0]
    return y


@register
class SensorLag(Effect):
    """Dead time and first-order lag on the recorded sensor channels (post-processing)."""

    name: ClassVar[str] = "sensor_lag"
    Params: ClassVar[type] = SensorLagParams
    outputs: ClassVar[tuple[str, ...]] = ("tq_out_nm", "tq_in_nm", "w_in_rad_s", "w_out_rad_s",
                                          "w_motor_rad_s")

    def measure(self, signals: dict[str, Any], params: Any) -> None:
        """Replace the recorded sensor channels by what the sensors would show."""
        t = np.asarray(signals["time_s"], dtype=float)
        if t.size < 2:
            return
        dt = float(t[1] - t[0])
        for group, chans in GROUPS.items():
            td = getattr(self.p, f"{group}_dead_time_s")
            tau = getattr(self.p, f"{group}_time_constant_s")
            if td <= 0.0 and tau <= 0.0:
                continue
            for ch in chans:
                if ch in signals:
                    signals[ch] = delay_and_lag(signals[ch], dt, td, tau)
