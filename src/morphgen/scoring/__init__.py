"""Scoring: a finished generalist on a task's training and test sets, after training.

``episodes`` runs one run's scoring episodes (``score_run``, the modes ``MODES``); ``blocks`` says
which rows of a ``scores.csv`` make a complete block of a run (torch- and simulator-free, for the
report); ``scores`` scores the finished, unscored runs it is given into the file, under its lock
(``score_runs``). Which runs, sets and modes is the experiment's (``experiment.score``); the file's
format is the store's (``store.scores_file``), as every file's is.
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
    "score_runs": "scores",
}
__all__ = sorted(_HOMES)


__getattr__ = lazy.attributes(__name__, _HOMES)
