"""``morphgen report EXP``: the experiment's answer in the paper's terms, as one self-contained HTML file.

Reads ``experiment.json``, ``scores.csv`` and the run directories (never the training code), and
writes ``report/``: ``index.html`` (images embedded), ``summary.md``, the tables as CSV and every
figure as PNG and PDF. Where the spec's ``[report] compare`` names a study of the paper, it sets the
paper's reported medians and claims beside ours, scored and starred as the paper did.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path

import numpy as np
import pandas as pd

from morphgen import tasks
from morphgen.analysis import figures, paper
from morphgen.analysis import power as pw
from morphgen.analysis import stats as st
from morphgen.analysis.page import Page
from morphgen.analysis.page import write as write_page
from morphgen.errors import ConfigError, RenderUnavailable, RunDirError
from morphgen.experiment.spec import RunSpec, Spec, stored_spec
from morphgen.scoring.blocks import ScoredRun, complete_blocks
from morphgen.space import decomposition
from morphgen.store import (
    CONFIG,
    REPORT,
    REPORT_MARKER,
    SCORES,
    TABLE,
    load_run,
    read_config,
    read_scores,
    run_path,
    temporary_dir,
    write_atomic,
)


@dataclasses.dataclass(frozen=True)
class _Loaded:
    """What the report reads of an experiment, read once: the spec, the scores, every run's
    generations table, the bandit's arm counts, each scored task as its runs used it (``spaced``),
    the package versions, and a line for each run left out of the tables for a reason the reader
    should know."""

    spec: Spec
    scores: pd.DataFrame
    generations: pd.DataFrame
    arm_counts: pd.DataFrame
    spaced: dict[str, tasks.Task]
    versions: dict[str, str]
    notes: list[str]


def _load(exp: Path) -> _Loaded:
    """The experiment ``exp`` as the report reads it (``_Loaded``); RunDirError if nothing is scored."""
    spec = stored_spec(exp)
    grid = [(run, exp / run.rel) for run in spec.runs()]  # listed once: the listing derives each run's plan
    runs = [ScoredRun.of(run.config, run.variant, path) for run, path in grid]
    scores = complete_blocks(
        read_scores(exp / SCORES), runs, spec.scoring["split"], spec.scoring["episodes"]
    )  # only the spec's runs, and only those scored completely
    if scores.empty:
        held = f"no {SCORES}" if not (exp / SCORES).exists() else f"{SCORES} holds no run of the spec completely"
        raise RunDirError(f"{exp} has no scored runs yet ({held}); finish some runs, then `morphgen score {exp}`")
    scored = set(zip(scores["task"], scores["variant"], scores["seed"], strict=True))
    tables, arms, notes = [], [], []
    for run_spec, path in grid:
        task, variant, seed = run_spec.task, run_spec.variant, run_spec.seed
        if not path.exists():
            if (task, variant, seed) in scored:
                notes.append(f"{path.relative_to(exp)} is scored, but its run directory is gone: not in the curves")
            continue
        try:
            run = load_run(path)
        except RunDirError as exc:
            notes.append(f"Left out of the curves: {exc}")
            continue
        if run.mixes_kernels:
            notes.append(
                f"{path.relative_to(exp)}: its numbers mix math kernels (continued or scored with "
                "--accept-kernel-change; config.json says from which generation which applied), so another "
                "machine would not reproduce them exactly"
            )
        frame = run.generations
        if frame.empty:
            if (task, variant, seed) in scored:
                notes.append(f"{path.relative_to(exp)} is scored, but its {TABLE} is empty: not in the curves")
            continue
        keep = ["generation", "f", *[c for c in frame.columns if c.startswith("m_") or c == "arm"]]
        frame = frame[keep].assign(task=task, variant=variant, seed=seed)
        tables.append(frame)
        if "arm" in frame:
            counts = frame["arm"].value_counts()
            arms.append(
                pd.DataFrame(
                    {
                        "task": task,
                        "variant": variant,
                        "seed": seed,
                        "arm": counts.index.astype(int),
                        "count": counts.to_numpy(),
                    }
                )
            )
    generations = pd.concat(tables, ignore_index=True) if tables else pd.DataFrame()
    arm_counts = (
        pd.concat(arms, ignore_index=True) if arms else pd.DataFrame(columns=["task", "variant", "arm", "count"])
    )
    spaced = {name: _task(grid, name) for name in dict.fromkeys(scores["task"])}
    versions = _first_config(grid).get("versions", {})
    return _Loaded(spec, scores, generations, arm_counts, spaced, versions, notes)


def _first_config(grid: list[tuple[RunSpec, Path]], task: str | None = None) -> dict:
    """The config.json of the first run of ``grid`` (of ``task`` only, if given) that has one ({} if
    none has started)."""
    for run, path in grid:
        if task in (None, run.task) and (path / CONFIG).exists():
            return read_config(path)
    return {}


def _task(grid: list[tuple[RunSpec, Path]], name: str) -> tasks.Task:
    """The task with the space and training box its runs used."""
    return tasks.of_run({**_first_config(grid, name), "task": name})


def _answers(summary: pd.DataFrame, pairs: pd.DataFrame, criterion: str) -> list[str]:
    """One sentence per task and set: the best median against the runner-up, with effect size and test,
    its p named by the correction the pairwise table gives it (``correction``; the paper's criterion:
    uncorrected)."""
    p_col, star_col = ("p", "stars_paper") if criterion == "paper" else ("p_holm", "stars")
    text = st.cell_text
    lines = []
    for (task, set_name), cell in summary.groupby(["task", "set"], sort=False, observed=True):
        ranked = cell.sort_values("median")
        best = ranked.iloc[0]
        if len(ranked) == 1:
            lines.append(
                f"{task}, {set_name}: {best.variant} median {text(best['median'])} ({best.n} runs); "
                "one variant, nothing to compare"
            )
            continue
        second = ranked.iloc[1]
        pair = pairs[
            (pairs["task"] == task)
            & (pairs["set"] == set_name)
            & (
                ((pairs["a"] == best.variant) & (pairs["b"] == second.variant))
                | ((pairs["a"] == second.variant) & (pairs["b"] == best.variant))
            )
        ].iloc[0]
        effect = pair["a12"] if pair["a"] == best.variant else 1 - pair["a12"]
        correction = "uncorrected as in the paper" if criterion == "paper" else pair["correction"]
        lines.append(
            f"{task}, {set_name}: {best.variant} median {text(best['median'])} vs {second.variant} "
            f"{text(second['median'])}, A12 = {text(effect)}, p = {text(pair[p_col], 'p')} {pair[star_col]}".rstrip()
            + f", {correction} (runs: {best.n} and {second.n})"
        )
    return lines


def _variance_table(scores: pd.DataFrame, spaced: dict[str, tasks.Task]) -> pd.DataFrame:
    """Per task and variant: how much of the variance of the mean score per morphology over the outer
    grid each parameter's main effect and their interaction explain (``decomposition``); ``spaced``:
    each task as its runs used it."""
    rows = []
    for (task_name, variant), cell in scores.groupby(["task", "variant"], sort=False):
        task = spaced[task_name]
        means = cell.groupby(list(task.param_names))["score"].mean()
        try:
            grid = decomposition.as_grid(means.index.to_frame().to_numpy(), means.to_numpy())
        except ValueError:
            continue  # a partial grid: nothing to decompose
        shares = decomposition.variance_shares(grid)
        names = dict(zip(decomposition.PARTS, (*task.param_names, "interaction"), strict=True))
        rows.extend(
            {"task": task_name, "variant": variant, "part": names[part], "share": share}
            for part, share in shares.items()
        )
    return pd.DataFrame(rows, columns=["task", "variant", "part", "share"])


def _is_paper_shaped(task: tasks.Task) -> bool:
    """Whether ``task`` varies two parameters over full grids: the paper's heat maps and shares apply."""
    return len(task.varied) == 2 and task.is_full_grid("train") and task.is_full_grid("test")


