"""Profiles: named sets of defaults for the settings a config leaves out.

``"gymnasium"`` is gymnasium's bodies and episodes; ``"authors"`` is what the paper's numbers were
produced with, read from the authors' code. A profile fills only what a config leaves out, so any
one of its settings can still be set alone.
"""

from __future__ import annotations

import math
from typing import Any

from morphgen import schedules, tasks

# What each profile of tasks.PROFILES sets beside the tasks' own settings (Task.profiles,
# Task.profile_settings), with the authors' file each comes from ("gymnasium" sets nothing of its
# own). A schedule entry applies only when that schedule is chosen.
SETTINGS: dict[str, dict[str, Any]] = {
    "authors": {
        "controller.hidden_activation": "identity",  # nn.py: no activation on the hidden layer
        "controller.output_bias_input": math.tanh(1.0),  # nn.py: the bias unit is tanh(ones)
        "rollout.validation_seeds": "zero",  # evo.py: every validation episode resets with seed 0
        "rollout.max_steps": 1001,  # evo.py, utils.py: the loop stops once s > nStep, after 1001 steps
        "schedule.incremental.order": "param2-fastest",  # utils.py: the grid's inner loop is parameter 2
        "schedule.bandit.reward_rule": "authors",  # evo.py: the mean includes the current f, ties win
    },
}


def schedule_defaults(profile: str, name: str) -> dict[str, Any]:
    """The settings schedule ``name`` takes under ``profile`` where a config sets none of them: its
    defaults, with what the profile sets for it (the authors' bandit's reward rule, say)."""
    prefix = f"schedule.{name}."
    own = {k.removeprefix(prefix): v for k, v in SETTINGS.get(profile, {}).items() if k.startswith(prefix)}
    return {**schedules.default_settings(name), **own}


def apply(data: dict[str, Any], task: tasks.Task | None) -> dict[str, Any]:
    """A copy of ``data`` with every setting its profile sets for ``task`` (the task ``data`` names;
    None if it names none) and ``data`` leaves out filled in."""
    out = {key: dict(value) if isinstance(value, dict) else value for key, value in data.items()}
    profile = data.get("profile", "gymnasium")
    if profile not in tasks.PROFILES:
        return out  # check() names the unknown profile
    schedule = out.get("schedule", {})
    try:
        name = schedules.canonical(schedule.get("name", "random")) if isinstance(schedule, dict) else None
    except ValueError:
        name = None  # check() names the unknown schedule
    own = dict(task.profile_settings.get(profile, {})) if task else {}
    for dotted, value in {**SETTINGS.get(profile, {}), **own}.items():
        section, *rest = dotted.split(".")
        if section == "schedule":
            if rest[0] != name:
                continue
            rest = rest[1:]
        node = out.setdefault(section, {})
        given = node.get("settings", {}) if section == "schedule" and isinstance(node, dict) else {}
        if isinstance(node, dict) and isinstance(given, dict) and rest[0] not in given:
            node.setdefault(rest[0], value)
    if task is not None and isinstance(out.get("env", {}), dict):
        out["env"] = {**task.profile_env(profile), **out.get("env", {})}
    return out
