"""The paper beside an experiment that a spec's ``[report] compare = "paper:<study>"`` says reproduces
one of its studies: its reported medians and significance claims (``morphgen.presets``), and ours
computed the way it computed them. Which study, if any, is the spec's data, never its name."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pandas as pd

from morphgen import presets
from morphgen.analysis import stats as st

PAPER_RUNS = 30
"""Runs per cell behind each median the paper reports."""

SIGNIFICANT = 0.05
"""The paper's level (its Mann-Whitney tests, uncorrected)."""

REPLICATION_COVERAGE = {
    5: 0.879, 6: 0.872, 7: 0.857, 8: 0.876, 9: 0.904, 10: 0.887, 11: 0.905, 12: 0.903, 13: 0.913, 14: 0.921,
    15: 0.912, 16: 0.919, 17: 0.929, 18: 0.929, 19: 0.926, 20: 0.936, 21: 0.922, 22: 0.932, 23: 0.926, 24: 0.934,
    25: 0.927, 26: 0.937, 27: 0.933, 28: 0.934, 29: 0.932, 30: 0.942,
}  # fmt: skip
"""How often the replication interval from n runs held an independent 30-run replication's median in
seeded simulations of normal scores (``benchmarks/replication_interval.py``: 2,000 trials, 2,000
resamples; lognormal scores up to 0.03 lower). Past 30 runs it nears its 95%."""


def _paper_file(compare: str | None, file: str) -> pd.DataFrame:
    table = pd.read_csv(resources.files(presets).joinpath(file).open(), keep_default_na=False, na_values=[""])
    if compare is None:
        return table.iloc[:0]
    study = compare.removeprefix("paper:")
    return table[table["study"] == study].reset_index(drop=True)


def reported_medians(compare: str | None) -> pd.DataFrame:
    """The medians the paper reports for the study ``compare`` names (none for None)."""
    return _paper_file(compare, presets.PAPER_RESULTS)


def reported_claims(compare: str | None) -> pd.DataFrame:
    """The paper's own significance claims, pair by pair, with the variant it found better."""
    return _paper_file(compare, presets.PAPER_CLAIMS)


def interval_coverage(n: int) -> float:
    """The measured coverage of the replication interval from ``n`` runs (``REPLICATION_COVERAGE``);
    none where it was not measured (no interval below ``stats.MIN_RUNS_FOR_INTERVAL`` runs; past 30
    runs it nears its level)."""
    return REPLICATION_COVERAGE.get(n, float("nan"))


def _cell(runs: pd.DataFrame, scoring: str, task: str, variant: str, set_name: str) -> pd.Series:
    mask = (runs["scoring"] == scoring) & (runs["task"] == task) & (runs["variant"] == variant)
    return runs.loc[mask & (runs["set"] == set_name), "score"]


