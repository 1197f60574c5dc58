"""Where everything lives: every file name of a run and an experiment directory, their paths, atomic writes."""

from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

CONFIG = "config.json"


TABLE = "generations.csv"


GENERALISTS = "generalists.npz"


CHECKPOINT = "checkpoint.json"


SETS = "sets.csv"
"""The run's validation, scored-train and test morphologies: one row each (``set``, ``index``, parameters)."""


DESIGNS = "designs.csv"
"""Beside ``sets.csv`` where a set is a design: per set, how it is made, its size and its discrepancy."""


SCHEDULE = "schedule.json"


BODY = "body"
"""A body-file task's own copy of its body file and the MJCF it names, in a run (or experiment)
directory: ``config.json``'s ``body.file`` names it relative to the directory."""


def body_home(task: str | None = None) -> str:
    """Where a directory keeps its copy of a body file, relative to it: a run's ``body``, an
    experiment's ``body/TASK``."""
    return BODY if task is None else f"{BODY}/{task}"


def kept_body(body: dict[str, Any], home: str) -> dict[str, Any]:
    """A body (``file`` and ``sha256``) as stored: its ``file`` the copy in ``home`` (``body_home``)."""
    return {**body, "file": f"{home}/{Path(body['file']).name}"}


def located_body(directory: str | Path, body: Any) -> Any:
    """A stored body as read back: its ``file`` the copy in ``directory``; anything else as it is."""
    if isinstance(body, dict) and isinstance(body.get("file"), str):
        return {**body, "file": str(Path(directory) / body["file"])}
    return body


CHECKPOINTS = "checkpoints"

CHECKPOINT_GLOB = "gen-*.npz"


def checkpoint_file(generation: int) -> str:
    """The name of checkpoint ``generation`` in ``checkpoints/``."""
    return f"gen-{generation:06d}.npz"


TENSORBOARD = "tensorboard"
"""TensorBoard's event files of a run tracked with it (``--track tensorboard``): the tracker's, not the run's."""


LOCK = "run.lock"


TMP_GLOB = ".*.tmp"


SPEC = "experiment.json"


RUNS = "runs"


SCORES = "scores.csv"


SCORES_LOCK = ".scores.lock"


REPORT = "report"
"""The experiment's report directory (``morphgen report``'s default ``--out``)."""


REPORT_MARKER = ".morphgen-report"
"""In every report directory: marks it as a report's, the only kind of non-empty directory a report
written elsewhere than ``EXP/report`` may replace files in."""


def write_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that a reader sees the old file or the new one, never a mix."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=TMP_GLOB[2:])
    try:
        os.fchmod(fd, 0o644)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(path)  # a failed write names no file of its own
        raise


def temporary_dir(path: Path) -> Path:
    """Where a directory ``path`` is built before its files move into place (``is_temporary`` knows it)."""
    return path.with_name(f".{path.name}.{os.getpid()}{TMP_GLOB[2:]}")


def is_temporary(path: Path) -> bool:
    """Whether ``path`` is a temporary ``write_atomic`` left behind when its process was killed."""
    return path.match(TMP_GLOB)


def npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    return buf.getvalue()


def json_bytes(obj: Any) -> bytes:
    return (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode()


def holding_dir(path: str | Path) -> Path | None:
    """The run or experiment directory ``path`` is, or lies in (the nearest), or None: where a file
    written at ``path`` would sit among files only morphgen writes."""
    path = Path(path)
    for folder in (path, *path.resolve().parents):
        if (folder / CONFIG).is_file() or (folder / SPEC).is_file():
            return folder
    return None


def run_path(task: str, variant: str, seed: int) -> str:
    """Where the run (task, variant, seed) of an experiment lives, relative to the experiment directory."""
    return f"{RUNS}/{task}/{variant}/seed-{seed}"
