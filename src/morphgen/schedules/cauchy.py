"""cauchy: like gaussian but Cauchy (heavier tails), scale = scale_fraction x range, truncated.

The paper names the distribution; scale_fraction = 1/4 comes from the authors' code ("cauchy1";
their "cauchy2" is 3/8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.core.checks import positive
from morphgen.schedules.sampling import truncated
from morphgen.schedules.state import Stateless


@dataclass
class Cauchy(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    scale_fraction: float = 0.25

    def __post_init__(self) -> None:
        self.scale_fraction = positive("schedule.scale_fraction", self.scale_fraction)

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        centre, scale = (self.low + self.high) / 2, self.scale_fraction * (self.high - self.low)
        return truncated(lambda: centre + scale * rng.standard_cauchy(len(centre)), self.low, self.high)
