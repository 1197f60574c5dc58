"""The task registry: ``get(name)`` gives a Task; importing registers the built-ins' gymnasium ids.

A task is a ``Task`` object (``tasks.base``) in an importable module: ``register(name,
"module:TASK")`` adds one (installed packages: the ``morphgen.tasks`` entry-point group). Modules
load lazily, so registering costs no simulator import. The entry point travels with every batch
of episodes, so a user's task runs in worker processes and Ray tasks too.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from typing import Any

import gymnasium as gym

from morphgen.core.registry import Registry, check_call, load_entry
from morphgen.errors import ConfigError, PluginError
from morphgen.tasks.base import PROFILES, RENDERERS, Morphology, Param, Task
from morphgen.tasks.stepping import check_stepper

MAX_EPISODE_STEPS = 1000
BODY_FILE_SUFFIX = ".toml"
"""What a task setting that names a body file ends with (``is_body_file``)."""

_BUILTINS = {
    "bipedal": "morphgen.tasks.bipedal:TASK",
    "walker2d": "morphgen.tasks.walker2d:TASK",
    "ant": "morphgen.tasks.ant:TASK",
    "hopper": "morphgen.tasks.hopper:TASK",
    "halfcheetah": "morphgen.tasks.halfcheetah:TASK",
    "swimmer": "morphgen.tasks.swimmer:TASK",
    "humanoid": "morphgen.tasks.humanoid:TASK",
}
_GYM_IDS = {
    "morphgen/BipedalWalker-v0": "morphgen.tasks.bipedal:MorphBipedalWalker",
    "morphgen/Walker2d-v0": "morphgen.tasks.walker2d:MorphWalker2d",
    "morphgen/Ant-v0": "morphgen.tasks.ant:MorphAnt",
    "morphgen/Hopper-v0": "morphgen.tasks.hopper:MorphHopper",
    "morphgen/HalfCheetah-v0": "morphgen.tasks.halfcheetah:MorphHalfCheetah",
    "morphgen/Swimmer-v0": "morphgen.tasks.swimmer:MorphSwimmer",
    "morphgen/Humanoid-v0": "morphgen.tasks.humanoid:MorphHumanoid",
}


def _check_task(name: str, task: Any) -> None:
    """PluginError naming the task if it is not a ``Task`` called ``name`` whose environment factory and
    lockstep take the calls morphgen makes."""
    what = REGISTRY.describe(name)
    if not isinstance(task, Task):
        raise PluginError(f"{what} is a {type(task).__name__}, not a morphgen.tasks.Task")
    if task.name != name:
        raise PluginError(f"{what} is registered as {name!r} but calls itself {task.name!r}")
    if task.renderer not in RENDERERS:
        raise PluginError(f"{what} declares renderer {task.renderer!r}; allowed: {', '.join(RENDERERS)}")
    check_call(what, task.env_factory, "env_factory(morphology=m, **env)", kwargs={"morphology": None})
    if task.lockstep is not None:
        check_stepper(what, load_entry(task.lockstep) if isinstance(task.lockstep, str) else task.lockstep)


def _load_body_file(entry: str) -> Task:
    from morphgen.tasks import body_file

    return body_file.from_entry(entry)


REGISTRY = Registry("task", "morphgen.tasks", _BUILTINS, check=_check_task, files=(BODY_FILE_SUFFIX, _load_body_file))


def register(name: str, target: str) -> Any:
    """Add task ``name``: ``register("hopper", "mypkg.hopper:TASK")``, the entry point of a ``Task``
    whose ``name`` is ``name`` (by entry point, so that worker processes find it too)."""
    return REGISTRY.register(name, target)


def names() -> tuple[str, ...]:
    """Registered task names."""
    return REGISTRY.names()


def check_spaces(name: str, env: Any) -> None:
    """PluginError naming task ``name`` if ``env``'s spaces are not the ``obs_dim`` and ``act_dim`` it declares."""
    task = get(name)
    shapes = (env.observation_space.shape, env.action_space.shape)
    if shapes != ((task.obs_dim,), (task.act_dim,)):
        raise PluginError(
            f"{REGISTRY.describe(name)} declares obs_dim {task.obs_dim} and act_dim {task.act_dim}, "
            f"but its environment's spaces have shapes {shapes[0]} and {shapes[1]}"
        )


def get(name: str) -> Task:
    """The task called ``name``; ConfigError (a ValueError) listing the allowed names otherwise."""
    return REGISTRY.load(name)


def spaced(name: str, space: Any = "paper", train_box: dict[str, Any] | None = None) -> Task:
    """Task ``name`` varying ``space`` (a run's ``[space]``), ``train_box`` laid over its training
    ranges: the task every set, schedule and table of a run is built from. Where the space gives a
    parameter's ``train`` range, ``train_box`` may only narrow it (ConfigError naming both)."""
    task = get(name).with_space(space)
    for key, bounds in (train_box or {}).items():
        given = space.get(key) if isinstance(space, dict) else None
        if not isinstance(given, dict) or "train" not in given or key not in task.param_names:
            continue
        (lo, hi), (glo, ghi) = task.varied[task.param_names.index(key)].train, bounds
        if isinstance(glo, int | float) and isinstance(ghi, int | float) and not lo <= glo < ghi <= hi:
            raise ConfigError(
                f"train_box.{key} {list(bounds)} is not inside space.{key}.train {[lo, hi]}: train_box narrows "
                "a training range the space gives, never widens it; change one of them"
            )
    return task.with_train_box(train_box or {})


def is_body_file(task: Any) -> bool:
    """Whether a task setting names a body file (``tasks.body_file``) rather than a registered task."""
    return isinstance(task, str | os.PathLike) and os.fspath(task).endswith(BODY_FILE_SUFFIX)


def with_body(settings: Mapping[str, Any]) -> dict[str, Any]:
    """``settings`` with a body file's task registered (``task`` a body file's path, or a run's
    ``body``): ``task`` its name, ``body`` its file and digest (``tasks.body_file.resolved``). Settings
    of a registered task come back as they are, and load no simulator."""
    settings = dict(settings)
    if not settings.get("body") and not is_body_file(settings.get("task")):
        return settings
    from morphgen.tasks import body_file

    return body_file.resolved(settings)


def named(settings: Mapping[str, Any]) -> tuple[dict[str, Any], Task | None]:
    """``settings`` with a body file's task registered (``with_body``), and the task they name
    (``bipedal`` if none; None if no task has that name, for the plan's check to name)."""
    settings = with_body(settings)
    try:
        return settings, get(settings.get("task", "bipedal"))
    except ValueError:
        return settings, None


def of_run(settings: Mapping[str, Any]) -> Task:
    """The task a run's settings describe (``config.json``'s, a spec's): ``spaced`` over their space
    and training box, a body file's task registered from the run's own copy. The one reading of
    those keys, for the layers that hold settings as a dict."""
    settings = with_body(settings)
    return spaced(settings["task"], settings.get("space", "paper"), settings.get("train_box", {}))


for _env_id, _entry in _GYM_IDS.items():
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=_entry, max_episode_steps=MAX_EPISODE_STEPS)

__all__ = [
    "MAX_EPISODE_STEPS",
    "PROFILES",
    "Morphology",
    "Param",
    "Task",
    "get",
    "is_body_file",
    "named",
    "names",
    "of_run",
    "register",
    "spaced",
    "with_body",
]
