"""The paper beside an experiment that a spec's ``[report] compare = "paper:<study>"`` says reproduces
one of its studies: its reported medians and significance claims (``morphgen.presets``), and ours
computed the way it computed them. Which study, if any, is the spec's data, never its name."""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources

import numpy as np
import pandas as pd
from scipy import stats as sps

from morphgen import presets
from morphgen.analysis import power as pw
from morphgen.analysis import stats as st

PAPER_RUNS = 30
"""Runs per cell behind each median the paper reports."""

SIGNIFICANT = 0.05
"""The paper's level (its Mann-Whitney tests, uncorrected)."""

REPLICATION_COVERAGE = {
    "normal": {
        5: 0.879, 6: 0.872, 7: 0.857, 8: 0.876, 9: 0.904, 10: 0.887, 11: 0.905, 12: 0.903, 13: 0.913, 14: 0.921,
        15: 0.912, 16: 0.919, 17: 0.929, 18: 0.929, 19: 0.926, 20: 0.936, 21: 0.922, 22: 0.932, 23: 0.926,
        24: 0.934, 25: 0.927, 26: 0.937, 27: 0.933, 28: 0.934, 29: 0.932, 30: 0.942,
    },
    "lognormal": {
        5: 0.850, 6: 0.854, 7: 0.836, 8: 0.859, 9: 0.894, 10: 0.875, 11: 0.904, 12: 0.892, 13: 0.897, 14: 0.910,
        15: 0.914, 16: 0.908, 17: 0.921, 18: 0.912, 19: 0.922, 20: 0.924, 21: 0.912, 22: 0.922, 23: 0.924,
        24: 0.929, 25: 0.926, 26: 0.934, 27: 0.923, 28: 0.920, 29: 0.929, 30: 0.935,
    },
    "bimodal": {
        5: 0.744, 6: 0.657, 7: 0.695, 8: 0.753, 9: 0.727, 10: 0.743, 11: 0.778, 12: 0.772, 13: 0.772, 14: 0.795,
        15: 0.797, 16: 0.814, 17: 0.818, 18: 0.839, 19: 0.825, 20: 0.857, 21: 0.836, 22: 0.843, 23: 0.852,
        24: 0.860, 25: 0.856, 26: 0.866, 27: 0.877, 28: 0.875, 29: 0.878, 30: 0.893,
    },
}  # fmt: skip
"""How often the replication interval from n runs held an independent 30-run replication's median in
seeded simulations, per shape of the scores (``benchmarks/replication_interval.py``: 2,000 trials,
2,000 resamples): normal, lognormal, and bimodal (half the runs learned, half failed, the modes five
standard deviations apart), where it is far below its 95%."""
BIMODAL = 5 / 9
"""Sarle's bimodality coefficient above which scores look bimodal (that of a uniform distribution)."""


def bimodality(x: np.ndarray) -> float:
    """Sarle's bimodality coefficient of ``x``: (skewness^2 + 1) / (excess kurtosis + 3 (n - 1)^2 /
    ((n - 2)(n - 3))), both bias-corrected; 1/3 for normal scores, near 1 for two separated modes,
    above ``BIMODAL`` where they look bimodal. NaN below 4 values or for constant ones."""
    x = np.asarray(x, dtype=float)
    n = len(x)
    if n < 4 or np.ptp(x) == 0:
        return float("nan")
    skew, kurt = float(sps.skew(x, bias=False)), float(sps.kurtosis(x, bias=False))
    return (skew**2 + 1) / (kurt + 3 * (n - 1) ** 2 / ((n - 2) * (n - 3)))


def shape_of(x: np.ndarray) -> str:
    """``"bimodal"`` where the scores look it (``bimodality`` above ``BIMODAL``), else ``"normal"``."""
    return "bimodal" if bimodality(x) > BIMODAL else "normal"


def _paper_file(compare: str | None, file: str) -> pd.DataFrame:
    with resources.files(presets).joinpath(file).open() as handle:
        table = pd.read_csv(handle, keep_default_na=False, na_values=[""])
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


def interval_coverage(n: int, shape: str = "normal") -> float:
    """The measured coverage of the replication interval from ``n`` runs of scores of ``shape``
    (``REPLICATION_COVERAGE``); none where it was not measured (no interval below
    ``stats.MIN_RUNS_FOR_INTERVAL`` runs; past 30 runs it nears its level, but for bimodal scores)."""
    return REPLICATION_COVERAGE[shape].get(n, float("nan"))


def _cell(runs: pd.DataFrame, mode: str, task: str, variant: str, set_name: str) -> pd.Series:
    mask = (runs["mode"] == mode) & (runs["task"] == task) & (runs["variant"] == variant)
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
            rows.append(
                {
                    "task": row.task,
                    "schedule": row.schedule,
                    "set": row.set,
                    "paper_median": row.median_score,
                    "n": 0,
                    "paper_note": _not_run(row.task, row.schedule, set(means["task"])),
                }
            )
            continue
        shape = shape_of(basis.to_numpy())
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
                "interval_mode": scoring,
                "interval_coverage": interval_coverage(len(basis), shape),
                "scores_shape": shape,
                "paper_inside": None if pd.isna(lo) else bool(lo <= row.median_score <= hi),
                "n": len(basis),
                "generations": gens,
                "paper_note": "" if pd.isna(row.paper_note) else row.paper_note,
            }
        )
    return pd.DataFrame(rows, columns=MEDIAN_COLUMNS)