EFFECT_COLUMNS = [
    "task", "variant", "parameter", "main", "main_low", "main_high", "total", "total_low", "total_high",
    "unexplained", "q2", "degree", "terms", "reliable", "estimator",
]  # fmt: skip


def _effects_table(
    scores: pd.DataFrame, spaced: dict[str, tasks.Task]
) -> tuple[pd.DataFrame, dict[tuple[str, str], decomposition.Chaos | None]]:
    """Per task whose space is not the paper's shape, per variant and parameter: its main and total
    effect on the mean score per scored morphology (train and test sets together) with their 95%
    intervals, the share no parameter explains, the fit's leave-one-out Q², degree and terms, whether
    that is reliable, and the estimator; and per (task, variant) the fitted chaos (None: exact)."""
    rows, surrogates = [], {}
    for (task_name, variant), cell in scores.groupby(["task", "variant"], sort=False):
        task = spaced[task_name]
        if _is_paper_shaped(task):
            continue
        means = cell.groupby(list(task.param_names))["score"].mean()
        points = means.index.to_frame().to_numpy()
        low, high = (np.array([p.outer[k] for p in task.varied]) for k in (0, 1))
        found = decomposition.effects(points, means.to_numpy(), low, high)
        surrogates[(task_name, variant)] = found["surrogate"]
        for k, name in enumerate(task.param_names):
            rows.append(
                {
                    "task": task_name,
                    "variant": variant,
                    "parameter": name,
                    "main": found["main"][k],
                    "main_low": found["main_ci"][k][0],
                    "main_high": found["main_ci"][k][1],
                    "total": found["total"][k],
                    "total_low": found["total_ci"][k][0],
                    "total_high": found["total_ci"][k][1],
                    "unexplained": found["unexplained"],
                    "q2": found["q2"],
                    "degree": found["degree"] if found["degree"] is not None else "exact",
                    "terms": found["terms"] if found["terms"] is not None else "",
                    "reliable": found["reliable"],
                    "estimator": found["estimator"],
                }
            )
    return pd.DataFrame(rows, columns=EFFECT_COLUMNS), surrogates


