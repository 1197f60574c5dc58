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

from morphgen.tasks.base import Param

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


TERRAIN = ("terrain_roughness", "hill_height")
"""The MuJoCo tasks' ground parameters (``terrain_params``): flat at 0, the model's own floor."""
TERRAIN_CELLS = 160
"""Height-field samples per side: 0.5 m apart on a 80 m square."""
TERRAIN_CLEAR = (1.5, 3.0)
"""Within the first radius of the start the ground stays flat, beyond the second it has its full
height (a body starts on flat ground, never inside a hill)."""
TERRAIN_HILLS = 40
"""Hills per episode, at uniform places: smooth bumps ``(1 - d^2 / HILL_RADIUS^2)^2`` of the distance
d to their centre, nothing beyond it. Built from + - * / alone (and the ramp from sqrt), which IEEE
754 rounds the same on every CPU: numpy's exp has SIMD variants that differ in the last bit."""
HILL_RADIUS = 5.0
TERRAIN_STREAM = 0x7E44A1
"""Keys the terrain's generator beside the episode's reset seed: its own stream, so the reset's
noise is the flat ground's."""


def world_params(
    terrain: tuple[tuple[tuple[float, float], tuple[float, float]], tuple[tuple[float, float], tuple[float, float]]]
    | None = None,
    unit: str = "x gymnasium's",
) -> tuple[Param, ...]:
    """The MuJoCo tasks' world parameters: ``friction`` (a factor of every geom's sliding friction,
    ``unit`` naming whose), ``gravity`` (m/s^2) and, given their (train, outer) ranges, the ground's
    (``terrain_params``). ``apply_world`` applies them."""
    return (
        Param("friction", 1.0, unit, (0.5, 1.5), (0.25, 2.0), 0.25, (0.01, 10.0), role="world"),
        Param("gravity", 9.81, "m/s^2", (7.0, 12.0), (4.0, 15.0), 1.0, (0.1, 100.0), role="world"),
        *(terrain_params(*terrain) if terrain else ()),
    )


def apply_world(spec: mujoco.MjSpec, m: dict[str, float]) -> None:
    """The world parameters of ``world_params`` at their values in ``m`` (the ground where it has them)."""
    scale_friction(spec, m["friction"])
    set_gravity(spec, m["gravity"])
    if TERRAIN[0] in m:
        add_terrain(spec, m)


def terrain_params(
    roughness: tuple[tuple[float, float], tuple[float, float]], hills: tuple[tuple[float, float], tuple[float, float]]
) -> tuple[Param, Param]:
    """The two ground parameters with their (train, outer) ranges in m: ``terrain_roughness`` (each
    height sample up to that much above the floor, at random) and ``hill_height`` (smooth hills up
    to that high)."""
    return (
        Param("terrain_roughness", 0.0, "m", roughness[0], roughness[1], roughness[0][1] / 5, (0.0, 1.0), role="world"),
        Param("hill_height", 0.0, "m", hills[0], hills[1], hills[0][1] / 5, (0.0, 5.0), role="world"),
    )


def add_terrain(spec: mujoco.MjSpec, m: dict[str, float], floor: str = "floor") -> None:
    """The floor geom ``floor`` as a height field of its size where ``m`` asks for rough ground or
    hills (``TERRAIN``), its heights drawn at each reset (``terrain_heights``); nothing otherwise, so
    flat ground is the model itself."""
    roughness, hills = (m[name] for name in TERRAIN)
    if roughness == 0.0 and hills == 0.0:
        return
    geom = spec.geom(floor)
    half = float(min(geom.size[0], geom.size[1], 40.0))
    n = TERRAIN_CELLS
    spec.add_hfield(name="terrain", size=[half, half, roughness + hills, 0.1], nrow=n, ncol=n, userdata=[0.0] * n * n)
    geom.type = mujoco.mjtGeom.mjGEOM_HFIELD
    geom.hfieldname = "terrain"


