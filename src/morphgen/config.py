"""A run's plan: settings from every source in, one frozen, checked and fully resolved ``RunConfig`` out.

``plan(settings)`` is the one edge: old names read as today's, the profile's defaults and the
paper's per-task ones filled in (``profiles.py``), every setting checked, names canonical, the
space resolved. Every error names the field (``optimizer.popsize``, ``schedule.sigma_fraction``,
...) and, where there is a fixed set, the allowed values. The trainer, the launcher, scoring, status
and render take a ``RunConfig`` as it is: no other code makes one, so one in hand is checked.
"""

from __future__ import annotations

import contextlib
import contextvars
import copy
import dataclasses
import functools
import json
import os
import sys
import tomllib
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from morphgen import profiles, schedules, tasks
from morphgen.controller import Controller
from morphgen.core.checks import int_at_least, one_of, positive
from morphgen.core.renames import current_keys, renamed_attribute, warn_old
from morphgen.core.seeds import VALIDATION_SEEDS
from morphgen.errors import ConfigError, PluginError
from morphgen.optimizer import check_name, check_options, check_size, default_popsize
from morphgen.rollout import backends
from morphgen.store import run_settings

EPISODE_SEEDS = ("independent", "shared")
PLACEMENT = ("backend", "workers", "ray_address")
"""The settings that say where episodes run, never what they return: a resumed run may change
them, and an experiment's launcher chooses them."""


@dataclass(frozen=True)
class ScheduleConfig:
    name: str = "random"
    settings: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class OptimizerConfig:
    name: str = "xnes"
    popsize: int | None = None
    """None: 4 + floor(3 ln n), EvoTorch's xNES default (the authors' code keeps it)."""
    stdev_init: float | None = None
    """None: the task's, from the authors' code (0.1; ant 0.01)."""
    center_init: float = 1e-5
    """Initial centre uniform in [-center_init, center_init]."""
    options: dict[str, Any] = field(default_factory=dict)
    """Extra keyword arguments for the EvoTorch searcher."""


@dataclass(frozen=True)
class ControllerConfig:
    hidden: int = 20
    hidden_activation: str = "tanh"
    """tanh (the paper); identity (the authors' code)."""
    output_bias_input: float = 1.0
    """The output layer's bias input: 1 (the paper's plain bias); tanh(1) (the authors' code)."""


@dataclass(frozen=True)
class RolloutConfig:
    backend: str = "processes"
    workers: int | None = None
    """None: every core."""
    ray_address: str | None = None
    max_steps: int = tasks.MAX_EPISODE_STEPS
    episode_seeds: str = "independent"
    """independent: a reset seed per episode (the paper); shared: one per generation (common random numbers)."""
    validation_seeds: str = "fixed"
    """fixed: the same reset seed per validation morphology at every generation, so f is not noisy;
    per-generation: fresh ones each generation; zero: seed 0 everywhere (the authors' code)."""
    engine: str = "mujoco"
    """mujoco: each task's own stepping (C MuJoCo, Box2D), float64; warp: MuJoCo Warp, a body per world,
    float32 (``rollout.warp_engine``; ``pip install 'morphgen[warp]'``)."""
    device: str | None = None
    """Where the warp engine runs: cuda or cpu (None: the GPU where there is one, else the CPU); the
    mujoco engine runs on the CPU, and a device given for it is dropped."""


