"""Named experiments on the simulated bench (layer 8).

The paper's experiments and the project's own (:mod:`.scenarios`), the steady-state operating
points (:mod:`.steady`) and the Modelica CoupledClutches peer check (:mod:`.peer`). A new
scenario goes into :mod:`.scenarios`.
"""
