"""Statistics of an experiment's scores: the paper's medians and Mann-Whitney U tests, plus what it lacked.

Scores are minus episode returns: lower is better. scipy does the tests; this module adds the
Vargha-Delaney effect size, Holm's correction, the IQM with a stratified-bootstrap interval and an
interval for the median an independent replication would find.
"""

from __future__ import annotations

import html
import itertools

import numpy as np
import pandas as pd
from scipy import stats as sps

from morphgen.analysis import power as pw
from morphgen.core.checks import finite_scores
from morphgen.core.numbers import judged
from morphgen.errors import ConfigError
from morphgen.experiment.spec import AGGREGATES
from morphgen.space.decomposition import RELIABLE_Q2

REPORTED_SETS = ("train", "test", "all")
"""robustness (training set), generalization (test set), and both together."""
RESAMPLES = 50_000
"""Bootstrap resamples, rliable's number."""
MIN_RUNS_FOR_INTERVAL = 5
"""Below this many runs a cell gets no interval: nothing is trimmed and a percentile interval is the data's range."""
IQM_COVERAGE = {
    "normal": {
        5: 0.905, 6: 0.914, 7: 0.918, 8: 0.932, 10: 0.931, 12: 0.935, 15: 0.949, 20: 0.951, 25: 0.942, 30: 0.942,
    },
    "lognormal": {
        5: 0.887, 6: 0.892, 7: 0.920, 8: 0.934, 10: 0.957, 12: 0.934, 15: 0.931, 20: 0.948, 25: 0.952, 30: 0.959,
    },
    "bimodal": {
        5: 0.902, 6: 0.920, 7: 0.923, 8: 0.917, 10: 0.927, 12: 0.935, 15: 0.927, 20: 0.939, 25: 0.932, 30: 0.928,
    },
}  # fmt: skip
"""How often the IQM's 95% interval from n runs held the true interquartile mean, in seeded
simulations per shape of the scores (``benchmarks/interval_coverage.py iqm``: 1,000 cells, 2,000
resamples): about 0.89-0.91 at 5 runs, 0.93 at 10, 0.93-0.96 at 30."""


def _with_mode(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with a ``mode`` column (tables made before scoring modes existed: "fresh")."""
    return frame if "mode" in frame else frame.assign(mode="fresh")


def per_run(scores: pd.DataFrame, aggregate: str = "mean") -> pd.DataFrame:
    """One value per (task, variant, seed, set) and scoring mode: the run's mean (or median) score over
    that set's morphologies (each morphology's score is the mean over its episodes)."""
    if aggregate not in AGGREGATES:
        raise ConfigError(f"aggregate must be one of {', '.join(AGGREGATES)}, got {aggregate!r}")
    finite_scores(scores["score"], "per_run")
    scores = _with_mode(scores)
    keys = ["mode", "task", "variant", "seed"]
    by_morph = scores.groupby([*keys, "set", "morph_index"], sort=False)["score"].mean()
    runs = by_morph.groupby([*keys, "set"], sort=False).agg(aggregate).reset_index()
    both = by_morph.groupby(keys, sort=False).agg(aggregate).reset_index().assign(set="all")
    out = pd.concat([runs, both], ignore_index=True)
    out["set"] = pd.Categorical(out["set"], REPORTED_SETS, ordered=True)
    return out.sort_values(["mode", "task", "variant", "set", "seed"], kind="stable").reset_index(drop=True)


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50% (rliable's aggregate). NaN is refused."""
    return float(sps.trim_mean(finite_scores(x, "iqm"), 0.25))


def iqm_ci(x: np.ndarray, seed: int = 0, confidence: float = 0.95, resamples: int = RESAMPLES) -> tuple[float, float]:
    """Percentile-bootstrap interval of the IQM over runs (rliable's stratified bootstrap: one stratum
    per task, so within a (task, variant, set) cell a plain resampling of runs), reproducible from ``seed``;
    none (NaN) below ``MIN_RUNS_FOR_INTERVAL`` runs. A NaN score is refused."""
    x = finite_scores(x, "iqm_ci")
    if len(x) < MIN_RUNS_FOR_INTERVAL:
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


