"""discrete random: a uniformly random member of the 36-morphology grid each generation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.schedules.state import Stateless


@dataclass
class DiscreteRandom(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        return self.grid[rng.integers(len(self.grid))].copy()
