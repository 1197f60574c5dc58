"""Scoring: a finished generalist on a task's training and test sets, after training.

``episodes`` runs one run's scoring episodes (``score_run``, the modes ``MODES``); ``blocks`` says
which rows of an experiment's ``scores.csv`` make a complete block of a run (torch- and
simulator-free, for the report). The experiment layer (``experiment.score``) decides which runs to
score and writes the file (``store.scores_file``).
"""

import importlib
from typing import Any

from morphgen.store.renames import renamed_attribute

# name: the module of this package that defines it (loaded on first use, so that the report, which
# needs only ``blocks``, never loads the simulators)
_HOMES = {
    "MODES": "episodes",
    "score_run": "episodes",
    "ScoredRun": "blocks",
    "complete_blocks": "blocks",
    "expected": "blocks",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        name = renamed_attribute(__name__, name)
    return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)
