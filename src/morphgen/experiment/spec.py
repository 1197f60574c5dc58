"""Experiment specs: what a grid of runs is (tasks x variants x seeds), read and checked before any work."""

from __future__ import annotations

import copy
import dataclasses
import json
import tomllib
import unicodedata
import warnings
from importlib import resources
from pathlib import Path
from typing import Any

from morphgen import config as cfgmod
from morphgen import tasks
from morphgen import tracking as tracking_
from morphgen.core.checks import int_at_least, one_of
from morphgen.core.renames import SCORING_SETTINGS, SPEC_TABLES
from morphgen.errors import ConfigError, PluginError
from morphgen.presets import paper_comparisons
from morphgen.scoring.episodes import MODES
from morphgen.space.space import SPLITS
from morphgen.store import (
    BODIES,
    current_names,
    damaged_spec,
    read_spec,
    run_path,
    warn_old,
)

SPEC_KEYS = ("name", "tasks", "seeds", "run", "variants", "scoring", "report", "engines")


SCORING_KEYS = ("episodes", "modes", "split")

REPORT_KEYS = ("compare", "aggregate", "pairs")

AGGREGATES = ("mean", "median")
"""A run's score over a set's morphologies: the mean (the paper's text) or the median (the authors'
box plots and tests from 2024-01-22 on)."""


_FORMAT = 1


MAX_LABEL_BYTES = 255
"""The longest variant label: a file name on the usual file systems (NAME_MAX)."""

MAX_RUNS = 100_000
"""The largest grid a spec may ask for (the paper's studies are 90-270 runs)."""


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """One run of the grid: where it lives, its settings as the spec gives them, and its plan."""

    task: str
    variant: str
    seed: int
    config: dict[str, Any]
    plan: cfgmod.RunConfig = dataclasses.field(repr=False, compare=False)
    """``config`` checked and resolved: what the launcher trains, status measures and scoring scores."""

    @property
    def rel(self) -> str:
        return run_path(self.task, self.variant, self.seed)


@dataclasses.dataclass
class Spec:
    """A resolved experiment spec (what ``experiment.json`` stores)."""

    name: str
    tasks: list[str]
    seeds: list[int]
    run: dict[str, Any]
    variants: dict[str, dict[str, Any]]
    scoring: dict[str, Any]
    report: dict[str, Any] = dataclasses.field(default_factory=lambda: {"compare": None, "aggregate": "mean"})
    """What the report compares with (``compare``: a study of the paper, or None) and how it
    aggregates a run over morphologies (``aggregate``); never what a run computes, so it may change."""
    tracking: tracking_.Settings | None = dataclasses.field(default=None, compare=False)
    """Where its runs are watched live (the spec's ``[tracking]``): never stored, so it may change."""
    bodies: dict[str, dict[str, str]] = dataclasses.field(default_factory=dict)
    """The body-file tasks among ``tasks``, by name: each one's ``file`` and ``sha256`` (a run's ``body``)."""
    engines: dict[str, str] = dataclasses.field(default_factory=dict)
    """The engine of a task's runs where it is not ``[run]``'s (``rollout.engine``), by task:
    ``experiment run --engine warp`` sets it for every task MuJoCo Warp serves (``on_engine``)."""
    _resolved: dict[str, cfgmod.RunConfig] = dataclasses.field(
        default_factory=dict, init=False, repr=False, compare=False
    )
    """Resolved configs by their settings less the seed: one validation per task and variant."""

    def to_dict(self) -> dict[str, Any]:
        out = {"format": _FORMAT, **{key: copy.deepcopy(getattr(self, key)) for key in SPEC_KEYS}}
        if not self.engines:
            del out["engines"]  # the spec of every experiment before the warp engine
        if self.bodies:
            out[BODIES] = copy.deepcopy(self.bodies)
        return out

    def config_of(self, run: RunSpec) -> cfgmod.RunConfig:
        """``run.plan``'s old way (it goes in 0.3.0)."""
        warnings.warn("Spec.config_of(run) is now run.plan", DeprecationWarning, stacklevel=2)
        return run.plan

    def variant_config(self, task: str, label: str) -> cfgmod.RunConfig:
        """The plan every run of ``task`` and variant ``label`` shares but for its seed (the first
        seed's): their length, network and costs."""
        return self.run_of(task, label, self.seeds[0]).plan

    def space_of(self, task: str) -> tasks.Task:
        """``task`` varying the parameters its variants share (``spec_from_dict`` checks they do), over
        the first variant's ranges."""
        return self.variant_config(task, next(iter(self.variants))).spaced

    def runs(self) -> list[RunSpec]:
        """Every run of the grid, task by task, variant by variant, seed by seed."""
        return [self.run_of(task, label, seed) for task in self.tasks for label in self.variants for seed in self.seeds]

    def run_of(self, task: str, label: str, seed: int) -> RunSpec:
        """The run of ``task``, variant ``label`` and ``seed``: the spec's [run] with the variant's overrides."""
        own = {"task": task, "seed": seed, **({"body": self.bodies[task]} if task in self.bodies else {})}
        if task in self.engines:
            own["rollout"] = {"engine": self.engines[task]}
        settings = cfgmod.layered(self.run, self.variants[label], own)
        key = json.dumps({**settings, "seed": None}, sort_keys=True, default=repr)
        if key not in self._resolved:  # one check for all the seeds of a task and variant
            self._resolved[key] = cfgmod.plan(settings)
        return RunSpec(task, label, seed, settings, cfgmod.derived(self._resolved[key], seed=seed))


