"""Names of the drivetrain's shafts and clutches, and the ratio each clutch locks.

One home for the topology that the MuJoCo model builds, the simulation loop indexes, the
effects act on and the controller's command arrays follow (``mjcf/hmt.xml`` holds the same
names as joints and tendons).
"""

from __future__ import annotations

from hmt_mj.errors import InputError
from hmt_mj.params import Params

SHAFTS: tuple[str, ...] = (
    "input", "sun1", "pump", "motor", "ring", "carrier", "sun2", "odd_shaft", "even_shaft",
    "subshift_out", "hmt_out", "vehicle",
)
"""Every shaft (hinge joint) of the model, engine side first."""

RANGE_CLUTCHES: tuple[str, ...] = ("CL1", "CL2", "CL3", "CL4")
DIRECTION_CLUTCHES: tuple[str, ...] = ("FOR", "REV")
CLUTCHES: tuple[str, ...] = RANGE_CLUTCHES + DIRECTION_CLUTCHES
"""Every clutch, in the order of the clutch arrays of the simulation and of
:attr:`hmt_mj.interface.Command.valves`."""


def clutch_ratio(p: Params, name: str) -> tuple[str, str, float]:
    """Joints and gear ratio of clutch ``name``.

    Returns ``(joint_a, joint_b, ratio)``; the clutch is locked when ``w_a = ratio·w_b``.
    """
    g = p.gears
    # Range clutches are referred to the sub-shift output (PHYSICS.md §3.3: the pack's capacity
    # N·μ·R_eff·A·P is the torque at the output, k_ref = 1): the tendon is
    # q_subshift_out − q_shaft/i_k, so its friction force is the output torque and its slip the
    # output-side slip speed.
    table = {
        "CL1": ("subshift_out", "odd_shaft", 1.0 / g.i_range1),
        "CL2": ("subshift_out", "even_shaft", 1.0 / g.i_range2),
        "CL3": ("subshift_out", "odd_shaft", 1.0 / g.i_range3),
        "CL4": ("subshift_out", "even_shaft", 1.0 / g.i_range4),
        "FOR": ("hmt_out", "subshift_out", 1.0),
        "REV": ("hmt_out", "subshift_out", -1.0),
    }
    if name not in table:
        raise InputError(f"clutch: unknown clutch {name!r}; known: {', '.join(table)}")
    return table[name]



SIGNAL_NAME: dict[str, str] = {"input": "in", "hmt_out": "out"}
"""Shafts whose speed signal has a shorter name (``w_in_rad_s``, ``w_out_rad_s``), as in the
bench format."""
