"""Live tracking: a run's settings and, per generation, its numbers sent to a tracker the user
already watches (MLflow's file store, TensorBoard's event files), optionally and never in the way.

Tracking is not a run setting: it never enters ``config.json`` or ``experiment.json``, never
changes a number or a file of the run, and a tracker that fails (a full disk, a server gone) is
reported once on stderr and dropped while the run goes on. ``[tracking]`` in a config file or a
spec, ``--track`` on the command line, or ``train(track=...)`` turns it on.

Adding a tracker is one module defining a class built as ``cls(settings, run, start)`` with the
methods of ``Tracker`` and ``register(name, "module:Class")``; installed packages add theirs
through the ``morphgen.trackers`` entry-point group.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import math
import sys
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Protocol

from morphgen.core.registry import Registry, check_call, check_methods
from morphgen.errors import ConfigError, PluginError

KEYS = ("tracker", "uri", "experiment")
"""What ``[tracking]`` takes: which tracker, where it keeps what it is sent (MLflow: a tracking URI
or a directory; default ``MLFLOW_TRACKING_URI``, else ``./mlruns``), and the group its runs go in
(MLflow's experiment; default the spec's name, or "morphgen" for a run trained alone)."""

STATUSES = ("FINISHED", "FAILED", "KILLED")
"""How a tracked run ends: trained to its length, failed, or stopped (Ctrl-C, SIGTERM; resumable)."""

# method: how a run calls it (arguments after self, keywords), as the error shows it
_CALLS = {
    "params": ((None,), {}, "params(settings)"),
    "log": ((0, None), {}, "log(generation, metrics)"),
    "close": (("FINISHED",), {}, "close(status)"),
}


def _check_tracker(name: str, cls: Any) -> None:
    """PluginError naming the tracker if it cannot be built as ``cls(settings, run, start)``, lacks a
    method of the ``Tracker`` protocol (``attach`` too where it ``holds_files``) or takes other arguments."""
    what, protocol = REGISTRY.describe(name), "morphgen.tracking.Tracker"
    check_call(what, cls, "cls(settings, run, start)", (None, None, 0), protocol=protocol)
    holds = getattr(cls, "holds_files", None)
    if not isinstance(holds, bool):
        raise PluginError(f"{what} must say whether it keeps files: a class attribute holds_files = True or False")
    calls = {**_CALLS, "attach": ((None,), {}, "attach(path)")} if holds else _CALLS
    check_methods(what, cls, calls, protocol)


REGISTRY = Registry(
    "tracker",
    "morphgen.trackers",
    {
        "mlflow": "morphgen.tracking.mlflow_store:MlflowTracker",
        "tensorboard": "morphgen.tracking.tensorboard_events:TensorboardTracker",
    },
    check=_check_tracker,
)
register = REGISTRY.register

# tracker: (the module it needs, the extra that installs it)
_NEEDS = {"mlflow": ("mlflow", "mlflow"), "tensorboard": ("tensorboard", "tensorboard")}


@dataclasses.dataclass(frozen=True)
class Settings:
    """A checked ``[tracking]`` table."""

    tracker: str
    uri: str | None = None
    experiment: str | None = None

    def to_dict(self) -> dict[str, str]:
        return {k: v for k, v in dataclasses.asdict(self).items() if v is not None}


@dataclasses.dataclass(frozen=True)
class RunInfo:
    """What a tracker is told of the run it follows: its directory, its name in the tracker, the
    group it is compared in (an experiment's runs share one) and its tags (task, variant, seed...)."""

    path: Path
    name: str
    group: str
    tags: Mapping[str, str]


@dataclasses.dataclass(frozen=True)
class Tracked:
    """Tracking as a launcher asks it of one run: the settings, and the run's name, group and tags in
    the tracker (each None: the run directory's name, "morphgen", and the run's task, schedule and
    seed beside them). The settings' ``experiment`` names the group over the launcher's."""

    settings: Settings
    name: str | None = None
    group: str | None = None
    tags: Mapping[str, str] = dataclasses.field(default_factory=dict)

    @property
    def group_name(self) -> str:
        """The group its runs go in: the settings' ``experiment``, else the launcher's, else "morphgen"."""
        return self.settings.experiment or self.group or "morphgen"

    def info(self, path: Path, task: str, schedule: str, seed: int) -> RunInfo:
        tags = {"task": task, "schedule": schedule, "seed": str(seed), **self.tags}
        return RunInfo(path, self.name or path.name, self.group_name, tags)


class Tracker(Protocol):
    """One tracked run, built as ``cls(settings, run, start)`` (``start``: the first generation it will
    log, those before it done; 0: a new run, else the tracker's run of the same directory continued
    where it has one). ``log`` takes a generation as ``generations.csv`` numbers it (from 0).

    ``holds_files``: whether the tracker keeps files (MLflow's artifacts) and so has ``attach``;
    where not, the final scores are logged as numbers only and the report is not attached."""

    holds_files: bool

    def params(self, settings: Mapping[str, str]) -> None: ...

    def log(self, generation: int, metrics: Mapping[str, float]) -> None: ...

    def attach(self, path: Path) -> None: ...

    def close(self, status: str) -> None: ...


def names() -> tuple[str, ...]:
    return REGISTRY.names()


def settings(value: Any, where: str = "tracking") -> Settings | None:
    """``value`` (None, a tracker's name, a ``[tracking]`` table or Settings) checked: ConfigError
    naming the key and the allowed values, or the extra to install, PluginError naming a tracker
    that breaks the contract, before any work."""
    if value is None or isinstance(value, Settings):
        return value
    table = {"tracker": value} if isinstance(value, str) else value
    if not isinstance(table, dict):
        raise ConfigError(f"{where} must be a tracker's name ({', '.join(names())}) or a table, got {value!r}")
    for key in table:
        if key not in KEYS:
            raise ConfigError(f"unknown key {key!r} in [{where}]; allowed: {', '.join(KEYS)}")
    if "tracker" not in table:
        raise ConfigError(f"{where}.tracker is required: {', '.join(names())}")
    for key, text in table.items():
        if not isinstance(text, str) or not text.strip():
            raise ConfigError(f"{where}.{key} must be a non-empty string, got {text!r}")
    name = REGISTRY.canonical(table["tracker"])
    REGISTRY.load(name)  # a plugin that cannot keep the contract is named now, not once the run is under way
    module, extra = _NEEDS.get(name, (None, None))
    if module is not None and importlib.util.find_spec(module) is None:
        raise ConfigError(f"tracking with {name} needs its extra: pip install 'morphgen[{extra}]'")
    return Settings(name, table.get("uri"), table.get("experiment"))


def tracked(value: Any, where: str = "track") -> Tracked | None:
    """``train``'s ``track``: anything ``settings`` takes, or a launcher's Tracked, checked."""
    if value is None or isinstance(value, Tracked):
        return value
    return Tracked(settings(value, where))


def holds_files(settings: Settings) -> bool:
    """Whether ``settings``' tracker keeps files (the final scores' table, the report)."""
    return bool(REGISTRY.load(settings.tracker).holds_files)


def split(data: dict[str, Any], where: str) -> tuple[dict[str, Any], Settings | None]:
    """A config's settings without their ``[tracking]`` table, and that table checked."""
    rest = {k: v for k, v in data.items() if k != "tracking"}
    return rest, settings(data.get("tracking"), f"{where}: tracking" if where else "tracking")


class Guarded:
    """A tracker that never stops the run: its first failure (starting included) is reported once on
    stderr, then it is dropped and the run goes on untracked."""

    def __init__(self, settings: Settings, run: RunInfo, start: int):
        self.settings, self.run = settings, run
        self._tracker: Tracker | None = None
        self._tracker = self._guard(lambda: REGISTRY.load(settings.tracker)(settings, run, start))

    @property
    def alive(self) -> bool:
        return self._tracker is not None

    @property
    def holds_files(self) -> bool:
        return self._tracker is not None and bool(self._tracker.holds_files)

    def params(self, settings: Mapping[str, Any]) -> None:
        if self._tracker is not None:
            self._guard(lambda: self._tracker.params({k: _text(v) for k, v in settings.items()}))

    def log(self, generation: int, metrics: Mapping[str, float]) -> None:
        finite = {k: float(v) for k, v in metrics.items() if v is not None and math.isfinite(v)}
        if self._tracker is not None:
            self._guard(lambda: self._tracker.log(generation, finite))

    def attach(self, path: Path) -> None:
        if self.holds_files:
            self._guard(lambda: self._tracker.attach(path))

    def close(self, status: str) -> None:
        if status not in STATUSES:
            raise ValueError(f"status must be one of {', '.join(STATUSES)}, got {status!r}")
        if self._tracker is not None:
            self._guard(lambda: self._tracker.close(status))
        self._tracker = None

    def _guard(self, action: Callable[[], Any]) -> Any:
        try:
            return action()
        except Exception as exc:  # a tracker's failure is never the run's
            self._tracker = None
            print(
                f"morphgen: tracking {self.run.name} with {self.settings.tracker} failed ({type(exc).__name__}: "
                f"{exc}); the run goes on untracked",
                file=sys.stderr,
                flush=True,
            )
            return None


def _text(value: Any) -> str:
    return value if isinstance(value, str) else repr(value) if isinstance(value, float) else str(value)


def generation_metrics(row: Mapping[str, Any], generalists: int) -> dict[str, float]:
    """A generation's numbers as a tracker gets them: f, best f, G's size, the schedule's morphology
    (one ``morphology/<parameter>`` each) and env-steps/s, from its ``generations.csv`` row."""
    out = {"f": row["f"], "best_f": row["best_f"], "generalists": generalists}
    out.update({f"morphology/{k[2:]}": v for k, v in row.items() if k.startswith("m_")})
    if row.get("wall_s"):
        out["env_steps_per_s"] = row["env_steps"] / row["wall_s"]
    return out
