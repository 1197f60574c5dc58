"""Which morphology parameter matters: a two-way decomposition of scores over a grid of morphologies.

For a 2-parameter grid with one value per cell (e.g. the mean score per morphology), the total sum
of squares around the grand mean splits exactly into each parameter's main effect and their
interaction (the two-way ANOVA without replication). The parameter with the larger main-effect
share is the *discriminative* one. Both the report and the feature curriculum's ``"auto"`` order
use these functions, so they mean the same thing by it.
"""

from __future__ import annotations

import numpy as np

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


def discriminative(grid: np.ndarray) -> int:
    """0 or 1: the parameter whose main effect explains more of the variance (ties: parameter 1)."""
    shares = variance_shares(grid)
    return 0 if shares["param1"] >= shares["param2"] else 1
