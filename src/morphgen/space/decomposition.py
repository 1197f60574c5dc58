"""Which morphology parameter matters: a variance decomposition of scores over a set of morphologies.

For a 2-parameter grid with one value per cell (e.g. the mean score per morphology), the total sum
of squares around the grand mean splits exactly into each parameter's main effect and their
interaction (the two-way ANOVA without replication). The parameter with the larger main-effect
share is the *discriminative* one. Both the report and the feature curriculum's ``"auto"`` order
use these functions, so they mean the same thing by it.

In N dimensions (``effects``) each parameter has a *main effect* (the share of the variance its value
alone explains, Sobol's first-order index) and a *total effect* (the share it takes part in, its
interactions included). On a full grid both are exact (the functional ANOVA of the grid, with
equal weight per point; with two parameters the main effects are ``variance_shares``'). On a design
they are those of a Legendre polynomial chaos fitted by least squares (Sudret 2008) whose basis is
chosen by its corrected leave-one-out error (Blatman & Sudret 2011): each comes with the fit's
leave-one-out Q², a residual-bootstrap interval and the share no parameter explains, and is
``reliable`` only where Q² >= ``RELIABLE_Q2``.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.polynomial import legendre

from morphgen.core import fixedmath
from morphgen.core.checks import finite_scores
from morphgen.core.numbers import judged
from morphgen.errors import ConfigError

PARTS = ("param1", "param2", "interaction")


def as_grid(morphologies: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` laid out on the full grid of ``morphologies`` (n1 x n2: parameter 1 down, 2 across).

    Every combination of the two parameters' values must appear exactly once.
    """
    morphologies = np.asarray(morphologies, dtype=float)
    if morphologies.ndim != 2 or morphologies.shape[1] != 2:
        shape = morphologies.shape[1] if morphologies.ndim == 2 else morphologies.ndim
        raise ConfigError(f"the two-way variance decomposition takes morphologies of two parameters, got {shape}")
    firsts, i = np.unique(morphologies[:, 0], return_inverse=True)
    seconds, j = np.unique(morphologies[:, 1], return_inverse=True)
    grid = np.full((len(firsts), len(seconds)), np.nan)
    grid[i, j] = values
    if len(morphologies) != grid.size or np.isnan(grid).any():
        raise ConfigError("the morphologies must form a full grid, each point once")
    return grid


def variance_shares(grid: np.ndarray) -> dict[str, float]:
    """The share of the variance over the cells that each parameter's main effect and their
    interaction explain; the three sum to 1 (all 0 if the grid is constant)."""
    grid = np.asarray(grid, dtype=float)
    centred = grid - grid.mean()
    rows = centred.mean(axis=1, keepdims=True)
    cols = centred.mean(axis=0, keepdims=True)
    total = float((centred**2).sum())
    if total == 0.0:
        return dict.fromkeys(PARTS, 0.0)
    first = float(grid.shape[1] * (rows**2).sum())
    second = float(grid.shape[0] * (cols**2).sum())
    interaction = float(((centred - rows - cols) ** 2).sum())
    return {"param1": first / total, "param2": second / total, "interaction": interaction / total}


def is_full_grid(morphologies: np.ndarray) -> bool:
    """Whether every combination of the parameters' values appears exactly once."""
    morphologies = np.asarray(morphologies, dtype=float)
    levels = [len(np.unique(morphologies[:, k])) for k in range(morphologies.shape[1])]
    return int(np.prod(levels)) == len(morphologies) == len(np.unique(morphologies, axis=0))


GRID_ESTIMATOR = "exact (functional ANOVA of the full grid)"
RELIABLE_Q2 = 0.5
"""Below this leave-one-out Q² a chaos predicts less than half the variance of the points it did not
see: its effects are not reliable, and the report withholds them."""
BOOTSTRAP = 200
"""Residual-bootstrap refits behind each effect's 95% interval."""
MEASURED_COVERAGE = 0.88
"""The lowest share of reliable fits whose 95% effect intervals held the analytic Sobol index, over
every parameter of the known functions of ``benchmarks/interval_coverage.py effects`` (Ishigami at
256 and 400 points with and without noise, the 4-D G-function at 128 and 256 points; 40 designs
each): most parameters 0.98-1.00, the lowest Ishigami's x2 with noise at 256 points."""
MAX_TERMS = 300
"""The largest basis tried: fitting costs grow with its square, and 300 terms already resolve the
Ishigami function's effects to 0.003."""
MAX_DEGREE = 20
"""The highest total degree tried (where the term budget allows): Ishigami's effects need 9 to 10."""
Q_NORMS = (1.0, 0.75, 0.5)
"""Hyperbolic truncations tried at each degree (1: the full total-degree basis; smaller keeps fewer
interactions, so high degrees fit in few points: Blatman & Sudret 2011)."""