def _bodies(stored: Any) -> dict[str, dict[str, str]]:
    """A stored spec's body-file tasks, each registered from its file, which must be the body it names."""
    if not isinstance(stored, dict):
        raise ConfigError(f"{BODIES} must be a table of body files by task name, got {stored!r}")
    return {name: tasks.with_body({"task": name, "body": body})["body"] for name, body in stored.items()}


def presets() -> dict[str, str]:
    """The shipped experiment specs: name -> first line of their description."""
    out = {}
    for item in sorted(resources.files("morphgen.presets").iterdir(), key=lambda p: p.name):
        if item.name.endswith(".toml"):
            first = item.read_text().splitlines()[0].lstrip("# ").strip()
            out[item.name.removesuffix(".toml")] = first
    return out


def load_spec(path: str | Path | None = None, preset: str | None = None, run: dict[str, Any] | None = None) -> Spec:
    """Read and check a spec from a TOML file or a shipped preset; ConfigError naming the key otherwise.
    ``run``: dotted settings laid over its ``[run]`` table (``experiment run --set``)."""
    return spec_from_dict(*spec_data(path, preset, run))


def spec_data(
    path: str | Path | None = None, preset: str | None = None, run: dict[str, Any] | None = None
) -> tuple[dict[str, Any], str, Path | None]:
    """What ``load_spec`` checks: a spec file's or preset's table (``run`` laid over its ``[run]``), the
    name of where it came from, and the folder its body files are read from."""
    if preset is not None:
        if preset not in presets():
            raise ConfigError(f"unknown preset {preset!r}; allowed: {', '.join(presets())}")
        data = tomllib.loads(resources.files("morphgen.presets").joinpath(f"{preset}.toml").read_text())
    else:
        data = cfgmod.load_toml(path)
    for key, value in (run or {}).items():
        if not isinstance(data.setdefault("run", {}), dict):
            break  # the spec's own check names it
        cfgmod.set_dotted(data["run"], key, value)
    return data, f"spec {path}" if preset is None else f"preset {preset}", Path(path).parent if preset is None else None


