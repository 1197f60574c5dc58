"""beta: low + (high - low) x Beta(alpha, beta) per parameter; alpha = beta = 0.1 (the paper) favours the edges.

The authors' code also has "beta02": alpha = beta = 0.2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.core.checks import positive
from morphgen.schedules.state import Stateless


@dataclass
class Beta(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    alpha: float = 0.1
    beta: float = 0.1

    def __post_init__(self) -> None:
        self.alpha = positive("schedule.alpha", self.alpha)
        self.beta = positive("schedule.beta", self.beta)

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        return self.low + (self.high - self.low) * rng.beta(self.alpha, self.beta, size=len(self.low))
