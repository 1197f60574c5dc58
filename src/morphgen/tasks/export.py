"""Bodies out: a MuJoCo task's model at a morphology as an MJCF file (MuJoCo's own ``MjSpec.to_xml``),
so that other tools (the authors' code reads one XML per body) load exactly the bodies morphgen
trains and scores on: the same geometry, masses, joints, friction and gravity as the environment's.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco

from morphgen import tasks
from morphgen.errors import ConfigError
from morphgen.space.designs import STREAMS
from morphgen.store.layout import write_atomic
from morphgen.tasks.base import Morphology, Task
from morphgen.tasks.mujoco_model import MorphologyModelMixin

INDEX = "bodies.csv"
"""The index a set's export writes beside its files: one row per body, its file and its values."""


def is_mujoco(task: Task) -> bool:
    """Whether ``task``'s bodies are MuJoCo models (and so can be written as MJCF)."""
    return isinstance(task.env_factory, type) and issubclass(task.env_factory, MorphologyModelMixin)


def mujoco_names() -> list[str]:
    """The registered tasks whose bodies are MuJoCo models."""
    return [name for name in tasks.names() if is_mujoco(tasks.get(name))]


def spec_of(task: Task, morphology: Morphology = None, env: Mapping[str, Any] | None = None) -> mujoco.MjSpec:
    """The model ``task``'s environment simulates at ``morphology`` with the settings ``env`` (a run's
    ``[env]``, which its profile filled in), as the env edits it: gymnasium's file, then the task's edit."""
    if not is_mujoco(task):
        names = ", ".join(mujoco_names())
        raise ConfigError(f"task {task.name!r} is not a MuJoCo body; bodies are written for {names}")
    made = task.make_env(morphology, **dict(env or {}))
    try:
        spec = mujoco.MjSpec.from_file(made.fullpath)
        type(made)._spec_editor(spec, tuple(float(v) for v in made.morphology), dict(made.body))
    finally:
        made.close()
    spec.compile()  # to_xml writes what compiled; a model that does not compile is MuJoCo's error here
    return spec


def write_body(task: Task, morphology: Morphology, out: str | Path, env: Mapping[str, Any] | None = None) -> Path:
    """``out``: the MJCF file of ``task`` at ``morphology`` (written whole or not at all)."""
    out = Path(out)
    write_atomic(out, spec_of(task, morphology, env).to_xml().encode())
    return out


def write_set(task: Task, name: str, out: str | Path, env: Mapping[str, Any] | None = None) -> Path:
    """``out``: a folder holding one MJCF file per morphology of ``task``'s set ``name`` (validation,
    train or test) and ``bodies.csv`` naming each file with its parameter values; returns the index."""
    if name not in STREAMS:
        raise ConfigError(f"the set to export must be one of {', '.join(STREAMS)}, got {name!r}")
    out = Path(out)
    full = task.full(task.sets()[name])
    table = io.StringIO()
    rows = csv.writer(table, lineterminator="\n")
    rows.writerow(["file", "set", "index", *task.all_names])
    for index, morphology in enumerate(full):
        file = f"{task.name}-{name}-{index:04d}.xml"
        write_body(task, morphology, out / file, env)
        rows.writerow([file, name, index, *(repr(float(v)) for v in morphology)])
    write_atomic(out / INDEX, table.getvalue().encode())
    return out / INDEX
