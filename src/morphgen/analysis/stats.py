"""Statistics of an experiment's scores: the paper's medians and Mann-Whitney U tests, plus what it lacked.

Scores are minus episode returns: lower is better. scipy does the tests; this module adds the
Vargha-Delaney effect size, Holm's correction and the IQM with a stratified-bootstrap interval.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
from scipy import stats as sps

SETS = ("train", "test", "all")
"""robustness (training grid), generalization (test set), and both together."""


def per_run(scores: pd.DataFrame) -> pd.DataFrame:
    """One value per (task, variant, seed, set): the run's mean score over that set's morphologies."""
    by_morph = scores.groupby(["task", "variant", "seed", "set", "morph_index"], sort=False)["score"].mean()
    runs = by_morph.groupby(["task", "variant", "seed", "set"], sort=False).mean().reset_index()
    both = by_morph.groupby(["task", "variant", "seed"], sort=False).mean().reset_index().assign(set="all")
    out = pd.concat([runs, both], ignore_index=True)
    out["set"] = pd.Categorical(out["set"], SETS, ordered=True)
    return out.sort_values(["task", "variant", "set", "seed"], kind="stable").reset_index(drop=True)


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% (rliable's aggregate)."""
    return float(sps.trim_mean(np.asarray(x, dtype=float), 0.25))


def iqm_ci(x: np.ndarray, seed: int = 0, confidence: float = 0.95, resamples: int = 2000) -> tuple[float, float]:
    """Percentile-bootstrap interval of the IQM over runs (rliable's stratified bootstrap: one stratum
    per task, so within a (task, variant, set) cell a plain resampling of runs), reproducible from ``seed``."""
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return float("nan"), float("nan")
    res = sps.bootstrap(
        (x,),
        lambda s, axis: sps.trim_mean(s, 0.25, axis=axis),
        n_resamples=resamples,
        confidence_level=confidence,
        method="percentile",
        rng=np.random.default_rng(seed),
    )
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def summary(runs: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """Per (task, variant, set): n, median, quartiles, mean, IQM and its 95% bootstrap interval."""
    rows = []
    for (task, variant, set_name), group in runs.groupby(["task", "variant", "set"], sort=False, observed=True):
        x = group["score"].to_numpy(dtype=float)
        lo, hi = iqm_ci(x, seed)
        rows.append(
            {
                "task": task,
                "variant": variant,
                "set": set_name,
                "n": len(x),
                "median": float(np.median(x)),
                "q1": float(np.quantile(x, 0.25)),
                "q3": float(np.quantile(x, 0.75)),
                "mean": float(x.mean()),
                "iqm": iqm(x),
                "iqm_lo": lo,
                "iqm_hi": hi,
            }
        )
    return pd.DataFrame(rows)


def a12(a: np.ndarray, b: np.ndarray) -> float:
    """Vargha-Delaney A: the probability that a run of ``a`` scores better (lower) than one of ``b``,
    ties counting half. 0.5: no effect; 0.56 / 0.64 / 0.71: small / medium / large in favour of ``a``."""
    a, b = np.asarray(a, dtype=float)[:, None], np.asarray(b, dtype=float)[None, :]
    return float(((a < b).sum() + 0.5 * (a == b).sum()) / (a.size * b.size))


def holm(p: np.ndarray) -> np.ndarray:
    """Holm's step-down adjusted p-values for one family of tests."""
    p = np.asarray(p, dtype=float)
    order = np.argsort(p)
    adjusted = np.empty_like(p)
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (len(p) - rank) * p[i]))
        adjusted[i] = running
    return adjusted


def stars(p: float) -> str:
    """The paper's marks: ** p < 0.01, * p < 0.05."""
    return "**" if p < 0.01 else "*" if p < 0.05 else ""


def pairwise(runs: pd.DataFrame) -> pd.DataFrame:
    """Every pair of variants within a task and set: two-sided Mann-Whitney U p (as the paper), A12 of
    the first over the second, and Holm-corrected p over the pairs of that task and set."""
    rows = []
    for (task, set_name), group in runs.groupby(["task", "set"], sort=False, observed=True):
        values = {v: g["score"].to_numpy(dtype=float) for v, g in group.groupby("variant", sort=False)}
        family = []
        for a, b in itertools.combinations(values, 2):
            x, y = values[a], values[b]
            p = float(sps.mannwhitneyu(x, y, alternative="two-sided").pvalue) if len(x) and len(y) else float("nan")
            family.append(
                {
                    "task": task,
                    "set": set_name,
                    "a": a,
                    "b": b,
                    "n_a": len(x),
                    "n_b": len(y),
                    "median_a": float(np.median(x)),
                    "median_b": float(np.median(y)),
                    "p": p,
                    "a12": a12(x, y),
                }
            )
        if family:
            adjusted = holm(np.array([row["p"] for row in family]))
            for row, p_holm in zip(family, adjusted, strict=True):
                row["p_holm"] = float(p_holm)
                row["stars"] = stars(p_holm)
            rows.extend(family)
    columns = ["task", "set", "a", "b", "n_a", "n_b", "median_a", "median_b", "p", "a12", "p_holm", "stars"]
    return pd.DataFrame(rows, columns=columns)


def markdown(frame: pd.DataFrame, floatfmt: str = ".3g") -> str:
    """A GitHub-flavoured Markdown table of ``frame``."""

    def cell(value: object) -> str:
        if isinstance(value, float):
            return "" if np.isnan(value) else format(value, floatfmt)
        return str(value)

    head = "| " + " | ".join(map(str, frame.columns)) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join([head, rule, *body])
