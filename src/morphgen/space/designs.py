"""Seeded space-filling designs: a fixed number of morphologies spread over a box in any dimension.

A set whose full grid would exceed its budget is drawn instead, seeded by the space's ``design_seed``
and the set's stream, never by a run's seed, so every run of an experiment validates and is scored
on the same points:

- ``lhs`` (the default): scipy's Latin hypercube optimised for centred discrepancy
  (``optimization="random-cd"``), any number of points;
- ``sobol``: scipy's scrambled Sobol sequence, whose balance holds for powers of two only, so a set
  takes the largest power of two within its budget (validation: 32 of 36).

A region with a hole (the outer box minus the training box) keeps the design's points outside the
hole, in the design's order, drawing more until there are enough. Each set's centred L2 discrepancy
(``discrepancy``, on the unit cube of its box) says how evenly it covers it: lower is better.
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

import numpy as np

from morphgen.errors import ConfigError

DESIGNS = ("lhs", "sobol")
STREAMS = ("validation", "train", "test")
"""The sets drawn from designs, each from its own stream of the design seed."""
EPS = 1e-9
"""How far outside a box a point may lie and still count as inside (grid values are rounded)."""


def size(design: str, budget: int) -> int:
    """How many points ``design`` draws for a set of at most ``budget``."""
    return budget if design == "lhs" else 1 << (budget.bit_length() - 1)


def inside(points: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Per row of ``points``: whether it lies in the box [low, high] (within ``EPS``)."""
    return np.all((points >= np.asarray(low) - EPS) & (points <= np.asarray(high) + EPS), axis=1)


def draw(
    design: str,
    budget: int,
    low: np.ndarray,
    high: np.ndarray,
    seed: tuple[int, int],
    hole: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """``size(design, budget)`` points of ``design`` over the box [low, high], none inside ``hole``
    (a box), as a new array. Cached: an optimised Latin hypercube takes seconds to draw."""
    key = (tuple(np.asarray(low, float).tolist()), tuple(np.asarray(high, float).tolist()))
    hole_key = None if hole is None else tuple(tuple(np.asarray(b, float).tolist()) for b in hole)
    return _draw(design, size(design, budget), *key, tuple(seed), hole_key).copy()


@functools.lru_cache(maxsize=64)
def _draw(
    design: str,
    n: int,
    low: tuple[float, ...],
    high: tuple[float, ...],
    seed: tuple[int, int],
    hole: tuple[tuple[float, ...], tuple[float, ...]] | None,
) -> np.ndarray:
    from scipy.stats import qmc  # on first use: importing scipy.stats would slow every command's start

    sampler = _sampler(qmc, design, len(low), seed)
    kept: list[np.ndarray] = []
    count, drawn = 0, 0
    for _ in range(64):
        batch = n if drawn == 0 else drawn  # Sobol's totals stay powers of two: n, 2n, 4n, ...
        points = qmc.scale(sampler.random(batch), low, high)
        drawn += batch
        if hole is not None:
            points = points[~inside(points, *hole)]
        kept.append(points)
        count += len(points)
        if count >= n:
            out = np.concatenate(kept)[:n]
            out.flags.writeable = False
            return out
    raise ConfigError(
        "space: the outer range leaves too little room outside the training box to draw a test design from"
    )


def _sampler(qmc: Any, design: str, d: int, seed: tuple[int, int]) -> Any:
    rng = np.random.default_rng(list(seed))
    if design == "sobol":
        return qmc.Sobol(d, scramble=True, seed=rng)
    return qmc.LatinHypercube(d, optimization="random-cd", seed=rng)


def discrepancy(points: np.ndarray, low: np.ndarray, high: np.ndarray) -> float:
    """The centred L2 discrepancy of ``points`` on the unit cube of the box [low, high] (scipy's)."""
    from scipy.stats import qmc

    unit = (np.asarray(points, float) - low) / np.where(np.asarray(high) > low, np.asarray(high) - low, 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a point on the box's edge is fine
        return float(qmc.discrepancy(np.clip(unit, 0.0, 1.0), method="CD"))
