"""A run directory read back and checked: config, table, generalist set, how far it got."""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from morphgen.core import kernels
from morphgen.core.renames import current_names
from morphgen.errors import ConfigError, RunDirError
from morphgen.store.generalists import GeneralistSet
from morphgen.store.layout import CHECKPOINT, CONFIG, GENERALISTS, TABLE, located_body
from morphgen.store.table import checked_rows, complete_lines, tail_of

CONFIG_KEYS = ("task", "seed", "generations", "schedule", "rollout")
"""Settings every ``config.json`` morphgen wrote holds (resolved, so never left out)."""

RECORDS = ("versions", "kernels", kernels.HISTORY, kernels.SCORED_WITH)
"""Keys of ``config.json`` that record where a run was computed, beside its settings."""


def run_settings(config: dict[str, Any]) -> dict[str, Any]:
    """A stored ``config.json`` without its records: the run's settings alone."""
    return {k: v for k, v in config.items() if k not in RECORDS}


def read_config(path: str | Path) -> dict[str, Any]:
    """A run directory's config.json, its settings under today's names; RunDirError if there is none or it
    is damaged."""
    path = Path(path)
    if not (path / CONFIG).is_file():
        raise RunDirError(f"{path} is not a morphgen run directory (no {CONFIG})")
    try:
        config = json.loads((path / CONFIG).read_text())
    except (ValueError, OSError) as exc:
        raise RunDirError(f"{path / CONFIG} is damaged ({exc})") from None
    if not isinstance(config, dict):
        raise RunDirError(f"{path / CONFIG} is damaged (not a JSON object)")
    try:
        config = current_names(config)
    except ConfigError as exc:
        raise RunDirError(f"{path / CONFIG} is damaged ({exc})") from None
    if "body" in config:
        config["body"] = located_body(path, config["body"])  # the run's own copy
    missing = [key for key in CONFIG_KEYS if key not in config]
    if missing or not isinstance(config["schedule"], dict) or "name" not in config["schedule"]:
        what = f"no {', '.join(missing)}" if missing else "schedule is not a table with a name"
        raise RunDirError(f"{path / CONFIG} is damaged ({what}: morphgen writes every resolved setting there)")
    return config


def read_generalists(path: str | Path) -> GeneralistSet:
    """G from ``generalists.npz``; RunDirError if it is damaged."""
    file = Path(path) / GENERALISTS
    if not file.exists():
        return GeneralistSet()
    try:
        with np.load(file, allow_pickle=False) as npz:
            return GeneralistSet.from_arrays(npz["generation"], npz["f"], npz["weights"])
    except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise RunDirError(f"{file} is damaged ({exc}); `morphgen train --resume` rebuilds it") from None


@dataclass
class Run:
    """A run read back from its directory."""

    path: Path
    config: dict[str, Any]
    generations: pd.DataFrame
    generalists: GeneralistSet

    @property
    def mixes_kernels(self) -> bool:
        """Whether the run's numbers were computed under several kernel records (``--accept-kernel-change``)."""
        return kernels.mixes_kernels(self.config)

    @property
    def final(self) -> np.ndarray:
        """The final generalist: the last member added to G."""
        if not self.generalists:
            raise RunDirError(f"{self.path} has no generalist yet")
        return self.generalists[-1].weights


def load_run(path: str | Path) -> Run:
    """Read a run directory: config, per-generation table, generalist set.

    RunDirError naming the file (and line) if any of them is damaged; only a last table line cut
    short by a kill mid-write is dropped, as the resume would drop it.
    """
    path = Path(path)
    config = read_config(path)
    table = path / TABLE
    lines = complete_lines(table) if table.exists() else []
    checked_rows(table, lines)
    frame = pd.read_csv(io.StringIO("".join(lines))) if len(lines) > 1 else pd.DataFrame()
    generalists = read_generalists(path)
    if len(frame) and not generalists:  # G is written before the generation's row
        raise RunDirError(
            f"{path / GENERALISTS} is missing though {table} holds {len(frame)} generations; "
            "`morphgen train --resume` rebuilds it"
        )
    return Run(path, config, frame, generalists)


@dataclass(frozen=True)
class Progress:
    """How far a run directory got, read in time independent of its table's length."""

    rows: int
    """Generations done, as the table's last whole row says."""
    checkpoint: int
    """The newest checkpoint's generation (0: none)."""
    damaged: bool
    """The table's header or last row is not whole, or G is missing though generations are done."""
    recent: list[dict[str, str]]
    """The table's last rows (``tail_of``)."""


def progress_of(path: str | Path) -> Progress | None:
    """How far the run in ``path`` got, from its table's end, its checkpoint manifest and whether G
    is there; None if no run was started there. Nothing else is read or judged."""
    path = Path(path)
    if not (path / CONFIG).exists():
        return None
    tail = tail_of(path / TABLE)
    try:
        checkpoint = int(json.loads((path / CHECKPOINT).read_bytes())["generation"])
    except (OSError, ValueError, KeyError, TypeError):
        checkpoint = 0
    lost_g = tail.rows > 0 and not (path / GENERALISTS).exists()
    return Progress(tail.rows, checkpoint, tail.damaged or lost_g, tail.recent)


def run_state(path: Path, generations: int) -> tuple[str, int]:
    """("done" | "started" | "damaged" | "pending", generations done) of one run directory, in time
    independent of its table's length (``progress_of``)."""
    progress = progress_of(path)
    if progress is None:
        return "pending", 0
    if progress.damaged:
        return "damaged", progress.rows
    if progress.checkpoint >= generations:  # a finished run whose table lost rows is not done: resuming it says why
        return ("done" if progress.rows >= generations else "damaged"), progress.rows
    return "started", progress.rows
