"""The episodes of one run's scoring: its final generalist on the task's training and test sets, as
the paper reports them.

Two modes pick the episodes (``MODES``; the ``scoring`` column of ``scores.csv``):

- ``"fresh"`` (the default, the honest number): reset seeds fixed per (set, morphology, episode),
  the same for every run and apart from every validation seed (``seeds.scoring_seeds``), so a
  training-set score comes from new episodes, not the ones that selected the generalist.
- ``"validation"`` (the paper's): one episode per morphology from the reset seed the run's own
  validation used, so on a validation morphology it is the very episode that selected the final
  generalist (its ``val_*`` score at the generation it joined G). With ``validation_seeds = "zero"``
  (the authors' profile) every morphology resets with seed 0, as the authors' test.py does; otherwise
  a morphology validation never played gets its fresh seed.

``split`` names which outer-grid morphologies count as train and test (``tasks.SPLITS``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from morphgen import config as cfgmod
from morphgen import tasks
from morphgen.core import seeds
from morphgen.core.checks import one_of
from morphgen.rollout import EpisodeBatch, backends
from morphgen.scoring import blocks
from morphgen.store import load_run

MODES = ("fresh", "validation")


def score_run(
    run_dir: str | Path, backend: backends.Backend, episodes: int = 1, mode: str = "fresh", split: str = "box"
) -> pd.DataFrame:
    """One row per (set, morphology, episode) for the run's final generalist: ``set, morph_index,
    <parameter columns>, episode, reset_seed, score, steps`` (score = minus the episode return)."""
    one_of("scoring mode", mode, MODES)
    run = load_run(run_dir)
    cfg = cfgmod.of_run(run.config)
    task = cfg.spaced
    controller = cfg.network
    rows = blocks.expected(task, split, 1 if mode == "validation" else episodes)
    here = backends.on_device() if cfg.rollout.engine == "warp" else None
    frames = []
    for set_name, frame in rows.groupby("set", sort=False):
        morphologies = frame[list(task.param_names)].to_numpy()
        reset = seeds.scoring_seeds(set_name, frame["morph_index"].to_numpy(), frame["episode"].to_numpy())
        if mode == "validation":
            reset = _validation_seeds(cfg, task, run.generalists[-1].generation, morphologies, reset)
        batch = EpisodeBatch(
            cfg.task,
            controller,
            task.full(morphologies),
            np.tile(run.final, (len(frame), 1)),
            reset,
            cfg.rollout.max_steps,
            cfg.env,
            engine=cfg.rollout.engine,
            device=cfg.rollout.device,
        )
        res = backend.run(batch) if here is None else here.run(batch)
        frames.append(frame.assign(reset_seed=reset, score=-res.returns, steps=res.lengths))
    if here is not None:
        here.close()
    return pd.concat(frames, ignore_index=True)


def _validation_seeds(
    cfg: cfgmod.RunConfig, task: tasks.Task, generation: int, morphologies: np.ndarray, fresh: np.ndarray
) -> np.ndarray:
    """Each morphology's reset seed in the validation of ``generation`` (seed 0 for all under "zero";
    ``fresh`` where validation never played the morphology)."""
    rollout = cfg.rollout
    if rollout.validation_seeds == "zero":
        return np.zeros(len(morphologies), dtype=np.int64)
    validation, shared = task.validation_set(), rollout.episode_seeds == "shared"
    out = fresh.copy()
    for i, morphology in enumerate(morphologies):
        played = seeds.validation_seed_of(
            rollout.validation_seeds, cfg.seed, generation, validation, shared, morphology
        )
        if played is not None:
            out[i] = played
    return out
