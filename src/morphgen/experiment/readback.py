"""An experiment read back: its runs' states, scores, status with an ETA, and what a spec will cost."""

from __future__ import annotations

import dataclasses
import functools
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from morphgen import tasks
from morphgen.core import kernels
from morphgen.errors import RunDirError
from morphgen.experiment.runs import lengths_of, run_state
from morphgen.experiment.spec import Spec, stored_spec
from morphgen.rollout import backends
from morphgen.store import (
    DESIGNS,
    SCORE_COLUMNS,
    SCORE_KEYS,
    SCORES,
    SETS,
    load_run,
    progress_of,
    read_config,
    read_scores,
    run_path,
)


@dataclasses.dataclass
class Experiment:
    """An experiment read back from its directory."""

    path: Path
    spec: Spec
    runs: pd.DataFrame
    scores: pd.DataFrame

    def run(self, task: str, variant: str, seed: int):
        """The run directory of (task, variant, seed), as ``load_run`` reads it."""
        return load_run(self.path / run_path(task, variant, seed))


def load_experiment(path: str | Path) -> Experiment:
    """Read an experiment directory: ``.spec``, ``.runs`` (one row per run with its state; a run whose
    ``sets.csv`` is not what its config draws is damaged), ``.scores``."""
    path = Path(path)
    spec = stored_spec(path)
    lengths = lengths_of(spec)
    drawn: dict[tuple[str, str], bytes] = {}  # the sets the runs of a task and variant draw
    rows = []
    for r in spec.runs():
        generations = lengths[r.rel]
        state, done = run_state(path / r.rel, generations)
        kept = path / r.rel / SETS
        if state != "pending" and kept.exists():
            key = (r.task, r.variant)
            if key not in drawn:
                drawn[key] = r.plan.spaced.sets_csv()
            if kept.read_bytes() != drawn[key]:
                state = "damaged"  # resuming it says which line differs and what to do
        rows.append(
            {
                "task": r.task,
                "variant": r.variant,
                "seed": r.seed,
                "path": r.rel,
                "state": state,
                "generations_done": done,
                "generations": generations,
            }
        )
    scores = read_scores(path / SCORES)
    if scores.empty:
        scores = pd.DataFrame(columns=list(dict.fromkeys([*SCORE_KEYS, *SCORE_COLUMNS])))
    return Experiment(path, spec, pd.DataFrame(rows), scores)


def status(path: str | Path) -> pd.DataFrame:
    """Per task x variant: runs done / started / pending / damaged, generations done, median best f so
    far, ETA (from the runs' recent generations), runs whose numbers mix math kernels. A run whose
    config or table end cannot be read counts as damaged (resuming it says why). Each table's end is
    read, never the whole table."""
    exp = load_experiment(path)
    rows = []
    for (task, variant), group in exp.runs.groupby(["task", "variant"], sort=False):
        best, walls, mixed = [], [], 0
        group = group.copy()
        for index, rel in group["path"].items():
            progress = progress_of(exp.path / rel)
            if progress is None or not progress.recent:
                continue
            try:
                mixed += kernels.mixes_kernels(read_config(exp.path / rel))
                best.append(float(progress.recent[-1]["best_f"]))
                walls.append(statistics.median(float(row["wall_s"]) for row in progress.recent))
            except (RunDirError, KeyError, ValueError):
                group.at[index, "state"] = "damaged"
        left = int((group["generations"] - group["generations_done"]).clip(lower=0).sum())
        eta = left * statistics.median(walls) / backends.default_workers() if walls else float("nan")
        rows.append(
            {
                "task": task,
                "variant": variant,
                "done": int((group["state"] == "done").sum()),
                "started": int((group["state"] == "started").sum()),
                "pending": int((group["state"] == "pending").sum()),
                "damaged": int((group["state"] == "damaged").sum()),
                "generations": f"{int(group['generations_done'].sum())}/{int(group['generations'].sum())}",
                "median_best_f": statistics.median(best) if best else float("nan"),
                "eta_h": eta / 3600,
                "mixed_kernels": mixed,
            }
        )
    return pd.DataFrame(rows)


