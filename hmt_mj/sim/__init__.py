"""The simulation loop and its result (layer 5).

:mod:`.loop` steps a :class:`~hmt_mj.plant.model.HmtModel` with any
:class:`~hmt_mj.interface.Controller`; :mod:`.rig` is the one place that builds a rig from a
parameter set, builds its TCU and runs it; :mod:`.result` is the columnar run record. Never
imports :mod:`hmt_mj.controllers`: a controller is handed in.
"""
