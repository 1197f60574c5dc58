"""gaussian: centred in the training box, sigma = sigma_fraction x range per parameter, truncated.

The paper gives the centre and a diagonal covariance; sigma_fraction = 1/4 comes from the authors'
code ("gaussian1"; their "gaussian2" is 3/8). ``mean = "upper"`` centres it on the box's upper
corner instead, the authors' "gauss_dec" (utils.py), which the paper does not report.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.core.checks import one_of, positive
from morphgen.schedules.sampling import truncated
from morphgen.schedules.state import Stateless

MEANS = ("centre", "upper")


@dataclass
class Gaussian(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    sigma_fraction: float = 0.25
    mean: str = "centre"

    def __post_init__(self) -> None:
        self.sigma_fraction = positive("schedule.sigma_fraction", self.sigma_fraction)
        one_of("schedule.mean", self.mean, MEANS)

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        centre = (self.low + self.high) / 2 if self.mean == "centre" else self.high
        sigma = self.sigma_fraction * (self.high - self.low)
        return truncated(lambda: rng.normal(centre, sigma), self.low, self.high)
