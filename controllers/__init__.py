"""Transmission control units: stroke control and sub-shift logic.

Controllers implement :class:`hmt_mj.interface.Controller`; they import ``hmt_mj.interface`` and
the pure models (``hmt_mj.hysteresis``, ``hmt_mj.kinematics``, ``hmt_mj.params``), never the
simulation or MuJoCo.
"""
