"""feature-curriculum: variability on the non-discriminative parameter first, then on both.

The paper's first future direction, after Raviv et al. (2022, in the paper's references): learners
generalise better when variability comes first on the features that do not decide the outcome.
Morphologies come from ``within`` (one of the paper's distributions over the training box), in
phases:

1. until generation ``phase_fraction x horizon``: only the first parameter varies; the other, the
   discriminative one, stays at the box's centre;
2. from then on: both vary.

``order`` says which parameter goes first: ``"param1-first"``, ``"param2-first"``, or ``"auto"``,
which decides from the run's own validation scores and needs no prior study: the first
``decide_after`` generations (phase 0) train at the box's centre; once generation
``decide_after - 1`` is validated, each validation morphology's scores over those generations are
averaged, laid out on the validation grid and split into main effects and interaction
(``decomposition.variance_shares``, as the report's "which parameter matters"); the parameter whose
main effect explains more is the discriminative one, and the other goes first.

``horizon`` is the number of generations the fraction is of: by default the run's own, filled in
when the run starts and kept when it is extended (an extended run keeps its phase boundary).
``generations.csv`` records each generation's ``phase`` and ``first_param`` (1 or 2; 0 until decided).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphgen import decomposition
from morphgen.checks import int_at_least, one_of, unit_interval
from morphgen.errors import ConfigError
from morphgen.schedules import make
from morphgen.schedules.state import FieldState

ORDERS = ("auto", "param1-first", "param2-first")
WITHIN = ("uniform", "random", "gaussian", "cauchy", "beta")


@dataclass
class FeatureCurriculum(FieldState):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    order: str = "auto"
    phase_fraction: float = 0.5
    horizon: int | None = None
    within: str = "uniform"
    decide_after: int = 10
    first: int = field(init=False, default=-1)
    phase: int = field(init=False, default=0)
    seen: int = field(init=False, default=0)
    sums: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if len(self.low) != 2:
            raise ConfigError(f"schedule 'feature-curriculum' orders two parameters; this task has {len(self.low)}")
        one_of("schedule.order", self.order, ORDERS)
        self.phase_fraction = unit_interval("schedule.phase_fraction", self.phase_fraction)
        if self.horizon is not None:
            int_at_least("schedule.horizon", self.horizon, 1)
        one_of("schedule.within", self.within, WITHIN)
        int_at_least("schedule.decide_after", self.decide_after, 1)
        if self.order != "auto":
            self.first = ORDERS.index(self.order) - 1
        self.sums = np.zeros(len(self.grid))
        self._within = make(self.within, self.low, self.high, self.grid)

    def _phase_of(self, generation: int) -> int:
        if self.first < 0:
            return 0
        boundary = None if self.horizon is None else round(self.phase_fraction * self.horizon)
        return 1 if boundary is None or generation < boundary else 2

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        self.phase = self._phase_of(generation)
        centre = (self.low + self.high) / 2
        if self.phase == 0:
            return centre
        morphology = np.asarray(self._within.propose(generation, rng), dtype=float).copy()
        if self.phase == 1:
            held = 1 - self.first
            morphology[held] = centre[held]
        return morphology

    def observe_validation(self, generation: int, scores: np.ndarray) -> None:
        """Gather the validation scores ``"auto"`` decides from, and decide once there are enough."""
        if self.first >= 0:
            return
        self.sums = self.sums + np.asarray(scores, dtype=float)
        self.seen += 1
        if self.seen >= self.decide_after:
            grid = decomposition.as_grid(self.grid, self.sums / self.seen)
            self.first = 1 - decomposition.discriminative(grid)

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None:
        return None

    def record(self) -> dict[str, float]:
        return {"phase": self.phase, "first_param": self.first + 1}
