"""uniform: each parameter uniform over its training range."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.schedules.state import Stateless


@dataclass
class Uniform(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.low, self.high)
