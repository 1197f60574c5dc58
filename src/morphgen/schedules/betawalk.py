"""betawalk: Beta draws in cycles, each cycle visited in nearest-neighbour order (the authors' code).

Every ``samples_per_cycle`` generations a cycle of that many morphologies is drawn from the
``beta`` schedule's distribution (low + (high - low) x Beta(alpha, beta) per parameter); the
generations then visit them as a walk: each the closest remaining one (Euclidean distance in the
parameters' own units) to the one before, the first cycle starting at one of its draws at random
and every later cycle at the draw closest to where the previous one ended. So the walk favours the
edges, as beta does, but moves between neighbouring morphologies instead of jumping.

From the authors' utils.py (``generate_samples``, ``distr = "betawalk01"`` / ``"betawalk02"``):
alpha = beta = 0.1 (betawalk01; 0.2 is betawalk02) and ``samples_per_cycle = 50`` (biped.json,
ant.json). The paper does not report it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphgen.core.checks import int_at_least, positive
from morphgen.schedules.state import FieldState


@dataclass
class BetaWalk(FieldState):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    alpha: float = 0.1
    beta: float = 0.1
    samples_per_cycle: int = 50
    pending: np.ndarray = field(init=False)
    current: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        self.alpha = positive("schedule.alpha", self.alpha)
        self.beta = positive("schedule.beta", self.beta)
        int_at_least("schedule.samples_per_cycle", self.samples_per_cycle, 1)
        self.pending = np.empty((0, len(self.low)))
        self.current = np.empty(0)

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        if generation % self.samples_per_cycle == 0:
            size = (self.samples_per_cycle, len(self.low))
            self.pending = self.low + (self.high - self.low) * rng.beta(self.alpha, self.beta, size=size)
            if not self.current.size:
                self.current = self.pending[int(rng.integers(len(self.pending)))]
        nearest = int(np.argmin(np.linalg.norm(self.pending - self.current, axis=1)))
        self.current = self.pending[nearest]
        self.pending = np.delete(self.pending, nearest, axis=0)
        return self.current.copy()

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None:
        return None

    def record(self) -> dict[str, float]:
        return {}