def describe(spec: Spec) -> list[str]:
    """One line per (task, variant): the network, population, length and schedule its runs resolve to;
    per task, the space its runs vary and how each of its sets is made (a design's validation points listed)."""
    lines = []
    for task in spec.tasks:
        sets: dict[bytes, list[str]] = {}
        for label in spec.variants:
            sets.setdefault(spec.variant_config(task, label).spaced.sets_csv(), []).append(label)
        for labels in sets.values():
            shown = describe_space(spec.variant_config(task, labels[0]).spaced)
            if len(sets) > 1:
                shown = [line.replace(f"{task}:", f"{task} ({', '.join(labels)}):", 1) for line in shown]
            lines.extend(shown)
        for label in spec.variants:
            cfg = spec.variant_config(task, label)
            net = cfg.network
            settings = ", ".join(f"{k} = {v!r}" for k, v in cfg.schedule.settings.items())
            lines.append(
                f"{task}/{label}: network {net.obs_dim}-{net.hidden}-{net.act_dim} ({net.n_weights} weights, "
                f"hidden {net.hidden_activation}), population {cfg.optimizer.popsize}, {cfg.generations} "
                f"generations, episodes of at most {cfg.rollout.max_steps} steps, profile {cfg.profile}, "
                f"schedule {cfg.schedule.name}" + (f" ({settings})" if settings else "")
            )
    return lines


def describe_space(task: tasks.Task) -> list[str]:
    """The space ``task`` varies (each parameter's training and outer range) and its sets: full grids,
    or designs, whose validation points are listed (every run of the experiment uses them)."""
    ranges = "; ".join(f"{p.name} {list(p.train)} of {list(p.outer)} {p.unit}" for p in task.varied)
    kinds = []
    rows = task.set_quality()
    for row in rows:
        kind = "grid" if row["made_by"] == "grid" else f"{row['made_by']} design (seed {task.design_seed})"
        kinds.append(f"{row['set']} {row['points']} ({kind}, centred discrepancy {row['discrepancy']:.4f})")
    on_designs = any(row["made_by"] != "grid" for row in rows)
    kept = f"{SETS}, their discrepancies in {DESIGNS}" if on_designs else SETS
    lines = [f"{task.name}: varies {ranges}", f"{task.name}: sets {', '.join(kinds)}; each run keeps them in {kept}"]
    if not task.is_full_grid("validation"):
        lines.append(f"{task.name}: validation design ({', '.join(task.param_names)}):")
        lines.extend("  " + ", ".join(f"{v:.4g}" for v in row) for row in task.validation_set())
    return lines


def measure_cost(spec: Spec, seconds: float = 2.0) -> tuple[float, dict[str, float]]:
    """Core-hours the grid takes at most (every episode to its step cap), from a short calibration
    of each task's steps per second on this machine; also returns the calibrated rates. A task on the
    warp engine counts its device-hours (``costs`` tells them apart)."""
    costs = measure_costs(spec, seconds)
    return sum(c.hours for c in costs.values()), {task: c.rate for task, c in costs.items()}


@dataclasses.dataclass(frozen=True)
class Cost:
    """What one task's runs of a grid take at most on this machine: ``hours`` on ``engine`` (core-hours
    on ``mujoco``; device-hours on ``warp``'s ``device``, in lock-step, ``optimiser_hours`` of them the
    runs' optimiser updates, on the CPU cores beside the device) at ``rate`` env-steps/s."""

    engine: str
    device: str | None
    hours: float
    rate: float
    optimiser_hours: float = 0.0


