"""The project's exception types.

Every error that bad input can cause is an :class:`InputError` whose message names the file,
field or argument and what is wrong with it. A simulation that MuJoCo reset or warned about is a
:class:`SimulationError`: it is never returned as a result.
"""

from __future__ import annotations

import math


class HmtError(Exception):
    """Base class of every error hmt-mj raises on purpose."""


class InputError(HmtError, ValueError):
    """Bad input: a file, a key, a column or an argument that cannot be used.

    The message always names the offending item (``file.toml: clutch.mu: ...``).
    """


class SimulationError(HmtError, RuntimeError):
    """MuJoCo reset the simulation, warned, or the state left its physical range."""


def check_finite(where: str, **values: float) -> None:
    """Raise :class:`InputError` naming ``where`` and the argument unless each value is finite."""
    for name, v in values.items():
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise InputError(f"{where}: {name}: must be a finite number, got {v!r}")


def check_positive(where: str, **values: float) -> None:
    """Raise :class:`InputError` unless each value is a finite number > 0."""
    check_finite(where, **values)
    for name, v in values.items():
        if v <= 0:
            raise InputError(f"{where}: {name}: must be > 0, got {v!r}")


def check_nonneg(where: str, **values: float) -> None:
    """Raise :class:`InputError` unless each value is a finite number >= 0."""
    check_finite(where, **values)
    for name, v in values.items():
        if v < 0:
            raise InputError(f"{where}: {name}: must be >= 0, got {v!r}")
