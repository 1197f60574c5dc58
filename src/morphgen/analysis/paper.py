"""The paper beside an experiment that reproduces one of its studies: its reported medians and
significance claims (shipped in ``morphgen.presets``), and ours computed the way it computed them."""

from __future__ import annotations

from importlib import resources

import pandas as pd

from morphgen.analysis import stats as st

PAPER_RUNS = 30
"""Runs per cell behind each median the paper reports."""


def _paper_file(name: str, file: str) -> pd.DataFrame:
    table = pd.read_csv(resources.files("morphgen.presets").joinpath(file).open())
    study = name.removeprefix("paper-")
    return table[table["study"] == study].reset_index(drop=True) if name.startswith("paper-") else table.iloc[:0]


def reported_medians(name: str) -> pd.DataFrame:
    """The medians the paper reports for the study a preset reproduces (empty for other experiments)."""
    return _paper_file(name, "paper-results.csv")


def reported_claims(name: str) -> pd.DataFrame:
    """The paper's own significance claims, pair by pair, for the study a preset reproduces."""
    return _paper_file(name, "paper-claims.csv")


def _cell(runs: pd.DataFrame, scoring: str, task: str, variant: str, set_name: str) -> pd.Series:
    mask = (runs["scoring"] == scoring) & (runs["task"] == task) & (runs["variant"] == variant)
    return runs.loc[mask & (runs["set"] == set_name), "score"]


def median_table(
    name: str, means: pd.DataFrame, medians: pd.DataFrame, generations: pd.DataFrame, seed: int
) -> pd.DataFrame:
    """Per cell the paper reports: its median beside ours scored as the paper did (the validation
    episodes; each run's mean, and its median, over morphologies), ours on fresh episodes, the gap
    between the two (selection bias), and where an independent 30-run median of ours would fall."""
    rows = []
    for row in reported_medians(name).itertuples(index=False):
        as_paper = _cell(means, "validation", row.task, row.schedule, row.set)
        fresh = _cell(means, "fresh", row.task, row.schedule, row.set)
        basis = as_paper if len(as_paper) else fresh
        if basis.empty:
            continue
        lo, hi = st.median_interval(basis.to_numpy(), PAPER_RUNS, seed)
        done = generations[(generations["task"] == row.task) & (generations["variant"] == row.schedule)]
        gens = int(done.groupby("seed")["generation"].max().median()) + 1 if not done.empty else 0
        of_medians = _cell(medians, "validation", row.task, row.schedule, row.set)
        median_as_paper = float(as_paper.median()) if len(as_paper) else float("nan")
        median_fresh = float(fresh.median()) if len(fresh) else float("nan")
        rows.append(
            {
                "task": row.task,
                "schedule": row.schedule,
                "set": row.set,
                "paper_median": row.median_score,
                "median_as_paper": median_as_paper,
                "median_as_paper_of_run_medians": float(of_medians.median()) if len(of_medians) else float("nan"),
                "median_fresh": median_fresh,
                "selection_gap": median_as_paper - median_fresh,
                "interval_lo": lo,
                "interval_hi": hi,
                "paper_inside": None if pd.isna(lo) else bool(lo <= row.median_score <= hi),
                "n": len(basis),
                "generations": gens,
                "paper_note": "" if pd.isna(row.paper_note) else row.paper_note,
            }
        )
    return pd.DataFrame(rows)


def claims_table(name: str, pairs: pd.DataFrame) -> pd.DataFrame:
    """The paper's significance claims beside this experiment's verdict by the paper's criterion."""
    rows = []
    for claim in reported_claims(name).itertuples(index=False):
        cell = pairs[(pairs["task"] == claim.task) & (pairs["set"] == claim.set)]
        hit = cell[
            ((cell["a"] == claim.a) & (cell["b"] == claim.b)) | ((cell["a"] == claim.b) & (cell["b"] == claim.a))
        ]
        if hit.empty:
            continue
        ours = bool(hit.iloc[0]["p"] < 0.05)
        rows.append(
            {
                "task": claim.task,
                "set": claim.set,
                "pair": f"{claim.a} vs {claim.b}",
                "paper": "significant" if claim.significant else "not significant",
                "paper_p": claim.p_reported,
                "p": hit.iloc[0]["p"],
                "p_holm": hit.iloc[0]["p_holm"],
                "ours": "significant" if ours else "not significant",
                "verdict": "agree" if ours == bool(claim.significant) else "disagree",
            }
        )
    return pd.DataFrame(rows)