def _shown_effects(effects: pd.DataFrame) -> pd.DataFrame:
    """The effects table as the page shows it: a row whose fit is not reliable has its numbers
    withheld, naming its Q² and the threshold, instead of printing them as Sobol indices."""
    shown = effects.astype(object).copy()
    poor = ~effects["reliable"].astype(bool)
    numbers = ["main", "main_low", "main_high", "total", "total_low", "total_high", "unexplained"]
    for k in np.flatnonzero(poor.to_numpy()):
        withheld = f"withheld (Q2 {st.cell_text(effects['q2'].iloc[k], 'q2')} < {decomposition.RELIABLE_Q2})"
        shown.iloc[k, [shown.columns.get_loc(c) for c in numbers]] = [withheld] + [""] * (len(numbers) - 1)
    return shown.drop(columns=["reliable"])


def _effects_notes(effects: pd.DataFrame) -> list[str]:
    """A line per (task, variant) whose effects are withheld, and one on what the shares mean."""
    if effects.empty:
        return []
    lines = [
        "Main and total effects on designs come from a polynomial chaos fitted to the mean score per "
        "morphology; its leave-one-out Q2 says how much of the variance of points it did not see it "
        "predicts, and the share it cannot explain is the 'unexplained' column, not spread over the "
        f"parameters. Effects of a fit with Q2 below {decomposition.RELIABLE_Q2} are withheld. Each 95% interval "
        "is a residual bootstrap of the fit's shares, reflected about them, its top raised by the unexplained share "
        "(which could belong to any parameter); on known functions (benchmarks/interval_coverage.py) the intervals "
        f"of reliable fits held the analytic index at least {st.cell_text(decomposition.MEASURED_COVERAGE)} of the "
        "time, most 0.98-1.00."
    ]
    for (task, variant), rows in effects.groupby(["task", "variant"], sort=False):
        if not bool(rows["reliable"].iloc[0]):
            lines.append(
                f"{task}/{variant}: the surrogate predicts only Q2 = {st.cell_text(rows['q2'].iloc[0], 'q2')} of the "
                "variance (more runs, episodes or scored morphologies would sharpen it): its effects are not reliable"
            )
    return lines


def _heat_pairs(effects: pd.DataFrame, task: tasks.Task, asked: list[list[str]]) -> list[tuple[int, int]]:
    """The pair of parameters that matters most (the two largest total effects, over the variants) and
    every pair ``[report] pairs`` asks for that varies in ``task``'s space."""
    names = list(task.param_names)
    if len(names) < 2:
        return []
    totals = effects[effects["task"] == task.name].groupby("parameter")["total"].mean().reindex(names).fillna(0)
    first, second = sorted(np.argsort(-totals.to_numpy(), kind="stable")[:2].tolist())
    pairs = [(first, second)]
    for a, b in asked:
        if a in names and b in names and {names.index(a), names.index(b)} not in map(set, pairs):
            pairs.append((names.index(a), names.index(b)))
    return pairs


