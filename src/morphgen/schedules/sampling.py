"""Drawing inside the training box: the truncation the continuous schedules share."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def truncated(sample: Callable[[], np.ndarray], low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Redraw each parameter from ``sample`` (one value per parameter) until it lies in [low, high]."""
    out = sample()
    bad = (out < low) | (out > high)
    while bad.any():
        out = np.where(bad, sample(), out)
        bad = (out < low) | (out > high)
    return out
