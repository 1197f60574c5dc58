"""The paper beside an experiment that a spec's ``[report] compare = "paper:<study>"`` says reproduces
one of its studies: its reported medians and significance claims (``morphgen.presets``), and ours
computed the way it computed them. Which study, if any, is the spec's data, never its name."""

from __future__ import annotations

import functools
from collections.abc import Mapping
from importlib import resources

import numpy as np
import pandas as pd

from morphgen import presets
from morphgen.analysis import power as pw
from morphgen.analysis import stats as st
from morphgen.core.checks import finite_scores
from morphgen.core.numbers import judged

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
SHAPE_FALSE_ALARM = 0.10
"""How often ``shape_of`` calls normal scores bimodal: its threshold is that quantile of its statistic
over seeded normal samples of the same size. A false alarm only makes the page quote the lower,
bimodal coverage; a missed mix would quote a coverage the interval does not have."""
SHAPE_NULL_SAMPLES = 20_000
"""Seeded normal samples behind each size's threshold."""
BIMODAL_FOUND = {
    5: 0.370, 6: 0.469, 7: 0.550, 8: 0.640, 9: 0.706, 10: 0.769, 11: 0.827, 12: 0.861, 13: 0.899, 14: 0.914,
    15: 0.931, 16: 0.949, 17: 0.966, 18: 0.975, 19: 0.981, 20: 0.985, 21: 0.988, 22: 0.992, 23: 0.997,
    24: 0.995, 25: 0.996, 26: 0.999, 27: 0.998, 28: 0.997, 29: 0.999, 30: 1.000,
}  # fmt: skip
"""How often ``shape_of`` calls a half-learned / half-failed cell bimodal at n runs (the modes five
standard deviations apart; ``benchmarks/replication_interval.py --shape-check``, 2,000 cells): the
rest read normal, and there the replication interval held the replication's median only
``BIMODAL_MISSED_COVERAGE`` of the time."""
BIMODAL_MISSED_COVERAGE = "0.6-0.7"
"""The replication interval's measured coverage in the half-learned cells ``shape_of`` reads as
normal, from 5 to 18 runs (the same benchmark; beyond, too few such cells are left to measure)."""


def two_groups(x: np.ndarray) -> float:
    """The share of the variance of ``x`` that its best split into a lower and an upper group explains
    (one-dimensional two-means: 1 - within-group / total sum of squares); near 1 where the runs fall
    in two separated groups (some learned, others failed), lower for one spread of scores."""
    return float(_two_groups(finite_scores(x, "two_groups")[None, :])[0])


def _two_groups(rows: np.ndarray) -> np.ndarray:
    """``two_groups`` of each row; sums run in order (``cumsum``), so the same bits on any CPU."""
    x = np.sort(rows, axis=1)
    n = x.shape[1]
    spread = x[:, -1:] - x[:, :1]
    if n < 2:
        return np.zeros(len(x))
    x = (x - x[:, :1]) / np.where(spread > 0, spread, 1.0)
    s, q = np.cumsum(x, axis=1), np.cumsum(x * x, axis=1)
    k = np.arange(1, n)
    lower = q[:, :-1] - s[:, :-1] ** 2 / k
    upper = (q[:, -1:] - q[:, :-1]) - (s[:, -1:] - s[:, :-1]) ** 2 / (n - k)
    total = q[:, -1] - s[:, -1] ** 2 / n
    explained = 1.0 - np.min(lower + upper, axis=1) / np.where(total > 0, total, 1.0)
    return np.where(spread[:, 0] > 0, explained, 0.0)


@functools.cache
def two_groups_threshold(n: int) -> float:
    """The ``1 - SHAPE_FALSE_ALARM`` quantile of ``two_groups`` over ``SHAPE_NULL_SAMPLES`` seeded
    normal samples of ``n`` runs (the statistic does not depend on the normal's mean or spread)."""
    null = _two_groups(np.random.default_rng([20240708, n]).normal(size=(SHAPE_NULL_SAMPLES, n)))
    return float(np.quantile(null, 1 - SHAPE_FALSE_ALARM))


