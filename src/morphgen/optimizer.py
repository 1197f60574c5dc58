"""The optimiser's settings: which of EvoTorch's evolution strategies, its options, its population.

xNES is the paper's optimiser; SNES, CMA-ES and PGPE can be chosen by name. This module loads no
torch, so configs can be read and checked without it; ``searcher`` runs the chosen strategy.
"""

from __future__ import annotations

import importlib
import inspect
import math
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
    """ConfigError naming an ``optimizer.options`` key that the EvoTorch searcher ``name`` does not take."""
    if not options:
        return
    taken = set(inspect.signature(searcher_class(name).__init__).parameters) - {
        "self",
        "problem",
        "popsize",
        "stdev_init",
    }
    for key in options:
        if key not in taken:
            raise ConfigError(
                f"optimizer.options: unknown option {key!r} for {name}; allowed: {', '.join(sorted(taken))}"
            )


def default_popsize(n: int) -> int:
    """4 + floor(3 ln n): the default population size of xNES (23 for 584 weights)."""
    return 4 + math.floor(3 * math.log(n))