def _in_sample(spaced: dict[str, tasks.Task], split: str) -> set[tuple[str, str]]:
    """The (task, set) cells whose every scored morphology (under ``split``) was in the validation
    set: where scoring on the validation episodes is in-sample, so that minus fresh scoring is a
    selection bias."""
    out = set()
    for name, task in spaced.items():
        for set_name, points in task.split(split).items():
            if paper.in_validation(points, task.validation_set()):
                out.add((name, set_name))
    return out


def _shown_mode(spec: Spec, runs: pd.DataFrame) -> str:
    """The scoring mode the page and figures show: the paper's own where the spec compares with the
    paper, else fresh."""
    scored = set(runs["mode"])
    if spec.report["compare"] is not None and "validation" in scored:
        return "validation"
    return "fresh" if "fresh" in scored else min(scored)


def _notes(runs: pd.DataFrame, pairs: pd.DataFrame, mode: str, criterion: str, aggregate: str) -> list[str]:
    """What a reader needs to read the numbers right: scoring, aggregate, criterion, small samples."""
    scoring = (
        "the paper's: the validation episodes themselves, so on the training set they are the episodes that "
        "selected each generalist"
        if mode == "validation"
        else "fresh episodes, never the ones that selected a generalist"
    )
    of = (
        "mean over the set's morphologies, as the paper's text says"
        if aggregate == "mean"
        else "median over the set's morphologies, as the authors' box plots and tests from 2024-01-22 on"
    )
    both = " (the paper's claims are judged under both, labelled)" if criterion == "paper" else ""
    families = sorted(set(pairs["correction"])) if not pairs.empty else []
    one_each = families == [st.correction_of(1)]  # one comparison per task and set: nothing to correct
    if one_each:
        holm = "p_holm beside it is uncorrected (one comparison per task and set: nothing to correct)"
    else:
        holm = "Holm-corrected p over the pairs of each task and set beside it (correction says per row)"
    notes = [
        f"Scores on this page are {scoring}; the tables hold every scoring mode scored. A run's score on a set "
        f"is its {of} ([report] aggregate = {aggregate!r}){both}.",
        f"Stars: {st.TEST_METHOD}, uncorrected, * p < 0.05, ** p < 0.01 (the paper's captions; "
        f"{st.AUTHORS_FIGURE_STARS}); {holm}."
        if criterion == "paper"
        else (
            f"Stars: Holm-corrected {st.TEST_METHOD} over the pairs of a task and set, * p < 0.05, ** p < 0.01"
            + (" (one comparison per task and set: uncorrected, nothing to correct)." if one_each else ".")
        ),
        f"Intervals: the IQM's is a percentile bootstrap, {st.RESAMPLES:,} resamples, none below "
        f"{st.MIN_RUNS_FOR_INTERVAL} runs" + _iqm_coverage(runs) + ".",
    ]
    fewest = int(runs.groupby(["task", "variant"], observed=True)["seed"].nunique().min()) if len(runs) else 0
    if 0 < fewest < st.MIN_RUNS_FOR_INTERVAL:
        notes.append(
            f"Some cells have only {fewest} runs: nothing is trimmed there, so the IQM is the plain mean, "
            "and they get no interval."
        )
    if not pairs.empty:
        notes.extend(_floor_notes(pairs))
    return notes


def _floor_notes(pairs: pd.DataFrame) -> list[str]:
    """The smallest p the design can reach on distinct scores (``min_p``), and the pairs whose tied
    scores took the normal approximation below it: a floor at or above 0.05 says that no difference
    can be significant only where no tie took a p under it."""
    floor = float(pairs["min_p"].min())
    below = pairs[pairs["p"] < pairs["min_p"]]
    if floor >= 0.05 and below.empty:
        return [
            f"With this many runs the smallest two-sided Mann-Whitney p the design can reach is "
            f"{st.cell_text(floor, 'p')}: no difference here can be significant at 0.05."
        ]
    lines = [
        f"The smallest two-sided Mann-Whitney p this design can reach on distinct scores is "
        f"{st.cell_text(floor, 'p')} (min_p)"
        + (", so on distinct scores none could be significant at 0.05." if floor >= 0.05 else ".")
    ]
    if not below.empty:
        shown = "; ".join(
            f"{r.task} {r.set} {r.a} vs {r.b} (p = {st.cell_text(r.p, 'p')}, min_p {st.cell_text(r.min_p, 'p')})"
            for r in below.itertuples(index=False)
        )
        lines.append(
            f"Tied scores took these pairs below that floor: {shown}. scipy tests tied scores by the normal "
            "approximation, which is rough at so few runs: read their p and stars as approximate."
        )
    return lines


