"""Experiments: grids of runs (tasks x variants x seeds), trained on every core or a Ray cluster, then scored.

An experiment directory holds ``experiment.json`` (the resolved spec), ordinary run directories at
``runs/<task>/<variant>/seed-<k>/`` and ``scores.csv`` (one row per scored episode). Paths inside
are relative, so the directory can be copied elsewhere and continued or reported there. Running
the same spec again skips finished runs, resumes the others from their checkpoints and scores only
what is not scored yet; a spec may grow (seeds, variants, tasks) but not change.
"""

from __future__ import annotations

import contextlib
import copy
import ctypes
import dataclasses
import io
import json
import multiprocessing as mp
import signal
import statistics
import sys
import time
import tomllib
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from tqdm import tqdm

from morphgen import config as cfgmod
from morphgen import registry, score_table, tasks
from morphgen.checks import ConfigError, RunDirError, int_at_least, one_of
from morphgen.evaluation import backends
from morphgen.runstore import (
    CONFIG,
    MANIFEST,
    SCORE_COLUMNS,
    SCORE_KEYS,
    SCORES,
    TABLE,
    load_run,
    read_config,
    read_scores,
    scores_lock,
    settings_of,
    write_atomic,
)
from morphgen.scoring import SCORINGS, score_run
from morphgen.tasks.base import SPLITS

