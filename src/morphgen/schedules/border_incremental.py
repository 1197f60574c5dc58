"""border-incremental (alias border_incr): the incremental walk over the border of the grid only.

The authors' code (utils.py ``generate_border_morphologies``, evo.py ``"border_incr"``) lists the
grid's border in this order and walks it one morphology per generation, wrapping around: for each
value of parameter 1, (value, low 2) then (value, high 2); then for each value of parameter 2,
(low 1, value) then (high 1, value). Each corner appears twice, as in their list. Over the
validation grid (6 x 6) that is 24 morphologies a round. The paper does not report it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from morphgen.errors import ConfigError
from morphgen.schedules.state import Stateless


def border_walk(grid: np.ndarray) -> np.ndarray:
    """The authors' border list of a 2-parameter grid, in their order."""
    first, second = (np.unique(grid[:, k]) for k in range(2))
    rows = [(v, edge) for v in first for edge in (second[0], second[-1])]
    rows += [(edge, v) for v in second for edge in (first[0], first[-1])]
    return np.array(rows, dtype=float)


@dataclass
class BorderIncremental(Stateless):
    low: np.ndarray
    high: np.ndarray
    grid: np.ndarray

    def __post_init__(self) -> None:
        if self.grid.shape[1] != 2:
            raise ConfigError(
                f"schedule 'border-incremental' walks the border of a two-parameter grid; this space has "
                f"{self.grid.shape[1]} parameters (the incremental schedule walks any space)"
            )
        self._walk = border_walk(self.grid)  # derived from the grid, so no state

    def propose(self, generation: int, rng: np.random.Generator) -> np.ndarray:
        return self._walk[generation % len(self._walk)].copy()