@dataclass(frozen=True)
class RunConfig:
    task: str = "bipedal"
    profile: str = "gymnasium"
    """gymnasium or authors: the defaults the settings below fall back to (module docstring)."""
    seed: int = 0
    generations: int | None = None
    """None: the paper's (bipedal 3000, walker2d and ant 5000)."""
    checkpoint_every: int = 10
    schedule: ScheduleConfig = field(default_factory=ScheduleConfig)
    optimizer: OptimizerConfig = field(default_factory=OptimizerConfig)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    rollout: RolloutConfig = field(default_factory=RolloutConfig)
    space: str | dict[str, Any] = "paper"
    """The parameters that vary: "paper" (the task's two), or a table of parameter tables
    ({"thigh_left": {"train": [lo, hi], "outer": [lo, hi], "step": s}, ...}; ``Task.with_space``)."""
    train_box: dict[str, list[float]] = field(default_factory=dict)
    """Training ranges to replace, e.g. {"leg_width": [8, 16]}."""
    env: dict[str, Any] = field(default_factory=dict)
    """Keyword arguments for the environments (episode settings)."""
    body: dict[str, str] = field(default_factory=dict)
    """A body file's task: ``file``, where it is read from (the run's own copy once the run is made),
    and ``sha256``, its digest (``tasks.body_file``); empty for a registered task."""

    @property
    def spaced(self) -> tasks.Task:
        """The run's task varying its space over its training box, as ``plan`` resolved it (an
        unpickled plan, which travels without it, resolves it again on first use)."""
        if "_spaced" not in self.__dict__:
            object.__setattr__(self, "_spaced", tasks.spaced(self.task, self.space, self.train_box))
        return self.__dict__["_spaced"]

    @property
    def network(self) -> Controller:
        """The network the plan describes: the observation and action sizes of the task's environment
        under the run's ``[env]`` settings (``env.include_cinert_in_observation`` on the humanoid
        brings its 130 numbers back), ``[controller]``'s layers."""
        obs, act = env_sizes(self.task, self.env)
        return Controller(obs, act, **dataclasses.asdict(self.controller))

    def __getstate__(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "_spaced"}

    def __post_init__(self) -> None:
        if not _PLANNING.get():
            raise TypeError(
                "a RunConfig is made by morphgen.config.plan(settings), which checks and resolves them "
                "(config.derived(plan, seed=..., placement=...) for another seed or placement)"
            )

    def to_dict(self) -> dict[str, Any]:
        """The settings as nested dicts; the paper's space is left implicit, so a paper run's
        ``config.json`` and fingerprint are those it had before spaces existed."""
        out = dataclasses.asdict(self)
        if out["space"] == "paper":
            del out["space"]
        if not out["body"]:
            del out["body"]
        if out["rollout"]["engine"] == "mujoco":  # every run before the warp engine, unchanged
            del out["rollout"]["engine"], out["rollout"]["device"]
        return out


_SECTIONS = {
    "schedule": ScheduleConfig,
    "optimizer": OptimizerConfig,
    "controller": ControllerConfig,
    "rollout": RolloutConfig,
}


_PLANNING = contextvars.ContextVar("planning", default=False)
"""True while ``plan`` or ``derived`` makes a RunConfig: only they may."""


@contextlib.contextmanager
def _making() -> Iterator[None]:
    token = _PLANNING.set(True)
    try:
        yield
    finally:
        _PLANNING.reset(token)


@dataclass(frozen=True)
class Source:
    """Settings from one place, under that place's names: ``origin`` names the place in the one
    warning its old names earn ("config file run.toml", "command line"). Keys may be dotted
    (``optimizer.popsize``), as flags and ``--set`` give them."""

    origin: str
    settings: dict[str, Any]


Layer = Source | dict[str, Any] | str | os.PathLike | RunConfig
"""One source of settings for ``plan``: a Source; a dict (stored settings, read quietly); a TOML
file's path (``--config``); a RunConfig (its settings)."""


def plan(*layers: Layer) -> RunConfig:
    """The run's plan from its settings, laid over each other in the order given (a file, then
    flags, then ``--set``; a config, then keywords; a spec's run, then its variant), each read under
    today's names on its own: checked, then resolved. A RunConfig alone is a plan already, and is
    returned as it is, as is one with only empty layers beside it."""
    given = [layer for layer in layers if not isinstance(layer, Source | dict) or _settings(layer)]
    if len(given) == 1 and isinstance(given[0], RunConfig):
        return given[0]
    data = layered(*layers)
    top = {f.name for f in dataclasses.fields(RunConfig)}
    _reject_unknown(data, top, "the top level")
    data, task = tasks.named(data)
    data = profiles.apply(data, task)
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key in _SECTIONS:
            if not isinstance(value, dict):
                raise ConfigError(f"[{key}] must be a table, got {value!r}")
            kwargs[key] = _section(key, value)
        else:
            kwargs[key] = value
    with _making():
        given = RunConfig(**kwargs)
        check(given)
        return _resolved(given)