def spec_from_dict(data: dict[str, Any], source: str | None = "spec_from_dict()", base: Path | None = None) -> Spec:
    """Check every key of an experiment spec and every run it makes, before any work. Old setting
    names are read as today's, with one FutureWarning naming ``source`` (None: a stored spec, read
    quietly, since an old experiment directory holds the names of its day). A task that is a body
    file's path is read relative to ``base`` (the spec file's folder) and registered."""
    found: list[str] | None = [] if source is not None else None
    data = {k: v for k, v in data.items() if k != "format"}
    bodies = _bodies(data.pop(BODIES, {}) if source is None else {})
    data = current_names(data, SPEC_TABLES, found=found)
    data, watch = tracking_.split(data, "")
    for key in data:
        if key not in SPEC_KEYS:
            raise ConfigError(
                f"unknown key {key!r} in the experiment spec; allowed: {', '.join((*SPEC_KEYS, 'tracking'))}"
            )
    name = data.get("name", "experiment")
    if not isinstance(name, str) or not name:
        raise ConfigError(f"name must be a non-empty string, got {name!r}")
    task_names = data.get("tasks", ["bipedal"])
    if isinstance(task_names, str):
        task_names = [task_names]
    if not isinstance(task_names, list) or not task_names:
        raise ConfigError(f"tasks must be a non-empty list of {', '.join(tasks.names())}, got {task_names!r}")
    named = []
    for task in task_names:
        if tasks.is_body_file(task):
            file = Path(task) if base is None or Path(task).is_absolute() else base / task
            resolved = tasks.with_body({"task": str(file)})
            bodies[resolved["task"]], task = resolved["body"], resolved["task"]
        if task not in tasks.names():
            raise ConfigError(
                f"tasks: unknown task {task!r}; allowed: {', '.join(tasks.names())}, or a body file (NAME.toml)"
            )
        named.append(task)
    task_names = named
    if len(set(task_names)) != len(task_names):
        raise ConfigError(f"tasks: each task once, got {task_names!r}")
    seeds = data.get("seeds", 1)
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        if int_at_least("seeds", seeds, 1) > MAX_RUNS:
            raise ConfigError(f"seeds must be at most {MAX_RUNS:,}, got {seeds:,}")
        seeds = list(range(seeds))
    if isinstance(seeds, list):
        for seed in seeds:
            if int_at_least("seeds", seed, 0) > cfgmod.MAX_SEED:
                raise ConfigError(f"seeds: each seed at most {cfgmod.MAX_SEED} (2**63 - 1), got {seed}")
    if not isinstance(seeds, list) or not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds must be a count >= 1 or a non-empty list of distinct seeds, got {seeds!r}")
    run = data.get("run", {})
    if not isinstance(run, dict):
        raise ConfigError(f"[run] must be a table of run settings, got {run!r}")
    run = current_names(run, where="run.", found=found)
    for key in ("task", "seed"):
        if key in run:
            raise ConfigError(f"run.{key}: set {key}s with the experiment's `{key}s`, not in [run]")
    variants = _variants(data.get("variants"), found)
    for where, table in [("run", run), *((f"variants.{k}", v) for k, v in variants.items())]:
        rollout = table.get("rollout", {})
        for key in cfgmod.PLACEMENT:
            if isinstance(rollout, dict) and key in rollout:
                raise ConfigError(
                    f"{where}.rollout.{key}: where an experiment's episodes run is chosen when it is run "
                    "(`morphgen experiment run --backend/--ray-address`), not in the spec; remove it"
                )
    scoring = data.get("scoring", {})
    if not isinstance(scoring, dict):
        raise ConfigError(f"[scoring] must be a table, got {scoring!r}")
    scoring = current_names(scoring, SCORING_SETTINGS, "scoring.", found)
    for key in scoring:
        if key not in SCORING_KEYS:
            raise ConfigError(f"unknown key {key!r} in [scoring]; allowed: {', '.join(SCORING_KEYS)}")
    modes = scoring.get("modes", ["fresh"])
    modes = [modes] if isinstance(modes, str) else modes
    if not isinstance(modes, list) or not modes or len(set(map(str, modes))) != len(modes):
        raise ConfigError(f"scoring.modes must be a list of distinct {' and '.join(MODES)}, got {modes!r}")
    for mode in modes:
        one_of("scoring.modes", mode, MODES)
    scoring = {
        "episodes": int_at_least("scoring.episodes", scoring.get("episodes", 1), 1),
        "modes": modes,
        "split": one_of("scoring.split", scoring.get("split", "box"), SPLITS),
    }
    spec = Spec(
        name, list(task_names), [int(s) for s in seeds], run, variants, scoring, _report(data.get("report")), watch
    )
    spec.bodies = {task: bodies[task] for task in task_names if task in bodies}
    spec.engines = _engines(data.get("engines", {}), spec.tasks)
    size = len(spec.tasks) * len(spec.variants) * len(spec.seeds)
    if size > MAX_RUNS:
        raise ConfigError(f"the grid has {size:,} runs (tasks x variants x seeds); at most {MAX_RUNS:,}")
    for task in spec.tasks:
        for label in spec.variants:
            try:
                spec.variant_config(task, label)
            except PluginError:
                raise
            except ConfigError as exc:
                try:  # whose setting it is: [run]'s own, or the variant's
                    cfgmod.plan(spec.run, {"task": task, "seed": spec.seeds[0]})
                except ConfigError as of_run:
                    raise ConfigError(f"run on {task}: {of_run}") from None
                raise ConfigError(f"variants.{label} on {task}: {exc}") from None
        _check_one_space(spec, task)
        if scoring["split"] == "authors":
            try:
                spec.space_of(task).split("authors")
            except ConfigError as exc:
                raise ConfigError(f'scoring.split on {task}: {exc}; use split = "box"') from None
    varied = sorted({n for task in spec.tasks for n in spec.space_of(task).param_names})
    for pair in spec.report.get("pairs", []):
        for name in pair:
            if name not in varied:
                raise ConfigError(f"report.pairs: {name!r} varies in no task's space; allowed: {', '.join(varied)}")
    if source is not None:
        warn_old(source, found or [])
    return spec


