"""The one place that builds a rig from a parameter set, builds its TCU and runs it on the bench.

Scenarios, replays, calibrations, sweeps, benchmarks and tests all start a run through
:func:`run_rig`: the MuJoCo model is compiled from the parameter set (with its effects), the TCU
is built for the same set (or handed in ready), and :func:`hmt_mj.sim.loop.simulate` runs the
bench program (input speed, load, optional target speed) from the initial state.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from hmt_mj.interface import Controller
from hmt_mj.params import Params
from hmt_mj.plant.model import HmtModel, build_model
from hmt_mj.sim.loop import InitialState, Profile, simulate
from hmt_mj.sim.result import RunResult

TcuFactory = Callable[[Params], Controller]
"""Builds the TCU for a parameter set (what the TCU was calibrated on may differ from the rig:
close over it)."""


def run_rig(
    p: Params,
    tcu: Controller | TcuFactory,
    *,
    duration_s: float,
    initial: InitialState,
    w_in_rad_s: Profile,
    tq_load_nm: Profile,
    v_target_kmh: Profile | None = None,
    istroke: Profile | None = None,
    name: str = "run",
    meta: dict[str, Any] | None = None,
    model: HmtModel | None = None,
) -> RunResult:
    """Build rig ``p`` and its TCU, run the bench program, return the signals.

    Parameters
    ----------
    p
        The rig's parameter set (effects included).
    tcu
        The TCU, or a function that builds it from ``p``.
    duration_s, initial, w_in_rad_s, tq_load_nm, v_target_kmh, istroke, name, meta
        As for :func:`hmt_mj.sim.loop.simulate`: simulated time (s), state at t = 0, input
        speed (rad/s) and load torque (N·m) set points, the target vehicle speed (km/h) handed to
        the TCU, an optional prescribed stroke, the run's name and extra metadata.
    model
        A model already compiled from ``p`` to reuse (its run-time fields are rewritten by the
        run); default: compile one.

    Raises
    ------
    SimulationError
        If MuJoCo warned or reset the simulation.
    """
    hm = model if model is not None else build_model(p)
    controller = tcu if isinstance(tcu, Controller) else tcu(p)
    return simulate(hm, controller, duration_s=duration_s, initial=initial,
                    w_in_rad_s=w_in_rad_s, tq_load_nm=tq_load_nm, v_target_kmh=v_target_kmh,
                    istroke=istroke,
                    name=name, meta=meta)
