"""MuJoCo models edited in memory with MjSpec, compiled once per (morphology, body settings) in a process.

Editing gymnasium's own XML through ``MjSpec`` and compiling it gives, at the default
morphology, a model bitwise equal to gymnasium's own load; writing XML back out does not.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import expand_model_path

Body = tuple[tuple[str, Any], ...]
"""Settings that change the model itself (friction, start height), as sorted (name, value) pairs."""
SpecEditor = Callable[[mujoco.MjSpec, tuple[float, ...], dict[str, Any]], None]


@lru_cache(maxsize=256)
def _compiled(xml_path: str, editor: SpecEditor, morphology: tuple[float, ...], body: Body) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(xml_path)
    editor(spec, morphology, dict(body))
    return spec.compile()


def compiled_model(xml_file: str, editor: SpecEditor, morphology: np.ndarray, body: Body = ()) -> mujoco.MjModel:
    """A private copy of the model of ``xml_file`` edited to ``morphology`` and ``body`` (cached compile)."""
    key = tuple(float(v) for v in morphology)
    return copy.copy(_compiled(expand_model_path(xml_file), editor, key, body))


def scale_friction(spec: mujoco.MjSpec, scale: float) -> None:
    """Every geom's sliding friction times ``scale``: MuJoCo takes a contact's friction from its two
    geoms' (the larger), so every contact's friction scales with it, the ground's included."""
    if scale != 1.0:
        for geom in spec.geoms:
            geom.friction[0] *= scale


def set_gravity(spec: mujoco.MjSpec, gravity: float) -> None:
    """Gravity pulling down with ``gravity`` m/s^2 (gymnasium's models: 9.81)."""
    spec.option.gravity[2] = -gravity


class MorphologyModelMixin:
    """Replaces ``MujocoEnv._initialize_simulation`` so the env simulates an edited model.

    The class using it defines ``_spec_editor(spec, morphology, body)`` as a static method and
    sets ``self.morphology`` and ``self.body`` before MujocoEnv's constructor runs.
    """

    morphology: np.ndarray
    task: Any = None
    """The ``Task`` the class simulates (set on the class once the task exists), which names its
    bodies in errors; None: they are named by their bare morphology vectors."""
    body: Body = ()
    fullpath: str
    width: int
    height: int

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...], body: dict[str, Any]) -> None:
        raise NotImplementedError

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        model = compiled_model(self.fullpath, type(self)._spec_editor, self.morphology, self.body)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)
