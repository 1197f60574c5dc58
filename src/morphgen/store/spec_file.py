"""An experiment's ``experiment.json``: its resolved spec with a checksum of its settings."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from morphgen.errors import RunDirError
from morphgen.store.layout import SPEC, json_bytes, write_atomic

SPEC_CHECK = "sha256"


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
    if stored is not None and stored != _spec_check(data):  # specs stored before checks have none
        raise damaged_spec(exp, f"its {SPEC_CHECK} does not match its settings: it was edited or garbled")
    return data


def write_spec(exp: str | Path, data: dict[str, Any]) -> None:
    """Store an experiment's resolved spec in ``experiment.json`` with a checksum of its settings."""
    write_atomic(Path(exp) / SPEC, json_bytes({**data, SPEC_CHECK: _spec_check(data)}))


def damaged_spec(exp: str | Path, reason: str) -> RunDirError:
    """The error for an experiment whose ``experiment.json`` cannot be used, saying how to recover."""
    return RunDirError(
        f"{Path(exp) / SPEC} is damaged ({reason}); restore it, or delete it and run "
        "`morphgen experiment run` again with the spec that made it"
    )
