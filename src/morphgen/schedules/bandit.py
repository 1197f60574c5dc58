"""bandit (alias mab): Thompson sampling over the grid, one Beta(alpha_k, beta_k) arm per morphology.

After each generation the reward is r = 1 if the validation score f improved (strictly lower) on
the mean f of the preceding ``window`` generations (fewer at the start, r = 0 in the first); every
arm decays toward the prior by ``gamma``, then the chosen arm gets alpha += r, beta += 1 - r.
``reward_rule = "authors"`` instead compares with a mean that includes the current f and counts
ties as wins, as the paper's code does.

Sources of the defaults: the paper gives Thompson sampling, the reward, the decay rule and
window = 10; the authors' code gives gamma = 0.01 and the Beta(1, 1) prior.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphgen.core.checks import int_at_least, one_of, positive, unit_interval
from morphgen.schedules.state import FieldState

REWARD_RULES = ("paper", "authors")


def improvement_reward(history: list[float], f: float, window: int, rule: str = "paper") -> int:
    """1 if f improved on the mean f of the preceding ``window`` generations (the paper: strictly
    lower, 0 in the first generation; "authors": the mean includes f and ties count as wins)."""
    if rule == "authors":
        return int(f <= np.mean([*history, f][-window:]))
    if not history:
        return 0
    return int(f < np.mean(history[-window:]))


@dataclass
class Bandit(FieldState):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    prior_alpha: float = 1.0
    prior_beta: float = 1.0
    gamma: float = 0.01
    window: int = 10
    reward_rule: str = "paper"
    alpha: np.ndarray = field(init=False)
    beta: np.ndarray = field(init=False)
    counts: np.ndarray = field(init=False)
    history: list[float] = field(init=False, default_factory=list)
    arm: int = field(init=False, default=-1)
    reward: int = field(init=False, default=0)

    def __post_init__(self) -> None:
        self.prior_alpha = positive("schedule.prior_alpha", self.prior_alpha)
        self.prior_beta = positive("schedule.prior_beta", self.prior_beta)
        self.gamma = unit_interval("schedule.gamma", self.gamma)
        int_at_least("schedule.window", self.window, 1)
        one_of("schedule.reward_rule", self.reward_rule, REWARD_RULES)
        n = len(self.grid)
        self.alpha = np.full(n, self.prior_alpha)
        self.beta = np.full(n, self.prior_beta)
        self.counts = np.zeros(n, dtype=np.int64)

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        draws = rng.beta(self.alpha, self.beta)
        best = np.flatnonzero(draws == draws.max())
        self.arm = int(best[0] if len(best) == 1 else rng.choice(best))
        return self.grid[self.arm].copy()

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None:
        self.reward = self._reward(f)
        self.history = [*self.history, float(f)][-self.window :]
        g = self.gamma
        self.alpha = (1 - g) * self.alpha + g * self.prior_alpha
        self.beta = (1 - g) * self.beta + g * self.prior_beta
        self.alpha[self.arm] += self.reward
        self.beta[self.arm] += 1 - self.reward
        self.counts[self.arm] += 1

    def _reward(self, f: float) -> int:
        return improvement_reward(self.history, f, self.window, self.reward_rule)

    def record(self) -> dict[str, float]:
        row: dict[str, float] = {"arm": self.arm, "reward": self.reward}
        row.update({f"alpha_{k:02d}": a for k, a in enumerate(self.alpha)})
        row.update({f"beta_{k:02d}": b for k, b in enumerate(self.beta)})
        return row