MEDIAN_COLUMNS = [
    "task", "schedule", "set", "paper_median", "median_as_paper", "median_as_paper_of_run_medians",
    "median_fresh", "selection_gap", "interval_lo", "interval_hi", "interval_mode", "interval_coverage",
    "scores_shape", "paper_inside", "n", "generations", "paper_note",
]  # fmt: skip
CLAIM_COLUMNS = [
    "task", "set", "pair", "aggregate", "paper", "paper_p", "p", "p_holm", "min_p", "a12", "ours",
    "power", "detectable_a12", "runs_needed", "verdict", "matched_by",
]  # fmt: skip


def verdict(significant: bool, better: str, pair: pd.Series, ours_better: str, power: float) -> str:
    """The paper's claim against ours (``pair``, a row of ``stats.pairwise``), following the p shown:
    where ours is significant, "agree", "disagree" (the paper found no difference) or "opposite" (the
    other variant better); where it is not, "agree" or "disagree" only if this design had power
    ``power.ADEQUATE`` to detect a large difference, else "inconclusive (power 0.13 at n = 5 vs 5)"."""
    if pair["p"] < SIGNIFICANT:
        if not significant:
            return "disagree"
        return "agree" if ours_better == better else "opposite"
    if power < pw.ADEQUATE:
        return f"inconclusive (power {power:.2f} at n = {int(pair['n_a'])} vs {int(pair['n_b'])})"
    return "disagree" if significant else "agree"


def _not_run(task: str, missing: str, tasks_run: set[str]) -> str:
    """Why a cell or claim of the paper has no numbers of ours."""
    return f"not run ({task} not in this experiment)" if task not in tasks_run else f"not run ({missing} missing)"


def _matching(name: str, labels: Mapping[str, str]) -> tuple[str | None, str]:
    """The variant that stands for the paper's schedule ``name``, and how it was matched: the variant
    labelled ``name``, else the one variant running schedule ``name`` with the paper's (default)
    settings (``labels``: each such variant's schedule)."""
    if name in labels and labels[name] == name:
        return name, "label"
    same = [label for label, schedule in labels.items() if schedule == name]
    if len(same) == 1:
        return same[0], f"schedule: variant {same[0]!r} runs {name}"
    return None, ""


def claims_table(
    compare: str | None, pairs: dict[str, pd.DataFrame], schedules_of: Mapping[str, str] | None = None
) -> pd.DataFrame:
    """The paper's significance claims beside this experiment's verdict by the paper's criterion, once
    per aggregate of ``pairs`` (aggregate -> ``stats.pairwise`` of the runs so aggregated), each with
    the power this design had to detect a large difference, the smallest difference it could detect
    and the runs per side the observed difference would need. ``schedules_of`` maps each variant
    label to the schedule it runs with the paper's settings, so a claim finds its variants by
    schedule where their labels differ; a claim whose variants were not run is a row saying so."""
    schedules_of = dict(schedules_of or {})
    rows = []
    for aggregate, table in pairs.items():
        labels = schedules_of or {v: v for v in {*table["a"], *table["b"]}}
        for claim in reported_claims(compare).itertuples(index=False):
            significant = bool(claim.significant)
            better = "" if pd.isna(claim.better) else str(claim.better)
            row = {
                "task": claim.task,
                "set": claim.set,
                "pair": f"{claim.a} vs {claim.b}",
                "aggregate": aggregate,
                "paper": f"significant, {better} better" if significant else "not significant",
                "paper_p": claim.p_reported,
            }
            (a, how_a), (b, how_b) = _matching(claim.a, labels), _matching(claim.b, labels)
            cell = table[(table["task"] == claim.task) & (table["set"] == claim.set)]
            hit = cell[((cell["a"] == a) & (cell["b"] == b)) | ((cell["a"] == b) & (cell["b"] == a))]
            if a is None or b is None or hit.empty:
                missing = ", ".join(n for n, v in ((claim.a, a), (claim.b, b)) if v is None) or claim.set
                rows.append({**row, "verdict": _not_run(claim.task, missing, set(table["task"])), "matched_by": ""})
                continue
            pair = hit.iloc[0]
            first_wins = pair["a12"] > 0.5  # A12: the chance that a run of `a` scores lower than one of `b`
            winner = pair["a"] if first_wins else pair["b"] if pair["a12"] < 0.5 else ""
            named = {a: claim.a, b: claim.b}
            ours_better = named.get(winner, "")
            a12 = pair["a12"] if pair["a"] == a else 1 - pair["a12"]
            n_a, n_b = int(pair["n_a"]), int(pair["n_b"])
            power = pw.power(n_a, n_b)
            rows.append(
                {
                    **row,
                    "p": pair["p"],
                    "p_holm": pair["p_holm"],
                    "min_p": pair["min_p"],
                    "a12": a12,
                    "ours": f"significant, {ours_better} better" if pair["p"] < SIGNIFICANT else "not significant",
                    "power": power,
                    "detectable_a12": pw.detectable_a12(n_a, n_b),
                    "runs_needed": pw.runs_needed(a12),
                    "verdict": verdict(significant, better, pair, ours_better, power),
                    "matched_by": ", ".join(sorted({how_a, how_b} - {"label"})) or "label",
                }
            )
    return pd.DataFrame(rows, columns=CLAIM_COLUMNS)


def in_validation(points: np.ndarray, validation: np.ndarray) -> bool:
    """Whether every morphology of ``points`` is one of ``validation``'s."""
    return all(np.isclose(validation, point).all(axis=1).any() for point in points)
