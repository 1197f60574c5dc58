"""An experiment's runs in a tracker: how each is named, grouped and tagged, and, once scored, its
final scores (and, where the tracker keeps files, its rows of ``scores.csv`` and the report)."""

from __future__ import annotations

import tempfile
from pathlib import Path

import pandas as pd

from morphgen import tracking
from morphgen.experiment.spec import RunSpec, Spec
from morphgen.store import SCORES, write_scores

REPORT_RUN = "report"
"""The tracker's run that holds an experiment's report and its whole ``scores.csv``."""


def of_run(settings: tracking.Settings, spec: Spec, run: RunSpec) -> tracking.Tracked:
    """How ``run`` of ``spec`` is tracked: named by its place in the grid, grouped by the experiment,
    tagged with its task, variant and seed."""
    tags = {"experiment": spec.name, "task": run.task, "variant": run.variant, "seed": str(run.seed)}
    return tracking.Tracked(settings, name=run.rel, group=spec.name, tags=tags)


def final_scores(rows: pd.DataFrame, aggregate: str) -> dict[str, float]:
    """A run's score per scoring mode and set, as the report aggregates it: each morphology's mean
    over its episodes, then the ``aggregate`` (mean or median) over the set's morphologies."""
    per_morphology = rows.groupby(["mode", "set", "morph_index"])["score"].mean()
    per_set = per_morphology.groupby(level=["mode", "set"]).agg(aggregate)
    return {f"score/{mode}/{name}": float(value) for (mode, name), value in per_set.items()}


def record_scores(exp: Path, spec: Spec, settings: tracking.Settings, scores: pd.DataFrame) -> None:
    """Each scored run's final scores logged in its tracked run (at its last generation's step), with its
    rows of ``scores.csv`` attached where the tracker keeps files."""
    by_run = dict(list(scores.groupby(["task", "variant", "seed"])))
    for run in spec.runs():
        rows = by_run.get((run.task, run.variant, run.seed))
        if rows is None:
            continue
        config = run.plan
        track = of_run(settings, spec, run)
        tracker = tracking.Guarded(
            settings, track.info(exp / run.rel, run.task, config.schedule.name, run.seed), config.generations
        )
        tracker.log(config.generations - 1, final_scores(rows, spec.report.get("aggregate", "mean")))
        if tracker.holds_files:
            with tempfile.TemporaryDirectory() as tmp:
                write_scores(Path(tmp) / SCORES, rows.reset_index(drop=True))
                tracker.attach(Path(tmp) / SCORES)
        tracker.close("FINISHED")


def record_report(exp: Path, spec: Spec, settings: tracking.Settings, report: Path) -> None:
    """The report directory and the experiment's ``scores.csv`` attached to one run of the
    experiment's group, where the tracker keeps files (TensorBoard does not)."""
    if not tracking.holds_files(settings):
        return
    group = tracking.Tracked(settings, group=spec.name).group_name
    info = tracking.RunInfo(report, REPORT_RUN, group, {"morphgen.kind": "report"})
    tracker = tracking.Guarded(settings, info, start=1)
    tracker.attach(report)
    tracker.attach(exp / SCORES)
    tracker.close("FINISHED")