def effects(morphologies: np.ndarray, values: np.ndarray, low: Any = None, high: Any = None) -> dict[str, Any]:
    """Each parameter's ``main`` and ``total`` effect (shares of the variance of ``values``), their 95%
    intervals (``main_ci``, ``total_ci``: rows of [low, high]), and how sure they are: exact on a full
    grid (no interval), else those of a polynomial chaos over the box [low, high] (default: the
    points' own range) with its leave-one-out ``q2``, ``degree``, ``terms``, the ``unexplained`` share
    and whether it is ``reliable`` (q2 >= ``RELIABLE_Q2``). All zero if ``values`` is constant."""
    points = np.asarray(morphologies, dtype=float)
    values = finite_scores(values, "effects", "a fit to them would be meaningless: score those morphologies again")
    d = points.shape[1]
    if is_full_grid(points):
        return _without_fit(*_grid_effects(points, values), np.full((d, 2), np.nan), GRID_ESTIMATOR)
    if np.ptp(values) == 0:  # nothing varies: least squares would share out rounding noise
        return _without_fit(np.zeros(d), np.zeros(d), np.zeros((d, 2)), "constant values: nothing to explain")
    low = points.min(axis=0) if low is None else np.asarray(low, dtype=float)
    high = points.max(axis=0) if high is None else np.asarray(high, dtype=float)
    return chaos(points, values, low, high).effects()


def _without_fit(main: np.ndarray, total: np.ndarray, ci: np.ndarray, estimator: str) -> dict[str, Any]:
    """``effects``' answer where no chaos is fitted (a full grid, constant values): exact, so reliable."""
    return {
        "main": main,
        "total": total,
        "main_ci": ci,
        "total_ci": ci.copy(),
        "estimator": estimator,
        "q2": 1.0,
        "degree": None,
        "terms": None,
        "unexplained": 0.0,
        "reliable": True,
        "surrogate": None,
    }


