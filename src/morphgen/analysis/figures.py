"""The paper's figures from an experiment, as PNG and PDF sized for one column of a paper.

Each function takes tidy frames (per-run values and scores, as ``analysis.stats`` and ``report`` make
them) and writes ``<out>/<name>.png`` and ``.pdf``, returning the PNG's path.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.patches import Rectangle

from morphgen.core.numbers import judged
from morphgen.errors import ConfigError
from morphgen.space.decomposition import RELIABLE_Q2, Chaos
from morphgen.tasks import Task

COLUMN = 3.4  # inches: one column of a two-column paper
FEW_RUNS = 10
"""Below this many runs a side a box plot's points lead and its box is faint: quartiles and whiskers
of a handful of numbers are not the data (rliable; Weissgerber et al. 2015, "Beyond bar and line graphs")."""
plt.rcParams.update({"font.size": 7, "axes.titlesize": 7, "axes.labelsize": 7, "legend.fontsize": 6})


def _save(fig: plt.Figure, out: Path, name: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / f"{name}.png", dpi=200, bbox_inches="tight")
    fig.savefig(out / f"{name}.pdf", bbox_inches="tight", metadata={"CreationDate": None})  # the same bytes each time
    plt.close(fig)
    return out / f"{name}.png"


def _label(task: Task, k: int) -> str:
    p = task.varied[k]
    return f"{p.name} ({p.unit})"


def boxplot(
    runs: pd.DataFrame,
    pairs: pd.DataFrame,
    task: str,
    set_name: str,
    out: Path,
    paper: dict[str, float] | None = None,
    stars: str = "stars",
    aggregate: str = "mean",
) -> Path:
    """One box per variant of one task and set, of each run's ``aggregate`` score over the set's
    morphologies, with every run's score a point over it; below ``FEW_RUNS`` runs a side the points
    lead and the box is drawn faint (a box of three numbers says little more than they do); bars
    with stars join significantly different pairs (``stars``: the column of ``pairs`` to mark,
    Holm's or the paper's); a red diamond marks the paper's reported median where there is one,
    labelled with the statistic it is (by the paper's text, a median of per-run means)."""
    cell = runs[(runs["task"] == task) & (runs["set"] == set_name)]
    variants = list(dict.fromkeys(cell["variant"]))
    data = [cell.loc[cell["variant"] == v, "score"].to_numpy() for v in variants]
    fig, ax = plt.subplots(figsize=(COLUMN, 2.4))
    few = min((len(d) for d in data), default=0) < FEW_RUNS
    faint = {"color": "0.75"} if few else {}
    ax.boxplot(
        data,
        tick_labels=variants,
        showmeans=not few,
        meanprops={"marker": "^", "markersize": 3},
        boxprops=faint,
        whiskerprops=faint,
        capprops=faint,
        medianprops={"color": "0.55"} if few else {},
        flierprops={"markersize": 0} if few else {},
    )
    for i, d in enumerate(data, start=1):
        spread = np.linspace(-0.12, 0.12, len(d)) if len(d) > 1 else np.zeros(len(d))
        order = np.argsort(np.argsort(d, kind="stable"), kind="stable")  # by rank: the same offsets each time
        ax.scatter(i + spread[order], d, s=16 if few else 5, color="tab:blue", alpha=0.9 if few else 0.5, zorder=3,
                   linewidths=0, label="a run" if i == 1 else None)  # fmt: skip
    marked = [(i, v) for i, v in enumerate(variants, start=1) if v in (paper or {})]
    for k, (i, v) in enumerate(marked):
        label = "paper's median of per-run means" if k == 0 else None
        ax.plot(i, paper[v], "D", color="red", markersize=4, label=label)
    ax.legend(loc="best", frameon=False)
    sig = pairs[(pairs["task"] == task) & (pairs["set"] == set_name) & (pairs[stars] != "")]
    top = max((float(np.max(d)) for d in data if len(d)), default=0.0)
    span = (top - min((float(np.min(d)) for d in data if len(d)), default=0.0)) or 1.0
    for level, row in enumerate(sig.itertuples(index=False), start=1):
        i, j = variants.index(row.a) + 1, variants.index(row.b) + 1
        y = top + 0.08 * span * level
        ax.plot([i, i, j, j], [y - 0.02 * span, y, y, y - 0.02 * span], color="red", linewidth=0.8)
        ax.text((i + j) / 2, y, getattr(row, stars), ha="center", va="bottom", color="red")
    ax.set_ylabel(f"run's {aggregate} score on {set_name}\n(lower is better)")
    counts = sorted({len(d) for d in data})
    runs_per = "-".join(map(str, counts[:: max(1, len(counts) - 1)]))
    shown = f"each run a point; box faint below {FEW_RUNS} runs" if few else "each run a point"
    ax.set_title(f"{task}, {set_name}: {runs_per} runs per variant ({shown})")
    ax.tick_params(axis="x", labelrotation=20)
    return _save(fig, out, f"box-{task}-{set_name}")


def heatmaps(scores: pd.DataFrame, task: Task, out: Path) -> Path:
    """Mean score per morphology over runs on the whole outer grid, one panel per variant, one colour
    scale; the training box outlined in red."""
    cell = scores[scores["task"] == task.name]
    variants = list(dict.fromkeys(cell["variant"]))
    if len(task.param_names) != 2:
        raise ConfigError(f"heat maps show two parameters; task {task.name!r} has {len(task.param_names)}")
    p1, p2 = task.param_names
    means = {v: cell[cell["variant"] == v].groupby([p1, p2])["score"].mean() for v in variants}
    lo = min(float(m.min()) for m in means.values())
    hi = max(float(m.max()) for m in means.values())
    fig, axes = plt.subplots(1, len(variants), figsize=(COLUMN * min(len(variants), 3) / 1.5, 2.2), squeeze=False)
    step1, step2 = (p.step for p in task.varied)
    image = None
    for ax, v in zip(axes[0], variants, strict=True):
        grid = means[v].unstack(p1)
        image = ax.pcolormesh(
            _edges(grid.columns.to_numpy(), step1),
            _edges(grid.index.to_numpy(), step2),
            grid.to_numpy(),
            vmin=lo,
            vmax=hi,
            cmap="viridis_r",
        )
        (x0, x1), (y0, y1) = (p.train for p in task.varied)
        ax.add_patch(
            Rectangle((x0 - step1 / 2, y0 - step2 / 2), x1 - x0 + step1, y1 - y0 + step2, fill=False, color="red", lw=1)
        )
        ax.set_title(v)
        ax.set_xlabel(_label(task, 0))
    axes[0][0].set_ylabel(_label(task, 1))
    fig.colorbar(image, ax=axes[0].tolist(), label="mean score (lower is better)")
    return _save(fig, out, f"heat-{task.name}")


def variance_shares(variance: pd.DataFrame, task: Task, out: Path) -> Path:
    """Per variant, stacked: the shares of the heat map's variance that each parameter's main effect
    and their interaction explain."""
    cell = variance[variance["task"] == task.name]
    table = cell.pivot(index="variant", columns="part", values="share")
    table = table.reindex(index=list(dict.fromkeys(cell["variant"])), columns=[*task.param_names, "interaction"])
    fig, ax = plt.subplots(figsize=(COLUMN, 0.5 + 0.28 * len(table)))
    left = np.zeros(len(table))
    for part, colour in zip(table.columns, ("tab:blue", "tab:orange", "tab:grey"), strict=True):
        ax.barh(table.index, table[part], left=left, color=colour, label=part)
        left += table[part].to_numpy()
    ax.set_xlim(0, 1)
    ax.set_xlabel("share of the variance of the mean score per morphology")
    ax.invert_yaxis()
    ax.legend(frameon=False, ncol=3, loc="lower center", bbox_to_anchor=(0.5, 1.0))
    return _save(fig, out, f"variance-{task.name}")


def _edges(centres: np.ndarray, step: float) -> np.ndarray:
    return np.append(centres - step / 2, centres[-1] + step / 2)


def bandit_arms(frequencies: pd.DataFrame, task: Task, out: Path) -> Path | None:
    """How often the bandit chose each of its 36 arms (``stats.arm_frequencies``: the mean count over
    runs, zeros counted), per bandit variant."""
    cell = frequencies[frequencies["task"] == task.name]
    if cell.empty:
        return None
    variants = list(dict.fromkeys(cell["variant"]))
    grid = task.validation_set()
    if not (grid.shape[1] == 2 and task.is_full_grid("validation")):
        return _arm_bars(cell, variants, len(grid), task, out)
    n1 = len(np.unique(grid[:, 0]))
    fig, axes = plt.subplots(1, len(variants), figsize=(COLUMN * min(len(variants), 2) / 1.3, 2.2), squeeze=False)
    for ax, v in zip(axes[0], variants, strict=True):
        counts = cell[cell["variant"] == v].set_index("arm")["mean"].reindex(range(len(grid)), fill_value=0)
        image = ax.imshow(counts.to_numpy().reshape(-1, n1), origin="lower", cmap="magma")
        ax.set_xticks(range(n1), [f"{x:g}" for x in np.unique(grid[:, 0])], rotation=45)
        ys = np.unique(grid[:, 1])
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys])
        ax.set_xlabel(_label(task, 0))
        ax.set_title(f"{v}: mean choices per arm")
        fig.colorbar(image, ax=ax)
    axes[0][0].set_ylabel(_label(task, 1))
    return _save(fig, out, f"arms-{task.name}")


