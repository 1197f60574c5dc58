"""MuJoCo models edited in memory with MjSpec, compiled once per (morphology, body settings) in a process.

Editing gymnasium's own XML through ``MjSpec`` and compiling it gives, at the default
morphology, a model bitwise equal to gymnasium's own load; writing XML back out does not.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable
from functools import lru_cache
from typing import Any

import mujoco
import numpy as np
from gymnasium.envs.mujoco.mujoco_env import expand_model_path

Body = tuple[tuple[str, Any], ...]
"""Settings that change the model itself (friction, start height), as sorted (name, value) pairs."""
SpecEditor = Callable[[mujoco.MjSpec, tuple[float, ...], dict[str, Any]], None]


KNOWN_WARNINGS = r"compiler attribute 'settotalmass' is deprecated"
"""What MuJoCo says of gymnasium's own models when they compile (half_cheetah.xml sets a total mass):
not the user's to act on, so not shown."""


def compile_quietly(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """``spec.compile()`` without ``KNOWN_WARNINGS``."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", KNOWN_WARNINGS, UserWarning)
        return spec.compile()


def reference(spec: mujoco.MjSpec) -> mujoco.MjModel:
    """``spec`` compiled as it stands, before an editor changes it: the frame ``stretch_limb`` reads."""
    return compile_quietly(spec.copy())


@lru_cache(maxsize=256)
def _compiled(xml_path: str, editor: SpecEditor, morphology: tuple[float, ...], body: Body) -> mujoco.MjModel:
    spec = mujoco.MjSpec.from_file(xml_path)
    editor(spec, morphology, dict(body))
    return compile_quietly(spec)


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


def limb_ends(model: mujoco.MjModel, geom: str) -> tuple[np.ndarray, np.ndarray]:
    """The (near, far) ends of a capsule-like limb geom's axis in its body's frame, in compiled
    ``model``: near is the end closer to the body's first joint (its origin if it has none)."""
    g = model.geom(geom)
    axis = np.zeros(3)
    mujoco.mju_rotVecQuat(axis, np.array([0.0, 0.0, 1.0]), g.quat)
    ends = (g.pos - g.size[1] * axis, g.pos + g.size[1] * axis)
    body = int(g.bodyid[0])
    pivot = model.jnt_pos[model.body_jntadr[body]] if model.body_jntnum[body] else np.zeros(3)
    near, far = sorted(ends, key=lambda end: float(np.linalg.norm(end - pivot)))
    return near, far


def stretch_limb(spec: mujoco.MjSpec, reference: mujoco.MjModel, geom: str, factor: float) -> np.ndarray:
    """Geom ``geom`` ``factor`` times as long along its axis, its near end fixed (``limb_ends`` in
    ``reference``, the unedited model), and what hangs from its far end moved with it: each child
    body and each other geom of its body nearer the far end than the near end. Returns how far
    the far end moved, in its body's frame."""
    near, far = limb_ends(reference, geom)
    shift = (factor - 1.0) * (far - near)
    if factor == 1.0:
        return shift
    edited = spec.geom(geom)
    if np.isnan(edited.fromto[0]):
        edited.pos = near + factor * (reference.geom(geom).pos - near)
        edited.size[1] *= factor
    else:
        start, end = edited.fromto[:3].copy(), edited.fromto[3:].copy()
        start_is_near = np.linalg.norm(start - near) <= np.linalg.norm(end - near)
        if start_is_near:
            edited.fromto[3:] = start + factor * (end - start)
        else:
            edited.fromto[:3] = end + factor * (start - end)
    body = reference.body(int(reference.geom(geom).bodyid[0])).name
    hanging = lambda pos: np.linalg.norm(pos - far) < np.linalg.norm(pos - near)  # noqa: E731
    for child in spec.body(body).bodies:
        if hanging(np.asarray(child.pos)):
            child.pos = child.pos + shift
    for other in spec.body(body).geoms:
        if other.name == geom:
            continue
        placed = np.isnan(other.fromto[0])
        centre = np.asarray(other.pos) if placed else (other.fromto[:3] + other.fromto[3:]) / 2
        if hanging(centre):
            if placed:
                other.pos = other.pos + shift
            else:
                other.fromto = other.fromto + np.tile(shift, 2)
    return shift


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