def _grid_effects(points: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = points.shape[1]
    inverse = [np.unique(points[:, k], return_inverse=True) for k in range(d)]
    cube = np.empty(tuple(len(levels) for levels, _ in inverse))
    cube[tuple(index for _, index in inverse)] = values
    var = cube.var()
    if var == 0.0:
        return np.zeros(d), np.zeros(d)
    main = np.array([cube.mean(axis=tuple(a for a in range(d) if a != k)).var() / var for k in range(d)])
    total = np.array([cube.var(axis=k).mean() / var for k in range(d)])
    return main, total


@dataclass(frozen=True)
class Chaos:
    """A Legendre polynomial chaos fitted to ``values`` over the box [low, high] (Sudret 2008): its
    multi-indices, coefficients, leave-one-out residuals and Q²; it predicts, and gives the effects."""

    indices: tuple[tuple[int, ...], ...]
    """Every term but the constant's: a degree per parameter."""
    coef: np.ndarray
    """The constant's coefficient first, then one per index."""
    low: np.ndarray
    high: np.ndarray
    loo: np.ndarray
    """Each point's leave-one-out residual: its value minus the prediction of a fit without it."""
    q2: float
    """1 - (corrected) leave-one-out error / the values' variance: how much of the variance of
    points it did not see the fit predicts (1: all; 0: no better than the mean)."""
    solver: np.ndarray = field(repr=False, compare=False)
    """The matrix that maps values to coefficients: (X^T X)^-1 X^T."""

    @property
    def n(self) -> int:
        """The points it was fitted to."""
        return len(self.loo)

    @property
    def degree(self) -> int:
        return max((sum(a) for a in self.indices), default=0)

    @property
    def residual_variance(self) -> float:
        """The variance the chaos does not explain: the mean squared leave-one-out residual."""
        return float(fixedmath.sum_leading(self.loo**2) / len(self.loo))

    def predict(self, points: np.ndarray) -> np.ndarray:
        """The chaos at ``points`` (rows)."""
        return self.marginal(range(len(self.low)), points)

    def marginal(self, keep: Sequence[int], points: np.ndarray, coef: np.ndarray | None = None) -> np.ndarray:
        """The chaos averaged over every parameter not in ``keep`` (uniformly over the box), at
        ``points`` (rows of every parameter; only ``keep``'s columns matter): the constant and the
        terms of ``keep``'s parameters alone, since every other term averages to 0. ``coef``: other
        coefficients than the fit's, one column per draw (``bootstrap``), giving a column each."""
        kept = [k for k, a in enumerate(self.indices) if all(j in keep for j, e in enumerate(a) if e)]
        indices = [self.indices[k] for k in kept]
        drawn = self.coef[:, None] if coef is None else coef
        rows = np.concatenate([drawn[:1], drawn[1:][kept]])
        values = fixedmath.matmul(_basis(np.asarray(points, float), self.low, self.high, indices), rows)
        return values[:, 0] if coef is None else values

    def shares(self, coef: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        """Main and total shares, and the unexplained one, of the chaos with coefficients ``coef``
        (rows: the constant then the indices; columns: draws). Shares are of the chaos's variance
        plus the residual variance, so that what the fit does not explain is not shared out."""
        parts = coef[1:] ** 2
        d = len(self.low)
        main, total = np.zeros((d, coef.shape[1])), np.zeros((d, coef.shape[1]))
        for row, alpha in zip(parts, self.indices, strict=True):
            used = [j for j, k in enumerate(alpha) if k]
            for j in used:
                total[j] += row
            if len(used) == 1:
                main[used[0]] += row
        explained = fixedmath.sum_leading(parts) if len(parts) else np.zeros(coef.shape[1])
        var = explained + self.residual_variance
        safe = np.where(var > 0, var, 1.0)
        return main / safe, total / safe, self.residual_variance / safe

    def effects(self) -> dict[str, Any]:
        """``effects``' answer for this chaos, with residual-bootstrap 95% intervals (``BOOTSTRAP``
        refits of the fitted values plus resampled leave-one-out residuals, seeded, CPU-independent)."""
        main, total, unexplained = (x[..., 0] if np.ndim(x) else x for x in self.shares(self.coef[:, None]))
        bmain, btotal, _ = self.shares(self.bootstrap())
        q = judged(self.q2, [RELIABLE_Q2])
        return {
            "main": main,
            "total": total,
            "main_ci": _interval(bmain, main, float(unexplained)),
            "total_ci": _interval(btotal, total, float(unexplained)),
            "estimator": f"degree-{self.degree} Legendre chaos, {len(self.indices) + 1} terms, "
            f"least squares on {self.n} points (leave-one-out Q2 {q})",
            "q2": self.q2,
            "degree": self.degree,
            "terms": len(self.indices) + 1,
            "unexplained": float(unexplained),
            "reliable": bool(self.q2 >= RELIABLE_Q2),
            "surrogate": self,
        }

    def bootstrap(self) -> np.ndarray:
        """Coefficients refitted to fitted values plus leave-one-out residuals drawn with replacement,
        one column per draw: what the effects' intervals and the main-effect curves' bands come from."""
        rng = np.random.default_rng(20240708)  # fixed: the intervals are the same on every run of the report
        picks = rng.integers(0, self.n, size=(self.n, BOOTSTRAP))
        return self.coef[:, None] + fixedmath.matmul(self.solver, self.loo[picks])


def _interval(draws: np.ndarray, estimate: np.ndarray, unexplained: float) -> np.ndarray:
    """Per row of ``draws`` (bootstrap shares) a 95% interval for the share the parameter truly takes.

    Two errors are in a fitted share, and the interval holds both. Sampling error: the basic
    bootstrap interval (the percentiles reflected about ``estimate``), since a share is a sum of
    squared coefficients whose bootstrap lies above it (the square of a noisy coefficient), so the
    plain percentiles sit too high and never reach 0 for an inert parameter. What the basis misses:
    the variance no term holds (``unexplained``) may belong to any parameter, so the upper end is
    raised by it. Clipped to [0, 1] and widened to hold ``estimate``; its measured coverage is in
    ``benchmarks/interval_coverage.py`` and docs/reports.md."""
    low, high = np.percentile(draws, [2.5, 97.5], axis=1)
    low, high = 2 * estimate - high, 2 * estimate - low + unexplained
    low, high = np.clip(low, 0.0, 1.0), np.clip(high, 0.0, 1.0)
    return np.stack([np.minimum(low, estimate), np.maximum(high, estimate)], axis=1)


def chaos(points: np.ndarray, values: np.ndarray, low: np.ndarray, high: np.ndarray) -> Chaos:
    """The chaos whose basis (total degree up to ``MAX_DEGREE`` and hyperbolic truncation ``Q_NORMS``,
    at most half as many terms as points and ``MAX_TERMS``) has the smallest corrected leave-one-out
    error (Blatman & Sudret 2011). Every degree that fits the budget is tried: an oscillating
    response (the Ishigami function) fits worse at degrees 2 and 3 than at 1 and far better from 4
    on, so stopping at the first degrees that do no better keeps a line. The same bits on every CPU."""
    points, values = np.asarray(points, dtype=float), np.asarray(values, dtype=float)
    n, d = points.shape
    best, best_error = _fit(points, values, low, high, ())
    seen: set[tuple[tuple[int, ...], ...]] = set()
    norms = list(Q_NORMS)  # a truncation over the budget at one degree is over it at every higher one
    for degree in range(1, MAX_DEGREE + 1):
        bases = {q: _indices(d, degree, q) for q in norms}
        norms = [q for q in norms if len(bases[q]) + 1 <= _most_terms(n)]
        if not norms:
            break
        for indices in (bases[q] for q in norms):
            if indices in seen:
                continue
            seen.add(indices)
            fit, error = _fit(points, values, low, high, indices)
            if error < best_error:
                best, best_error = fit, error
    return best


def _most_terms(n: int) -> int:
    return min(max(n // 2, 2), MAX_TERMS)


@functools.cache
def _indices(d: int, degree: int, q: float) -> tuple[tuple[int, ...], ...]:
    """Multi-indices alpha != 0 with (sum alpha_i^q)^(1/q) <= degree, by total degree then lexically."""
    budget = degree**q + 1e-9

    def grow(prefix: tuple[int, ...], used: float) -> Iterator[tuple[int, ...]]:
        if len(prefix) == d:
            yield prefix
            return
        for k in range(degree + 1):
            if used + k**q > budget or sum(prefix) + k > degree:
                break
            yield from grow((*prefix, k), used + k**q)

    found = [a for a in grow((), 0.0) if sum(a) > 0]
    return tuple(sorted(found, key=lambda a: (sum(a), [-k for k in a])))


def _basis(points: np.ndarray, low: np.ndarray, high: np.ndarray, indices: Sequence[tuple[int, ...]]) -> np.ndarray:
    """The design matrix: a column of ones, then each index's product of orthonormal Legendre
    polynomials (sqrt(2k + 1) P_k, under the uniform measure on [-1, 1]) of the scaled points."""
    n, d = points.shape
    top = max((max(a) for a in indices), default=0)
    unit = 2 * (points - low) / np.where(high > low, high - low, 1.0) - 1
    per_axis = [
        np.stack([legendre.legval(unit[:, j], np.eye(top + 1)[k]) * np.sqrt(2 * k + 1) for k in range(top + 1)])
        for j in range(d)
    ]
    x = np.ones((n, len(indices) + 1))
    for col, alpha in enumerate(indices, start=1):
        for j, k in enumerate(alpha):
            if k:
                x[:, col] *= per_axis[j][k]
    return x


def _fit(
    points: np.ndarray, values: np.ndarray, low: np.ndarray, high: np.ndarray, indices: tuple[tuple[int, ...], ...]
) -> tuple[Chaos, float]:
    """The least-squares chaos on ``indices`` and its corrected leave-one-out error: the closed form
    e_i / (1 - h_i) of the hat matrix's diagonal h, times Chapelle's correction for the number of
    terms (n / (n - m) (1 + tr(C^-1) / n), C = X^T X / n), which penalises a basis near saturation."""
    x = _basis(points, low, high, indices)
    n, m = x.shape
    inv = fixedmath.inverse(fixedmath.matmul(x.T, x))
    solver = fixedmath.matmul(inv, x.T)  # coefficients = solver @ values
    coef = fixedmath.matmul(solver, values[:, None])[:, 0]
    fitted = fixedmath.matmul(x, coef[:, None])[:, 0]
    hat = fixedmath.sum_leading(solver * x.T)  # diag(X (X^T X)^-1 X^T), from the solver already at hand
    loo = (values - fitted) / np.maximum(1 - hat, 1e-12)
    raw = float(fixedmath.sum_leading(loo**2) / n)
    trace = float(fixedmath.sum_leading(np.diag(inv) * n)) if m else 0.0
    error = raw * (n / max(n - m, 1)) * (1 + trace / n)
    centred = values - fixedmath.sum_leading(values) / n
    var = float(fixedmath.sum_leading(centred**2) / n)
    q2 = 1.0 - error / var if var > 0 else 1.0
    return Chaos(indices=indices, coef=coef, low=low, high=high, loo=loo, q2=q2, solver=solver), error


def discriminative(grid: np.ndarray) -> int:
    """0 or 1: the parameter whose main effect explains more of the variance (ties: parameter 1)."""
    shares = variance_shares(grid)
    return 0 if shares["param1"] >= shares["param2"] else 1
