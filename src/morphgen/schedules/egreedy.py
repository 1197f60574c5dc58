"""egreedy: the authors' code's "RL" schedule, epsilon-greedy over the validation grid's arms.

Written as a plugin would be, against the public schedule API only. Each arm (grid morphology) has
an action value Q, starting at ``q_init``; a generation trains on the best arm (ties at random) or,
with probability ``epsilon``, on a uniformly random one; afterwards the chosen arm's Q moves toward
the bandit's improvement reward by ``alpha``: Q <- Q + alpha (r - Q).

Every default is the authors' (evo.py, ``training_schedule == "RL"``): Q starts at 0.5 (``V = 0.5``),
epsilon 0.1, alpha 0.1, the last 10 f, and their reward rule (the mean includes the current f, ties
win). Q starting at 0.5 keeps every arm in play: an arm that fails drops below the untried ones; at
0 the first arm that pays once would stay greedy for good. The paper does not report it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphgen.core.checks import int_at_least, one_of, unit_interval
from morphgen.schedules.bandit import REWARD_RULES, improvement_reward
from morphgen.schedules.state import FieldState


@dataclass
class EpsilonGreedy(FieldState):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    epsilon: float = 0.1
    alpha: float = 0.1
    window: int = 10
    reward_rule: str = "authors"
    q_init: float = 0.5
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
        self.q_init = unit_interval("schedule.q_init", self.q_init)
        self.q = np.full(len(self.grid), self.q_init)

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
