"""alp-gmm: an absolute-learning-progress teacher over the continuous training box (Portelas et al., 2019).

Written as a plugin would be, against the public schedule API only. As in TeachMyAgent's ALP-GMM:
every generation's (morphology, score) joins a history, where the score is the population's best
on that morphology; its ALP is |score - score of the nearest earlier morphology|. For the first
``fit_rate`` generations morphologies are uniform in the box; afterwards, every ``fit_rate``
generations, Gaussian mixtures with 2 .. ``max_components`` components are fitted (scikit-learn)
on the last ``fit_rate`` (morphology, ALP) points and the one with the best AIC is kept. A
generation then draws uniformly with probability ``random_task_ratio``, else from one Gaussian
picked in proportion to its mean ALP (clipped to the box): training goes where scores change.

Morphologies are scaled to [0, 1] per parameter for the mixture and the nearest neighbour, so that
parameters in different units weigh alike. The mixture is kept as arrays (weights, means,
covariances), so a restored schedule samples exactly as the original would.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from morphgen.core.checks import int_at_least, unit_interval
from morphgen.schedules.state import FieldState


@dataclass
class AlpGmm(FieldState):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    fit_rate: int = 250
    random_task_ratio: float = 0.2
    max_components: int = 10
    em_inits: int = 1
    tasks: list[list[float]] = field(init=False, default_factory=list)
    scores: list[float] = field(init=False, default_factory=list)
    alps: list[float] = field(init=False, default_factory=list)
    weights: list[float] = field(init=False, default_factory=list)
    means: list[list[float]] = field(init=False, default_factory=list)
    covariances: list[list[list[float]]] = field(init=False, default_factory=list)
    alp: float = field(init=False, default=0.0)

    def __post_init__(self) -> None:
        int_at_least("schedule.fit_rate", self.fit_rate, 2)
        int_at_least("schedule.max_components", self.max_components, 2)
        int_at_least("schedule.em_inits", self.em_inits, 1)
        self.random_task_ratio = unit_interval("schedule.random_task_ratio", self.random_task_ratio)

    def _unit(self, morphology: np.ndarray) -> np.ndarray:
        return (np.asarray(morphology, dtype=float) - self.low) / (self.high - self.low)

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        n = len(self.tasks)
        if n >= self.fit_rate and n % self.fit_rate == 0:
            self._fit(int(rng.integers(2**31)))
        if not self.weights or rng.random() < self.random_task_ratio:
            return rng.uniform(self.low, self.high)
        means = np.array(self.means)
        alp_means = np.clip(means[:, -1], 0, None)
        p = alp_means / alp_means.sum() if alp_means.sum() > 0 else np.full(len(means), 1 / len(means))
        k = int(rng.choice(len(means), p=p))
        draw = rng.multivariate_normal(means[k], np.array(self.covariances[k]))[:-1]
        return np.clip(self.low + draw * (self.high - self.low), self.low, self.high)

    def _fit(self, seed: int) -> None:
        from sklearn.mixture import GaussianMixture

        data = np.column_stack([np.array(self.tasks[-self.fit_rate :]), np.array(self.alps[-self.fit_rate :])])
        best, best_aic = None, np.inf
        for k in range(2, min(self.max_components, len(data) - 1) + 1):
            gmm = GaussianMixture(n_components=k, covariance_type="full", n_init=self.em_inits, random_state=seed)
            gmm.fit(data)
            aic = gmm.aic(data)
            if aic < best_aic:
                best, best_aic = gmm, aic
        if best is not None:
            self.weights = best.weights_.tolist()
            self.means = best.means_.tolist()
            self.covariances = best.covariances_.tolist()

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None:
        score = float(f if pop_best is None else pop_best)
        task = self._unit(morphology)
        if self.tasks:
            nearest = int(np.argmin(np.linalg.norm(np.array(self.tasks) - task, axis=1)))
            self.alp = abs(score - self.scores[nearest])
        else:
            self.alp = 0.0
        self.tasks = [*self.tasks, task.tolist()]
        self.scores = [*self.scores, score]
        self.alps = [*self.alps, self.alp]

    def record(self) -> dict[str, float]:
        return {"alp": self.alp, "components": len(self.weights)}
