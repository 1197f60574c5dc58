"""Episode reset seeds: every one derives from (run seed, stream, generation) or is fixed by design.

Training and validation seeds are 32-bit draws; scoring seeds (scoring a finished
generalist on the training grid and test set) live at 2**32 and above, so a score is never the
episode that selected the generalist, whatever a run's seed.
"""

from __future__ import annotations

import numpy as np

# Independent random streams derived from (seed, stream, generation).
POPULATION, VALIDATION, SCHEDULE, OPTIMIZER, VALIDATION_FIXED, SCORING = range(6)
VALIDATION_SEEDS = ("fixed", "per-generation", "zero")
"""fixed: one seed per validation morphology drawn once from the run seed (default);
per-generation: fresh seeds every generation; zero: seed 0 everywhere (the authors' code)."""
SCORING_BASE = 2**32
SCORED_SETS = ("train", "test")


def stream(seed: int, stream_id: int, generation: int = 0) -> np.random.SeedSequence:
    return np.random.SeedSequence([seed, stream_id, generation])


def episode_seeds(seed: int, stream_id: int, generation: int, n: int, shared: bool) -> np.ndarray:
    """Reset seeds for ``n`` episodes of one phase of one generation (all equal if ``shared``)."""
    seeds = stream(seed, stream_id, generation).generate_state(n, dtype=np.uint32).astype(np.int64)
    return np.full(n, seeds[0]) if shared else seeds


def validation_seeds(mode: str, seed: int, generation: int, n: int, shared: bool) -> np.ndarray:
    """Reset seeds of the ``n`` validation episodes of ``generation`` under ``mode``."""
    if mode == "zero":
        return np.zeros(n, dtype=np.int64)
    if mode == "fixed":
        return episode_seeds(seed, VALIDATION_FIXED, 0, n, shared)
    return episode_seeds(seed, VALIDATION, generation, n, shared)


def validation_seed_of(
    mode: str, seed: int, generation: int, grid: np.ndarray, shared: bool, morphology: np.ndarray
) -> int | None:
    """The reset seed validation at ``generation`` used for ``morphology``; None if ``grid`` (the
    validation morphologies) does not hold it."""
    hit = np.flatnonzero(np.all(np.isclose(grid, morphology), axis=1))
    return int(validation_seeds(mode, seed, generation, len(grid), shared)[hit[0]]) if len(hit) else None


def scoring_seeds(set_name: str, morph_index: np.ndarray, episode: np.ndarray) -> np.ndarray:
    """Reset seeds for scoring episodes, fixed per (set, morphology, episode) and the same for every run."""
    code = SCORED_SETS.index(set_name)
    return np.array(
        [
            SCORING_BASE + int(np.random.SeedSequence([SCORING, code, int(m), int(e)]).generate_state(1)[0])
            for m, e in zip(np.ravel(morph_index), np.ravel(episode), strict=True)
        ],
        dtype=np.int64,
    )
