"""Scoring an experiment: fresh (or validation) episodes of each finished run's final generalist, into scores.csv."""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd
from tqdm import tqdm

from morphgen.core import kernels
from morphgen.errors import ReproducibilityError, RunDirError
from morphgen.experiment.runs import check_run_matches, run_state
from morphgen.experiment.spec import stored_spec
from morphgen.rollout import backends
from morphgen.scoring.blocks import ScoredRun, complete_blocks
from morphgen.scoring.episodes import score_run
from morphgen.store import (
    CONFIG,
    SCORE_KEYS,
    SCORES,
    SPEC,
    RunLock,
    RunStore,
    load_run,
    read_config,
    read_scores,
    scores_lock,
    write_scores,
)


def score_experiment(
    target: str | Path,
    *,
    backend: str = "processes",
    ray_address: str | None = None,
    workers: int | None = None,
    episodes: int | None = None,
    progress: bool = True,
    accept_kernel_change: bool = False,
) -> pd.DataFrame:
    """Score every finished, unscored run of an experiment (or one run directory); returns all scores.

    Writes ``scores.csv`` beside ``experiment.json`` (or in the run directory), adding only the
    runs not scored yet. A run is scored only where episodes compute as they did when it was
    trained, unless ``accept_kernel_change``: then its ``config.json`` records the kernels its
    scores were computed with (``kernels.SCORED_WITH``).
    """
    target = Path(target)
    alone: dict | None = None  # the config of a run directory scored on its own
    if (target / SPEC).exists():
        spec = stored_spec(target)
        episodes = episodes or spec.scoring["episodes"]
        modes, split = spec.scoring["modes"], spec.scoring["split"]
        grid = spec.runs()
        for r in grid:
            check_run_matches(target / r.rel, r, spec.config_of(r))
        runs = [ScoredRun.of(r.config, r.variant, target / r.rel) for r in grid]
    elif (target / CONFIG).exists():
        alone = read_config(target)
        runs = [ScoredRun.of(alone, alone["schedule"]["name"], target)]
        episodes, modes, split = episodes or 1, ["fresh"], "box"
    else:
        raise RunDirError(f"{target} is neither an experiment ({SPEC}) nor a run directory ({CONFIG})")
    scores_path = target / SCORES
    with scores_lock(target):
        stored = read_scores(scores_path)
        ours = {run.key for run in runs}
        scores = complete_blocks(stored, runs, split, episodes)  # cut or edited blocks: rescored
        keys = zip(stored.get("task", []), stored.get("variant", []), stored.get("seed", []), strict=True)
        foreign = stored[[key not in ours for key in keys]]  # other runs' rows: kept, not ours to judge
        scored = set() if scores.empty else set(zip(*(scores[c] for c in SCORE_KEYS), strict=True))
        todo = [
            (run, mode)
            for run in runs
            for mode in modes
            if (*run.key, mode) not in scored
            and (run.path / CONFIG).exists()
            and run_state(run.path, read_config(run.path)["generations"])[0] == "done"
        ]
        if not todo:
            if alone is not None and not scores.size:
                length = alone["generations"]
                state, done = run_state(target, length)
                raise RunDirError(
                    f"{target} is {state} ({done} of {length} generations), so it has no final generalist to "
                    f"score yet; finish it with `morphgen train --resume {target}`"
                )
            return scores
        for path in dict.fromkeys(run.path for run, _ in todo):
            _check_kernels(path, accept_kernel_change)
        engine = backends.make(backend, workers, ray_address)
        try:
            terminal = progress and sys.stderr.isatty()
            for run, mode in tqdm(todo, disable=not terminal, desc="scoring", unit="run"):
                frame = score_run(run.path, engine, episodes, mode, split)
                if progress and not terminal:
                    print(
                        f"scoring: {run.task}/{run.variant}/seed-{run.seed} ({mode}) done", file=sys.stderr, flush=True
                    )
                config = load_run(run.path).config
                head = pd.DataFrame(
                    {"task": run.task, "variant": run.variant, "schedule": config["schedule"]["name"]},
                    index=frame.index,
                )
                head["seed"] = run.seed
                head["scoring"] = mode
                frame = pd.concat([head, frame], axis=1)
                scores = frame if scores.empty else pd.concat([scores, frame], ignore_index=True)
                write_scores(scores_path, pd.concat([foreign, scores], ignore_index=True))
        finally:
            engine.close()
    return scores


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