def median_interval(
    x: np.ndarray, replication: int | None = None, seed: int = 0, confidence: float = 0.95, resamples: int = RESAMPLES
) -> tuple[float, float]:
    """Where the median of an independent replication of ``replication`` runs (default: as many as
    ``x``) would fall, at ``confidence``: median(x) plus the bootstrap quantiles of the difference
    between two independent resampled medians, one of ``replication`` runs and one of ``len(x)``.

    An interval for the true median covers another sample's median less often than its level says
    (both vary: at 30 vs 30 runs a 95% interval holds it about 83% of the time); this one holds it at
    its level. None (NaN) below ``MIN_RUNS_FOR_INTERVAL`` runs; a NaN score is refused.
    """
    x = finite_scores(x, "median_interval")
    if len(x) < MIN_RUNS_FOR_INTERVAL:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    m = replication or len(x)
    other = np.median(rng.choice(x, size=(resamples, m)), axis=1)
    ours = np.median(rng.choice(x, size=(resamples, len(x))), axis=1)
    tail = (1 - confidence) / 2
    lo, hi = np.quantile(other - ours, [tail, 1 - tail])
    centre = float(np.median(x))
    return centre + float(lo), centre + float(hi)


EXACT_UP_TO = 8
"""scipy's ``mannwhitneyu`` (method "auto", the paper's call) runs the exact test when one side has at
most this many runs and no score ties, the normal approximation with continuity correction otherwise."""

TEST_METHOD = (
    "two-sided Mann-Whitney U (scipy's mannwhitneyu, method 'auto': the exact test where one side has at "
    f"most {EXACT_UP_TO} runs and no scores tie, else the normal approximation with continuity correction)"
)


def mann_whitney_method(x: np.ndarray, y: np.ndarray) -> str:
    """ "exact" or "normal": the method scipy's ``mannwhitneyu`` uses on ``x`` against ``y``."""
    pooled = np.concatenate([np.asarray(x, dtype=float), np.asarray(y, dtype=float)])
    exact = min(len(x), len(y)) <= EXACT_UP_TO and len(np.unique(pooled)) == len(pooled)
    return "exact" if exact else "normal"


def mann_whitney(x: np.ndarray, y: np.ndarray) -> float:
    """The two-sided Mann-Whitney U p of ``x`` against ``y``, as the paper computed it."""
    if not len(x) or not len(y):
        return float("nan")
    x, y = finite_scores(x, "mann_whitney"), finite_scores(y, "mann_whitney")
    return float(sps.mannwhitneyu(x, y, alternative="two-sided").pvalue)


def min_p(n_a: int, n_b: int) -> float:
    """The smallest p ``mann_whitney`` can give ``n_a`` against ``n_b`` runs of distinct scores: its
    value on complete separation, by the method scipy uses at that size (3 vs 3: the exact 0.1; 9 vs
    9: the normal approximation's 4.1e-4, not the exact test's 4.1e-5). Tied scores can lower the
    normal approximation's p below it."""
    if not n_a or not n_b:
        return float("nan")
    return mann_whitney(np.arange(n_a), np.arange(n_a, n_a + n_b))


def arm_frequencies(arms: pd.DataFrame, n_arms: int) -> pd.DataFrame:
    """Mean choices per arm over a variant's runs, a run that never chose an arm counting 0 for it.

    ``arms``: one row per (task, variant, seed, arm) with its ``count``; returns (task, variant, arm, mean).
    """
    rows = []
    for (task, variant), cell in arms.groupby(["task", "variant"], sort=False):
        table = cell.pivot_table(index="seed", columns="arm", values="count", aggfunc="sum", fill_value=0)
        table = table.reindex(columns=range(n_arms), fill_value=0)
        rows.append(
            pd.DataFrame({"task": task, "variant": variant, "arm": range(n_arms), "mean": table.mean().to_numpy()})
        )
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame(columns=["task", "variant", "arm", "mean"])