def _engines(raw: Any, task_names: list[str]) -> dict[str, str]:
    """The ``[engines]`` table: a task of the spec = an engine (``config.ENGINES``)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"[engines] must be a table of task = engine, got {raw!r}")
    for task, engine in raw.items():
        if task not in task_names:
            raise ConfigError(f"engines.{task}: not a task of this spec; allowed: {', '.join(task_names)}")
        one_of(f"engines.{task}", engine, cfgmod.ENGINES)
    return dict(raw)


def on_engine(
    spec: Spec, data: dict[str, Any], engine: str, source: str | None, base: Path | None = None
) -> tuple[Spec, list[str]]:
    """``spec`` (checked from ``data``, ``source`` and ``base``: ``spec_data``) with its runs on ``engine``
    wherever it can run them, and one line for each task it cannot, saying why that task's runs stay
    on the engine they had."""
    served, kept = {}, []
    for task in spec.tasks:
        first = spec.run_of(task, next(iter(spec.variants)), spec.seeds[0])
        try:
            cfgmod.plan(first.config, {"rollout": {"engine": engine}})
        except ConfigError as exc:
            kept.append(f"{task} stays on rollout.engine = {first.plan.rollout.engine!r}: {exc}")
            continue
        served[task] = engine
    data = {**data, "engines": {**data.get("engines", {}), **served}}
    return spec_from_dict(data, source, base), kept


def _check_one_space(spec: Spec, task: str) -> None:
    """ConfigError naming the variant if the variants of ``task`` vary different parameters: the report
    compares them parameter by parameter (their ranges and training boxes may differ, as before spaces)."""
    varied = {label: spec.variant_config(task, label).spaced.param_names for label in spec.variants}
    first, *others = varied
    for label in others:
        if varied[label] != varied[first]:
            raise ConfigError(
                f"variants.{label} on {task}: it varies {', '.join(varied[label])}, variants.{first} "
                f"{', '.join(varied[first])}; the variants of a task vary the same parameters (give them one "
                "[run.space], or make two experiments)"
            )


def _report(raw: Any) -> dict[str, Any]:
    """The ``[report]`` table: ``compare`` (one of ``presets.paper_comparisons()``; absent: none),
    ``aggregate`` (``AGGREGATES``) and ``pairs``: pairs of parameters to draw heat maps of, beside the
    pair that matters most (``[["thigh_left", "foot"]]``; kept only when given)."""
    raw = {} if raw is None else raw
    if not isinstance(raw, dict):
        raise ConfigError(f"[report] must be a table, got {raw!r}")
    for key in raw:
        if key not in REPORT_KEYS:
            raise ConfigError(f"unknown key {key!r} in [report]; allowed: {', '.join(REPORT_KEYS)}")
    compare = raw.get("compare")
    if compare is not None:
        one_of("report.compare", compare, paper_comparisons())
    out = {"compare": compare, "aggregate": one_of("report.aggregate", raw.get("aggregate", "mean"), AGGREGATES)}
    if "pairs" in raw:
        pairs = raw["pairs"]
        shaped = isinstance(pairs, list) and all(
            isinstance(p, list) and len(p) == 2 and all(isinstance(n, str) for n in p) and p[0] != p[1] for p in pairs
        )
        if not shaped:
            raise ConfigError(f"report.pairs must be a list of pairs of two parameter names, got {pairs!r}")
        out["pairs"] = pairs
    return out


def _variants(raw: Any, found: list[str] | None = None) -> dict[str, dict[str, Any]]:
    """``[variants.<label>]`` tables, or a list of schedule names / tables (label = the schedule's name);
    ``found`` collects the old setting names they use."""
    if raw is None:
        raise ConfigError("variants: an experiment needs at least one variant, e.g. [variants.random]")
    if isinstance(raw, list):
        items = {}
        for item in raw:
            if not isinstance(item, str | dict):
                raise ConfigError(f"variants: each item is a schedule name or a table of run settings, got {item!r}")
            table = {"schedule": item} if isinstance(item, str) else dict(item)
            label = table.pop("label") if "label" in table else _schedule_name(table)
            if label in items:
                raise ConfigError(f"variants: two variants are labelled {label!r}; give each a `label`")
            items[label] = table
        raw = items
    if raw == {} or raw == []:
        raise ConfigError("variants: an experiment needs at least one variant, e.g. [variants.random]; got none")
    if not isinstance(raw, dict):
        raise ConfigError(f"variants must be a table of labelled run overrides, got {raw!r}")
    out = {}
    for given, table in raw.items():
        label = unicodedata.normalize("NFC", given) if isinstance(given, str) else given
        if isinstance(label, str) and label in out:
            raise ConfigError(
                f"variants: {given!r} and another label differ only in how their characters are encoded "
                f"(both read {label!r}); give each variant a distinct label"
            )
        if (
            not isinstance(label, str)
            or not label.strip()
            or not label.isprintable()
            or "/" in label
            or label.startswith(".")
            or len(label.encode()) > MAX_LABEL_BYTES
        ):
            raise ConfigError(
                f"variants: {label!r} is not a usable label (a directory name: not blank, printable, no '/', not "
                f"starting with '.', at most {MAX_LABEL_BYTES} bytes)"
            )
        if not isinstance(table, dict):
            raise ConfigError(f"variants.{label} must be a table of run settings, got {table!r}")
        for key in ("task", "seed"):
            if key in table:
                raise ConfigError(
                    f"variants.{label}.{key}: set {key}s with the experiment's `{key}s`, not in a variant"
                )
        table = current_names(copy.deepcopy(table), where=f"variants.{label}.", found=found)
        if isinstance(table.get("schedule"), str):
            table["schedule"] = {"name": table["schedule"]}
        out[label] = table
    return out


def _schedule_name(table: dict[str, Any]) -> str:
    schedule = table.get("schedule", "random")
    if not isinstance(schedule, str | dict):
        raise ConfigError(f"variants: schedule must be a schedule name or a table, got {schedule!r}")
    return schedule if isinstance(schedule, str) else schedule.get("name", "random")


def stored_spec(exp: str | Path) -> Spec:
    """The spec an experiment directory holds; RunDirError naming ``experiment.json`` if it is damaged."""
    data = read_spec(exp)
    try:
        return spec_from_dict(data, source=None)
    except PluginError:
        raise  # the spec may be sound: what it names cannot be loaded here
    except ConfigError as exc:
        raise damaged_spec(exp, str(exc)) from None
