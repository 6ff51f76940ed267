"""The library of physical effects a simple model misses (PHYSICS.md §5).

Each effect lives in its own module of this package, is **off by default**, and changes the
model's physics through a small set of hooks (:class:`Effect`). A parameter file switches one
on::

    [effects.line_sag]
    enabled = true
    lube_fill_volume_m3 = 2.0e-5

``Params.effects`` holds the resolved settings; :func:`from_params` builds the effect objects
that :func:`hmt_mj.plant.model.build_model` and :func:`hmt_mj.sim.loop.simulate` apply.

Hook order per plant period (see :mod:`hmt_mj.sim.loop`):

1. ``before_plant(t, plant, cmd)``: may change the command the plant receives (``cmd`` is the
   controller's :class:`~hmt_mj.interface.Command`; change a copy's fields, e.g. a rate limit
   on ``u_stroke``);
2. the swash plate and the clutch hydraulics advance;
3. ``before_step(t, plant)``: may change capacities (``plant.hyd.cap``), the line pressure,
   applied torques (``plant.data.qfrc_applied``), model parameters (``plant.model``);
4. MuJoCo steps; then ``after_step(t, plant)``.

At build time ``build(spec, params)`` may change the MuJoCo spec (replace a rigid coupling by a
compliant one); after the run ``measure(signals, params)`` may change the *recorded outputs*
(sensor effects), never the physics.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any, ClassVar

from hmt_mj.errors import InputError
from hmt_mj.params import EFFECT_PARAMS

REGISTRY: dict[str, type[Effect]] = {}
"""Effect name -> effect class; filled by :func:`register`."""


class Effect:
    """Base class of an effect. Subclasses declare ``name`` and a frozen ``Params`` dataclass.

    The ``Params`` dataclass holds the effect's own parameters with their defaults, units and
    sources; it lives in :mod:`hmt_mj.params` (:data:`hmt_mj.params.EFFECT_PARAMS`, under the
    effect's name), which validates every ``[effects.NAME]`` table; ``enabled`` is handled
    there.
    """

    name: ClassVar[str] = ""
    Params: ClassVar[type] = type(None)
    outputs: ClassVar[tuple[str, ...]] = ()
    """The measured channels (SI names) this effect changes most, for the diagnosis."""

    @classmethod
    def params_from(cls, table: Mapping[str, Any]) -> Any:
        """The effect's ``Params`` from its ``[effects.NAME]`` table (``enabled`` left out)."""
        return cls.Params(**{k: v for k, v in table.items() if k != "enabled"})

    @classmethod
    def compensated(cls, params: Any, runs: Any) -> dict[str, float]:
        """Declared values that make up for switching this effect on, at ``runs``' operating point.

        With them and the effect at its values in ``params``, the model is what ``params``
        without the effect was at that operating point.

        A calibration without the effect may have moved a declared parameter to stand in for
        it (a constant leakage coefficient raised to the leakage of the runs' pressures); the
        effect added on top of that counts twice, a start the diagnosis' linearised screen
        does not come back from. Keys ``section.field``; empty: no such parameter.
        """
        return {}

    def __init__(self, params: Any) -> None:
        self.p = params

    def build(self, spec: Any, params: Any) -> None:
        """Change the MuJoCo spec before it is compiled."""

    def attach(self, plant: Any) -> None:
        """Resolve ids after compilation (called once per run)."""

    def before_plant(self, t_s: float, plant: Any, cmd: Any) -> None:
        """Change the command before the plant (swash plate, valves) sees it."""

    def before_step(self, t_s: float, plant: Any) -> None:
        """Change capacities, pressures, applied torques before MuJoCo steps."""

    def after_step(self, t_s: float, plant: Any) -> None:
        """Observe or correct after MuJoCo stepped."""

    def measure(self, signals: dict[str, Any], params: Any) -> None:
        """Change the recorded outputs in place (sensor effects)."""


def register(cls: type[Effect]) -> type[Effect]:
    """Class decorator: add an effect to :data:`REGISTRY`."""
    if not cls.name:
        raise TypeError(f"{cls.__name__}: effects need a name")
    if EFFECT_PARAMS.get(cls.name) is not cls.Params:
        raise TypeError(f"{cls.__name__}: its Params must be hmt_mj.params.EFFECT_PARAMS"
                        f"[{cls.name!r}] (every parameter lives in hmt_mj.params)")
    REGISTRY[cls.name] = cls
    return cls


def _load_all() -> None:
    """Import every effect module so that each registers itself."""
    import importlib
    import pkgutil

    for mod in pkgutil.iter_modules(__path__):
        if not mod.name.startswith("_"):
            importlib.import_module(f"{__name__}.{mod.name}")


def effect_class(name: str, origin: str = "effects") -> type[Effect]:
    """The class of effect ``name``."""
    _load_all()
    if name not in REGISTRY:
        raise InputError(f"{origin}: unknown effect [effects.{name}]; known: "
                         f"{', '.join(sorted(REGISTRY)) or '(none)'}")
    return REGISTRY[name]



def from_params(effects: Mapping[str, Mapping[str, Any]]) -> list[Effect]:
    """The enabled effects of a parameter set, built, in a stable (sorted) order."""
    out: list[Effect] = []
    for name in sorted(effects):
        if not effects[name].get("enabled", True):
            continue
        cls = effect_class(name)
        out.append(cls(cls.params_from(effects[name])))
    return out


def names() -> list[str]:
    """Every registered effect name."""
    _load_all()
    return sorted(REGISTRY)


EffectFactory = Callable[[Any], Effect]