SPEC = "experiment.json"
SPEC_KEYS = ("name", "tasks", "seeds", "run", "variants", "evaluation")
EVALUATION_KEYS = ("episodes", "scoring", "split")
_FORMAT = 1


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of the grid: where it lives and the run config that makes it."""

    task: str
    variant: str
    seed: int
    config: dict[str, Any]

    @property
    def rel(self) -> str:
        return f"runs/{self.task}/{self.variant}/seed-{self.seed}"


@dataclasses.dataclass
class Spec:
    """A resolved experiment spec (what ``experiment.json`` stores)."""

    name: str
    tasks: list[str]
    seeds: list[int]
    run: dict[str, Any]
    variants: dict[str, dict[str, Any]]
    evaluation: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        return {"format": _FORMAT, **dataclasses.asdict(self)}

    def runs(self) -> list[RunSpec]:
        """Every run of the grid, task by task, variant by variant, seed by seed."""
        out = []
        for task in self.tasks:
            for label, overrides in self.variants.items():
                for seed in self.seeds:
                    data = _merge(copy.deepcopy(self.run), overrides)
                    data.update(task=task, seed=seed)
                    out.append(RunSpec(task, label, seed, data))
        return out


def presets() -> dict[str, str]:
    """The shipped experiment specs: name -> first line of their description."""
    out = {}
    for item in sorted(resources.files("morphgen.presets").iterdir(), key=lambda p: p.name):
        if item.name.endswith(".toml"):
            first = item.read_text().splitlines()[0].lstrip("# ").strip()
            out[item.name.removesuffix(".toml")] = first
    return out


def load_spec(path: str | Path | None = None, preset: str | None = None) -> Spec:
    """Read and check a spec from a TOML file or a shipped preset; ConfigError naming the key otherwise."""
    if preset is not None:
        if preset not in presets():
            raise ConfigError(f"unknown preset {preset!r}; allowed: {', '.join(presets())}")
        data = tomllib.loads(resources.files("morphgen.presets").joinpath(f"{preset}.toml").read_text())
    else:
        data = cfgmod.load_toml(path)
    return spec_from_dict(data)


def spec_from_dict(data: dict[str, Any]) -> Spec:
    """Check every key of an experiment spec and every run it makes, before any work."""
    data = {k: v for k, v in data.items() if k != "format"}
    for key in data:
        if key not in SPEC_KEYS:
            raise ConfigError(f"unknown key {key!r} in the experiment spec; allowed: {', '.join(SPEC_KEYS)}")
    name = data.get("name", "experiment")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"name must be a non-empty string, got {name!r}")
    task_names = data.get("tasks", ["bipedal"])
    if isinstance(task_names, str):
        task_names = [task_names]
    if not isinstance(task_names, list) or not task_names:
        raise ConfigError(f"tasks must be a non-empty list of {', '.join(tasks.names())}, got {task_names!r}")
    for task in task_names:
        if task not in tasks.names():
            raise ConfigError(f"tasks: unknown task {task!r}; allowed: {', '.join(tasks.names())}")
    if len(set(task_names)) != len(task_names):
        raise ConfigError(f"tasks: each task once, got {task_names!r}")
    seeds = data.get("seeds", 1)
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        seeds = list(range(int_at_least("seeds", seeds, 1)))
    if not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds must be a count >= 1 or a non-empty list of distinct seeds, got {seeds!r}")
    for seed in seeds:
        int_at_least("seeds", seed, 0)
    run = data.get("run", {})
    if not isinstance(run, dict):
        raise ConfigError(f"[run] must be a table of run settings, got {run!r}")
    for key in ("task", "seed"):
        if key in run:
            raise ConfigError(f"run.{key}: set {key}s with the experiment's `{key}s`, not in [run]")
    variants = _variants(data.get("variants"))
    evaluation = data.get("evaluation", {})
    if not isinstance(evaluation, dict):
        raise ConfigError(f"[evaluation] must be a table, got {evaluation!r}")
    for key in evaluation:
        if key not in EVALUATION_KEYS:
            raise ConfigError(f"unknown key {key!r} in [evaluation]; allowed: {', '.join(EVALUATION_KEYS)}")
    scorings = evaluation.get("scoring", ["fresh"])
    scorings = [scorings] if isinstance(scorings, str) else scorings
    if not isinstance(scorings, list) or not scorings or len(set(map(str, scorings))) != len(scorings):
        raise ConfigError(f"evaluation.scoring must be a list of distinct {' and '.join(SCORINGS)}, got {scorings!r}")
    for mode in scorings:
        one_of("evaluation.scoring", mode, SCORINGS)
    evaluation = {
        "episodes": int_at_least("evaluation.episodes", evaluation.get("episodes", 1), 1),
        "scoring": scorings,
        "split": one_of("evaluation.split", evaluation.get("split", "box"), SPLITS),
    }
    spec = Spec(name, list(task_names), [int(s) for s in seeds], run, variants, evaluation)
    for task in spec.tasks:
        for label in spec.variants:
            one = next(r for r in spec.runs() if r.task == task and r.variant == label)
            try:
                cfgmod.from_dict(one.config)
            except ConfigError as exc:
                raise ConfigError(f"variants.{label} on {task}: {exc}") from None
    return spec


def _variants(raw: Any) -> dict[str, dict[str, Any]]:
    """``[variants.<label>]`` tables, or a list of schedule names / tables (label = the schedule's name)."""
    if raw is None:
        raise ConfigError("variants: an experiment needs at least one variant, e.g. [variants.random]")
    if isinstance(raw, list):
        items = {}
        for item in raw:
            if not isinstance(item, str | dict):
                raise ConfigError(f"variants: each item is a schedule name or a table of run settings, got {item!r}")
            table = {"schedule": item} if isinstance(item, str) else dict(item)
            label = table.pop("label", None) or _schedule_name(table)
            if label in items:
                raise ConfigError(f"variants: two variants are labelled {label!r}; give each a `label`")
            items[label] = table
        raw = items
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"variants must be a table of labelled run overrides, got {raw!r}")
    out = {}
    for label, table in raw.items():
        if not isinstance(label, str) or not label or "/" in label or label.startswith("."):
            raise ConfigError(f"variants: {label!r} is not a usable label (a non-empty name without '/')")
        if not isinstance(table, dict):
            raise ConfigError(f"variants.{label} must be a table of run settings, got {table!r}")
        for key in ("task", "seed"):
            if key in table:
                raise ConfigError(
                    f"variants.{label}.{key}: set {key}s with the experiment's `{key}s`, not in a variant"
                )
        table = copy.deepcopy(table)
        if isinstance(table.get("schedule"), str):
            table["schedule"] = {"name": table["schedule"]}
        out[label] = table
    return out


