"""Bodies out: a MuJoCo task's model at a morphology as an MJCF file (MuJoCo's own ``MjSpec.to_xml``),
so that other tools (the authors' code reads one XML per body) load exactly the bodies morphgen
trains and scores on: the same geometry, masses, joints, friction and gravity as the environment's,
and on rough or hilly ground the height field an episode of one reset seed draws.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pandas as pd

from morphgen import tasks
from morphgen.errors import ConfigError
from morphgen.space.designs import STREAMS
from morphgen.store.layout import holding_dir, write_atomic
from morphgen.tasks.base import Morphology, Task
from morphgen.tasks.mujoco_model import TERRAIN, TERRAIN_STREAM, MorphologyModelMixin, terrain_heights

INDEX = "bodies.csv"
"""The index a set's export writes beside its files: one row per body, its file and its values."""


def is_mujoco(task: Task) -> bool:
    """Whether ``task``'s bodies are MuJoCo models (and so can be written as MJCF)."""
    return isinstance(task.env_factory, type) and issubclass(task.env_factory, MorphologyModelMixin)


def mujoco_names() -> list[str]:
    """The registered tasks whose bodies are MuJoCo models."""
    return [name for name in tasks.names() if is_mujoco(tasks.get(name))]


def spec_of(
    task: Task, morphology: Morphology = None, env: Mapping[str, Any] | None = None, ground_seed: int = 0
) -> mujoco.MjSpec:
    """The model ``task``'s environment simulates at ``morphology`` with the settings ``env`` (a run's
    ``[env]``, which its profile filled in), as the env edits it: gymnasium's file, then the task's edit.
    Where its floor is a height field (``terrain_roughness``, ``hill_height``), the ground an episode
    reset with seed ``ground_seed`` stands on (each episode draws its own)."""
    if not is_mujoco(task):
        names = ", ".join(mujoco_names())
        raise ConfigError(f"task {task.name!r} is not a MuJoCo body; bodies are written for {names}")
    made = task.make_env(morphology, **dict(env or {}))
    try:
        spec = mujoco.MjSpec.from_file(made.fullpath)
        type(made)._spec_editor(spec, tuple(float(v) for v in made.morphology), dict(made.body))
        values = dict(zip(task.all_names, made.morphology.tolist(), strict=True))
    finally:
        made.close()
    model = spec.compile()  # to_xml writes what compiled; a model that does not compile is MuJoCo's error here
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "terrain") >= 0:
        _draw_ground(spec, model, [values[k] for k in TERRAIN], ground_seed)
    return spec


def _draw_ground(spec: mujoco.MjSpec, model: mujoco.MjModel, terrain: list[float], seed: int) -> None:
    """Write into the height field "terrain" the heights an episode reset with ``seed`` draws. MuJoCo
    scales a file's elevation data to a top of 1, so the field's height takes the highest sample."""
    heights = terrain_heights(np.random.default_rng([TERRAIN_STREAM, seed]), model, *terrain)
    field = spec.hfield("terrain")
    top = float(heights.max())
    if top > 0:
        field.userdata = (heights / top).ravel().tolist()
        field.size[2] *= top
    spec.compile()


def write_body(
    task: Task, morphology: Morphology, out: str | Path, env: Mapping[str, Any] | None = None, ground_seed: int = 0
) -> Path:
    """``out``: the MJCF file of ``task`` at ``morphology`` (written whole or not at all)."""
    out = Path(out)
    write_atomic(out, spec_of(task, morphology, env, ground_seed).to_xml().encode())
    return out


def write_set(
    task: Task, name: str, out: str | Path, env: Mapping[str, Any] | None = None, ground_seed: int = 0
) -> Path:
    """``out``: a folder holding one MJCF file per morphology of ``task``'s set ``name`` (validation,
    train or test) and ``bodies.csv`` naming each file with its parameter values; returns the index.
    An earlier export's folder has the files its index names replaced (``check_out``)."""
    if name not in STREAMS:
        raise ConfigError(f"the set to export must be one of {', '.join(STREAMS)}, got {name!r}")
    out = Path(out)
    full = task.full(task.sets()[name])
    for file in _earlier_files(out):
        (out / file).unlink(missing_ok=True)
    table = io.StringIO()
    rows = csv.writer(table, lineterminator="\n")
    rows.writerow(["file", "set", "index", *task.all_names])
    for index, morphology in enumerate(full):
        file = f"{task.name}-{name}-{index:04d}.xml"
        write_body(task, morphology, out / file, env, ground_seed)
        rows.writerow([file, name, index, *(repr(float(v)) for v in morphology)])
    write_atomic(out / INDEX, table.getvalue().encode())
    return out / INDEX


def on_drawn_ground(task: Task, morphologies: np.ndarray) -> bool:
    """Whether any of the full ``morphologies`` (rows) stands on rough or hilly ground, which each
    episode draws anew (so an exported file holds one draw of it)."""
    columns = [task.all_names.index(k) for k in TERRAIN if k in task.all_names]
    return bool(columns) and bool(np.any(np.atleast_2d(morphologies)[:, columns] > 0))


def check_out(out: str | Path, one_body: bool) -> None:
    """ConfigError naming ``--out`` where writing there would replace or mix with files no export
    wrote: inside a run or experiment directory, an existing file (one body) or a directory (one
    body), or a non-empty folder that is not an earlier export's (a set: one holding ``bodies.csv``
    and only the files it names). Checked before anything is written."""
    out = Path(out)
    folder = holding_dir(out)
    if folder is not None:
        raise ConfigError(
            f"export-body --out {out}: that is inside the run or experiment directory {folder}, whose files "
            "an export must not touch; give a path outside it"
        )
    if one_body:
        if out.is_dir():
            raise ConfigError(
                f"export-body --out {out} is a folder; give a file name (FILE.xml), or --of SET for a folder"
            )
        if out.exists():
            raise ConfigError(f"export-body --out {out} exists; give a new file name, or remove it to write it again")
        return
    if out.exists() and not out.is_dir():
        raise ConfigError(f"export-body --out {out} is a file; give a new or empty folder for a set of bodies")
    if out.is_dir():
        held = {p.name for p in out.iterdir()}
        if held and held - {INDEX, *_earlier_files(out)}:
            shown = ", ".join(sorted(held)[:3]) + (", ..." if len(held) > 3 else "")
            raise ConfigError(
                f"export-body --out {out} holds files no export wrote ({shown}); give a new or empty folder, or "
                "an earlier export's"
            )


def _earlier_files(out: Path) -> list[str]:
    """The body files an earlier export's ``bodies.csv`` in ``out`` names (none where there is none)."""
    index = out / INDEX
    if not index.is_file():
        return []
    try:
        files = pd.read_csv(index)["file"].astype(str).tolist()
    except (ValueError, KeyError, pd.errors.ParserError):
        return []
    return [f for f in files if Path(f).name == f]