def _iqm_coverage(runs: pd.DataFrame) -> str:
    """The IQM interval's measured coverage at this page's numbers of runs (the nearest measured
    below each), over the shapes of scores measured, as the end of a sentence ("" where no cell has
    an interval)."""
    counts = sorted(set(runs.groupby(["task", "variant"], observed=True)["seed"].nunique())) if len(runs) else []
    parts = []
    for n in (c for c in counts if c >= st.MIN_RUNS_FOR_INTERVAL):
        measured = max(k for k in st.IQM_COVERAGE["normal"] if k <= n)
        values = [table[measured] for table in st.IQM_COVERAGE.values()]
        parts.append(f"{st.cell_text(min(values))}-{st.cell_text(max(values))} of the time at {n} runs")
    if not parts:
        return ""
    return (
        "; called 95%, it held the true IQM in seeded simulations "
        + ", ".join(parts)
        + " (benchmarks/interval_coverage.py)"
    )


def _schedules_of(spec: Spec) -> dict[str, str]:
    """Each variant's schedule as the paper names it, where it runs that schedule with the paper's
    settings: its defaults, or those its run's profile gives it (the authors' profile's bandit
    reward rule is what produced the paper's numbers); ``"<name> (other settings)"`` where not, so
    no claim or reported median is matched to it."""
    from morphgen import profiles, schedules

    out = {}
    for label in spec.variants:
        plan = spec.variant_config(spec.tasks[0], label)
        name = schedules.canonical(plan.schedule.name)
        papers = (schedules.default_settings(name), profiles.schedule_defaults(plan.profile, name))
        out[label] = name if plan.schedule.settings in papers else f"{name} (other settings)"
    return out


def _claims_notes(claims: pd.DataFrame, reported: pd.DataFrame, aggregate: str) -> list[str]:
    """The opening lines on the paper's claims: how many this experiment could decide at all, at what
    power, how many runs deciding would take, which were not run, and runs shorter than the paper's."""
    if claims.empty:
        return []
    chosen = claims[claims["aggregate"] == aggregate]
    verdicts = chosen["verdict"].astype(str)
    not_run = chosen[verdicts.str.startswith("not run")]
    inconclusive = chosen[verdicts.str.startswith("inconclusive")]
    decided = chosen[verdicts.isin(["agree", "disagree", "opposite"])]
    counts = ", ".join(f"{(verdicts == v).sum()} {v}" for v in ("agree", "disagree", "opposite"))
    lines = [
        f"Of the paper's {len(chosen)} significance claims here, this experiment could decide {len(decided)} "
        f"({counts}) under the {aggregate} aggregate; {len(inconclusive)} are inconclusive and "
        f"{len(not_run)} were not run. A claim is decided where our test is significant, or where it is not but "
        f"the design had power of at least {pw.ADEQUATE} to find a large difference (A12 = {pw.LARGE_A12}, Vargha "
        f"and Delaney's 'large'), which takes {int(pw.runs_needed(pw.LARGE_A12))} runs a side; runs_needed says "
        "how many runs a side each claim's observed difference would need (by the verdicts' own simulated power)."
    ]
    if not inconclusive.empty:
        powers = sorted(set(inconclusive["power"]))
        lines.append(
            "Inconclusive means not significant here at a power of "
            + ", ".join(dict.fromkeys(st.cell_text(float(x), "power") for x in powers))
            + ": a real large difference would usually be missed, so agreeing or disagreeing with the paper is not"
            " shown by these runs."
        )
    if not not_run.empty:
        lines.append("Not run: " + "; ".join(f"{r.task} {r.set} {r.pair} ({r.verdict})" for r in not_run.itertuples()))
    matched = chosen[chosen["matched_by"].astype(str).str.startswith("schedule")]
    if not matched.empty:
        lines.append(
            "Matched by schedule, not by label: " + "; ".join(sorted(set(matched["matched_by"].astype(str)))) + "."
        )
    if claims["aggregate"].nunique() > 1:
        lines.append(
            "Each claim is judged under both aggregates (mean and median over morphologies): two looks at the same "
            f"runs, not corrected for; the counts above are the chosen aggregate's ({aggregate})."
        )
    if not reported.empty and "generations" in reported:
        ran = reported.dropna(subset=["generations"]).groupby("task")["generations"].median()
        short = [
            f"{task} {int(g):,} against the paper's {tasks.get(task).generations:,}"
            for task, g in ran.items()
            if 0 < g < tasks.get(task).generations
        ]
        if short:
            lines.append(
                "These runs are shorter than the paper's (generations, median per task: " + "; ".join(short) + "): "
                "a verdict here is about shorter training than the paper's."
            )
    return lines