def _schedule_name(table: dict[str, Any]) -> str:
    schedule = table.get("schedule", "random")
    if not isinstance(schedule, str | dict):
        raise ConfigError(f"variants: schedule must be a schedule name or a table, got {schedule!r}")
    return schedule if isinstance(schedule, str) else schedule.get("name", "random")


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    for key, value in over.items():
        if key == "schedule" and isinstance(value, dict) and value.get("name") != base.get("schedule", {}).get("name"):
            base[key] = copy.deepcopy(value)  # another schedule: the base's schedule settings do not apply
        elif isinstance(value, dict) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = copy.deepcopy(value)
    return base


def _open(exp: Path, spec: Spec) -> None:
    """Create ``exp`` or check that ``spec`` only extends the one stored there; store ``spec``."""
    stored_path = exp / SPEC
    if exp.exists() and not exp.is_dir():
        raise RunDirError(f"--out {exp} is a file, not an experiment directory")
    if stored_path.exists():
        old = spec_from_dict(json.loads(stored_path.read_text()))
        if old.name != spec.name:
            raise ConfigError(f"{exp} holds the experiment {old.name!r}, not {spec.name!r}; use another --out")
        if old.run != spec.run or old.evaluation != spec.evaluation:
            raise ConfigError(f"{exp} holds an experiment with other [run] or [evaluation] settings; use another --out")
        for label, table in old.variants.items():
            if spec.variants.get(label, table) != table:
                raise ConfigError(f"{exp}: variant {label!r} has other settings than when the experiment started")
        spec.tasks = [*old.tasks, *[t for t in spec.tasks if t not in old.tasks]]
        spec.seeds = [*old.seeds, *[s for s in spec.seeds if s not in old.seeds]]
        spec.variants = {**old.variants, **{k: v for k, v in spec.variants.items() if k not in old.variants}}
    elif exp.exists() and any(exp.iterdir()):
        raise RunDirError(f"{exp} exists and is not an experiment directory (no {SPEC})")
    exp.mkdir(parents=True, exist_ok=True)
    write_atomic(stored_path, (json.dumps(spec.to_dict(), indent=2, sort_keys=True) + "\n").encode())


# Settings a run of an experiment may hold otherwise than its spec: its length grows with the spec,
# and where episodes run is the launcher's choice.
_RUN_MAY_DIFFER = ("generations", "evaluation.backend", "evaluation.workers", "evaluation.ray_address")


def check_run_matches(path: Path, run: RunSpec) -> None:
    """RunDirError naming the setting if the run directory ``path`` holds another run than ``run``."""
    if not (path / CONFIG).exists():
        return
    try:
        stored = cfgmod.resolve(cfgmod.from_dict(settings_of(read_config(path))))
    except ConfigError as exc:
        raise RunDirError(f"{path / CONFIG} is not a run config this experiment can use ({exc})") from None
    wanted = cfgmod.resolve(cfgmod.from_dict(run.config))
    for key, have, want in cfgmod.differences(stored, wanted, _RUN_MAY_DIFFER)[:1]:
        raise RunDirError(
            f"{path} holds another run than the experiment asks for there ({run.task}, {run.variant}, seed "
            f"{run.seed}): its {key} is {have!r}, the spec's is {want!r}; move it away or use another --out"
        )


def run_state(path: Path, generations: int) -> tuple[str, int]:
    """("done" | "started" | "damaged" | "pending", generations done) of one run directory."""
    if not (path / CONFIG).exists():
        return "pending", 0
    table = path / TABLE
    done = max(0, len(table.read_text().splitlines()) - 1) if table.exists() else 0
    try:
        checkpoint = json.loads((path / MANIFEST).read_text())["generation"]
    except (OSError, ValueError, KeyError):
        checkpoint = 0
    if checkpoint >= generations:  # a finished run whose table lost rows is not done: resuming it says why
        return ("done" if done >= generations else "damaged"), done
    return "started", done


def _generations(run: RunSpec) -> int:
    return cfgmod.resolve(cfgmod.from_dict(run.config)).generations


