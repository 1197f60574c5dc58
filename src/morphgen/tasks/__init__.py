"""The task registry: ``get(name)`` gives a Task; importing registers the gymnasium ids.

Adding a task is one new module defining ``TASK`` and its env class, plus one line in ``_TASKS``.
Modules load lazily, so registering costs no simulator import.
"""

from __future__ import annotations

import importlib

import gymnasium as gym

from morphgen.tasks.base import Morphology, Param, Task

MAX_EPISODE_STEPS = 1000

# name: (module, env class, gymnasium id)
_TASKS = {
    "bipedal": ("morphgen.tasks.bipedal", "MorphBipedalWalker", "morphgen/BipedalWalker-v0"),
    "walker2d": ("morphgen.tasks.walker2d", "MorphWalker2d", "morphgen/Walker2d-v0"),
    "ant": ("morphgen.tasks.ant", "MorphAnt", "morphgen/Ant-v0"),
}


def names() -> tuple[str, ...]:
    """Registered task names."""
    return tuple(_TASKS)


def get(name: str) -> Task:
    """The task called ``name``; ValueError listing the allowed names otherwise."""
    if name not in _TASKS:
        raise ValueError(f"unknown task {name!r}; allowed: {', '.join(_TASKS)}")
    return importlib.import_module(_TASKS[name][0]).TASK


for _module, _cls, _env_id in _TASKS.values():
    if _env_id not in gym.registry:
        gym.register(id=_env_id, entry_point=f"{_module}:{_cls}", max_episode_steps=MAX_EPISODE_STEPS)

__all__ = ["MAX_EPISODE_STEPS", "Morphology", "Param", "Task", "get", "names"]
