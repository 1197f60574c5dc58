"""discrete incremental: walk the grid in order (parameter 1 fastest, then parameter 2), wrapping."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.schedules import register
from morphgen.schedules.stateless import Stateless


@register("incremental")
@dataclass
class Incremental(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        return self.grid[generation % len(self.grid)].copy()