def _arm_bars(cell: pd.DataFrame, variants: list[str], n: int, task: Task, out: Path) -> Path:
    """The bandit's choices per arm as bars: its arms are the points of a design, not a grid."""
    fig, axes = plt.subplots(len(variants), 1, figsize=(COLUMN, 1.2 * len(variants) + 0.4), squeeze=False)
    for ax, v in zip(axes[:, 0], variants, strict=True):
        counts = cell[cell["variant"] == v].set_index("arm")["mean"].reindex(range(n), fill_value=0)
        ax.bar(range(n), counts.to_numpy(), color="tab:purple")
        ax.set_title(f"{v}: mean choices per arm (validation morphology; sets.csv lists them)")
    axes[-1][0].set_xlabel("arm")
    return _save(fig, out, f"arms-{task.name}")


def sampled(generations: pd.DataFrame, task: Task, out: Path, pair: tuple[int, int] = (0, 1)) -> Path:
    """The morphologies each variant trained on, over all its runs' generations: a 2-D histogram of
    the pair of parameters ``pair`` (a 1-D one in a one-parameter space)."""
    cell = generations[generations["task"] == task.name]
    variants = list(dict.fromkeys(cell["variant"]))
    fig, axes = plt.subplots(1, len(variants), figsize=(COLUMN * min(len(variants), 3) / 1.5, 2.0), squeeze=False)
    one = len(task.varied) == 1
    i, j = (0, 0) if one else pair
    c1, c2 = f"m_{task.param_names[i]}", f"m_{task.param_names[j]}"
    (x0, x1), (y0, y1) = task.varied[i].train, task.varied[j].train
    for ax, v in zip(axes[0], variants, strict=True):
        rows = cell[cell["variant"] == v]
        if one:
            ax.hist(rows[c1], bins=12, range=(x0, x1), color="tab:blue")
        else:
            ax.hist2d(rows[c1], rows[c2], bins=12, range=[[x0, x1], [y0, y1]], cmap="Blues")
        ax.set_title(v)
        ax.set_xlabel(_label(task, i))
    axes[0][0].set_ylabel("generations" if one else _label(task, j))
    return _save(fig, out, f"sampled-{task.name}")


