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
they are those of a Legendre polynomial chaos fitted by least squares (Sudret 2008, "Global
sensitivity analysis using polynomial chaos expansions"): total degree 2 where the design has at
least twice as many points as terms, degree 1 (no interactions: total = main) otherwise.
"""

from __future__ import annotations

import itertools
from typing import Any

import numpy as np
from numpy.polynomial import legendre

from morphgen import fixedmath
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


def effects(morphologies: np.ndarray, values: np.ndarray, low: Any = None, high: Any = None) -> dict[str, Any]:
    """Each parameter's ``main`` and ``total`` effect (shares of the variance of ``values``) and the
    ``estimator`` that gave them: exact on a full grid, else a polynomial chaos over the box
    [low, high] (default: the points' own range). All zero if ``values`` is constant."""
    points = np.asarray(morphologies, dtype=float)
    values = np.asarray(values, dtype=float)
    if is_full_grid(points):
        main, total = _grid_effects(points, values)
        return {"main": main, "total": total, "estimator": GRID_ESTIMATOR}
    low = points.min(axis=0) if low is None else np.asarray(low, dtype=float)
    high = points.max(axis=0) if high is None else np.asarray(high, dtype=float)
    return _chaos_effects(points, values, low, high)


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


def _chaos_effects(points: np.ndarray, values: np.ndarray, low: np.ndarray, high: np.ndarray) -> dict[str, Any]:
    n, d = points.shape
    degree = 2 if n >= 2 * _terms(d, 2) else 1
    indices = [a for a in itertools.product(range(degree + 1), repeat=d) if 0 < sum(a) <= degree]
    unit = 2 * (points - low) / np.where(high > low, high - low, 1.0) - 1  # onto [-1, 1]
    # orthonormal Legendre polynomials under the uniform measure: sqrt(2k + 1) P_k
    basis = [
        np.stack([legendre.legval(unit[:, j], np.eye(degree + 1)[k]) * np.sqrt(2 * k + 1) for k in range(degree + 1)])
        for j in range(d)
    ]
    design = np.ones((n, len(indices) + 1))
    for col, alpha in enumerate(indices, start=1):
        for j, k in enumerate(alpha):
            if k:
                design[:, col] *= basis[j][k]
    coef = _least_squares(design, values)[1:]
    parts = coef**2
    var = parts.sum()
    main, total = np.zeros(d), np.zeros(d)
    if var > 0:
        for share, alpha in zip(parts / var, indices, strict=True):
            used = [j for j, k in enumerate(alpha) if k]
            for j in used:
                total[j] += share
            if len(used) == 1:
                main[used[0]] += share
    return {"main": main, "total": total, "estimator": f"degree-{degree} Legendre chaos, least squares ({n} points)"}


def _least_squares(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The coefficients c minimising |x c - y|, the same bits on any CPU: the normal equations summed
    in a fixed order (``fixedmath.sum_leading``, not a BLAS) and solved by Gaussian elimination on
    Python floats; a column that depends on earlier ones gets 0. The chaos basis is orthonormal, so
    the normal equations are well conditioned (x^T x is about n times the identity)."""
    gram = fixedmath.sum_leading(x[:, :, None] * x[:, None, :]).tolist()
    rhs = fixedmath.sum_leading(x * y[:, None]).tolist()
    m = len(rhs)
    scale = max(abs(gram[k][k]) for k in range(m)) or 1.0
    rows = [[*gram[k], rhs[k]] for k in range(m)]
    pivots: list[int] = []
    for col in range(m):
        r = max(range(len(pivots), m), key=lambda i: abs(rows[i][col]), default=None)
        if r is None or abs(rows[r][col]) <= 1e-12 * scale:
            continue
        top = len(pivots)
        rows[top], rows[r] = rows[r], rows[top]
        for i in range(m):
            if i != top and rows[i][col] != 0.0:
                factor = rows[i][col] / rows[top][col]
                rows[i] = [a - factor * b for a, b in zip(rows[i], rows[top], strict=True)]
        pivots.append(col)
    coef = np.zeros(m)
    for top, col in enumerate(pivots):
        coef[col] = rows[top][m] / rows[top][col]
    return coef


def _terms(d: int, degree: int) -> int:
    return sum(1 for a in itertools.product(range(degree + 1), repeat=d) if sum(a) <= degree)


def discriminative(grid: np.ndarray) -> int:
    """0 or 1: the parameter whose main effect explains more of the variance (ties: parameter 1)."""
    shares = variance_shares(grid)
    return 0 if shares["param1"] >= shares["param2"] else 1
