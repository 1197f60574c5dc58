"""Scoring: a finished generalist on a task's training and test sets, after training.

``episodes`` runs one run's scoring episodes (``score_run``, the modes ``MODES``); ``blocks`` says
which rows of an experiment's ``scores.csv`` make a complete block of a run (torch- and
simulator-free, for the report). The experiment layer (``experiment.score``) decides which runs to
score and writes the file (``store.scores_file``).
"""

from morphgen.core import lazy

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


__getattr__ = lazy.attributes(__name__, _HOMES)