def layered(*layers: Layer) -> dict[str, Any]:
    """The settings of ``layers`` as one dict of nested tables: each layer under today's names on its
    own (an old name in one and the new in another is fine), laid over the ones before it, a dotted
    key or a schedule's name as ``set_dotted`` sets it, a table as ``merge`` lays it."""
    out: dict[str, Any] = {}
    for layer in layers:
        for key, value in _current(layer).items():
            if "." in key or (key == "schedule" and isinstance(value, str)):
                set_dotted(out, key if "." in key else "schedule.name", copy.deepcopy(value))
            else:
                merge(out, {key: value})
    return out


def _settings(layer: Source | dict[str, Any]) -> dict[str, Any]:
    settings = layer.settings if isinstance(layer, Source) else layer
    if not isinstance(settings, dict):
        raise ConfigError(f"settings must be a table of settings, got {settings!r}")
    return settings


def _current(layer: Layer) -> dict[str, Any]:
    """One layer's settings under today's names, warning once for the old names a user's source used."""
    if isinstance(layer, RunConfig):
        return layer.to_dict()
    if isinstance(layer, str | os.PathLike):
        layer = Source(f"config file {layer}", load_toml(layer))
    source = layer if isinstance(layer, Source) else Source("", _settings(layer))
    found: list[str] = []
    try:
        keys = current_keys(list(source.settings), found=found)
    except ConfigError as exc:
        raise ConfigError(f"{source.origin}: {exc}" if source.origin else str(exc)) from None
    if source.origin:
        warn_old(source.origin, found)
    return dict(zip(keys, source.settings.values(), strict=True))


def derived(cfg: RunConfig, *, seed: int | None = None, placement: dict[str, Any] | None = None) -> RunConfig:
    """``cfg`` with another seed and/or placement (``rollout.backend``, ...), checking only what changed."""
    for key in placement or {}:
        if key not in PLACEMENT:
            raise ConfigError(f"rollout.{key} is not a placement setting; allowed: {', '.join(PLACEMENT)}")
    out = _replaced(cfg, seed, placement)
    _check_seed(out.seed)
    _check_placement(out.rollout)
    return out


def _replaced(cfg: RunConfig, seed: int | None, placement: dict[str, Any] | None) -> RunConfig:
    """``cfg`` with another seed and/or placement, unchecked, sharing its resolved space."""
    with _making():
        out = cfg if seed is None else dataclasses.replace(cfg, seed=seed)
        if placement:
            out = dataclasses.replace(out, rollout=dataclasses.replace(cfg.rollout, **placement))
    if out is not cfg:
        object.__setattr__(out, "_spaced", cfg.spaced)  # neither a seed nor a placement changes the space
    return out


def of_run(config: dict[str, Any]) -> RunConfig:
    """The plan a stored run's ``config.json`` describes (its records set aside), read back on any
    machine to score or compare the run. Where its episodes ran is kept as it was and not checked
    here: its workers may be more than this machine's cores allow, its backend one not installed
    here. A run continued here is planned by ``plan``, its placement checked (``prepare_resume``)."""
    data = run_settings(config)
    rollout = data.get("rollout", {})
    if not isinstance(rollout, dict):
        return plan(data)
    planned = plan({**data, "rollout": {k: v for k, v in rollout.items() if k not in PLACEMENT}})
    return _replaced(planned, None, {k: rollout[k] for k in PLACEMENT if k in rollout})


def controller_of(cfg: RunConfig) -> Controller:
    """``cfg.network``'s old name (it goes in 0.3.0)."""
    warnings.warn("morphgen.config.controller_of(cfg) is now cfg.network", DeprecationWarning, stacklevel=2)
    return cfg.network


