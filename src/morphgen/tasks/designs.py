"""Seeded low-discrepancy designs: a fixed number of morphologies spread over a box in any dimension.

A set whose full grid would exceed its budget is drawn instead from scipy's scrambled Sobol sequence
(``sobol``, the default) or a Latin hypercube (``lhs``), seeded by the space's ``design_seed`` and the
set's stream, never by a run's seed: every run of an experiment validates and is scored on the same
points. A region with a hole (the outer box minus the training box) keeps the design's points that
``keep`` accepts, in the design's order, drawing more until there are enough.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

from morphgen.errors import ConfigError

DESIGNS = ("sobol", "lhs")
STREAMS = ("validation", "train", "test")
"""The sets drawn from designs, each from its own stream of the design seed."""


def _sampler(qmc: Any, design: str, d: int, seed: tuple[int, int]) -> Any:
    rng = np.random.default_rng(list(seed))
    if design == "sobol":
        return qmc.Sobol(d, scramble=True, seed=rng)
    return qmc.LatinHypercube(d, seed=rng)


def draw(
    design: str,
    n: int,
    low: np.ndarray,
    high: np.ndarray,
    seed: tuple[int, int],
    keep: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """``n`` points of ``design`` over the box [low, high], only those ``keep`` (rows -> bools) accepts."""
    from scipy.stats import qmc  # on first use: importing scipy.stats would slow every command's start

    low, high = np.asarray(low, float), np.asarray(high, float)
    sampler = _sampler(qmc, design, len(low), seed)
    kept: list[np.ndarray] = []
    count = 0
    batch = n
    for _ in range(64):
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*balance properties.*")  # n need not be a power of 2
            points = qmc.scale(sampler.random(batch), low, high)
        if keep is not None:
            points = points[keep(points)]
        kept.append(points)
        count += len(points)
        if count >= n:
            return np.concatenate(kept)[:n]
        batch = 2 * batch
    raise ConfigError(
        "space: the outer range leaves too little room outside the training box to draw a test design from"
    )
