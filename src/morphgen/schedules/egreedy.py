"""egreedy: the authors' code's "RL" schedule, epsilon-greedy over the validation grid's arms.

Written as a plugin would be, against the public schedule API only. Each arm (grid morphology) has
an action value Q; a generation trains on the best arm (ties at random) or, with probability
``epsilon``, on a uniformly random one; afterwards the chosen arm's Q moves toward the bandit's
improvement reward by ``alpha``: Q <- Q + alpha (r - Q). The paper's future work: a learned schedule.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphgen.checks import int_at_least, one_of, unit_interval
from morphgen.schedules import register
from morphgen.schedules.bandit import REWARD_RULES, improvement_reward
from morphgen.schedules.stateless import FieldState


@register("egreedy")
@dataclass
class EpsilonGreedy(FieldState):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    epsilon: float = 0.1
    alpha: float = 0.1
    window: int = 10
    reward_rule: str = "paper"
    q: np.ndarray = field(init=False)
    history: list[float] = field(init=False, default_factory=list)
    arm: int = field(init=False, default=-1)
    explored: bool = field(init=False, default=False)
    reward: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        self.epsilon = unit_interval("schedule.epsilon", self.epsilon)
        self.alpha = unit_interval("schedule.alpha", self.alpha)
        int_at_least("schedule.window", self.window, 1)
        one_of("schedule.reward_rule", self.reward_rule, REWARD_RULES)
        self.q = np.zeros(len(self.grid))

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        self.explored = bool(rng.random() < self.epsilon)
        if self.explored:
            self.arm = int(rng.integers(len(self.grid)))
        else:
            best = np.flatnonzero(self.q == self.q.max())
            self.arm = int(best[0] if len(best) == 1 else rng.choice(best))
        return self.grid[self.arm].copy()

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None:
        self.reward = improvement_reward(self.history, f, self.window, self.reward_rule)
        self.history = [*self.history, float(f)][-self.window :]
        self.q[self.arm] += self.alpha * (self.reward - self.q[self.arm])

    def record(self) -> dict[str, float]:
        row: dict[str, float] = {"arm": self.arm, "explored": self.explored, "reward": self.reward}
        row.update({f"q_{k:02d}": v for k, v in enumerate(self.q)})
        return row
