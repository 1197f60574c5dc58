"""What a design could detect: the power of the paper's test at an experiment's numbers of runs.

The paper judges a claim by a two-sided Mann-Whitney U at p < 0.05. The chance that this test
finds a difference that is there (its power) depends on the runs per side and on the size of the
difference, here Vargha-Delaney's A12. With few runs a real large difference is usually missed:
power 0.10 at 4 vs 4 runs, 0.34 at 10 vs 10, 0.83 at 30 vs 30 for A12 = 0.71, Vargha and Delaney's
"large". A "not significant" from such a design says nothing about the paper's claim either way.

Power is simulated: normal scores shifted so that A12 is the given value (A12 = Phi(shift / sqrt 2)),
``TRIALS`` seeded draws tested by scipy's ``mannwhitneyu`` as ``stats.mann_whitney`` calls it
(exact at small sizes, the normal approximation above), so it is the power of the very test the
report runs; its standard error is at most 0.005. The runs needed for a given A12 are the fewest
at which that same simulated power reaches its target, searched from Noether's (1987) formula for
the Mann-Whitney test (which asks for one or two runs more at these sizes).
"""

from __future__ import annotations

import functools
import math

import numpy as np
from scipy import stats as sps

LARGE_A12 = 0.71
"""Vargha and Delaney's (2000) threshold of a large effect: the effect each verdict's power is of."""
ADEQUATE = 0.8
"""Power at or above which a design that finds no significant difference counts as evidence of none."""
LEVEL = 0.05
"""The paper's significance level."""
TRIALS = 10_000
"""Simulated experiments behind each power."""
MAX_SIMULATED = 100
"""Runs per side up to which ``runs_needed`` simulates; past it, Noether's formula, whose asymptotics
hold there (within a run or two, on the safe side)."""


def _shift(a12: float) -> float:
    return math.sqrt(2.0) * float(sps.norm.ppf(a12))


@functools.lru_cache(maxsize=8)
def _noise(n_a: int, n_b: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng([20240708, n_a, n_b])
    return rng.normal(size=(TRIALS, n_a)), rng.normal(size=(TRIALS, n_b))


def _power_at_shift(n_a: int, n_b: int, shift: float) -> float:
    x, y = _noise(n_a, n_b)
    p = sps.mannwhitneyu(x, y + shift, alternative="two-sided", axis=1).pvalue
    return float(np.mean(p < LEVEL))


@functools.cache
def power(n_a: int, n_b: int, a12: float = LARGE_A12) -> float:
    """The chance that the paper's test finds p < 0.05 between ``n_a`` and ``n_b`` runs whose true
    difference is ``a12`` (either direction: A12 and 1 - A12 have the same power)."""
    if n_a < 1 or n_b < 1:
        return 0.0
    return _power_at_shift(n_a, n_b, _shift(max(a12, 1.0 - a12)))


@functools.cache
def detectable_a12(n_a: int, n_b: int, target: float = ADEQUATE) -> float:
    """The smallest A12 (>= 0.5) that ``n_a`` vs ``n_b`` runs detect with power ``target``, to 0.005;
    NaN where no difference, however large, reaches it (too few runs for p < 0.05 often enough)."""
    if n_a < 1 or n_b < 1 or power(n_a, n_b, 0.9999) < target:
        return float("nan")
    low, high = 0.5, 0.9999
    while high - low > 0.005:
        mid = (low + high) / 2
        low, high = (low, mid) if power(n_a, n_b, round(mid, 6)) >= target else (mid, high)
    return round(high, 3)


def runs_needed(a12: float, target: float = ADEQUATE) -> int | float:
    """Runs per side (equal sides) at which the report's own test detects a true ``a12`` with power
    ``target`` (``power``, as every verdict's): the fewest found searching down and up from Noether's
    (1987) (z_0.975 + z_power)^2 / (6 (A12 - 0.5)^2), which is used as it is past ``MAX_SIMULATED``;
    infinite for no effect (0.5)."""
    effect = abs(a12 - 0.5)
    if not effect > 0:
        return math.inf
    z = float(sps.norm.ppf(1 - LEVEL / 2) + sps.norm.ppf(target))
    n = math.ceil(z * z / (6 * effect * effect))
    if n > MAX_SIMULATED:
        return n
    while n > 1 and power(n - 1, n - 1, a12) >= target:
        n -= 1
    while power(n, n, a12) < target:
        n += 1
    return n
