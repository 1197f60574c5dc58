"""Scoring an experiment (or one run directory): which runs, on which sets, in which modes; the
scoring itself is ``scoring.scores``."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from morphgen.errors import RunDirError
from morphgen.experiment.runs import check_run_matches
from morphgen.experiment.spec import stored_spec
from morphgen.scoring.blocks import ScoredRun
from morphgen.scoring.scores import score_runs
from morphgen.store import CONFIG, SPEC, read_config, run_state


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

    Writes ``scores.csv`` beside ``experiment.json`` (or in the run directory), adding only the runs
    not scored yet: an experiment's in its spec's modes and split, a run directory's on fresh
    episodes under the box split. ``accept_kernel_change``: runs trained under other kernels are
    scored here, and their ``config.json`` records it (``kernels.SCORED_WITH``)."""
    target = Path(target)
    where = {"backend": backend, "ray_address": ray_address, "workers": workers, "progress": progress}
    where["accept_kernel_change"] = accept_kernel_change
    if (target / SPEC).exists():
        spec = stored_spec(target)
        grid = spec.runs()
        for r in grid:
            check_run_matches(target / r.rel, r, r.plan)
        runs = [ScoredRun.of(r.config, r.variant, target / r.rel) for r in grid]
        how = {**spec.scoring, "episodes": episodes or spec.scoring["episodes"]}
        return score_runs(target, runs, **how, **where)
    if not (target / CONFIG).exists():
        raise RunDirError(f"{target} is neither an experiment ({SPEC}) nor a run directory ({CONFIG})")
    config = read_config(target)
    run = ScoredRun.of(config, config["schedule"]["name"], target)
    how = {"episodes": episodes or 1, "modes": ["fresh"], "split": "box"}
    scores = score_runs(target, [run], **how, **where)
    if scores.empty:
        state, done = run_state(target, config["generations"])
        if state != "done":
            raise RunDirError(
                f"{target} is {state} ({done} of {config['generations']} generations), so it has no final "
                f"generalist to score yet; finish it with `morphgen train --resume {target}`"
            )
    return scores
