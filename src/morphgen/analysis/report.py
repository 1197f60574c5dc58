"""``morphgen report EXP``: the experiment's answer in the paper's terms, as one self-contained HTML file.

Reads ``experiment.json``, ``scores.csv`` and the run directories (never the training code), and
writes ``report/``: ``index.html`` (images embedded), ``summary.md``, the tables as CSV and every
figure as PNG and PDF. For the paper's presets it sets the paper's reported medians beside ours.
"""

from __future__ import annotations

import base64
import html
import json
from collections.abc import Iterator
from importlib import resources
from pathlib import Path

import pandas as pd

from morphgen import tasks
from morphgen.analysis import figures
from morphgen.analysis import stats as st
from morphgen.checks import RunDirError
from morphgen.runstore import load_run

SPEC, SCORES = "experiment.json", "scores.csv"


def paper_medians(name: str) -> pd.DataFrame:
    """The medians the paper reports for the study a preset reproduces (empty for other experiments)."""
    table = pd.read_csv(resources.files("morphgen.presets").joinpath("paper-results.csv").open())
    study = name.removeprefix("paper-")
    return table[table["study"] == study].reset_index(drop=True) if name.startswith("paper-") else table.iloc[:0]


def _load(exp: Path) -> tuple[dict, pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """The spec, the scores, every run's generations table and the bandit's arm counts."""
    if not (exp / SPEC).is_file():
        raise RunDirError(f"{exp} is not a morphgen experiment directory (no {SPEC}); run `morphgen experiment run`")
    spec = json.loads((exp / SPEC).read_text())
    if not (exp / SCORES).is_file() or pd.read_csv(exp / SCORES).empty:
        raise RunDirError(
            f"{exp} has no scored runs yet (no {SCORES}); finish some runs, then `morphgen evaluate {exp}`"
        )
    scores = pd.read_csv(exp / SCORES)
    tables, arms = [], []
    for task, variant, seed, path in _run_dirs(exp, spec):
        if not (path / "generations.csv").exists():
            continue
        frame = load_run(path).generations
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
    return spec, scores, generations, arm_counts


def _run_dirs(exp: Path, spec: dict, task: str | None = None) -> Iterator[tuple[str, str, int, Path]]:
    """(task, variant, seed, run directory) of every run the spec names (of ``task`` only, if given)."""
    for name in [task] if task else spec["tasks"]:
        for variant in spec["variants"]:
            for seed in spec["seeds"]:
                yield name, variant, seed, exp / "runs" / name / variant / f"seed-{seed}"


def _first_config(exp: Path, spec: dict, task: str | None = None) -> dict:
    """The config.json of the first run that has one ({} if none has started)."""
    for *_, path in _run_dirs(exp, spec, task):
        if (path / "config.json").exists():
            return json.loads((path / "config.json").read_text())
    return {}


def _task(exp: Path, spec: dict, name: str) -> tasks.Task:
    """The task with the training box its runs used."""
    return tasks.get(name).with_train_box(_first_config(exp, spec, name).get("train_box", {}))


def _answers(summary: pd.DataFrame, pairs: pd.DataFrame) -> list[str]:
    """One sentence per task and set: the best median against the runner-up, with effect size and test."""
    lines = []
    for (task, set_name), cell in summary.groupby(["task", "set"], sort=False, observed=True):
        ranked = cell.sort_values("median")
        best = ranked.iloc[0]
        if len(ranked) == 1:
            lines.append(
                f"{task}, {set_name}: {best.variant} median {best['median']:.2f} ({best.n} runs); "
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
        lines.append(
            f"{task}, {set_name}: {best.variant} median {best['median']:.2f} vs {second.variant} "
            f"{second['median']:.2f}, A12 = {effect:.2f}, Holm p = {pair['p_holm']:.3g} {pair['stars']}".rstrip()
            + f" (runs: {best.n} and {second.n})"
        )
    return lines


def _paper_table(spec: dict, summary: pd.DataFrame, generations: pd.DataFrame) -> pd.DataFrame:
    paper = paper_medians(spec.get("name", ""))
    rows = []
    for row in paper.itertuples(index=False):
        ours = summary[
            (summary["task"] == row.task) & (summary["variant"] == row.schedule) & (summary["set"] == row.set)
        ]
        if ours.empty:
            continue
        o = ours.iloc[0]
        done = generations[(generations["task"] == row.task) & (generations["variant"] == row.schedule)]
        gens = int(done.groupby("seed")["generation"].max().median()) + 1 if not done.empty else 0
        rows.append(
            {
                "task": row.task,
                "schedule": row.schedule,
                "set": row.set,
                "paper_median": row.median_score,
                "median": o["median"],
                "iqm_lo": o["iqm_lo"],
                "iqm_hi": o["iqm_hi"],
                "n": o["n"],
                "generations": gens,
                "paper_inside_ci": bool(o["iqm_lo"] <= row.median_score <= o["iqm_hi"]),
            }
        )
    return pd.DataFrame(rows)


def build(exp: str | Path, out: str | Path | None = None, seed: int = 0) -> Path:
    """Write the report of experiment ``exp`` to ``out`` (default ``EXP/report``); returns index.html's path."""
    exp = Path(exp)
    spec, scores, generations, arm_counts = _load(exp)
    out = Path(out) if out is not None else exp / "report"
    out.mkdir(parents=True, exist_ok=True)
    runs = st.per_run(scores)
    summary = st.summary(runs, seed)
    pairs = st.pairwise(runs)
    paper = _paper_table(spec, summary, generations)
    tables = {"per-run": runs, "summary": summary, "pairwise": pairs}
    if not paper.empty:
        tables["paper-vs-this"] = paper
    for name, frame in tables.items():
        frame.to_csv(out / f"{name}.csv", index=False)

    paper_by_cell = paper_medians(spec.get("name", ""))
    images: list[tuple[str, Path]] = []
    for task_name in dict.fromkeys(scores["task"]):
        task = _task(exp, spec, task_name)
        for set_name in st.SETS:
            marks = paper_by_cell[(paper_by_cell["task"] == task_name) & (paper_by_cell["set"] == set_name)]
            images.append(
                (
                    f"{task_name}, {set_name}: scores per run",
                    figures.boxplot(
                        runs,
                        pairs,
                        task_name,
                        set_name,
                        out,
                        dict(zip(marks["schedule"], marks["median_score"], strict=True)),
                    ),
                )
            )
        images.append(
            (f"{task_name}: mean score per morphology (training box in red)", figures.heatmaps(scores, task, out))
        )
        arms = figures.bandit_arms(arm_counts, task, out)
        if arms is not None:
            images.append((f"{task_name}: how often the bandit chose each morphology", arms))
        film = _filmstrip(exp, summary, scores, task, out)
        if film is not None:
            images.append(film)
        if not generations.empty:
            images.append((f"{task_name}: morphologies sampled in training", figures.sampled(generations, task, out)))
            images.append((f"{task_name}: validation f over generations", figures.curves(generations, task_name, out)))

    expected = len(spec["tasks"]) * len(spec["variants"]) * len(spec["seeds"])
    scored = scores.groupby(["task", "variant", "seed"]).ngroups
    versions = _first_config(exp, spec).get("versions", {})
    answers = _answers(summary, pairs)
    status = f"{scored} of {expected} runs scored" + ("" if scored == expected else " (the experiment is not finished)")
    sections = [("Summary per task, variant and set", summary), ("Pairwise tests (within a task and set)", pairs)]
    if not paper.empty:
        sections.append(("The paper vs this experiment", paper))
    _write_markdown(out, spec, answers, status, sections, images, versions)
    _write_html(out, spec, answers, status, sections, images, versions)
    return out / "index.html"


def _filmstrip(exp: Path, summary: pd.DataFrame, scores: pd.DataFrame, task: tasks.Task, out: Path):
    """The best variant's generalist (its run closest to the variant's median) on one training and one
    test morphology; None where this machine cannot render."""
    from morphgen import render

    cell = summary[(summary["task"] == task.name) & (summary["set"] == "all")]
    best = cell.sort_values("median").iloc[0]
    per_seed = scores[(scores["task"] == task.name) & (scores["variant"] == best.variant)].groupby("seed")["score"]
    seed = (per_seed.mean() - best["median"]).abs().idxmin()
    train, test = task.train_grid(), task.test_set()
    morphs = [train[len(train) // 2], test[0]]
    try:
        path = render.filmstrip(
            exp / "runs" / task.name / best.variant / f"seed-{seed}", morphs, out / f"film-{task.name}.png"
        )
    except render.RenderUnavailable:
        return None
    label = ", ".join(f"({', '.join(f'{v:g}' for v in m)})" for m in morphs)
    return f"{task.name}: {best.variant}, seed {seed}, on a training and a test morphology {label}", path


def _write_markdown(out, spec, answers, status, sections, images, versions) -> None:
    lines = [f"# {spec.get('name', 'experiment')}: report", "", status, ""]
    lines += [f"- {a}" for a in answers] + [""]
    for title, frame in sections:
        lines += [f"## {title}", "", st.markdown(frame), ""]
    lines += ["## Figures", ""] + [f"![{title}]({path.name})" for title, path in images] + [""]
    lines += [
        "## Settings",
        "",
        "```json",
        json.dumps(spec, indent=2),
        "```",
        "",
        "Package versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
        "",
    ]
    (out / "summary.md").write_text("\n".join(lines))


def _write_html(out, spec, answers, status, sections, images, versions) -> None:
    esc = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        f"<title>{esc(spec.get('name', 'experiment'))}: morphgen report</title>",
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em}"
        "table{border-collapse:collapse;font-size:12px;margin-bottom:1.5em}td,th{border:1px solid #ccc;"
        "padding:2px 6px;text-align:right}th{background:#eee}img{max-width:100%;margin:0.5em 0}</style>",
        "</head><body>",
        f"<h1>{esc(spec.get('name', 'experiment'))}</h1>",
        f"<p>{esc(status)}. Scores are minus episode returns: lower is better.</p>",
        "<ul>" + "".join(f"<li>{esc(a)}</li>" for a in answers) + "</ul>",
    ]
    for title, frame in sections:
        parts.append(f"<h2>{esc(title)}</h2>")
        parts.append(frame.to_html(index=False, float_format=lambda x: f"{x:.4g}", na_rep="", border=0))
    parts.append("<h2>Figures</h2>")
    for title, path in images:
        data = base64.b64encode(path.read_bytes()).decode()
        parts.append(
            f"<figure><img alt='{esc(title)}' src='data:image/png;base64,{data}'>"
            f"<figcaption>{esc(title)}</figcaption></figure>"
        )
    parts.append("<h2>Settings</h2><pre>" + esc(json.dumps(spec, indent=2)) + "</pre>")
    parts.append("<p>Package versions: " + esc(", ".join(f"{k} {v}" for k, v in versions.items())) + "</p>")
    parts.append("</body></html>")
    (out / "index.html").write_text("\n".join(parts))