def _die_with_parent() -> None:
    """In a run process: end when the experiment's process ends, however it ends (Linux)."""
    with contextlib.suppress(OSError):
        ctypes.CDLL("libc.so.6").prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG


def _train_one(exp: str, run: RunSpec, evaluation: dict[str, Any], plugins: dict[str, dict[str, str]]) -> str:
    """Train (or resume) one run of the grid to its full length; returns its relative path.

    ``plugins``: the schedules, tasks and backends the experiment's process registered, by entry point.
    """
    from morphgen.evolution import train

    registry.adopt(plugins)
    path = Path(exp) / run.rel
    if (path / MANIFEST).exists():
        train(resume=path, evaluation=evaluation, progress=False)
    else:
        data = _merge(copy.deepcopy(run.config), {"evaluation": evaluation})
        train(data, out=path, force=(path / CONFIG).exists(), progress=False)
    return run.rel


def run_experiment(
    spec: Spec,
    out: str | Path,
    *,
    jobs: int | None = None,
    backend: str = "processes",
    ray_address: str | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """Train every unfinished run of ``spec`` in ``out``, then score every unscored one; returns the scores."""
    exp = Path(out)
    backends.check(backend, None, ray_address)  # what scoring will need, before the first run
    if backend == "ray" and ray_address not in (None, "auto"):
        from morphgen.evaluation.backends.ray_cluster import check_reachable

        check_reachable(ray_address)
    _open(exp, spec)
    runs = spec.runs()
    for r in runs:
        check_run_matches(exp / r.rel, r)
    lengths = {r.rel: _generations(r) for r in runs}
    todo = [r for r in runs if run_state(exp / r.rel, lengths[r.rel])[0] != "done"]
    terminal = progress and sys.stderr.isatty()
    bar = tqdm(
        total=sum(lengths.values()), disable=not terminal, unit="gen", dynamic_ncols=True, desc=f"{spec.name}: runs"
    )
    seen = {r.rel for r in runs if r not in todo}
    tick = lambda: _refresh(bar, exp, lengths, seen if progress and not terminal else None)  # noqa: E731
    with bar:
        if backend == "ray":
            _train_on_ray(exp, todo, ray_address, tick)
        else:
            _train_locally(exp, todo, jobs or backends.default_workers(), tick)
        tick()
    return evaluate(exp, backend=backend, ray_address=ray_address, progress=progress)  # scoring: every core


def _refresh(bar: tqdm, exp: Path, lengths: dict[str, int], announced: set[str] | None = None) -> None:
    """Show the grid's generations done and runs finished (read from the run directories); where
    there is no terminal (``announced``: the runs already reported), one line per run that finished."""
    done = finished = 0
    for rel, length in lengths.items():
        state, generations = run_state(exp / rel, length)
        done += generations
        finished += state == "done"
        if announced is not None and state == "done" and rel not in announced:
            announced.add(rel)
            print(f"{exp.name}: {rel} done ({len(announced)}/{len(lengths)} runs)", file=sys.stderr, flush=True)
    bar.n = min(done, bar.total)
    bar.set_postfix_str(f"{finished}/{len(lengths)} runs done")
    bar.refresh()


def _train_locally(exp: Path, todo: list[RunSpec], jobs: int, tick: Callable[[], None]) -> None:
    """Up to ``jobs`` runs at once, one core each; the last runs get the idle cores as episode workers."""
    ctx = mp.get_context("spawn")
    pending = list(todo)
    running: dict[Future, RunSpec] = {}
    with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_die_with_parent) as pool:
        while pending or running:
            while pending and len(running) < jobs:
                free = min(jobs, backends.default_workers()) - len(running)  # the cores no run holds
                cores = max(1, free // len(pending))
                evaluation = {"backend": "serial"} if cores == 1 else {"backend": "processes", "workers": cores}
                run = pending.pop(0)
                running[pool.submit(_train_one, str(exp), run, evaluation, registry.snapshot())] = run
            finished, _ = wait(list(running), timeout=1.0, return_when=FIRST_COMPLETED)
            for future in finished:
                running.pop(future)
                future.result()
            tick()


def _train_on_ray(exp: Path, todo: list[RunSpec], address: str | None, tick: Callable[[], None]) -> None:
    """Each run as a Ray task of one CPU; a task lost with its worker or node is retried and resumes."""
    import ray

    owns = not ray.is_initialized()
    if owns:
        ray.init(address=address, include_dashboard=False, log_to_driver=False, configure_logging=False)
    try:
        remote = ray.remote(num_cpus=1, max_retries=-1, retry_exceptions=False)(_train_one)
        plugins = registry.snapshot()
        refs = [remote.remote(str(exp.resolve()), run, {"backend": "serial"}, plugins) for run in todo]
        while refs:
            done, refs = ray.wait(refs, num_returns=len(refs), timeout=1.0)
            ray.get(done)
            tick()
    finally:
        if owns:
            ray.shutdown()


def evaluate(
    target: str | Path,
    *,
    backend: str = "processes",
    ray_address: str | None = None,
    workers: int | None = None,
    episodes: int | None = None,
    progress: bool = True,
) -> pd.DataFrame:
    """Score every finished, unscored run of an experiment (or one run directory); returns all scores.

    Writes ``scores.csv`` beside ``experiment.json`` (or in the run directory), adding only the
    runs not scored yet.
    """
    target = Path(target)
    if (target / SPEC).exists():
        spec = spec_from_dict(json.loads((target / SPEC).read_text()))
        episodes = episodes or spec.evaluation["episodes"]
        modes, split = spec.evaluation["scoring"], spec.evaluation["split"]
        for r in spec.runs():
            check_run_matches(target / r.rel, r)
        runs = [(r.task, r.variant, r.seed, target / r.rel, r.config.get("train_box", {})) for r in spec.runs()]
    elif (target / CONFIG).exists():
        config = read_config(target)
        runs = [(config["task"], config["schedule"]["name"], config["seed"], target, config.get("train_box", {}))]
        episodes, modes, split = episodes or 1, ["fresh"], "box"
    else:
        raise RunDirError(f"{target} is neither an experiment ({SPEC}) nor a run directory ({CONFIG})")
    scores_path = target / SCORES
    with scores_lock(target):
        stored = read_scores(scores_path)
        ours = {(task, variant, seed) for task, variant, seed, *_ in runs}
        boxes = [(task, variant, seed, box) for task, variant, seed, _, box in runs]
        scores = score_table.complete_blocks(stored, boxes, split, episodes)  # cut or edited blocks: rescored
        keys = zip(stored.get("task", []), stored.get("variant", []), stored.get("seed", []), strict=True)
        foreign = stored[[key not in ours for key in keys]]  # other runs' rows: kept, not ours to judge
        scored = set() if scores.empty else set(zip(*(scores[c] for c in SCORE_KEYS), strict=True))
        todo = [
            (task, variant, seed, path, mode)
            for task, variant, seed, path, _ in runs
            for mode in modes
            if (task, variant, seed, mode) not in scored
            and (path / CONFIG).exists()
            and run_state(path, read_config(path)["generations"])[0] == "done"
        ]
        if not todo:
            return scores
        engine = backends.make(backend, workers, ray_address)
        try:
            terminal = progress and sys.stderr.isatty()
            for task, variant, seed, path, mode in tqdm(todo, disable=not terminal, desc="scoring", unit="run"):
                frame = score_run(path, engine, episodes, mode, split)
                if progress and not terminal:
                    print(f"scoring: {task}/{variant}/seed-{seed} ({mode}) done", file=sys.stderr, flush=True)
                config = load_run(path).config
                head = pd.DataFrame(
                    {"task": task, "variant": variant, "schedule": config["schedule"]["name"]}, index=frame.index
                )
                head["seed"] = seed
                head["scoring"] = mode
                frame = pd.concat([head, frame], axis=1)
                scores = frame if scores.empty else pd.concat([scores, frame], ignore_index=True)
                buf = io.StringIO()
                pd.concat([foreign, scores], ignore_index=True).to_csv(buf, index=False)
                write_atomic(scores_path, buf.getvalue().encode())
        finally:
            engine.close()
    return scores


@dataclasses.dataclass
class Experiment:
    """An experiment read back from its directory."""

    path: Path
    spec: Spec
    runs: pd.DataFrame
    scores: pd.DataFrame

    def run(self, task: str, variant: str, seed: int):
        """The run directory of (task, variant, seed), as ``load_run`` reads it."""
        return load_run(self.path / f"runs/{task}/{variant}/seed-{seed}")


def load_experiment(path: str | Path) -> Experiment:
    """Read an experiment directory: ``.spec``, ``.runs`` (one row per run with its state), ``.scores``."""
    path = Path(path)
    if not (path / SPEC).exists():
        raise RunDirError(f"{path} is not a morphgen experiment directory (no {SPEC})")
    spec = spec_from_dict(json.loads((path / SPEC).read_text()))
    rows = []
    for r in spec.runs():
        generations = _generations(r)
        state, done = run_state(path / r.rel, generations)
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
    """Per task x variant: runs done / started / pending, generations done, median best f so far, ETA."""
    exp = load_experiment(path)
    rows = []
    for (task, variant), group in exp.runs.groupby(["task", "variant"], sort=False):
        best, walls = [], []
        for rel in group["path"]:
            table = exp.path / rel / TABLE
            if table.exists() and len(table.read_text().splitlines()) > 1:
                frame = load_run(exp.path / rel).generations
                best.append(float(frame["best_f"].iloc[-1]))
                walls.append(float(frame["wall_s"].median()))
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
            }
        )
    return pd.DataFrame(rows)


