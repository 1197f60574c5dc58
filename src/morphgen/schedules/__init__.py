"""Training schedules Ψ: which morphology the population trains on at each generation.

A schedule is a small class with ``propose(generation, rng) -> morphology`` and
``observe(generation, morphology, f)`` (f: the generation's validation score, lower is better),
plus ``record()`` (extra per-generation columns), ``state()`` and ``load_state()`` (JSON-able).
Adding one is a module with a dataclass and ``register(name, "module:Class")`` (or ``@register``);
installed packages can add theirs through the ``morphgen.schedules`` entry-point group.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np

from morphgen.core.registry import Registry, check_methods
from morphgen.core.renames import renamed_attribute
from morphgen.errors import ConfigError
from morphgen.schedules.checked import Checked, checked_proposal, checked_record

__all__ = [
    "REGISTRY",
    "Checked",
    "Schedule",
    "canonical",
    "checked_proposal",
    "checked_record",
    "default_settings",
    "for_task",
    "make",
    "names",
    "register",
]


class Schedule(Protocol):
    """What Algorithm 1 asks of a schedule, once per generation g, in this order:

    1. ``propose(g, rng)`` -> the morphology (one value per parameter) the population trains on.
       ``rng`` is derived from (run seed, g) alone, so draw from it and nowhere else.
    2. ``observe(g, morphology, f, pop_best)`` with the same g, the generation's validation score
       f and the population's best score on the morphology (both lower is better): learn from them.
    3. ``record()`` -> extra columns for the generation's row of ``generations.csv`` (may be {}).

    ``state()`` / ``load_state(state)`` checkpoint it: the state is JSON, and a schedule restored
    from it continues exactly as the original would. Schedules keep their state in dataclass fields
    with ``init=False``, so ``state_of`` / ``load_state_into`` capture all of it and cannot drift.

    Optional: ``observe_validation(g, scores)``, if a schedule has it, gets the generation's scores
    on every validation morphology (in ``grid``'s order) just before ``observe``; and a setting
    named ``horizon`` left at None is filled with the run's generations when the run starts.
    """

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray: ...

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None: ...

    def record(self) -> dict[str, float]: ...

    def state(self) -> dict[str, Any]: ...

    def load_state(self, state: dict[str, Any]) -> None: ...


_BUILTINS = {
    "random": "morphgen.schedules.discrete_random:DiscreteRandom",
    "incremental": "morphgen.schedules.incremental:Incremental",
    "uniform": "morphgen.schedules.uniform:Uniform",
    "gaussian": "morphgen.schedules.gaussian:Gaussian",
    "cauchy": "morphgen.schedules.cauchy:Cauchy",
    "beta": "morphgen.schedules.beta:Beta",
    "bandit": "morphgen.schedules.bandit:Bandit",
    "egreedy": "morphgen.schedules.egreedy:EpsilonGreedy",
    "alp-gmm": "morphgen.schedules.alp_gmm:AlpGmm",
    "betawalk": "morphgen.schedules.betawalk:BetaWalk",
    "border-incremental": "morphgen.schedules.border_incremental:BorderIncremental",
    "feature-curriculum": "morphgen.schedules.feature_curriculum:FeatureCurriculum",
}
_GIVEN = ("low", "high", "grid")
# method: how Algorithm 1 calls it (arguments after self, keywords), as the error shows it
_CALLS = {
    "propose": ((0, None), {}, "propose(generation, rng)"),
    "observe": ((0, None, 0.0, 0.0), {}, "observe(generation, morphology, f, pop_best)"),
    "record": ((), {}, "record()"),
    "state": ((), {}, "state()"),
    "load_state": (({},), {}, "load_state(state)"),
}


def _check_protocol(name: str, cls: type) -> None:
    """PluginError naming the schedule, its entry point and the expected call if ``cls`` lacks a method
    of the ``Schedule`` protocol or takes other arguments (a plugin written to an earlier protocol)."""
    check_methods(REGISTRY.describe(name), cls, _CALLS, "morphgen.schedules.Schedule")


REGISTRY = Registry(
    "schedule",
    "morphgen.schedules",
    _BUILTINS,
    aliases={"mab": "bandit", "border_incr": "border-incremental"},
    check=_check_protocol,
)


def register(name: str, target: str | type | None = None, *aliases: str) -> Any:
    """Make a schedule class available as ``name``: ``register("mine", "pkg.mod:Mine")``, or as a
    class decorator ``@register("mine")``. The class is a dataclass taking ``low``, ``high``,
    ``grid`` and its own settings (with defaults); see ``Schedule`` for what it must do."""
    return REGISTRY.register(name, target, *aliases)


def names() -> tuple[str, ...]:
    """Schedule names (aliases not included)."""
    return REGISTRY.names()


def canonical(name: str) -> str:
    """The registered name for ``name`` or an alias; ConfigError listing the choices otherwise."""
    try:
        return REGISTRY.canonical(name)
    except ConfigError as exc:
        raise ConfigError(f"schedule.name: {exc}") from None


def default_settings(name: str) -> dict[str, Any]:
    """The settings a schedule takes, with their defaults."""
    return _settings_of(REGISTRY.load(canonical(name)))


def _settings_of(cls: type) -> dict[str, Any]:
    return {f.name: f.default for f in dataclasses.fields(cls) if f.init and f.name not in _GIVEN}


def make(name: str, low: np.ndarray, high: np.ndarray, grid: np.ndarray, **settings: Any) -> Schedule:
    """Build schedule ``name`` over the box [low, high] and the discrete set ``grid``.

    Unknown or invalid settings raise ValueError naming ``schedule.<setting>``.
    """
    name = canonical(name)
    cls = REGISTRY.load(name)
    allowed = _settings_of(cls)
    for key in settings:
        if key not in allowed:
            raise ConfigError(
                f"schedule.{key}: unknown setting for schedule {name!r}; allowed: {', '.join(allowed) or '(none)'}"
            )
    return cls(low=np.asarray(low, float), high=np.asarray(high, float), grid=np.asarray(grid, float), **settings)


def for_task(name: str, task: Any, validation: np.ndarray, settings: dict[str, Any]) -> Checked:
    """A fresh schedule ``name`` with ``settings`` over ``task``'s training box, validating on
    ``validation`` (the task's validation set), held as Algorithm 1 holds it (``Checked``, its
    errors naming the schedule as ``name`` does)."""
    return Checked(name, make(name, task.train_low, task.train_high, validation, **settings), task)


def __getattr__(name: str) -> Any:
    return globals()[renamed_attribute(__name__, name)]
