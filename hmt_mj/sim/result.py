"""A run's result: a columnar time series of named signals in SI units.

Every signal is a 1-D float array on the same time base ``time_s``; its name carries its unit
(``w_out_rad_s``, ``tq_out_nm``, ``p_cl1_pa``, ``istroke``). Results save to and load from a
single ``.npz`` file (numpy only, no pickles); ``meta`` holds the scenario name, the resolved
parameters and anything else JSON can carry.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hmt_mj.errors import InputError

_META_KEY = "__meta_json__"


@dataclass(frozen=True)
class RunResult:
    """Named signals on a common time base, plus metadata.

    Parameters
    ----------
    signals
        Name → 1-D array; must contain ``time_s``, and every array has its length.
    meta
        JSON-serialisable metadata (scenario, parameters, controller settings, events).
    """

    signals: Mapping[str, np.ndarray]
    meta: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if "time_s" not in self.signals:
            raise InputError("RunResult: signals: 'time_s' is required")
        n = len(self.signals["time_s"])
        for k, v in self.signals.items():
            if np.ndim(v) != 1 or len(v) != n:
                raise InputError(f"RunResult: signal {k!r}: expected shape ({n},), got "
                                 f"{np.shape(v)}")
            if isinstance(v, np.ndarray):
                v.flags.writeable = False

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; available: {', '.join(self.signals)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.signals

    def __iter__(self) -> Iterator[str]:
        return iter(self.signals)

    @property
    def time_s(self) -> np.ndarray:
        """The time base, s."""
        return self.signals["time_s"]

    @property
    def names(self) -> tuple[str, ...]:
        """Signal names."""
        return tuple(self.signals)

    def slice(self, t0_s: float, t1_s: float) -> RunResult:
        """The samples with ``t0_s <= time_s <= t1_s`` (views, no copies)."""
        t = self.time_s
        i0, i1 = np.searchsorted(t, t0_s, "left"), np.searchsorted(t, t1_s, "right")
        return RunResult({k: v[i0:i1] for k, v in self.signals.items()}, self.meta)

    def at(self, name: str, t_s: float) -> float:
        """Signal ``name`` linearly interpolated at time ``t_s``."""
        return float(np.interp(t_s, self.time_s, self[name]))

    def save(self, path: str | Path) -> Path:
        """Write the result to ``path`` (``.npz``); returns the path written."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        arrays = {k: np.asarray(v) for k, v in self.signals.items()}
        arrays[_META_KEY] = np.array(json.dumps(self.meta, default=_json_default))
        np.savez_compressed(path, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> RunResult:
        """Read a result written by :meth:`save`."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z[_META_KEY])) if _META_KEY in z else {}
                signals = {k: z[k] for k in z.files if k != _META_KEY}
        except (OSError, ValueError, KeyError) as exc:
            raise InputError(f"{path}: not a hmt-mj result file ({exc})") from None
        return cls(signals, meta)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")
