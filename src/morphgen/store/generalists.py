"""The generalist set G of Algorithm 1: each generation's best candidate that validated better than
every earlier one, in the order they joined. One shape everywhere: the trainer, the file, the checkpoint."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np


class Generalist(NamedTuple):
    """One member of G: the generation it joined at, its validation score f, its weights."""

    generation: int
    f: float
    weights: np.ndarray


@dataclass
class GeneralistSet:
    """G, oldest first; the last member is the run's final generalist."""

    members: list[Generalist] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.members)

    def __getitem__(self, index: int) -> Generalist:
        return self.members[index]

    def __iter__(self):
        return iter(self.members)

    @property
    def best_f(self) -> float:
        """The f every newcomer must beat (infinite while G is empty)."""
        return self.members[-1].f if self.members else math.inf

    def offer(self, generation: int, f: float, weights: np.ndarray) -> bool:
        """Add the candidate if it beats every member (f lower than ``best_f``); whether it joined."""
        if not f < self.best_f:
            return False
        self.members.append(Generalist(int(generation), float(f), np.array(weights, dtype=np.float64)))
        return True

    def arrays(self, n_weights: int) -> dict[str, np.ndarray]:
        """G as the arrays of ``generalists.npz``: ``generation``, ``f``, ``weights`` (one row per member)."""
        return {
            "generation": np.array([m.generation for m in self.members], dtype=np.int64),
            "f": np.array([m.f for m in self.members], dtype=np.float64),
            "weights": np.array([m.weights for m in self.members], dtype=np.float64).reshape(len(self), n_weights),
        }

    @classmethod
    def from_arrays(cls, generation: np.ndarray, f: np.ndarray, weights: np.ndarray) -> GeneralistSet:
        """What ``arrays`` wrote."""
        return cls([Generalist(int(g), float(x), np.array(w)) for g, x, w in zip(generation, f, weights, strict=True)])
