"""Closing the loop with measured data (layer 9).

Replay a bench run open-loop (:mod:`.replay`), calibrate declared parameters against it
(:mod:`.calibrate`), rank the library's physical effects by how much of the residual each
explains (:mod:`.diagnose`), and write the report, parameter file and overlay (:mod:`.report`).
"""
