"""The run store, the bottom layer: every file of a run and an experiment directory, written and read back.

Nothing here loads torch. A run directory:

Files (every one written to a temporary name, then renamed, except the table, which only
ever grows by whole lines and is rewritten atomically when a resume cuts it back):

- ``config.json``      the fully resolved config, seed, package versions and math-kernel record
- ``generations.csv``  a row per generation (pandas: ``pd.read_csv(run / "generations.csv")``)
- ``generalists.npz``  the generalist set G: ``generation``, ``f``, ``weights`` (one row per member)
- ``checkpoint.json``  points at the newest ``checkpoints/gen-XXXXXX.npz`` with its SHA-256
- ``schedule.json``    the schedule's state at the last checkpoint (the bandit: alpha, beta, counts)
- ``sets.csv``         the validation, train and test morphologies of the run's space (designs included)
- ``run.lock``         while a process writes the run: its host, pid and start time

A run directory is written by one process at a time (``RunLock``), checked when it is read back
(``load_run``: header, consecutive generations, whole rows) and when it is resumed (the table must
hold exactly the generations before the checkpoint; the checkpoint's SHA-256 covers its generation
and a fingerprint of the config).
"""

from typing import Any

from morphgen.core.renames import current_keys, current_names, renamed_attribute, warn_old
from morphgen.store.layout import (
    BODY,
    CHECKPOINT,
    CHECKPOINTS,
    CONFIG,
    DESIGNS,
    GENERALISTS,
    LOCK,
    REPORT,
    REPORT_MARKER,
    RUNS,
    SCHEDULE,
    SCORES,
    SCORES_LOCK,
    SETS,
    SPEC,
    TABLE,
    TENSORBOARD,
    body_home,
    is_temporary,
    kept_body,
    run_path,
    temporary_dir,
    write_atomic,
)
from morphgen.store.lock import LOCK_STALE_S, RunLock, scores_lock
from morphgen.store.reader import (
    RECORDS,
    Progress,
    Run,
    load_run,
    progress_of,
    read_config,
    read_generalists,
    run_settings,
    run_state,
)
from morphgen.store.scores_file import SCORE_COLUMNS, SCORE_KEYS, read_scores, write_scores
from morphgen.store.spec_file import BODIES, damaged_spec, read_spec, write_spec
from morphgen.store.table import Tail, complete_lines, tail_of
from morphgen.store.writer import RunStore, is_run_dir, keep_files

__all__ = [
    "BODIES",
    "BODY",
    "CHECKPOINT",
    "CHECKPOINTS",
    "CONFIG",
    "DESIGNS",
    "GENERALISTS",
    "LOCK",
    "LOCK_STALE_S",
    "RECORDS",
    "REPORT",
    "REPORT_MARKER",
    "RUNS",
    "SCHEDULE",
    "SCORES",
    "SCORES_LOCK",
    "SCORE_COLUMNS",
    "SCORE_KEYS",
    "SETS",
    "SPEC",
    "TABLE",
    "TENSORBOARD",
    "Progress",
    "Run",
    "RunLock",
    "RunStore",
    "Tail",
    "body_home",
    "complete_lines",
    "current_keys",
    "current_names",
    "damaged_spec",
    "is_run_dir",
    "is_temporary",
    "keep_files",
    "kept_body",
    "load_run",
    "progress_of",
    "read_config",
    "read_generalists",
    "read_scores",
    "read_spec",
    "run_path",
    "run_settings",
    "run_state",
    "scores_lock",
    "tail_of",
    "temporary_dir",
    "warn_old",
    "write_atomic",
    "write_scores",
    "write_spec",
]


def __getattr__(name: str) -> Any:
    return globals()[renamed_attribute(__name__, name)]