def shape_of(x: np.ndarray) -> str:
    """``"bimodal"`` where the runs' scores split into two groups more cleanly than all but
    ``SHAPE_FALSE_ALARM`` of normal samples of their size do (``two_groups``), else ``"normal"``;
    "normal" below 4 runs, too few to tell (no interval is given there). NaN is refused."""
    x = finite_scores(x, "shape_of")
    if len(x) < 4:
        return "normal"
    return "bimodal" if two_groups(x) > two_groups_threshold(len(x)) else "normal"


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
    schedules_of: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """Per cell the paper reports: its median beside ours scored as the paper did (the validation
    episodes; each run's mean, and its median, over morphologies), ours on fresh episodes, and where
    an independent 30-run median of ours would fall, with the scoring that interval used and its
    measured coverage. ``selection_gap`` (in-sample minus fresh: the selection bias) only on the
    (task, set) cells of ``in_sample``, whose every morphology was in the validation set. The variant
    of each cell is found as the claims find theirs (``schedules_of``, ``_matching``)."""
    labels = dict(schedules_of or {}) or {v: v for v in dict.fromkeys(means["variant"])}
    rows = []
    for row in reported_medians(compare).itertuples(index=False):
        variant, how = _matching(row.schedule, labels)
        as_paper = _cell(means, "validation", row.task, variant, row.set)
        fresh = _cell(means, "fresh", row.task, variant, row.set)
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
                    "paper_note": _not_run(row.task, row.schedule, set(means["task"]), [how] if how else None),
                }
            )
            continue
        shape = shape_of(basis.to_numpy())
        lo, hi = st.median_interval(basis.to_numpy(), PAPER_RUNS, seed)
        done = generations[(generations["task"] == row.task) & (generations["variant"] == variant)]
        gens = int(done.groupby("seed")["generation"].max().median()) + 1 if not done.empty else 0
        of_medians = _cell(medians, "validation", row.task, variant, row.set)
        notes = [how.removeprefix("schedule: ")] if how != "label" else []
        notes += [] if pd.isna(row.paper_note) else [row.paper_note]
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
                "paper_note": "; ".join(notes),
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
        return f"inconclusive (power {judged(power, [pw.ADEQUATE])} at n = {int(pair['n_a'])} vs {int(pair['n_b'])})"
    return "disagree" if significant else "agree"


def _not_run(task: str, missing: str, tasks_run: set[str], ambiguous: list[str] | None = None) -> str:
    """Why a cell or claim of the paper has no numbers of ours: its task or ``missing`` was not run,
    or (``ambiguous``: ``_matching``'s reasons) several variants could stand for one schedule."""
    if task not in tasks_run:
        return f"not run ({task} not in this experiment)"
    if ambiguous:
        return f"not matched ({'; '.join(ambiguous)})"
    return f"not run ({missing} missing)"


def _matching(name: str, labels: Mapping[str, str]) -> tuple[str | None, str]:
    """The variant that stands for the paper's schedule ``name``, and how it was matched: the variant
    labelled ``name``, else the one variant running schedule ``name`` with the paper's (default)
    settings (``labels``: each such variant's schedule). None and why where none is, or where several
    run it and none is labelled ``name``, so it cannot be told which one stands for the paper's."""
    if name in labels and labels[name] == name:
        return name, "label"
    same = [label for label, schedule in labels.items() if schedule == name]
    if len(same) == 1:
        return same[0], f"schedule: variant {same[0]!r} runs {name}"
    if same:
        named = " and ".join(repr(label) for label in same)
        return (
            None,
            f"variants {named} both run {name} with the paper's settings: label the one that stands for it {name!r}",
        )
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
                ambiguous = [how for v, how in ((a, how_a), (b, how_b)) if v is None and how]
                verdict_text = _not_run(claim.task, missing, set(table["task"]), ambiguous)
                rows.append({**row, "verdict": verdict_text, "matched_by": ""})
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