def _section(name: str, value: dict[str, Any]) -> Any:
    value = dict(value)
    if name == "schedule":
        name = value.pop("name", "random")
        return ScheduleConfig(name=name, settings=dict(value.pop("settings", {}), **value))
    cls = _SECTIONS[name]
    _reject_unknown(value, {f.name for f in dataclasses.fields(cls)}, f"[{name}]")
    return cls(**value)


def _reject_unknown(data: dict[str, Any], allowed: set[str], where: str) -> None:
    for key in data:
        if key not in allowed:
            raise ConfigError(f"unknown key {key!r} in {where}; allowed: {', '.join(sorted(allowed))}")


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML config file into a dict (checked later by ``plan``)."""
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file {path} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"config file {path} is a directory; --config takes a TOML file") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(f"config file {path} is not UTF-8 text (byte {exc.start}), so it is not TOML") from None
    except OSError as exc:
        raise ConfigError(f"config file {path} cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"config file {path} is not valid TOML: {exc}") from None


def set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    """``set_dotted(d, "optimizer.popsize", 30)``: an override written as a dotted key.

    Naming another schedule (``schedule.name``) drops the settings given for the previous one.
    """
    if dotted == "schedule.name" and data.get("schedule", {}).get("name") not in (None, value):
        data["schedule"] = {}
    *path, last = dotted.split(".")
    node = data
    for part in path:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ConfigError(f"{dotted}: {part!r} is not a table")
    node[last] = value


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over``'s settings laid over ``base`` table by table (in place; returns ``base``).

    Another schedule than the base's replaces the base's schedule table: its settings do not apply.
    """
    for key, value in over.items():
        if key == "schedule" and isinstance(value, dict) and value.get("name") != base.get("schedule", {}).get("name"):
            base[key] = copy.deepcopy(value)
        elif isinstance(value, dict) and isinstance(base.get(key), dict):
            merge(base[key], value)
        else:
            base[key] = copy.deepcopy(value)
    return base


MAX_SEED = 2**63 - 1
"""The largest seed: ``scores.csv`` and the tables store seeds as 64-bit integers."""

MAX_INIT = 1e3
"""The widest initial search distribution: weights that large already saturate every tanh unit."""


def check(cfg: RunConfig) -> None:
    """Raise ConfigError naming the first bad field; check everything that can be checked cheaply."""
    try:
        task = tasks.get(cfg.task)
    except PluginError:
        raise
    except ValueError as exc:
        raise ConfigError(f"task: {exc}") from None
    one_of("profile", cfg.profile, tasks.PROFILES)
    _check_seed(cfg.seed)
    if cfg.generations is not None:
        int_at_least("generations", cfg.generations, 1)
    int_at_least("checkpoint_every", cfg.checkpoint_every, 1)
    if not isinstance(cfg.train_box, dict):
        raise ConfigError(f"[train_box] must be a table of parameter = [low, high], got {cfg.train_box!r}")
    for key, bounds in cfg.train_box.items():
        if not isinstance(bounds, list | tuple) or len(bounds) != 2:
            raise ConfigError(f"train_box.{key} must be [low, high], got {bounds!r}")
    try:
        task = cfg.spaced  # resolved here once: the controller's check below and the plan reuse it
        schedules.for_task(cfg.schedule.name, task, task.validation_set(), cfg.schedule.settings)
        _check_placement(cfg.rollout)
        _check_engine(cfg.rollout, task, cfg.env)
    except PluginError:
        raise
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    if not isinstance(cfg.env, dict):
        raise ConfigError(f"[env] must be a table of environment keyword arguments, got {cfg.env!r}")
    try:
        task.check_env_settings(cfg.env)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"env: {exc}") from None
    _check_built(cfg.task, cfg.env)
    opt = cfg.optimizer
    check_name(opt.name)
    if not isinstance(opt.options, dict):
        raise ConfigError(f"[optimizer.options] must be a table, got {opt.options!r}")
    check_options(opt.name, opt.options)
    if opt.popsize is not None:
        int_at_least("optimizer.popsize", opt.popsize, 2)
    for key in ("stdev_init", "center_init"):
        value = getattr(opt, key)
        if value is not None and positive(f"optimizer.{key}", value) > MAX_INIT:
            raise ConfigError(
                f"optimizer.{key} must be in (0, {MAX_INIT:g}], got {value!r} (wider starts only saturate "
                "every unit, and far wider ones overflow the network to NaN)"
            )
    n_weights = cfg.network.n_weights
    check_size(opt.name, n_weights, opt.popsize or default_popsize(n_weights))
    rollout = cfg.rollout
    int_at_least("rollout.max_steps", rollout.max_steps, 1)
    one_of("rollout.episode_seeds", rollout.episode_seeds, EPISODE_SEEDS)
    one_of("rollout.validation_seeds", rollout.validation_seeds, VALIDATION_SEEDS)


