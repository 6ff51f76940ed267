"""What a controller sees and what it may command: the TCU's interface to the rig.

A controller is any object with ``period_s``, ``reset()`` and ``step(t_s, obs) -> Command``
(:class:`Controller`). The simulation calls ``step`` every ``period_s`` seconds, which must be a
whole multiple of the plant period (itself a whole multiple of the physics timestep). The controller
reads named observations in SI units and writes named commands; it never touches MuJoCo.
``controllers/`` (shipped as :mod:`hmt_mj.controllers`) holds the implementations; they import
only this module, :mod:`hmt_mj.params` and the closed-form physics of :mod:`hmt_mj.physics` (the
hysteresis inverse, the kinematics, the servo model, the timing law), never the plant
(``tests/unit/test_layers.py``).

For speed, :class:`Observation` and :class:`Command` are small mutable objects reused every
call (allocating a dataclass per call costs more than the controller itself). A controller must
not keep a reference to ``obs`` and expect it to stay unchanged.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from hmt_mj.physics.topology import CLUTCHES

CLUTCH_NAMES: tuple[str, ...] = CLUTCHES
"""Order of the clutch entries in :attr:`Observation.p_clutch_pa` and :attr:`Command.valves`
(the drivetrain's clutches, :data:`hmt_mj.physics.topology.CLUTCHES`)."""

VALVE_ON_LEVEL: float = 0.5
"""A valve command is "on" at or above this level (commands are 0 or 1; a recorded or measured
command is compared with it wherever a valve edge is looked for)."""


def valve_on(cmd: Any) -> Any:
    """Whether a valve command (a number or an array of them) is on (``>= VALVE_ON_LEVEL``)."""
    if isinstance(cmd, (int, float)):
        return cmd >= VALVE_ON_LEVEL
    return np.asarray(cmd, dtype=float) >= VALVE_ON_LEVEL


class Observation:
    """Sensor readings handed to the controller (SI units; the same object every call).

    Attributes
    ----------
    t_s : float
        Simulation time, s.
    w_in_rad_s, w_out_rad_s, w_motor_rad_s : float
        Input-shaft, HMT-output and HSU-motor speeds, rad/s.
    istroke : float
        Measured HSU stroke, dimensionless.
    p_hsu_pa : float
        HSU pressure difference (port A minus port B), Pa.
    p_line_pa : float
        Clutch supply line pressure, Pa.
    p_clutch_pa : list of float
        Piston pressures of CL1–CL4, FOR, REV, Pa.
    tq_out_nm, tq_in_nm : float
        Output- and input-shaft torque sensors, N·m.
    tq_load_nm : float
        The dynamometer's load torque set point, N·m.
    v_target_kmh : float
        The driver's (or test schedule's) target vehicle speed, km/h; NaN if there is none.
    """

    __slots__ = ("t_s", "w_in_rad_s", "w_out_rad_s", "w_motor_rad_s", "istroke", "p_hsu_pa",
                 "p_line_pa", "p_clutch_pa", "tq_out_nm", "tq_in_nm", "tq_load_nm",
                 "v_target_kmh")

    def __init__(self) -> None:
        self.t_s = 0.0
        self.w_in_rad_s = 0.0
        self.w_out_rad_s = 0.0
        self.w_motor_rad_s = 0.0
        self.istroke = 0.0
        self.p_hsu_pa = 0.0
        self.p_line_pa = 0.0
        self.p_clutch_pa = [0.0] * len(CLUTCH_NAMES)
        self.tq_out_nm = 0.0
        self.tq_in_nm = 0.0
        self.tq_load_nm = 0.0
        self.v_target_kmh = float("nan")


class Command:
    """The controller's outputs (the same object may be returned every call).

    Attributes
    ----------
    u_stroke : float
        Swash-plate valve command, normalised to [-1, 1] (the hysteresis model's input).
    valves : list of int
        On/off valve commands (0 or 1) of CL1–CL4, FOR, REV.
    istroke_cmd : float
        The stroke reference the controller is tracking (recorded; NaN if none).
    state : int
        The controller's state code, for the timeline (see the controller's ``STATES``).
    range : int
        The range the controller considers engaged (0 for none), for the timeline.
    """

    __slots__ = ("u_stroke", "valves", "istroke_cmd", "state", "range")

    def __init__(self, u_stroke: float = 0.0, valves: list[int] | None = None) -> None:
        self.u_stroke = u_stroke
        self.valves = list(valves) if valves is not None else [0] * len(CLUTCH_NAMES)
        self.istroke_cmd = float("nan")
        self.state = 0
        self.range = 0


@runtime_checkable
class Controller(Protocol):
    """A transmission control unit: called every ``period_s`` seconds by the simulation."""

    period_s: float
    """Call period, s: a whole multiple of the plant period."""

    def reset(self) -> None:
        """Return to the initial state (called once before a run)."""
        ...

    def step(self, t_s: float, obs: Observation) -> Command:
        """Read the observations at time ``t_s``; return the commands until the next call."""
        ...
