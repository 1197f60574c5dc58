"""discrete incremental: walk the grid in order, wrapping around.

``order = "param1-fastest"`` (the paper's text: parameter 1 varies fastest, then parameter 2) or
``"param2-fastest"`` (the authors' code walks its grid that way).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.checks import one_of
from morphgen.errors import ConfigError
from morphgen.schedules.state import Stateless

ORDERS = ("param1-fastest", "param2-fastest")


@dataclass
class Incremental(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    order: str = "param1-fastest"

    def __post_init__(self) -> None:
        one_of("schedule.order", self.order, ORDERS)
        if self.order == "param2-fastest" and self.grid.shape[1] != 2:
            raise ConfigError(
                f"schedule.order 'param2-fastest' names two parameters; this task has {self.grid.shape[1]}"
            )

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        keys = self.grid.T if self.order == "param1-fastest" else self.grid.T[::-1]
        return self.grid[np.lexsort(keys)[generation % len(self.grid)]].copy()