_BUILT: dict[tuple[str, int, str], tuple[int, int]] = {}
"""The observation and action sizes of each (task, its object, env settings) whose environment was
built and checked in this process."""


def env_sizes(name: str, env_settings: dict[str, Any]) -> tuple[int, int]:
    """The observation and action sizes of task ``name``'s environment under ``env_settings``: the
    task's declared ones where there are none, else those of the environment built with them (an
    ``[env]`` setting may add observations, as gymnasium's ``include_*_in_observation`` do)."""
    task = tasks.get(name)
    if not env_settings:
        return task.obs_dim, task.act_dim
    return _check_built(name, env_settings)


def _check_built(name: str, env_settings: dict[str, Any]) -> tuple[int, int]:
    """Build task ``name``'s environment with ``env_settings``, check its spaces against the task's
    declaration where no setting may change them (none given), and return their sizes; once per
    process: a grid's runs share a few of them, and each build costs milliseconds."""
    task = tasks.get(name)
    key = (name, id(task), json.dumps(env_settings, sort_keys=True, default=repr))
    if key in _BUILT:
        return _BUILT[key]
    try:
        env = task.make_env(**env_settings)
    except ConfigError:
        raise
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"env: {exc}") from None
    except OSError as exc:  # a plugin task's own files (models, assets), not a disk full of runs
        raise PluginError(f"{tasks.REGISTRY.describe(name)}: its environment cannot be built ({exc})") from None
    except Exception as exc:  # a setting the environment takes but cannot honour
        shown = ", ".join(f"{k} = {v!r}" for k, v in env_settings.items()) or "its defaults"
        raise ConfigError(
            f"env: task {name!r} cannot build its environment with {shown} ({type(exc).__name__}: {exc})"
        ) from None
    try:
        if not env_settings:
            tasks.check_spaces(name, env)
        sizes = _sizes(name, env)
    finally:
        env.close()
    _BUILT[key] = sizes
    return sizes


def _sizes(name: str, env: Any) -> tuple[int, int]:
    """The flat observation and action sizes of ``env``; PluginError naming task ``name`` where a
    space is not a flat vector, which the network cannot take."""
    shapes = (env.observation_space.shape, env.action_space.shape)
    if any(shape is None or len(shape) != 1 for shape in shapes):
        raise PluginError(
            f"{tasks.REGISTRY.describe(name)}: its environment's spaces have shapes {shapes[0]} and "
            f"{shapes[1]}; the network takes flat vectors"
        )
    return int(shapes[0][0]), int(shapes[1][0])


def _check_seed(seed: Any) -> None:
    if int_at_least("seed", seed, 0) > MAX_SEED:
        raise ConfigError(f"seed must be at most {MAX_SEED} (2**63 - 1: it is stored as a 64-bit integer), got {seed}")


ENGINES = ("mujoco", "warp")
ENGINE = ("engine", "device")
"""The settings that say what simulates the episodes: in a run's kernel record, not its fingerprint,
so that a resume may change them as it may change kernels (accepted, recorded)."""


