"""halfcheetah: gymnasium's HalfCheetah-v5 (MuJoCo) with every leg segment's capsule half-length as a parameter.

``bthigh``, ``bshin``, ``bfoot`` (back leg: 0.145, 0.15, 0.094 m) and ``fthigh``, ``fshin``,
``ffoot`` (front leg: 0.133, 0.106, 0.07 m) are the half-lengths of gymnasium's geoms of those
names; the back and front thighs are the default space. Each segment grows from its joint
(``stretch_limb``), and the segments below it move with its far end. ``torso`` is the torso
capsule's half-length (0.5 m): the thighs and the head move out with its ends. The torso starts so
much higher (or lower) that the lower-hanging leg's foot is as far above the floor as at
gymnasium's body. The model sets its total mass (14 kg): a longer limb shifts mass, it adds none.
World parameters: ``friction`` scales every geom's sliding friction, and ``gravity`` is its pull
in m/s^2. Episodes are gymnasium's (no termination: a cheetah on its back runs to the cap).
"""

from __future__ import annotations

from typing import Any

import mujoco
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.utils import EzPickle

from morphgen.tasks.base import Morphology, Param, Task
from morphgen.tasks.mujoco_model import MorphologyModelMixin, apply_world, reference, stretch_limb, world_params

SEGMENTS = {"bthigh": 0.145, "bshin": 0.15, "bfoot": 0.094, "fthigh": 0.133, "fshin": 0.106, "ffoot": 0.07}
"""Each leg segment's geom (and body) name, and its capsule half-length in gymnasium's model."""
LEGS = (("bthigh", "bshin", "bfoot"), ("fthigh", "fshin", "ffoot"))
TORSO0 = 0.5


class MorphHalfCheetah(MorphologyModelMixin, HalfCheetahEnv):
    """HalfCheetah-v5 at a given (bthigh, fthigh) morphology; gymnasium's env at the default."""

    def __init__(self, morphology: Morphology = None, profile: str = "gymnasium", **kwargs: Any):
        self.morphology = TASK.morphology(morphology)
        HalfCheetahEnv.__init__(self, **{**TASK.profile_env(profile), **kwargs})
        EzPickle.__init__(self, self.morphology.tolist(), profile, **kwargs)

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...], body: dict[str, Any]) -> None:
        m = dict(zip(TASK.all_names, morphology, strict=True))
        unedited = reference(spec)
        heights = _feet_heights(unedited)
        lowest = [
            low + sum(stretch_limb(spec, unedited, part, m[part] / SEGMENTS[part])[2] for part in leg)
            for leg, low in zip(LEGS, heights, strict=True)
        ]
        spec.body("torso").pos[2] += min(heights) - min(lowest)
        torso = m["torso"] / TORSO0
        if torso != 1.0:
            spec.geom("torso").fromto = spec.geom("torso").fromto * torso
            for hip in ("bthigh", "fthigh"):
                spec.body(hip).pos[0] *= torso
            spec.geom("head").pos[0] += (torso - 1.0) * TORSO0
        spec.camera("track").pos[1] *= max(torso, 1.0)  # films it whole
        apply_world(spec, m)


def _feet_heights(model: mujoco.MjModel) -> list[float]:
    """How high above the floor each leg's foot (``LEGS`` order) reaches down in the built pose."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    heights = []
    for *_, foot in LEGS:
        g = model.geom(foot).id
        axis_z = data.geom_xmat[g].reshape(3, 3)[2, 2]
        heights.append(float(data.geom_xpos[g, 2] - model.geom_size[g, 1] * abs(axis_z) - model.geom_size[g, 0]))
    return heights


def _segment(part: str, default: float) -> Param:
    """A segment's parameter: the thighs on the default space's box (6 x 6 values inside 12 x 12,
    as walker2d's), the shins and feet from their own length to half as long again inside 0.5-2x."""
    if part in ("bthigh", "fthigh"):
        return Param(part, default, "m", train=(0.2, 0.325), outer=(0.125, 0.4), step=0.025, limits=(0.03, 0.8))
    train, outer = (default, 1.5 * default), (0.5 * default, 2 * default)
    return Param(part, default, "m", train, outer, 0.25 * default, limits=(0.02, 0.6))


TASK = Task(
    name="halfcheetah",
    env_id="morphgen/HalfCheetah-v0",
    params=(
        *(_segment(part, default) for part, default in SEGMENTS.items()),
        Param("torso", TORSO0, "m", train=(0.4, 0.7), outer=(0.3, 0.8), step=0.05, limits=(0.2, 1.5)),
        *world_params(terrain=(((0.0, 0.05), (0.0, 0.1)), ((0.0, 0.25), (0.0, 0.5)))),
    ),
    space=("bthigh", "fthigh"),
    obs_dim=17,
    act_dim=6,
    env_factory=MorphHalfCheetah,
    lockstep="morphgen.tasks.mujoco_lockstep:MujocoLockstep",
    camera="track",
    stdev_init=0.1,
    generations=3000,
)

MorphHalfCheetah.task = TASK