def _cells(rows: pd.DataFrame) -> str:
    """The (task, schedule, set) cells of paper-vs-this ``rows``, for a sentence."""
    return ", ".join(f"{r.task} {r.schedule} {r.set}" for r in rows.itertuples(index=False))


def _paper_notes(reported: pd.DataFrame) -> list[str]:
    """What the paper-vs-this table's numbers rest on: the scoring behind each interval, the interval's
    measured coverage below 30 runs for the scores' shape, where the selection gap is left empty."""
    if reported.empty:
        return []
    notes = []
    fresh = reported[reported["interval_mode"] == "fresh"]
    if not fresh.empty:
        notes.append(
            f"No validation-mode scores for {_cells(fresh)}: there the replication interval and paper_inside use fresh "
            "scores (interval_mode says so per row)."
        )
    small = reported[
        (reported["n"] < paper.PAPER_RUNS)
        & reported["interval_coverage"].notna()
        & (reported["scores_shape"] == "normal")
    ]
    if not small.empty:
        covered = ", ".join(
            f"{st.cell_text(c)} of the time at {n} runs"
            for n, c in sorted(set(zip(small["n"], small["interval_coverage"], strict=True)))
        )
        found = ", ".join(
            f"{st.cell_text(paper.BIMODAL_FOUND[n])} at {n} runs"
            for n in sorted(set(small["n"]))
            if n in paper.BIMODAL_FOUND
        )
        notes.append(
            "Below 30 runs the replication interval is approximate: in seeded simulations it held an "
            f"independent 30-run median {covered}, not 95% (interval_coverage). That is on normal "
            f"scores; lognormal ones fare 0.01-0.04 worse, and bimodal ones (runs that learned and runs that "
            f"failed) far worse: {st.cell_text(paper.interval_coverage(5, 'bimodal'))} at 5 runs, "
            f"{st.cell_text(paper.interval_coverage(10, 'bimodal'))} at 10, "
            f"{st.cell_text(paper.interval_coverage(30, 'bimodal'))} at 30. Few runs hide such a mix: the shape check "
            f"(scores_shape) finds one in {found} of half-learned cells, and where it misses one the interval holds "
            f"the replication's median only {paper.BIMODAL_MISSED_COVERAGE} of the time."
        )
    bimodal = reported[reported["scores_shape"] == "bimodal"]
    if not bimodal.empty:
        notes.append(
            f"The scores of {_cells(bimodal)} look bimodal (their runs split into a lower and an upper group more "
            f"cleanly than all but {st.cell_text(paper.SHAPE_FALSE_ALARM)} of normal samples of their size do: some "
            "runs learned, others failed): there the interval holds a replication's median far less often than "
            "95%, as interval_coverage says per row; read it as a rough range."
        )
    if reported["selection_gap"].isna().any():
        notes.append(
            "selection_gap (validation-mode minus fresh median) is a selection bias only where every morphology "
            "of the set was in the validation set; it is left empty elsewhere (test sets, and training "
            "morphologies outside the validation set)."
        )
    return notes


def build(exp: str | Path, out: str | Path | None = None, seed: int = 0) -> Path:
    """Write the report of experiment ``exp`` to ``out`` (default ``EXP/report``); returns index.html's path.

    The report is made in a temporary directory beside ``out`` and its files then moved in, so a
    report stopped or failing half-way leaves ``out`` as it was. ``out`` must be new, empty, an
    earlier report's (``REPORT_MARKER``) or the experiment's own ``report/``, and never inside a run
    directory: ConfigError otherwise, before anything is written."""
    exp = Path(exp)
    out = Path(out) if out is not None else exp / REPORT
    _check_out(exp, out)
    work = temporary_dir(out)
    shutil.rmtree(work, ignore_errors=True)
    try:
        index = _build(exp, work, seed)
        (work / REPORT_MARKER).write_bytes(b"")
        out.mkdir(parents=True, exist_ok=True)
        for file in sorted(work.iterdir(), key=lambda p: p == index):  # index.html last
            os.replace(file, out / file.name)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return out / index.name


