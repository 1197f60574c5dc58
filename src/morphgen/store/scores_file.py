"""An experiment's ``scores.csv``: one row per scored episode, each row with its own check."""

from __future__ import annotations

import hashlib
import io
from pathlib import Path

import numpy as np
import pandas as pd

from morphgen.core import renames
from morphgen.errors import RunDirError
from morphgen.store.layout import write_atomic
from morphgen.store.spec_file import has_check

SCORE_KEYS = ("task", "variant", "seed", "mode")
"""What one run's block of an experiment's ``scores.csv`` rows is keyed by."""


SCORE_COLUMNS = ("task", "variant", "schedule", "seed", "set", "morph_index", "episode", "score", "steps")
"""The columns every ``scores.csv`` has (beside ``mode``, ``reset_seed`` and the parameters)."""


ROW_CHECK = "check"
"""The last column of ``scores.csv``: each row's digest of the rest of its line, so that a damaged row
is found; the column's name carries the header's own digest (``check-<digest>``)."""


_OLD_LAST = b"steps"  # how the header of a file from before the checks ends


def _digest(line: bytes) -> bytes:
    return hashlib.sha256(line).hexdigest()[:16].encode()


def is_unchecked(path: str | Path) -> bool:
    """Whether a ``scores.csv`` was written before rows had checks (``write_scores`` gives it them)."""
    with open(path, "rb") as fh:
        return fh.readline().rstrip(b"\r\n").rpartition(b",")[2] == _OLD_LAST


def write_scores(path: str | Path, scores: pd.DataFrame) -> None:
    """Write an experiment's ``scores.csv`` atomically, each row ending in its own check."""
    lines = scores.to_csv(index=False).encode().splitlines()
    header = lines[0] + f",{ROW_CHECK}-".encode() + _digest(lines[0])
    write_atomic(Path(path), b"\n".join([header, *(line + b"," + _digest(line) for line in lines[1:])]) + b"\n")


def _checked_rows(path: Path, data: bytes) -> bytes:
    """``scores.csv`` without its checks and without the rows whose check does not match (cut, edited
    or garbled ones): their runs' blocks are then incomplete and get scored again. A file from before
    the checks passes whole; RunDirError if the header itself was damaged."""
    lines = data.splitlines()
    if not lines:
        return data
    head, _, last = lines[0].rpartition(b",")
    if last == _OLD_LAST:
        if has_check(path.parent):
            raise RunDirError(
                f"{path} has no row checks, though its experiment was written by a morphgen that writes them "
                "(they were removed); delete the file and `morphgen score`"
            )
        return data
    if last != f"{ROW_CHECK}-".encode() + _digest(head):
        raise RunDirError(f"{path}, line 1: the header is damaged; delete the file and `morphgen score`")
    kept = [head]
    for line in lines[1:]:
        body, _, check = line.rpartition(b",")
        if check == _digest(body):
            kept.append(body)
    return b"\n".join(kept) + b"\n"


def read_scores(path: str | Path) -> pd.DataFrame:
    """An experiment's ``scores.csv`` (empty if there is none), checked as ``load_run`` checks a table:
    rows whose check fails are left out (scoring them again restores them); RunDirError naming the
    file (and line) if it cannot be read, lacks a column or holds a score or seed that is not a
    finite number. Columns under their old names are read as today's (``core.renames.SCORE_COLUMNS``);
    rows written before scoring modes existed are ``mode = "fresh"``; before reset
    seeds were kept, their ``reset_seed`` is empty."""
    path = Path(path)
    if not path.exists():
        return pd.DataFrame()
    try:
        scores = pd.read_csv(io.BytesIO(_checked_rows(path, path.read_bytes())), encoding="utf-8")
    except pd.errors.EmptyDataError:
        return pd.DataFrame()
    except (UnicodeDecodeError, pd.errors.ParserError, ValueError) as exc:
        reason = str(exc).splitlines()[0]
        raise RunDirError(f"{path} is damaged ({reason}); delete it and `morphgen score`") from None
    missing = [c for c in SCORE_COLUMNS if c not in scores]
    if missing:
        raise RunDirError(f"{path} is damaged: no column {', '.join(missing)}; delete it and `morphgen score`")
    for column in ("score", "seed", "morph_index", "episode", "steps"):
        values = pd.to_numeric(scores[column], errors="coerce")
        bad = ~np.isfinite(values.to_numpy(dtype=float))
        if bad.any():
            line = int(np.flatnonzero(bad)[0]) + 2
            raise RunDirError(
                f"{path} line {line}: {column} {scores[column].iloc[line - 2]!r} is not a finite number; "
                "delete the file (or that run's rows) and `morphgen score`"
            )
        scores[column] = values.astype(float if column == "score" else np.int64)
    scores = scores.rename(columns=renames.SCORE_COLUMNS)
    if "mode" not in scores:
        scores.insert(scores.columns.get_loc("seed") + 1, "mode", "fresh")
    return scores
