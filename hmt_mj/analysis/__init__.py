"""Analyses of recorded signals (layer 7): no simulation runs here.

Shift-quality metrics (:mod:`.metrics`), the residual between a measured and a simulated run
(:mod:`.residual`), the hysteresis identification (:mod:`.identify`) and the kinematics figure
(:mod:`.plots`). A new metric goes into
:mod:`.metrics`.
"""