def _check_out(exp: Path, out: Path) -> None:
    """ConfigError naming ``--out`` where a report would replace files that are not a report's: in a
    run directory, or a non-empty directory no report made (the experiment's own report/ excepted)."""
    here, root = out.resolve(), exp.resolve()
    inside = [here, *(p for p in here.parents if p.is_relative_to(root))] if here.is_relative_to(root) else [here]
    for folder in inside:  # a run directory of this experiment, or out itself; elsewhere the rule below holds
        if (folder / CONFIG).is_file():
            raise ConfigError(
                f"report --out {out}: that is inside the run directory {folder}, whose files a report must "
                "not touch; give a new or empty directory"
            )
    if out.resolve() == (exp / REPORT).resolve() or not out.exists():
        return
    if not out.is_dir():
        raise ConfigError(f"report --out {out} is a file, not a directory; give a new or empty directory")
    held = sorted(p.name for p in out.iterdir())
    if held and REPORT_MARKER not in held:
        shown = ", ".join(held[:3]) + (", ..." if len(held) > 3 else "")
        raise ConfigError(
            f"report --out {out} holds files no report wrote ({shown}); give a new or empty directory, or an "
            "earlier report's"
        )


def _build(exp: Path, out: Path, seed: int) -> Path:
    loaded = _load(exp)
    spec, scores, generations, problems = loaded.spec, loaded.scores, loaded.generations, loaded.notes
    out.mkdir(parents=True)
    compare, aggregate = spec.report["compare"], spec.report["aggregate"]
    by_aggregate = {name: st.per_run(scores, name) for name in st.AGGREGATES}
    means, medians, chosen = by_aggregate["mean"], by_aggregate["median"], by_aggregate[aggregate]
    summary = st.summary(chosen, seed)
    pairs = st.pairwise(chosen)
    mode = _shown_mode(spec, chosen)
    criterion = "paper" if compare is not None else "holm"
    in_sample = _in_sample(loaded.spaced, spec.scoring["split"])
    schedules_of = _schedules_of(spec)
    reported = paper.median_table(compare, means, medians, generations, seed, in_sample, schedules_of)
    variance = _variance_table(scores[scores["mode"] == mode], loaded.spaced)
    effects, surrogates = _effects_table(scores[scores["mode"] == mode], loaded.spaced)
    judged = {}  # the paper's claims under both aggregates, the chosen one first
    for name, runs in sorted(by_aggregate.items(), key=lambda item: item[0] != aggregate):
        table = pairs if name == aggregate or compare is None else st.pairwise(runs)
        judged[name] = table[table["mode"] == mode]
    claims = paper.claims_table(compare, judged, schedules_of)
    tables = {"per-run": chosen, "summary": summary, "pairwise": pairs, "variance": variance}
    if not effects.empty:
        tables["effects"] = effects
    if not reported.empty:
        tables["paper-vs-this"] = reported
    if not claims.empty:
        tables["paper-claims"] = claims
    for name, frame in tables.items():
        write_atomic(out / f"{name}.csv", st.csv_bytes(frame))
        if name != "per-run":
            write_atomic(out / f"{name}.tex", st.latex(frame).encode())

    runs = chosen[chosen["mode"] == mode]
    shown_pairs = pairs[pairs["mode"] == mode]
    shown_summary = summary[summary["mode"] == mode]
    shown_scores = scores[scores["mode"] == mode]
    paper_by_cell = paper.reported_medians(compare)
    star_column = "stars_paper" if criterion == "paper" else "stars"
    images: list[tuple[str, Path]] = []
    for task_name, task in loaded.spaced.items():
        for set_name in st.REPORTED_SETS:
            marks = paper_by_cell[(paper_by_cell["task"] == task_name) & (paper_by_cell["set"] == set_name)]
            box = figures.boxplot(
                runs,
                shown_pairs,
                task_name,
                set_name,
                out,
                dict(zip(marks["schedule"], marks["median_score"], strict=True)),
                star_column,
                aggregate,
            )
            images.append((f"{task_name}, {set_name}: scores per run", box))
        pair = (0, 1)
        if _is_paper_shaped(task):
            heat = figures.heatmaps(shown_scores, task, out)
            images.append((f"{task_name}: mean score per morphology (training box in red)", heat))
            if not variance[variance["task"] == task_name].empty:
                shares = figures.variance_shares(variance, task, out)
                images.append((f"{task_name}: which parameter matters (share of the heat map's variance)", shares))
        else:
            images.append(
                (
                    f"{task_name}: which parameter matters (main and total effects, 95% intervals)",
                    figures.effects(effects, task, out),
                )
            )
            images.append((f"{task_name}: main effects", figures.main_effects(shown_scores, task, out, surrogates)))
            heat_pairs = _heat_pairs(effects, task, spec.report.get("pairs", []))
            for i, j in heat_pairs:
                names = f"{task.param_names[i]} and {task.param_names[j]}"
                heat = figures.partial_dependence(shown_scores, task, (i, j), out, surrogates)
                images.append(
                    (f"{task_name}: mean score over {names}, the others averaged (training box in red)", heat)
                )
            pair = heat_pairs[0] if heat_pairs else pair
        arms = figures.bandit_arms(st.arm_frequencies(loaded.arm_counts, len(task.validation_set())), task, out)
        if arms is not None:
            images.append((f"{task_name}: how often the bandit chose each morphology", arms))
        film = _filmstrip(exp, shown_summary, runs, task, out, problems)
        if film is not None:
            images.append(film)
        if not generations.empty:
            sampled = figures.sampled(generations, task, out, pair)
            images.append((f"{task_name}: morphologies sampled in training", sampled))
            images.append((f"{task_name}: validation f over generations", figures.curves(generations, task_name, out)))

    expected = len(spec.runs())
    n_scored = scores.groupby(["task", "variant", "seed"]).ngroups
    answers = _answers(shown_summary, shown_pairs, criterion) + _notes(runs, shown_pairs, mode, criterion, aggregate)
    answers += _claims_notes(claims, reported, aggregate) + _paper_notes(reported) + _effects_notes(effects)
    unfinished = (
        ""
        if n_scored == expected
        else f" (the others are unfinished or not completely scored: `morphgen score {exp}` scores every finished run)"
    )
    status = f"{n_scored} of {expected} runs scored{unfinished}"
    sections = [("Summary per task, variant and set", summary), ("Pairwise tests (within a task and set)", pairs)]
    if not variance.empty:
        sections.append(("Which parameter matters: shares of the variance over the outer grid", variance))
    if not effects.empty:
        sections.append(
            (
                "Which parameter matters: main and total effects over the scored sets (Sobol indices, exact on "
                "a grid, else of a chaos surrogate with its leave-one-out Q2; 95% intervals)",
                _shown_effects(effects),
            )
        )
    if not reported.empty:
        sections.append(("The paper vs this experiment", reported))
    if not claims.empty:
        sections.append(
            ("The paper's significance claims vs this experiment (the paper's criterion, per aggregate)", claims)
        )
    return write_page(
        Page(spec.name, status, problems, answers, sections, images, spec.to_dict(), loaded.versions), out
    )