def median_table(
    compare: str | None,
    means: pd.DataFrame,
    medians: pd.DataFrame,
    generations: pd.DataFrame,
    seed: int,
    in_sample: set[tuple[str, str]],
) -> pd.DataFrame:
    """Per cell the paper reports: its median beside ours scored as the paper did (the validation
    episodes; each run's mean, and its median, over morphologies), ours on fresh episodes, and where
    an independent 30-run median of ours would fall, with the scoring that interval used and its
    measured coverage. ``selection_gap`` (in-sample minus fresh: the selection bias) only on the
    (task, set) cells of ``in_sample``, whose every morphology was in the validation set."""
    rows = []
    for row in reported_medians(compare).itertuples(index=False):
        as_paper = _cell(means, "validation", row.task, row.schedule, row.set)
        fresh = _cell(means, "fresh", row.task, row.schedule, row.set)
        scoring = "validation" if len(as_paper) else "fresh"
        basis = as_paper if len(as_paper) else fresh
        if basis.empty:
            continue
        lo, hi = st.median_interval(basis.to_numpy(), PAPER_RUNS, seed)
        done = generations[(generations["task"] == row.task) & (generations["variant"] == row.schedule)]
        gens = int(done.groupby("seed")["generation"].max().median()) + 1 if not done.empty else 0
        of_medians = _cell(medians, "validation", row.task, row.schedule, row.set)
        median_as_paper = float(as_paper.median()) if len(as_paper) else float("nan")
        median_fresh = float(fresh.median()) if len(fresh) else float("nan")
        gap = median_as_paper - median_fresh if (row.task, row.set) in in_sample else float("nan")
        rows.append(
            {
                "task": row.task,
                "schedule": row.schedule,
                "set": row.set,
                "paper_median": row.median_score,
                "median_as_paper": median_as_paper,
                "median_as_paper_of_run_medians": float(of_medians.median()) if len(of_medians) else float("nan"),
                "median_fresh": median_fresh,
                "selection_gap": gap,
                "interval_lo": lo,
                "interval_hi": hi,
                "interval_scoring": scoring,
                "interval_coverage": interval_coverage(len(basis)),
                "paper_inside": None if pd.isna(lo) else bool(lo <= row.median_score <= hi),
                "n": len(basis),
                "generations": gens,
                "paper_note": "" if pd.isna(row.paper_note) else row.paper_note,
            }
        )
    return pd.DataFrame(rows)


def verdict(significant: bool, better: str, pair: pd.Series, ours_better: str) -> str:
    """The paper's claim against ours (``pair``, a row of ``stats.pairwise``): "agree", "disagree",
    "opposite" (both significant, the other variant better) or "undecidable (n = 3 vs 3)" where no p
    of this design (its ``min_p``) can reach the paper's level."""
    if pair["min_p"] >= SIGNIFICANT:
        return f"undecidable (n = {int(pair['n_a'])} vs {int(pair['n_b'])})"
    ours = pair["p"] < SIGNIFICANT
    if not significant:
        return "disagree" if ours else "agree"
    if not ours:
        return "disagree"
    return "agree" if ours_better == better else "opposite"


def claims_table(compare: str | None, pairs: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """The paper's significance claims beside this experiment's verdict by the paper's criterion, once
    per aggregate of ``pairs`` (aggregate -> ``stats.pairwise`` of the runs so aggregated)."""
    rows = []
    for aggregate, table in pairs.items():
        for claim in reported_claims(compare).itertuples(index=False):
            cell = table[(table["task"] == claim.task) & (table["set"] == claim.set)]
            hit = cell[
                ((cell["a"] == claim.a) & (cell["b"] == claim.b)) | ((cell["a"] == claim.b) & (cell["b"] == claim.a))
            ]
            if hit.empty:
                continue
            pair = hit.iloc[0]
            first_wins = pair["a12"] > 0.5  # A12: the chance that a run of `a` scores lower than one of `b`
            ours_better = pair["a"] if first_wins else pair["b"] if pair["a12"] < 0.5 else ""
            significant = bool(claim.significant)
            better = "" if pd.isna(claim.better) else str(claim.better)
            a12 = pair["a12"] if pair["a"] == claim.a else 1 - pair["a12"]
            rows.append(
                {
                    "task": claim.task,
                    "set": claim.set,
                    "pair": f"{claim.a} vs {claim.b}",
                    "aggregate": aggregate,
                    "paper": f"significant, {better} better" if significant else "not significant",
                    "paper_p": claim.p_reported,
                    "p": pair["p"],
                    "p_holm": pair["p_holm"],
                    "min_p": pair["min_p"],
                    "a12": a12,
                    "ours": f"significant, {ours_better} better" if pair["p"] < SIGNIFICANT else "not significant",
                    "verdict": verdict(significant, better, pair, ours_better),
                }
            )
    return pd.DataFrame(rows)


def in_validation(points: np.ndarray, validation: np.ndarray) -> bool:
    """Whether every morphology of ``points`` is one of ``validation``'s."""
    return all(np.isclose(validation, point).all(axis=1).any() for point in points)