def describe(spec: Spec) -> list[str]:
    """One line per (task, variant): the network, population, length and schedule its runs resolve to."""
    lines = {}
    for r in spec.runs():
        if (r.task, r.variant) in lines:
            continue
        cfg = cfgmod.resolve(cfgmod.from_dict(r.config))
        net = cfgmod.controller_of(cfg)
        settings = ", ".join(f"{k} = {v!r}" for k, v in cfg.schedule.settings.items())
        lines[r.task, r.variant] = (
            f"{r.task}/{r.variant}: network {net.obs_dim}-{net.hidden}-{net.act_dim} ({net.n_weights} weights, "
            f"hidden {net.hidden_activation}), population {cfg.optimizer.popsize}, {cfg.generations} generations, "
            f"episodes of at most {cfg.evaluation.max_steps} steps, profile {cfg.profile}, "
            f"schedule {cfg.schedule.name}" + (f" ({settings})" if settings else "")
        )
    return list(lines.values())


def estimate(spec: Spec, seconds: float = 2.0) -> tuple[float, dict[str, float]]:
    """Core-hours the grid takes at most (every episode to its step cap), from a short calibration
    of each task's steps per second on this machine; also returns the calibrated rates."""
    from morphgen.controller import Controller
    from morphgen.evaluation import EnvPool, EpisodeBatch, run_batch

    rates: dict[str, float] = {}
    for name in spec.tasks:
        task = tasks.get(name)
        controller = Controller(task.obs_dim, task.act_dim)
        pool, steps, start = EnvPool(), 0, time.perf_counter()
        rng = np.random.default_rng(0)
        while time.perf_counter() - start < seconds / len(spec.tasks):
            w = rng.normal(0, 0.1, size=(8, controller.n_weights))
            res = run_batch(EpisodeBatch(name, controller, np.tile(task.defaults, (8, 1)), w, np.arange(8), 100), pool)
            steps += int(res.lengths.sum())
        rates[name] = steps / (time.perf_counter() - start)
        pool.close()
    total = 0.0
    for r in spec.runs():
        cfg = cfgmod.resolve(cfgmod.from_dict(r.config))
        task = tasks.get(cfg.task)
        per_generation = (cfg.optimizer.popsize + len(task.validation_grid())) * cfg.evaluation.max_steps
        scoring = (len(task.train_grid()) + len(task.test_set())) * spec.evaluation["episodes"]
        total += (cfg.generations * per_generation + scoring * cfg.evaluation.max_steps) / rates[cfg.task]
    return total / 3600, rates