def _check_engine(rollout: RolloutConfig, task: tasks.Task, env: dict[str, Any]) -> None:
    """ConfigError naming ``rollout.engine`` or ``rollout.device`` where the engine cannot serve the task."""
    one_of("rollout.engine", rollout.engine, ENGINES)
    from morphgen.rollout import warp_engine

    if rollout.device is not None:
        one_of("rollout.device", rollout.device, warp_engine.DEVICES)
    if rollout.engine == "mujoco":
        return
    if task.lockstep != warp_engine.SERVED:
        raise ConfigError(
            f"rollout.engine = 'warp' cannot run the task {task.name!r}: MuJoCo Warp steps MuJoCo models "
            "(walker2d, hopper, halfcheetah, swimmer, ant and body files of those)"
        )
    ground = [p.name for p in task.varied if p.name in warp_engine.PER_EPISODE]
    if ground:
        raise ConfigError(
            f"rollout.engine = 'warp' cannot vary {', '.join(ground)}: a height field is shared by every "
            "MuJoCo Warp world, and these draw one per episode; use rollout.engine = 'mujoco'"
        )
    warp_engine.check_installed()
    warp_engine.check_env(task.make_env(**env))
    warp_engine.check_device(rollout.device or "cpu")


@functools.cache
def _note_cpu_device() -> None:
    """Once a process: the warp engine's default device here is the CPU's."""
    print("note: rollout.engine = 'warp' runs on warp's CPU device here (no GPU): for testing", file=sys.stderr)


def _check_placement(rollout: RolloutConfig) -> None:
    backends.check(rollout.backend, rollout.workers, rollout.ray_address)
    if rollout.ray_address is not None and rollout.backend != "ray":
        raise ConfigError("rollout.ray_address is only used with rollout.backend = 'ray'")


def differences(a: RunConfig, b: RunConfig, ignore: tuple[str, ...] = ()) -> list[tuple[str, Any, Any]]:
    """Every dotted setting (``schedule.settings.gamma``, ...) whose value differs between ``a`` and
    ``b``, with both values; settings named in ``ignore`` (or under them) are left out."""
    flat_a, flat_b = flatten(a.to_dict()), flatten(b.to_dict())
    keys = sorted(set(flat_a) | set(flat_b))
    skip = tuple(ignore)
    return [
        (key, flat_a.get(key), flat_b.get(key))
        for key in keys
        if flat_a.get(key) != flat_b.get(key) and not any(key == i or key.startswith(f"{i}.") for i in skip)
    ]


def flatten(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested settings as dotted keys: ``{"rollout": {"max_steps": 5}}`` -> ``{"rollout.max_steps": 5}``."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict) and value:
            out.update(flatten(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _resolved(cfg: RunConfig) -> RunConfig:
    """``cfg`` (checked) with the per-task and computed defaults filled in and the schedule name canonical."""
    spaced = cfg.spaced  # resolved by check already
    generations = cfg.generations if cfg.generations is not None else spaced.generations
    settings = {**schedules.default_settings(cfg.schedule.name), **cfg.schedule.settings}
    if settings.get("horizon", 0) is None:
        settings["horizon"] = generations
    n = cfg.network.n_weights
    out = dataclasses.replace(
        cfg,
        generations=generations,
        schedule=ScheduleConfig(name=schedules.canonical(cfg.schedule.name), settings=settings),
        optimizer=dataclasses.replace(
            cfg.optimizer,
            popsize=cfg.optimizer.popsize or default_popsize(n),
            stdev_init=cfg.optimizer.stdev_init or spaced.stdev_init,
        ),
        space=cfg.space if cfg.space == "paper" else spaced.space_table(),
        train_box={p.name: list(p.train) for p in spaced.varied},
    )
    if out.rollout.engine == "mujoco" and out.rollout.device is not None:  # it runs on the CPU
        out = dataclasses.replace(out, rollout=dataclasses.replace(out.rollout, device=None))
    if out.rollout.engine == "warp" and out.rollout.device is None:
        from morphgen.rollout import warp_engine

        device = warp_engine.default_device()
        if device == "cpu":
            _note_cpu_device()
        out = dataclasses.replace(out, rollout=dataclasses.replace(out.rollout, device=device))
    object.__setattr__(out, "_spaced", spaced)  # the space resolved once, for every layer above
    return out


def __getattr__(name: str) -> Any:
    return globals()[renamed_attribute(__name__, name)]
