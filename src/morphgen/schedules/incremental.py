"""discrete incremental: walk the validation set in order, wrapping around.

On a grid, ``order = "param1-fastest"`` (the paper's text: parameter 1 varies fastest, then
parameter 2, ...) or ``"param2-fastest"`` (the authors' code walks its grid that way; two parameters
only). A design has no rows to walk, so it is toured by nearest neighbour: from the point nearest
the training box's low corner, each step goes to the nearest point not yet visited (distances in
the box's unit cube, ties to the earlier point). That keeps consecutive bodies close, as the walk
along a grid row does.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from morphgen.core import fixedmath
from morphgen.core.checks import one_of
from morphgen.errors import ConfigError
from morphgen.schedules.state import Stateless
from morphgen.space import decomposition

ORDERS = ("param1-fastest", "param2-fastest")


@dataclass
class Incremental(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray
    order: str = "param1-fastest"

    def __post_init__(self) -> None:
        one_of("schedule.order", self.order, ORDERS)
        if self.order == "param2-fastest" and self.grid.shape[1] != 2:
            raise ConfigError(
                f"schedule.order 'param2-fastest' names two parameters; this space has {self.grid.shape[1]}"
            )

    @cached_property
    def walk(self) -> np.ndarray:
        """The validation set's indices in the order they are trained on."""
        if decomposition.is_full_grid(self.grid):
            return np.lexsort(self.grid.T if self.order == "param1-fastest" else self.grid.T[::-1])
        return nearest_neighbour_tour(self.grid, self.low, self.high)

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        return self.grid[self.walk[generation % len(self.grid)]].copy()


def nearest_neighbour_tour(points: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """The indices of ``points`` in nearest-neighbour order from the box's low corner (unit-cube
    distances summed in a fixed order, so the tour is the same on every CPU)."""
    unit = (np.asarray(points, float) - low) / np.where(high > low, high - low, 1.0)

    def squared(frm: np.ndarray) -> np.ndarray:
        return fixedmath.sum_leading(((unit - frm) ** 2).T)

    left = np.ones(len(unit), dtype=bool)
    tour, here = [], np.zeros(unit.shape[1])
    for _ in range(len(unit)):
        d = np.where(left, squared(here), np.inf)
        nxt = int(np.argmin(d))
        tour.append(nxt)
        left[nxt] = False
        here = unit[nxt]
    return np.array(tour, dtype=np.intp)
