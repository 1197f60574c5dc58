"""The blocks of an experiment's ``scores.csv``: which runs it holds completely, and only the spec's.

A run's block (task, variant, seed, scoring) is complete when it has exactly one row per (set,
morphology, episode) of the split it was scored on, each with that morphology's parameters; a
block cut short by a kill, or edited, is not. Torch-free, for the experiment layer and the report.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from morphgen import tasks
from morphgen.store import SCORE_KEYS


@dataclass(frozen=True)
class ScoredRun:
    """One run as scoring sees it: its key in ``scores.csv``, its directory, its space, training box
    and body file (a body-file task is registered from it wherever the run is read back)."""

    task: str
    variant: str
    seed: int
    path: Path
    train_box: dict[str, Any] = field(default_factory=dict, hash=False)
    space: Any = field(default="paper", hash=False)
    body: dict[str, Any] = field(default_factory=dict, hash=False)

    @classmethod
    def of(cls, config: dict[str, Any], variant: str, path: Path) -> ScoredRun:
        """The run whose settings (``config.json``'s or a spec's) are ``config``, under ``variant``."""
        box, space, body = config.get("train_box", {}), config.get("space", "paper"), config.get("body") or {}
        return cls(config["task"], variant, config["seed"], path, box, space, body)

    @property
    def task_obj(self) -> tasks.Task:
        settings = {"task": self.task, "space": self.space, "train_box": self.train_box}
        return tasks.of_run({**settings, "body": self.body} if self.body else settings)

    @property
    def key(self) -> tuple[str, str, int]:
        return self.task, self.variant, self.seed


def expected(t: tasks.Task, split: str, episodes: int) -> pd.DataFrame:
    """The (set, morph_index, <parameters>, episode) rows a complete block of task ``t`` (varying
    its run's space) has: what ``episodes.score_run`` scores, and what a block is checked against."""
    frames = []
    for set_name, grid in t.split(split).items():
        index = np.repeat(np.arange(len(grid)), episodes)
        frame = pd.DataFrame({"set": set_name, "morph_index": index})
        for k, name in enumerate(t.param_names):
            frame[name] = grid[index, k]
        frame["episode"] = np.tile(np.arange(episodes), len(grid))
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def complete_blocks(scores: pd.DataFrame, runs: list[ScoredRun], split: str, episodes: int) -> pd.DataFrame:
    """The rows of ``scores`` that belong to one of ``runs`` and to a complete block of it; every other
    row (other runs, cut or edited blocks) is left out."""
    if scores.empty:
        return scores
    wanted = {run.key: run for run in runs}
    keep = []
    for key, block in scores.groupby(list(SCORE_KEYS), sort=False):
        task, variant, seed, mode = key
        if (task, variant, seed) not in wanted:
            continue
        want = expected(wanted[task, variant, seed].task_obj, split, 1 if mode == "validation" else episodes)
        columns = list(want.columns)
        have = block[columns].sort_values(["set", "morph_index", "episode"], kind="stable").reset_index(drop=True)
        want = want.sort_values(["set", "morph_index", "episode"], kind="stable").reset_index(drop=True)
        if len(have) == len(want) and have.astype(str).equals(want.astype(str)):
            keep.append(block)
    return pd.concat(keep) if keep else scores.iloc[:0]