def curves(generations: pd.DataFrame, task: str, out: Path) -> Path:
    """Validation f over generations: median over runs and the inter-quartile band, per variant."""
    cell = generations[generations["task"] == task]
    fig, ax = plt.subplots(figsize=(COLUMN, 2.2))
    for v, rows in cell.groupby("variant", sort=False):
        q = rows.groupby("generation")["f"].quantile([0.25, 0.5, 0.75]).unstack()
        ax.plot(q.index, q[0.5], label=v, linewidth=1)
        ax.fill_between(q.index, q[0.25], q[0.75], alpha=0.25)
    ax.set_xlabel("generation")
    ax.set_ylabel("validation f (lower is better)")
    ax.set_title(task)
    ax.legend(frameon=False)
    return _save(fig, out, f"curves-{task}")


MAX_LEVELS = 12
"""A parameter taking at most this many values (a grid axis) is shown per value; beyond, in bins."""
BINS = 6


def _levels(values: np.ndarray, bounds: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Each value's level and the levels' centres: the values themselves on a grid axis, else
    ``BINS`` equal bins over ``bounds``."""
    unique = np.unique(values)
    if len(unique) <= MAX_LEVELS:
        return np.searchsorted(unique, values), unique
    edges = np.linspace(bounds[0], bounds[1], BINS + 1)
    return np.clip(np.searchsorted(edges, values, side="right") - 1, 0, BINS - 1), (edges[:-1] + edges[1:]) / 2


def _morphology_means(scores: pd.DataFrame, task: Task) -> dict[str, pd.DataFrame]:
    """Per variant: the mean score per scored morphology (rows: the space's parameters and ``score``)."""
    cell = scores[scores["task"] == task.name]
    names = list(task.param_names)
    return {v: rows.groupby(names)["score"].mean().reset_index() for v, rows in cell.groupby("variant", sort=False)}


CURVE_POINTS = 41
"""Points along a parameter's outer range at which a surrogate's main effect is drawn."""


def _surrogate_of(surrogates: Mapping[tuple[str, str], Chaos | None] | None, task: Task, variant: str) -> Chaos | None:
    return None if surrogates is None else surrogates.get((task.name, variant))


def _withheld(chaos: Chaos) -> str:
    return f"withheld (Q2 {judged(chaos.q2, [RELIABLE_Q2])} < {RELIABLE_Q2})"


def _fit_of(chaos: Chaos | None) -> str:
    """How a variant's curves and maps are drawn, in words for a title."""
    if chaos is None:
        return "exact (full grid)"
    if chaos.q2 < RELIABLE_Q2:
        return _withheld(chaos)
    return f"Q2 {judged(chaos.q2, [RELIABLE_Q2])}"


def _what(surrogates: Mapping[tuple[str, str], Chaos | None] | None, task: Task) -> str:
    """What the curves of ``task`` are, for the figure's title."""
    fits = {v: c for (name, v), c in (surrogates or {}).items() if name == task.name and c is not None}
    if not fits:
        return "mean over the other parameters (a full grid, every cell once)"
    fitted = [f"{v} {_fit_of(c)}" for v, c in fits.items() if c.q2 >= RELIABLE_Q2]
    withheld = [f"{v} {_fit_of(c)}" for v, c in fits.items() if c.q2 < RELIABLE_Q2]
    parts = [f"chaos fit averaged over the other parameters, 95% band: {', '.join(fitted)}"] if fitted else []
    parts += [f"raw bin means with 95% intervals, dashed: {', '.join(withheld)}"] if withheld else []
    return "; ".join(parts)


def _band(chaos: Chaos, keep: list[int], at: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The surrogate's marginal curve over ``keep`` at ``at`` and its 95% band: the 2.5% and 97.5%
    percentiles of the same residual-bootstrap draws the effects' intervals come from."""
    low, high = np.percentile(chaos.marginal(keep, at, chaos.bootstrap()), [2.5, 97.5], axis=1)
    return chaos.marginal(keep, at), low, high


def _bin_means(values: np.ndarray, scores: np.ndarray, bounds: tuple[float, float]):
    """The scored morphologies' mean score per level of one parameter (``_levels``) and its 95%
    t-interval over the morphologies in the level (none for a level of one): raw data, the other
    parameters neither fixed nor averaged out."""
    from scipy import stats as sps

    level, centres = _levels(values, bounds)
    groups = pd.Series(scores).groupby(level)
    mean, sd, n = groups.mean(), groups.std(ddof=1), groups.count()
    half = sps.t.ppf(0.975, np.maximum(n - 1, 1)) * sd / np.sqrt(n)
    return centres[mean.index], mean.to_numpy(), np.where(n > 1, half, np.nan)


def main_effects(
    scores: pd.DataFrame, task: Task, out: Path, surrogates: Mapping[tuple[str, str], Chaos | None] | None = None
) -> Path:
    """One panel per parameter, one line per variant: how the score moves with the parameter, the
    others averaged out uniformly over the outer box. On a design that is the variant's fitted chaos
    (``decomposition.Chaos.marginal``) with a 95% band from the bootstrap behind the effects' intervals;
    where that fit is withheld, no curve of it, but the raw mean score per bin of the scored
    morphologies with its 95% interval, dashed; on a full grid, the mean over the other parameters
    at each value."""
    means = _morphology_means(scores, task)
    d = len(task.varied)
    cols = min(d, 4)
    rows = -(-d // cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(COLUMN * cols / 2, 1.7 * rows + 0.6), squeeze=False, sharey=True, layout="constrained"
    )
    colours = dict(zip(means, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 4, strict=False))
    for k, p in enumerate(task.varied):
        ax = axes[k // cols][k % cols]
        for v, frame in means.items():
            chaos, colour = _surrogate_of(surrogates, task, v), colours[v]
            if chaos is not None and chaos.q2 >= RELIABLE_Q2:
                xs = np.linspace(*p.outer, CURVE_POINTS)
                at = np.tile((chaos.low + chaos.high) / 2, (len(xs), 1))
                at[:, k] = xs
                curve, low, high = _band(chaos, [k], at)
                ax.plot(xs, curve, linewidth=1, label=v, color=colour)
                ax.fill_between(xs, low, high, color=colour, alpha=0.2, linewidth=0)
            elif chaos is not None:
                x, mean, half = _bin_means(frame[p.name].to_numpy(), frame["score"].to_numpy(), p.outer)
                ax.errorbar(x, mean, yerr=half, fmt=".--", linewidth=0.8, capsize=1.5, color=colour,
                            label=f"{v} (raw bin means)")  # fmt: skip
            else:
                level, centres = _levels(frame[p.name].to_numpy(), p.outer)
                mean = pd.Series(frame["score"].to_numpy()).groupby(level).mean()
                ax.plot(centres[mean.index], mean.to_numpy(), marker=".", linewidth=1, label=v, color=colour)
        ax.axvspan(*p.train, color="red", alpha=0.08)
        ax.set_xlabel(_label(task, k))
    for k in range(d, rows * cols):
        axes[k // cols][k % cols].axis("off")
    for r in range(rows):
        axes[r][0].set_ylabel("score")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 5), frameon=False, fontsize=6)
    fig.suptitle(
        f"{task.name}: main effect of each parameter (training range shaded)\n{_what(surrogates, task)}", fontsize=7
    )
    return _save(fig, out, f"main-effects-{task.name}")


def partial_dependence(
    scores: pd.DataFrame,
    task: Task,
    pair: tuple[int, int],
    out: Path,
    surrogates: Mapping[tuple[str, str], Chaos | None] | None = None,
) -> Path:
    """Heat maps of one pair of parameters, one panel per variant, one colour scale: the score with
    the other parameters averaged out (a variant's chaos on a design, titled with its Q², the cell
    means on a full grid), training box in red; a variant whose fit is withheld draws no map, only a
    line saying so, as the effects table does."""
    means = _morphology_means(scores, task)
    (i, j), (pi, pj) = pair, (task.varied[pair[0]], task.varied[pair[1]])
    tables: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray] | None] = {}
    for v, frame in means.items():
        chaos = _surrogate_of(surrogates, task, v)
        if chaos is not None and chaos.q2 < RELIABLE_Q2:
            tables[v] = None
        elif chaos is not None:
            ci, cj = np.linspace(*pi.outer, BINS * 2), np.linspace(*pj.outer, BINS * 2)
            at = np.tile((chaos.low + chaos.high) / 2, (len(ci) * len(cj), 1))
            at[:, i], at[:, j] = np.tile(ci, len(cj)), np.repeat(cj, len(ci))
            tables[v] = (chaos.marginal([i, j], at).reshape(len(cj), len(ci)), ci, cj)
        else:
            li, ci = _levels(frame[pi.name].to_numpy(), pi.outer)
            lj, cj = _levels(frame[pj.name].to_numpy(), pj.outer)
            cells = pd.Series(frame["score"].to_numpy()).groupby([lj, li]).mean().unstack()
            tables[v] = (cells.reindex(index=range(len(cj)), columns=range(len(ci))).to_numpy(), ci, cj)
    drawn = [t for t in tables.values() if t is not None]
    lo = min((float(np.nanmin(t[0])) for t in drawn), default=0.0)
    hi = max((float(np.nanmax(t[0])) for t in drawn), default=1.0)
    cols = min(len(tables), 3)
    rows = -(-len(tables) // cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(COLUMN * cols / 1.5, 2.0 * rows + 0.5), squeeze=False, sharey=True, layout="constrained"
    )
    image = None
    for n, (v, table) in enumerate(tables.items()):
        ax = axes[n // cols][n % cols]
        chaos = _surrogate_of(surrogates, task, v)
        ax.set_title(f"{v} ({_fit_of(chaos)})", fontsize=7)
        ax.set_xlabel(_label(task, i))
        ax.set_ylabel(_label(task, j))
        if table is None:
            ax.set_xlim(*pi.outer)
            ax.set_ylim(*pj.outer)
            ax.text(0.5, 0.5, f"{_withheld(chaos)}:\nno map of a fit\nthat predicts so little", transform=ax.transAxes,
                    ha="center", va="center", fontsize=6, color="0.3")  # fmt: skip
            continue
        grid, ci, cj = table
        xe, ye = _centre_edges(ci), _centre_edges(cj)
        image = ax.pcolormesh(xe, ye, grid, vmin=lo, vmax=hi, cmap="viridis_r")
        (x0, x1), (y0, y1) = pi.train, pj.train
        ax.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, color="red", lw=1))
    for n in range(len(tables), rows * cols):
        axes[n // cols][n % cols].axis("off")
    if image is not None:
        fig.colorbar(image, ax=axes.ravel().tolist(), label="score (lower is better)")
    fig.suptitle(f"{task.name}: {pi.name} and {pj.name}, the other parameters averaged out", fontsize=7)
    return _save(fig, out, f"pd-{task.name}-{pi.name}-{pj.name}")


def _centre_edges(centres: np.ndarray) -> np.ndarray:
    if len(centres) == 1:
        return np.array([centres[0] - 0.5, centres[0] + 0.5])
    mids = (centres[:-1] + centres[1:]) / 2
    return np.concatenate([[2 * centres[0] - mids[0]], mids, [2 * centres[-1] - mids[-1]]])


def effects(table: pd.DataFrame, task: Task, out: Path) -> Path:
    """One panel per variant (three across, as many rows as needed): each parameter's total effect
    (light) with its main effect (dark) inside it, 95% intervals as whiskers, and the share no
    parameter explains; a variant whose fit is not reliable draws no bars, only a line saying its
    effects are withheld, as the table withholds them."""
    cell = table[table["task"] == task.name]
    variants = list(dict.fromkeys(cell["variant"]))
    names = [*task.param_names, "unexplained"]
    cols = min(len(variants), 3)
    rows = -(-len(variants) // cols)
    fig, axes = plt.subplots(
        rows,
        cols,
        figsize=(COLUMN * cols / 1.5, (0.7 + 0.2 * len(names)) * rows + 0.4),
        squeeze=False,
        sharey=True,
        layout="constrained",
    )
    for n, v in enumerate(variants):
        ax = axes[n // cols][n % cols]
        rows_v = cell[cell["variant"] == v].set_index("parameter").reindex(list(task.param_names))
        reliable = bool(rows_v["reliable"].iloc[0])
        q2 = rows_v["q2"].iloc[0]
        ax.set_yticks(range(len(names)), names)
        ax.set_ylim(-0.5, len(names) - 0.5)
        ax.set_xlim(0, 1)
        ax.set_xlabel("share of the variance")
        if not reliable:
            withheld = (
                f"withheld (Q2 {judged(q2, [RELIABLE_Q2])} < {RELIABLE_Q2}):\n"
                "the fit predicts too little\nto share the variance out"
            )
            ax.text(0.5, 0.5, withheld, transform=ax.transAxes, ha="center", va="center", fontsize=6, color="0.3")
            ax.set_title(f"{v} (not reliable)", fontsize=7)
            continue
        ax.barh(names[:-1], rows_v["total"], color="tab:blue", alpha=0.35, label="total effect")
        ax.barh(names[:-1], rows_v["main"], color="tab:blue", label="main effect")
        ax.barh(names[-1:], rows_v["unexplained"].iloc[:1], color="white", edgecolor="black", hatch="///", lw=0.5,
                label="explained by no parameter")  # fmt: skip
        for key, y in (("main", -0.12), ("total", 0.12)):
            low, high = rows_v[f"{key}_low"].to_numpy(), rows_v[f"{key}_high"].to_numpy()
            mid = rows_v[key].to_numpy()
            if np.isfinite(low).any():
                ax.errorbar(
                    mid, np.arange(len(mid)) + y, xerr=[mid - low, high - mid], fmt="none", ecolor="black", lw=0.6
                )
        fit = "exact" if rows_v["degree"].iloc[0] == "exact" else f"Q2 {judged(q2, [RELIABLE_Q2])}"
        ax.set_title(f"{v} ({fit})", fontsize=7)
    for n in range(len(variants), rows * cols):
        axes[n // cols][n % cols].axis("off")
    for r in range(rows):
        axes[r][0].set_ylabel("parameter")
    axes[0][0].invert_yaxis()
    drawn = [ax for ax in axes.flat if ax.get_legend_handles_labels()[0]]
    if drawn:
        handles, labels = drawn[0].get_legend_handles_labels()
        fig.legend(handles, labels, loc="outside lower center", ncols=3, frameon=False, fontsize=6)
    return _save(fig, out, f"effects-{task.name}")
