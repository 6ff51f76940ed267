"""Transmission control units (TCUs): stroke control and sub-shift logic.

Shipped inside the installed package as ``hmt_mj.controllers`` (the source folder is the
top-level ``controllers/``, mapped in ``pyproject.toml``). A controller implements
:class:`hmt_mj.interface.Controller`; it imports :mod:`hmt_mj.interface`, :mod:`hmt_mj.params`
and the closed-form physics of :mod:`hmt_mj.physics` (the same laws the plant simulates), never
the plant, the simulation loop, MuJoCo or anything that analyses results (checked by
``tests/unit/test_layers.py``).
"""
