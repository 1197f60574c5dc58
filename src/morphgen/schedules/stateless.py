"""The shared faces of schedules: state from their own fields, and nothing to learn for the stateless ones."""

from __future__ import annotations

from typing import Any

import numpy as np

from morphgen.schedules import load_state_into, state_of


class FieldState:
    """Mixin: ``state()`` / ``load_state()`` are the dataclass's ``init=False`` fields, as JSON."""

    def state(self) -> dict[str, Any]:
        return state_of(self)

    def load_state(self, state: dict[str, Any]) -> None:
        load_state_into(self, state)


class Stateless(FieldState):
    """Mixin: nothing to observe or record (and no fields to checkpoint)."""

    def observe(self, generation: int, morphology: np.ndarray, f: float, pop_best: float | None = None) -> None:
        return None

    def record(self) -> dict[str, float]:
        return {}