def terrain_heights(rng: np.random.Generator, model: mujoco.MjModel, roughness: float, hills: float) -> np.ndarray:
    """One episode's ground (``model``'s height field "terrain"), as MuJoCo's normalised samples."""
    field = model.hfield("terrain")
    n, half = int(field.nrow[0]), float(field.size[0])
    axis = np.linspace(-half, half, n)
    rough = rng.uniform(0.0, roughness, (n, n)) if roughness else np.zeros((n, n))
    bumps = np.zeros((n, n))
    if hills:
        centres, heights = rng.uniform(-half, half, (TERRAIN_HILLS, 2)), rng.uniform(0.5, 1.0, TERRAIN_HILLS)
        spacing = axis[1] - axis[0]
        for (cx, cy), h in zip(centres, heights, strict=True):
            cols = slice(max(0, int((cx - HILL_RADIUS + half) / spacing)), int((cx + HILL_RADIUS + half) / spacing) + 2)
            rows = slice(max(0, int((cy - HILL_RADIUS + half) / spacing)), int((cy + HILL_RADIUS + half) / spacing) + 2)
            dx, dy = axis[cols] - cx, axis[rows] - cy
            inside = np.maximum(1.0 - (dy[:, None] * dy[:, None] + dx[None, :] * dx[None, :]) / HILL_RADIUS**2, 0.0)
            bumps[rows, cols] += h * (inside * inside)
        bumps = hills * np.minimum(bumps, 1.0)
    near, far = TERRAIN_CLEAR
    ramp = np.clip(
        (np.sqrt(axis[None, :] * axis[None, :] + axis[:, None] * axis[:, None]) - near) / (far - near), 0.0, 1.0
    )
    return (ramp * (rough + bumps) / (roughness + hills)).ravel()


def set_gravity(spec: mujoco.MjSpec, gravity: float) -> None:
    """Gravity pulling down with ``gravity`` m/s^2 (gymnasium's models: 9.81)."""
    spec.option.gravity[2] = -gravity


class RelativeHeightMixin:
    """For an env whose observation starts with the torso's world height (``qpos[2]``): that height
    less ``height_offset``, how much higher this body stands than gymnasium's, so the reading does
    not tell the controller its size. The class sets ``height_offset`` before the env's constructor."""

    height_offset: float = 0.0

    def _get_obs(self) -> np.ndarray:
        obs = super()._get_obs()  # type: ignore[misc]
        if self.height_offset and self._exclude_current_positions_from_observation:  # type: ignore[attr-defined]
            obs[0] -= self.height_offset
        return obs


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
        self._terrain_rng = np.random.default_rng()
        self._terrain = None  # (roughness, hills) where the model's floor is a height field it draws
        self._terrain_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_HFIELD, "terrain")
        if self._terrain_id >= 0:
            m = dict(zip(type(self).task.all_names, self.morphology.tolist(), strict=True))
            self._terrain = tuple(m[k] for k in TERRAIN)
        return model, mujoco.MjData(model)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """gymnasium's reset, on a new ground where the model has a height field: drawn from the reset
        seed (and, without one, the next draw of the last), so a seeded episode's ground is fixed."""
        if self._terrain is not None:
            if seed is not None:
                self._terrain_rng = np.random.default_rng([TERRAIN_STREAM, seed])
            self.model.hfield_data[:] = terrain_heights(self._terrain_rng, self.model, *self._terrain)
            for viewer in getattr(getattr(self, "mujoco_renderer", None), "_viewers", {}).values():
                viewer.make_context_current()  # a renderer holds the ground it drew last: give it this one
                mujoco.mjr_uploadHField(self.model, viewer.con, self._terrain_id)
        return super().reset(seed=seed, options=options)

    def robot_box(self) -> tuple[float, float, float, float] | None:
        """Where the robot stands in a picture ``render`` draws now: (left, top, right, bottom) in
        pixels, each robot geom's bounding sphere seen through the model camera the renderer films
        with (None for the free camera), so a filmstrip can frame the body whatever its size. It reads
        the positions ``render`` draws (those of the last step's kinematics) and changes nothing: an
        episode filmed is the episode scored."""
        renderer = getattr(self, "mujoco_renderer", None)
        cam = getattr(renderer, "camera_id", -1)
        if renderer is None or cam is None or cam < 0:
            return None
        robot = self.model.geom_bodyid > 0
        seen = (self.data.geom_xpos[robot] - self.data.cam_xpos[cam]) @ self.data.cam_xmat[cam].reshape(3, 3)
        depth = np.maximum(-seen[:, 2], 1e-6)  # a camera looks along its -z
        focal = renderer.height / 2 / np.tan(np.radians(self.model.cam_fovy[cam]) / 2)
        u = renderer.width / 2 + focal * seen[:, 0] / depth
        v = renderer.height / 2 - focal * seen[:, 1] / depth
        r = focal * self.model.geom_rbound[robot] / depth
        return float(np.min(u - r)), float(np.min(v - r)), float(np.max(u + r)), float(np.max(v + r))