def summary(runs: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """Per scoring mode, task, variant and set: n, median, quartiles, mean, IQM and its 95% bootstrap
    interval (none below ``MIN_RUNS_FOR_INTERVAL`` runs). NaN scores are refused."""
    finite_scores(runs["score"], "summary")
    rows = []
    cells = _with_mode(runs).groupby(["mode", "task", "variant", "set"], sort=False, observed=True)
    for (mode, task, variant, set_name), group in cells:
        x = group["score"].to_numpy(dtype=float)
        lo, hi = iqm_ci(x, seed)
        rows.append(
            {
                "mode": mode,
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
    a, b = finite_scores(a, "a12")[:, None], finite_scores(b, "a12")[None, :]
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
    """The paper's marks, as its captions define them: ** p < 0.01, * p < 0.05."""
    return "**" if p < 0.01 else "*" if p < 0.05 else ""


AUTHORS_FIGURE_STARS = (
    "the authors' plotting code draws ** only at p < 0.001 and * at p <= 0.05, not at the captions' p < 0.01"
)


def correction_of(tests: int) -> str:
    """What ``p_holm`` is for a family of ``tests`` pairs: Holm's correction, or nothing to correct."""
    return "uncorrected (one comparison)" if tests == 1 else f"Holm over {tests} pairs"


def pairwise(runs: pd.DataFrame) -> pd.DataFrame:
    """Every pair of variants within a scoring mode, task and set: two-sided Mann-Whitney U p and its
    stars (the paper's criterion: uncorrected, * p < 0.05, ** p < 0.01), A12 of the first over the
    second, Holm-corrected p over the pairs of that task and set with its stars and what that
    correction was (``correction_of``: none where the family is one pair), the smallest p the design
    can reach and the test's method (``mann_whitney_method``). NaN scores are refused."""
    finite_scores(runs["score"], "pairwise")
    rows = []
    cells = _with_mode(runs).groupby(["mode", "task", "set"], sort=False, observed=True)
    for (mode, task, set_name), group in cells:
        values = {v: g["score"].to_numpy(dtype=float) for v, g in group.groupby("variant", sort=False)}
        family = []
        for a, b in itertools.combinations(values, 2):
            x, y = values[a], values[b]
            p = mann_whitney(x, y)
            family.append(
                {
                    "mode": mode,
                    "task": task,
                    "set": set_name,
                    "a": a,
                    "b": b,
                    "n_a": len(x),
                    "n_b": len(y),
                    "median_a": float(np.median(x)),
                    "median_b": float(np.median(y)),
                    "p": p,
                    "stars_paper": stars(p),
                    "a12": a12(x, y),
                    "min_p": min_p(len(x), len(y)),
                    "test": mann_whitney_method(x, y),
                }
            )
        if family:
            adjusted = holm(np.array([row["p"] for row in family]))
            correction = correction_of(len(family))
            for row, p_holm in zip(family, adjusted, strict=True):
                row["p_holm"] = float(p_holm)
                row["stars"] = stars(p_holm)
                row["correction"] = correction
            rows.extend(family)
    columns = [
        "mode", "task", "set", "a", "b", "n_a", "n_b", "median_a", "median_b",
        "p", "stars_paper", "a12", "p_holm", "stars", "correction", "min_p", "test",
    ]  # fmt: skip
    return pd.DataFrame(rows, columns=columns)


P_COLUMNS = ("p", "p_holm", "min_p", "paper_p")
"""The columns holding p-values; every other number is a score, a share or a count."""


P_THRESHOLDS = (0.05, 0.01, 0.001)
"""The levels stars and verdicts are read at: a p below one is never printed as a value at or past it."""
COUNT_COLUMNS = ("runs_needed",)
"""Columns of whole numbers that a missing or infinite entry makes a float column: printed as counts."""
JUDGED_COLUMNS = {"power": (pw.ADEQUATE,), "q2": (RELIABLE_Q2,)}
"""Columns judged against a level (a verdict's power, a fit's Q²): printed never at or across it."""


def format_p(p: float) -> str:
    """A p-value: scientific notation below 1e-3 (``4.1e-05``), three decimals above (``0.004``), with
    more digits where rounding would carry it onto or past a level it is under (0.0496 is ``0.0496``,
    not ``0.050`` beside a star; 0.00996 is ``0.00996``)."""
    for extra in range(4):
        text = f"{p:.{1 + extra}e}" if p < 1e-3 else f"{p:.{3 + extra}f}"
        if not any(p < level <= float(text) for level in P_THRESHOLDS):
            return text
    return f"< {min(level for level in P_THRESHOLDS if p < level)}"


def cell_text(value: object, column: str = "") -> str:
    """How every output (Markdown, HTML, LaTeX, sentences) writes one value of column ``column``:
    p-values by ``format_p``, other numbers fixed-point with the paper's two decimals (``judged``: a
    power or a Q² never at or across its level, a small number never "-0.00"), counts and integers as
    they are, a missing value as an empty cell."""
    if value is None or (isinstance(value, float | np.floating) and np.isnan(value)):
        return ""
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | np.integer):
        return str(int(value))
    if isinstance(value, float | np.floating):
        if column in P_COLUMNS:
            return format_p(float(value))
        if column in COUNT_COLUMNS and float(value).is_integer():
            return str(int(value))
        return judged(float(value), JUDGED_COLUMNS.get(column, ()))
    return str(value)


def text_frame(frame: pd.DataFrame) -> pd.DataFrame:
    """``frame`` with every cell as ``cell_text`` writes it."""
    return pd.DataFrame(
        {column: [cell_text(v, str(column)) for v in frame[column]] for column in frame.columns}, dtype=object
    )


_LATEX_SPECIALS = str.maketrans(
    {
        "\\": r"\textbackslash{}",
        "&": r"\&",
        "%": r"\%",
        "$": r"\$",
        "#": r"\#",
        "_": r"\_",
        "{": r"\{",
        "}": r"\}",
        "~": r"\textasciitilde{}",
        "^": r"\textasciicircum{}",
        "<": r"\textless{}",
        ">": r"\textgreater{}",
        "|": r"\textbar{}",
    }
)


def latex(frame: pd.DataFrame) -> str:
    """A booktabs LaTeX table of ``frame`` (needs ``\\usepackage{booktabs}``), to paste into a paper."""

    def cell(value: object, column: str = "") -> str:
        return cell_text(value, column).translate(_LATEX_SPECIALS)

    numeric = [pd.api.types.is_numeric_dtype(frame[c]) and not pd.api.types.is_bool_dtype(frame[c]) for c in frame]
    lines = [
        r"\begin{tabular}{" + "".join("r" if n else "l" for n in numeric) + "}",
        r"\toprule",
        " & ".join(cell(c) for c in frame.columns) + r" \\",
        r"\midrule",
        *(
            " & ".join(cell(v, str(c)) for v, c in zip(row, frame.columns, strict=True)) + r" \\"
            for row in frame.itertuples(index=False)
        ),
        r"\bottomrule",
        r"\end{tabular}",
    ]
    return "\n".join(lines) + "\n"


def markdown(frame: pd.DataFrame) -> str:
    """A GitHub-flavoured Markdown table of ``frame``."""

    def cell(value: object, column: str = "") -> str:
        return markdown_text(cell_text(value, column)).replace("|", "\\|")

    head = "| " + " | ".join(map(cell, frame.columns)) + " |"
    rule = "|" + "|".join("---" for _ in frame.columns) + "|"
    body = [
        "| " + " | ".join(cell(v, str(c)) for v, c in zip(row, frame.columns, strict=True)) + " |"
        for row in frame.itertuples(index=False)
    ]
    return "\n".join([head, rule, *body])


def markdown_text(text: str) -> str:
    """``text`` as Markdown shows it literally: no HTML of its own (a label is a user's text)."""
    return html.escape(text, quote=False)


_FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")


def csv_bytes(frame: pd.DataFrame) -> bytes:
    """``frame`` as CSV that a spreadsheet opens as data: a text cell that would start a formula
    (``=cmd...``, as a label can) is prefixed with ``'`` (numbers are left as they are)."""

    def safe(value: object) -> object:
        return f"'{value}" if isinstance(value, str) and value.startswith(_FORMULA_STARTS) else value

    out = frame.copy()
    for column in out.columns:
        if not pd.api.types.is_numeric_dtype(out[column]):
            out[column] = out[column].map(safe)
    out.columns = [safe(str(c)) for c in out.columns]
    return out.to_csv(index=False).encode()
