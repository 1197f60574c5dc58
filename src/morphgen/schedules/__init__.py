"""Training schedules Ψ: which morphology the population trains on at each generation.

A schedule is a small class with ``propose(generation, rng) -> morphology`` and
``observe(generation, morphology, f)`` (f: the generation's validation score, lower is better),
plus ``record()`` (extra per-generation columns), ``state()`` and ``load_state()`` (JSON-able).
Adding one is one new module using ``@register`` plus one line in ``_MODULES``.
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np


class Schedule(Protocol):
    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray: ...

    def observe(self, generation: int, morphology: np.ndarray, f: float) -> None: ...

    def record(self) -> dict[str, float]: ...

    def state(self) -> dict[str, Any]: ...

    def load_state(self, state: dict[str, Any]) -> None: ...


_MODULES = (
    "morphgen.schedules.discrete_random",
    "morphgen.schedules.incremental",
    "morphgen.schedules.uniform",
    "morphgen.schedules.gaussian",
    "morphgen.schedules.cauchy",
    "morphgen.schedules.beta",
    "morphgen.schedules.bandit",
)
_GIVEN = ("low", "high", "grid")
_REGISTRY: dict[str, type] = {}
_ALIASES: dict[str, str] = {}


def register(name: str, *aliases: str) -> Callable[[type], type]:
    """Class decorator: make a schedule dataclass available as ``name`` (and its aliases)."""

    def deco(cls: type) -> type:
        _REGISTRY[name] = cls
        for alias in aliases:
            _ALIASES[alias] = name
        return cls

    return deco


def _load() -> None:
    if not _REGISTRY:
        for module in _MODULES:
            importlib.import_module(module)


def names() -> tuple[str, ...]:
    """Schedule names (aliases not included)."""
    _load()
    return tuple(_REGISTRY)


def canonical(name: str) -> str:
    """The registered name for ``name`` or an alias; ValueError listing the choices otherwise."""
    _load()
    name = _ALIASES.get(name, name)
    if name not in _REGISTRY:
        allowed = ", ".join([*_REGISTRY, *_ALIASES])
        raise ValueError(f"schedule.name: unknown schedule {name!r}; allowed: {allowed}")
    return name


def settings_of(name: str) -> dict[str, Any]:
    """The settings a schedule takes, with their defaults."""
    cls = _REGISTRY[canonical(name)]
    return {f.name: f.default for f in dataclasses.fields(cls) if f.init and f.name not in _GIVEN}


def make(name: str, low: np.ndarray, high: np.ndarray, grid: np.ndarray, **settings: Any) -> Schedule:
    """Build schedule ``name`` over the box [low, high] and the discrete set ``grid``.

    Unknown or invalid settings raise ValueError naming ``schedule.<setting>``.
    """
    allowed = settings_of(name)
    for key in settings:
        if key not in allowed:
            raise ValueError(
                f"schedule.{key}: unknown setting for schedule {canonical(name)!r}; "
                f"allowed: {', '.join(allowed) or '(none)'}"
            )
    cls = _REGISTRY[canonical(name)]
    return cls(low=np.asarray(low, float), high=np.asarray(high, float), grid=np.asarray(grid, float), **settings)


def truncated(sample: Callable[[], np.ndarray], low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Redraw each parameter from ``sample`` (one value per parameter) until it lies in [low, high]."""
    out = sample()
    bad = (out < low) | (out > high)
    while bad.any():
        out = np.where(bad, sample(), out)
        bad = (out < low) | (out > high)
    return out
