"""An experiment's ``experiment.json``: its resolved spec with a checksum of its settings."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from morphgen.errors import RunDirError
from morphgen.store.layout import SPEC, json_bytes, located_body, write_atomic

BODIES = "bodies"
"""The key of ``experiment.json`` holding its body-file tasks: each one's ``file`` (the experiment's
own copy, relative to its directory) and ``sha256``."""

SPEC_CHECK = "sha256"

TODAYS_MARK = "scoring"
"""A key only specs stored after checksums came have (the [scoring] table, named ``evaluation`` before)."""


def _spec_check(data: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def read_spec(exp: str | Path) -> dict[str, Any]:
    """An experiment directory's ``experiment.json`` as stored; RunDirError naming the file if there
    is none or it is not a JSON table (the caller checks its keys)."""
    path = Path(exp) / SPEC
    if not path.is_file():
        raise RunDirError(f"{exp} is not a morphgen experiment directory (no {SPEC})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (ValueError, OSError) as exc:
        raise damaged_spec(exp, str(exc)) from None
    if not isinstance(data, dict):
        raise damaged_spec(exp, "not a JSON table")
    stored = data.pop(SPEC_CHECK, None)
    if stored is None and TODAYS_MARK in data:  # only specs stored before checks, in the old names, have none
        raise damaged_spec(exp, f"its {SPEC_CHECK} was removed, though it is written in today's names")
    if stored is not None and stored != _spec_check(data):
        raise damaged_spec(exp, f"its {SPEC_CHECK} does not match its settings: it was edited or garbled")
    if isinstance(data.get(BODIES), dict):
        data[BODIES] = {task: located_body(exp, body) for task, body in data[BODIES].items()}
    return data


def has_check(exp: str | Path) -> bool:
    """Whether ``experiment.json`` in ``exp`` carries its checksum, so that the experiment was written
    by a morphgen that checks its files (and its ``scores.csv`` must carry row checks too)."""
    try:
        return SPEC_CHECK in json.loads((Path(exp) / SPEC).read_text(encoding="utf-8"))
    except (ValueError, OSError, TypeError):
        return False


def write_spec(exp: str | Path, data: dict[str, Any]) -> None:
    """Store an experiment's resolved spec in ``experiment.json`` with a checksum of its settings."""
    write_atomic(Path(exp) / SPEC, json_bytes({**data, SPEC_CHECK: _spec_check(data)}))


def damaged_spec(exp: str | Path, reason: str) -> RunDirError:
    """The error for an experiment whose ``experiment.json`` cannot be used, saying how to recover."""
    return RunDirError(
        f"{Path(exp) / SPEC} is damaged ({reason}); restore it, or delete it and run "
        "`morphgen experiment run` again with the spec that made it"
    )
