"""feature-curriculum: variability on the non-discriminative parameters first, then on the rest.

The paper's first future direction, after Raviv et al. (2022, in the paper's references): learners
generalise better when variability comes first on the features that do not decide the outcome.
Morphologies come from ``within`` (one of the paper's distributions over the training box), in
phases, the parameters taken in ``order``:

1. until generation ``phase_fraction x horizon``: only the first parameter varies; the others stay
   at the box's centre;
2. ... N. with N parameters, one more varies at each of N - 1 evenly spaced boundaries up to
   ``phase_fraction x horizon``; from the last, all vary (with two: the paper's two phases).

``order`` is ``"param1-first"``, ``"param2-first"`` (two parameters), a list of the parameters'
numbers in the space's order (``[3, 1, 2]``: the third first), or ``"auto"``, which decides from the
run's own validation scores and needs no prior study: the first ``decide_after`` generations (phase
0) train at the box's centre; once generation ``decide_after - 1`` is validated, each validation
morphology's scores over those generations are averaged and each parameter's main effect on them
measured (``decomposition``, as the report's "which parameter matters": on a design, a chaos whose
degree is chosen by leave-one-out error, so an optimum mid-range counts); the parameters go in
order of rising main effect, the most discriminative last (ties: the later parameter first).

``horizon`` is the number of generations the fraction is of: by default the run's own, filled in
when the run starts and kept when it is extended (an extended run keeps its phase boundary).
``generations.csv`` records each generation's ``phase`` and ``first_param`` (its number; 0 until
decided), and with more than two parameters the whole ``order`` (``"3-1-2"``) and, for ``"auto"``,
``order_fit``: how sure the order is (``"Q2 0.934"``, ``"Q2 0.312 poor"`` below the report's
threshold ``decomposition.RELIABLE_Q2``, ``"exact"`` on a grid, ``"undecided"`` before).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphgen.core.checks import finite_scores, int_at_least, one_of, unit_interval
from morphgen.core.numbers import judged
from morphgen.errors import ConfigError
from morphgen.schedules import make
from morphgen.schedules.state import FieldState, later
from morphgen.space import decomposition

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
    ranking: list[int] = field(init=False, default_factory=list)
    phase: int = field(init=False, default=0)
    seen: int = field(init=False, default=0)
    sums: np.ndarray = field(init=False)
    fit_q2: float | None = later()
    """The leave-one-out Q² of the fit ``"auto"`` ranked by (None: on a grid, exact, or not decided);
    checkpointed once set, so a run on a grid (the paper's) checkpoints what it did before the fit
    was recorded."""

    def __post_init__(self) -> None:
        n = len(self.low)
        if n < 2:
            raise ConfigError(f"schedule 'feature-curriculum' orders two or more parameters; this space has {n}")
        if isinstance(self.order, list):
            if sorted(self.order) != list(range(1, n + 1)):
                raise ConfigError(f"schedule.order must list each of the parameters 1..{n} once, got {self.order!r}")
            self.ranking = [k - 1 for k in self.order]
            self.first = self.ranking[0]
        else:
            one_of("schedule.order", self.order, ORDERS)
            if self.order != "auto" and n != 2:
                raise ConfigError(
                    f"schedule.order {self.order!r} names one of two parameters; this space has {n}: "
                    'give the order as a list of parameter numbers, or "auto"'
                )
        self.phase_fraction = unit_interval("schedule.phase_fraction", self.phase_fraction)
        if self.horizon is not None:
            int_at_least("schedule.horizon", self.horizon, 1)
        one_of("schedule.within", self.within, WITHIN)
        int_at_least("schedule.decide_after", self.decide_after, 1)
        if self.order in ORDERS[1:]:
            self.first = ORDERS.index(self.order) - 1
            self.ranking = [self.first, 1 - self.first]
        self.sums = np.zeros(len(self.grid))
        self._within = make(self.within, self.low, self.high, self.grid)

    def _order(self) -> list[int]:
        """The parameters (0-based) in the order they start varying; empty until decided."""
        if not self.ranking and self.first >= 0:  # a state checkpointed before rankings were kept
            self.ranking = [self.first, 1 - self.first]
        return self.ranking

    def _phase_of(self, generation: int) -> int:
        if self.first < 0:
            return 0
        n = len(self.low)
        if self.horizon is None:
            return 1
        end = self.phase_fraction * self.horizon
        passed = sum(generation >= round(end * j / (n - 1)) for j in range(1, n))
        return 1 + passed

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        self.phase = self._phase_of(generation)
        centre = (self.low + self.high) / 2
        if self.phase == 0:
            return centre
        morphology = np.asarray(self._within.propose(generation, rng), dtype=float).copy()
        for held in self._order()[self.phase :]:
            morphology[held] = centre[held]
        return morphology

    def observe_validation(self, generation: int, scores: np.ndarray) -> None:
        """Gather the validation scores ``"auto"`` decides from, and decide once there are enough."""
        if self.first >= 0:
            return
        scores = finite_scores(
            scores,
            "schedule 'feature-curriculum' (order 'auto'): a validation",
            "the order is decided from finite validation scores: the task's episodes returned no number",
        )
        self.sums = self.sums + scores
        self.seen += 1
        if self.seen >= self.decide_after:
            means = self.sums / self.seen
            if len(self.low) == 2 and decomposition.is_full_grid(self.grid):
                first = 1 - decomposition.discriminative(decomposition.as_grid(self.grid, means))
                self.ranking = [first, 1 - first]
            else:
                found = decomposition.effects(self.grid, means, self.low, self.high)
                mains = found["main"]
                self.ranking = sorted(range(len(self.low)), key=lambda k: (mains[k], -k))
                if found["degree"] is not None:
                    self.fit_q2 = float(found["q2"])
            self.first = self.ranking[0]

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None:
        return None

    def record(self) -> dict[str, float | str]:
        row: dict[str, float | str] = {"phase": self.phase, "first_param": self.first + 1}
        if len(self.low) > 2:
            row["order"] = "-".join(str(k + 1) for k in self._order()) or "undecided"
            if self.order == "auto":
                row["order_fit"] = self._fit_words()
        return row

    def _fit_words(self) -> str:
        """How sure the decided order is: the fit's Q², marked ``poor`` below the report's threshold."""
        if self.first < 0:
            return "undecided"
        if self.fit_q2 is None:
            return "exact"
        poor = " poor" if self.fit_q2 < decomposition.RELIABLE_Q2 else ""
        return f"Q2 {judged(self.fit_q2, [decomposition.RELIABLE_Q2], 3)}{poor}"
