"""The optimiser's settings: which of EvoTorch's evolution strategies, its options, its population.

xNES is the paper's optimiser; SNES, CMA-ES and PGPE can be chosen by name. This module loads no
torch, so configs can be read and checked without it; ``searcher`` runs the chosen strategy.
"""

from __future__ import annotations

import importlib
import inspect
import math
import numbers
import typing
from typing import Any

from morphgen.errors import ConfigError

# name: (class in evotorch.algorithms, default keyword arguments)
ALGORITHMS: dict[str, tuple[str, dict[str, Any]]] = {
    "xnes": ("XNES", {}),
    "snes": ("SNES", {}),
    "cmaes": ("CMAES", {}),
    "pgpe": ("PGPE", {"center_learning_rate": 0.075, "stdev_learning_rate": 0.1, "optimizer": "clipup"}),
}


def check_name(name: str) -> None:
    """ConfigError listing the optimisers if ``name`` is not one."""
    if name not in ALGORITHMS:
        raise ConfigError(f"optimizer.name: unknown optimizer {name!r}; allowed: {', '.join(ALGORITHMS)}")


def searcher_class(name: str) -> type:
    """The EvoTorch searcher class of optimiser ``name`` (this imports torch)."""
    check_name(name)
    return getattr(importlib.import_module("evotorch.algorithms"), ALGORITHMS[name][0])


def check_options(name: str, options: dict[str, Any]) -> None:
    """ConfigError naming an ``optimizer.options`` key that the EvoTorch searcher ``name`` does not take,
    or a value unlike its annotation's kind (a number that is not finite, text for a number, ...)."""
    if not options:
        return
    parameters = inspect.signature(searcher_class(name).__init__).parameters
    taken = set(parameters) - {"self", "problem", "popsize", "stdev_init"}
    for key, value in options.items():
        if key not in taken:
            raise ConfigError(
                f"optimizer.options: unknown option {key!r} for {name}; allowed: {', '.join(sorted(taken))}"
            )
        kind = _kind(parameters[key].annotation)
        if kind is not None and not _is_kind(value, kind):
            raise ConfigError(f"optimizer.options.{key} must be {kind} for {name}, got {value!r}")


def _kind(annotation: Any) -> str | None:
    """What an EvoTorch option takes, from its annotation: a number (or numbers), true/false, a text,
    a table; None where it says nothing checkable."""
    kinds = {a for a in (typing.get_args(annotation) or (annotation,)) if a is not type(None)}
    if kinds and kinds <= {bool}:
        return "true or false"
    if kinds and kinds <= {str}:
        return "a text"
    if kinds and kinds <= {int}:
        return "an integer"
    if kinds and kinds <= {dict}:
        return "a table"
    if kinds & {float, int, numbers.Real} and not kinds & {str, dict, bool}:
        return "a finite number" + (" or a list of them" if len(kinds) > 1 and int not in kinds else "")
    return None


def _is_kind(value: Any, kind: str) -> bool:
    def number(v: Any) -> bool:
        return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)

    if kind == "true or false":
        return isinstance(value, bool)
    if kind == "a text":
        return isinstance(value, str)
    if kind == "a table":
        return isinstance(value, dict)
    if kind == "an integer":
        return isinstance(value, int) and not isinstance(value, bool)
    if kind.endswith("or a list of them") and isinstance(value, list):
        return bool(value) and all(map(number, value))
    return number(value)


MAX_POPSIZE = 10_000
"""The largest population: far past any study's, and a generation of it is already hours of episodes."""

MAX_WEIGHTS = {"xnes": 5_000, "cmaes": 5_000, "snes": 1_000_000, "pgpe": 1_000_000}
"""The most network weights each optimiser takes: xNES and CMA-ES keep n x n matrices (5,000 weights:
200 MB each), SNES and PGPE vectors of n."""


def check_size(name: str, n_weights: int, popsize: int) -> None:
    """ConfigError naming the setting if the search would not fit in memory or time (the limits above)."""
    if popsize > MAX_POPSIZE:
        raise ConfigError(f"optimizer.popsize must be at most {MAX_POPSIZE:,}, got {popsize:,}")
    if n_weights > MAX_WEIGHTS[name]:
        raise ConfigError(
            f"controller.hidden gives {n_weights:,} network weights; {name} takes at most {MAX_WEIGHTS[name]:,} "
            "(xnes and cmaes keep an n x n matrix, snes and pgpe vectors)"
        )


def default_popsize(n: int) -> int:
    """4 + floor(3 ln n): the default population size of xNES (23 for 584 weights)."""
    return 4 + math.floor(3 * math.log(n))
