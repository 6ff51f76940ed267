"""Closed-form physics shared by the simulated plant and the TCU (layer 3).

The laws here are plain functions of the parameter set and of signals: the HMT's speed-ratio
lines and synchronous strokes (:mod:`.kinematics`), the modified Prandtl–Ishlinskii hysteresis
operator and its inverse (:mod:`.hysteresis`), the swash-plate servo's discretisation
(:mod:`.servo`), the clutch fill/dump timing law behind the torque-balance delay
(:mod:`.timing`) and the names and ratios of the drivetrain's shafts and clutches
(:mod:`.topology`). Both :mod:`hmt_mj.plant` (which simulates them) and
:mod:`hmt_mj.controllers` (which inverts or predicts them) import from here; nothing here
imports MuJoCo or anything above :mod:`hmt_mj.params`.
"""
