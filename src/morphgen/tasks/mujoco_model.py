"""MuJoCo models edited in memory with MjSpec, compiled once per morphology in a process.

Editing gymnasium's own XML through ``MjSpec`` and compiling it gives, at the default
morphology, a model bitwise equal to gymnasium's own load; writing XML back out does not.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from functools import lru_cache

import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import expand_model_path

SpecEditor = Callable[[mujoco.MjSpec, tuple[float, ...]], None]


@lru_cache(maxsize=256)
def _compiled(xml_path: str, editor: SpecEditor, morphology: tuple[float, ...]) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(xml_path)
    editor(spec, morphology)
    return spec.compile()


def compiled_model(xml_file: str, editor: SpecEditor, morphology: np.ndarray) -> mujoco.MjModel:
    """A private copy of the model of ``xml_file`` edited to ``morphology`` (cached compile)."""
    key = tuple(float(v) for v in morphology)
    return copy.copy(_compiled(expand_model_path(xml_file), editor, key))


class MorphologyModelMixin:
    """Replaces ``MujocoEnv._initialize_simulation`` so the env simulates an edited model.

    The class using it defines ``_spec_editor`` as a static method and sets ``self.morphology``
    before MujocoEnv's constructor runs.
    """

    morphology: np.ndarray
    fullpath: str
    width: int
    height: int

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...]) -> None:
        raise NotImplementedError

    def _initialize_simulation(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        model = compiled_model(self.fullpath, type(self)._spec_editor, self.morphology)
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, self.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, self.height)
        return model, mujoco.MjData(model)
