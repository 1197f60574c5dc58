"""Scores of finished generalists on a task's training grid and test set: the paper's evaluation.

Every run faces the same episodes: reset seeds are fixed per (set, morphology, episode) and lie
apart from every validation seed (``seeds.scoring_seeds``), so the training-grid score is an
honest re-evaluation, not the number that selected the generalist.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from morphgen import config as cfgmod
from morphgen import seeds, tasks
from morphgen.evaluation import EpisodeBatch, backends
from morphgen.runstore import load_run, settings_of

SETS = seeds.SETS


def score_run(run_dir: str | Path, backend: backends.Backend, episodes: int = 1) -> pd.DataFrame:
    """One row per (set, morphology, episode) for the run's final generalist: ``set, morph_index,
    <parameter columns>, episode, score, steps`` (score = minus the episode return)."""
    run = load_run(run_dir)
    cfg = cfgmod.from_dict(settings_of(run.config))
    task = tasks.get(cfg.task).with_train_box(cfg.train_box)
    controller = cfgmod.controller_of(cfg)
    frames = []
    for set_name, grid in (("train", task.train_grid()), ("test", task.test_set())):
        index = np.repeat(np.arange(len(grid)), episodes)
        episode = np.tile(np.arange(episodes), len(grid))
        batch = EpisodeBatch(
            cfg.task,
            controller,
            grid[index],
            np.tile(run.final, (len(index), 1)),
            seeds.scoring_seeds(set_name, index, episode),
            cfg.evaluation.max_steps,
            cfg.env,
        )
        res = backend.run(batch)
        frame = pd.DataFrame({"set": set_name, "morph_index": index})
        for k, name in enumerate(task.param_names):
            frame[name] = grid[index, k]
        frame["episode"] = episode
        frame["score"] = -res.returns
        frame["steps"] = res.lengths
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)