def _filmstrip(exp: Path, summary: pd.DataFrame, runs: pd.DataFrame, task: tasks.Task, out: Path, notes: list[str]):
    """The best variant's generalist (its run closest to the variant's median over all scored
    morphologies, each run's value the summary's, ``runs``) on one training and one test morphology;
    None, with a line in ``notes`` saying why, where it cannot be made."""
    from morphgen import videos

    cell = summary[(summary["task"] == task.name) & (summary["set"] == "all")]
    best = cell.sort_values("median").iloc[0]
    mine = (runs["task"] == task.name) & (runs["variant"] == best.variant) & (runs["set"] == "all")
    per_seed = runs[mine].set_index("seed")["score"]
    seed = (per_seed - best["median"]).abs().idxmin()
    train, test = task.train_set(), task.test_set()
    morphs = [train[len(train) // 2], test[0]]
    labels = [f"{which}: {videos.film_label(task, m)}" for which, m in zip(("training", "test"), morphs, strict=True)]
    run = run_path(task.name, best.variant, seed)
    try:
        path = videos.filmstrip(exp / run, morphs, out / f"film-{task.name}.png", labels=labels)
    except (RenderUnavailable, RunDirError) as exc:
        notes.append(f"No filmstrip of {task.name} ({best.variant}, seed {seed}): {exc}")
        return None
    return f"{task.name}: {best.variant}, seed {seed}, on a training and a test morphology ({'; '.join(labels)})", path
