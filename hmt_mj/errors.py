"""The project's exception types.

Every error that bad input can cause is an :class:`InputError` whose message names the file,
field or argument and what is wrong with it. A simulation that MuJoCo reset or warned about is a
:class:`SimulationError`: it is never returned as a result.
"""

from __future__ import annotations


class HmtError(Exception):
    """Base class of every error hmt-mj raises on purpose."""


class InputError(HmtError, ValueError):
    """Bad input: a file, a key, a column or an argument that cannot be used.

    The message always names the offending item (``file.toml: clutch.mu: ...``).
    """


class SimulationError(HmtError, RuntimeError):
    """MuJoCo reset the simulation, warned, or the state left its physical range."""
