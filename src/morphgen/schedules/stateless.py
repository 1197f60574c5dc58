"""The shared face of schedules that keep no state between generations."""

from __future__ import annotations

from typing import Any

import numpy as np


class Stateless:
    """Mixin: nothing to observe, record or checkpoint."""

    def observe(self, generation: int, morphology: np.ndarray, f: float) -> None:
        return None

    def record(self) -> dict[str, float]:
        return {}

    def state(self) -> dict[str, Any]:
        return {}

    def load_state(self, state: dict[str, Any]) -> None:
        return None
