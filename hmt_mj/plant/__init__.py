"""The rig as simulated (layer 4): the MuJoCo model and the plant stages run beside it.

:mod:`.model` turns ``mjcf/`` plus the parameter set into a compiled MuJoCo model (gear
equalities, Willis tendons, clutches, the hydrostat); :mod:`.swash`, :mod:`.hydraulics` and
:mod:`.clutch` are the slow plant stages stepped in Python once per plant period; a physical
effect the nominal model lacks is one module of :mod:`.effects`. Imports :mod:`hmt_mj.physics`
and below, never the simulation loop, a controller or anything that analyses results.
"""
