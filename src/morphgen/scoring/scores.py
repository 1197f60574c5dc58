"""Scoring runs into a ``scores.csv``: each finished, unscored run's final generalist on the scored
sets, in every mode asked for, under the file's lock, written after each run so a stop keeps what is done."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from morphgen.core import kernels
from morphgen.errors import ReproducibilityError
from morphgen.rollout import backends
from morphgen.scoring.blocks import ScoredRun, complete_blocks
from morphgen.scoring.episodes import score_run
from morphgen.store import (
    CONFIG,
    SCORE_KEYS,
    SCORES,
    RunLock,
    RunStore,
    read_config,
    read_scores,
    run_state,
    scores_lock,
    write_scores,
)


def score_runs(
    target: Path,
    runs: list[ScoredRun],
    *,
    episodes: int,
    modes: list[str],
    split: str,
    backend: str = "processes",
    ray_address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    accept_kernel_change: bool = False,
) -> pd.DataFrame:
    """Score each of ``runs`` that is finished and not yet scored in ``target/scores.csv``, ``episodes``
    episodes per morphology of ``split``'s sets in each of ``modes``; returns these runs' scores.

    Rows of other runs in the file are kept as they are; a block of ours cut short or edited is scored
    again. A run is scored only where its episodes compute as they did when it was trained, unless
    ``accept_kernel_change``: then its ``config.json`` records the kernels its scores came from."""
    path = target / SCORES
    with scores_lock(target):
        stored = read_scores(path)
        ours = {run.key for run in runs}
        scores = complete_blocks(stored, runs, split, episodes)
        keys = zip(stored.get("task", []), stored.get("variant", []), stored.get("seed", []), strict=True)
        foreign = stored[[key not in ours for key in keys]]
        scored = set() if scores.empty else set(zip(*(scores[c] for c in SCORE_KEYS), strict=True))
        todo = [(run, mode) for run in runs for mode in modes if (*run.key, mode) not in scored and _finished(run.path)]
        if not todo:
            return scores
        for run_dir in dict.fromkeys(run.path for run, _ in todo):
            _check_kernels(run_dir, accept_kernel_change)
        engine = backends.start(backend, workers, ray_address)
        try:
            terminal = progress and sys.stderr.isatty()
            for run, mode in tqdm(todo, disable=not terminal, desc="scoring", unit="run"):
                frame = score_run(run.path, engine, episodes, mode, split)
                if progress and not terminal:
                    print(
                        f"scoring: {run.task}/{run.variant}/seed-{run.seed} ({mode}) done", file=sys.stderr, flush=True
                    )
                head = pd.DataFrame(
                    {"task": run.task, "variant": run.variant, "schedule": read_config(run.path)["schedule"]["name"]},
                    index=frame.index,
                )
                head["seed"] = run.seed
                head["mode"] = mode
                frame = pd.concat([head, frame], axis=1)
                scores = frame if scores.empty else pd.concat([scores, frame], ignore_index=True)
                write_scores(path, pd.concat([foreign, scores], ignore_index=True))
        finally:
            engine.close()
    return scores


def _finished(run_dir: Path) -> bool:
    """Whether the run in ``run_dir`` has trained to its length (so it has a final generalist)."""
    return (run_dir / CONFIG).exists() and run_state(run_dir, read_config(run_dir)["generations"])[0] == "done"


def _check_kernels(path: Path, accept: bool) -> None:
    """ReproducibilityError naming the flag if the run's episodes would compute otherwise here than
    when it was trained; with ``accept``, record in its config.json what they are computed with."""
    config, here = read_config(path), kernels.record()
    try:
        kernels.check_same(path, config.get("kernels"), here, kernels.EPISODE_KEYS, verb="score")
    except ReproducibilityError:
        if not accept:
            raise
        lock = RunLock(path)
        lock.acquire()
        try:
            RunStore(path).write_config({**read_config(path), kernels.SCORED_WITH: here})
        finally:
            lock.release()