def measure_costs(spec: Spec, seconds: float = 2.0) -> dict[str, Cost]:
    """Each task's ``Cost``, calibrated here: on ``mujoco``, one core's env-steps/s on batches of 8; on
    ``warp``, the device's at the two batches a lock-step generation hands it (every run's
    population, then every run's validation), and one optimiser update timed on the CPU, the runs'
    updates spread over the cores."""
    from morphgen.rollout import EnvPool

    out: dict[str, Cost] = {}
    for name in spec.tasks:
        rollout = spec.variant_config(name, next(iter(spec.variants))).rollout
        budget = seconds / len(spec.tasks)
        pool = EnvPool()
        calibrate = functools.partial(_rate, spec.space_of(name), name, rollout, pool)
        try:
            if rollout.engine == "mujoco":
                rate = calibrate(8, budget)
            else:
                population, validation = _worlds_at_once(spec, name)
                calibrate(min(population, 8), 0.0)  # compiles or loads the kernels
                pop_rate, val_rate = calibrate(population, budget / 2), calibrate(validation, budget / 2)
                rate = (population + validation) / (population / pop_rate + validation / val_rate)
        finally:
            pool.close()
        seconds_at_most, optimiser = 0.0, 0.0
        for label in spec.variants:
            cfg = spec.variant_config(name, label)
            task = cfg.spaced
            per_generation = (cfg.optimizer.popsize + len(task.validation_set())) * cfg.rollout.max_steps
            scoring = (len(task.train_set()) + len(task.test_set())) * spec.scoring["episodes"]
            seconds_at_most += (
                len(spec.seeds) * (cfg.generations * per_generation + scoring * cfg.rollout.max_steps) / rate
            )
            if rollout.engine == "warp":
                runs = len(spec.seeds)
                optimiser += cfg.generations * _update_seconds(cfg) * runs / min(runs, backends.default_workers())
        hours = (seconds_at_most + optimiser) / 3600
        out[name] = Cost(rollout.engine, rollout.device, hours, rate, optimiser / 3600)
    return out


def _update_seconds(cfg: Any, repeats: int = 3) -> float:
    """Seconds one optimiser update of ``cfg``'s takes here (the scores it is told are made up)."""
    from morphgen.evolution.searcher import Searcher

    opt = cfg.optimizer
    searcher = Searcher(
        opt.name,
        cfg.network.n_weights,
        popsize=opt.popsize,
        stdev_init=opt.stdev_init,
        center_init=opt.center_init,
        seed=0,
        options=opt.options,
    )
    scores = np.random.default_rng(0)
    searcher.step(lambda w: scores.normal(size=len(w)))
    start = time.perf_counter()
    for _ in range(repeats):
        searcher.step(lambda w: scores.normal(size=len(w)))
    return (time.perf_counter() - start) / repeats


def _rate(task: Any, name: str, rollout: Any, pool: Any, k: int, budget: float) -> float:
    """Env-steps/s of batches of ``k`` episodes of ``task``'s default body on ``rollout``'s engine, for ``budget`` s."""
    from morphgen.controller import Controller
    from morphgen.rollout import EpisodeBatch, run_batch

    controller, rng = Controller(task.obs_dim, task.act_dim), np.random.default_rng(0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < budget or not steps:
        w = rng.normal(0, 0.1, size=(k, controller.n_weights))
        bodies = np.tile(task.defaults, (k, 1))
        batch = EpisodeBatch(
            name, controller, bodies, w, np.arange(k), 100, engine=rollout.engine, device=rollout.device
        )
        steps += int(run_batch(batch, pool).lengths.sum())
    return steps / (time.perf_counter() - start)


WARP_CALIBRATION_WORLDS = {"cuda": 16384, "cpu": 64}
"""The most worlds a warp calibration batch holds on each device (the CPU device is for testing)."""


def _worlds_at_once(spec: Spec, task: str) -> tuple[int, int]:
    """The worlds of the two batches a lock-step of ``spec``'s runs of ``task`` hands the engine each
    generation: every run's population, every run's validation (each at most the device's calibration size)."""
    cfgs = [spec.variant_config(task, label) for label in spec.variants]
    cap = WARP_CALIBRATION_WORLDS[cfgs[0].rollout.device or "cpu"]
    population = sum(cfg.optimizer.popsize for cfg in cfgs) * len(spec.seeds)
    validation = sum(len(cfg.spaced.validation_set()) for cfg in cfgs) * len(spec.seeds)
    return min(population, cap), min(validation, cap)
