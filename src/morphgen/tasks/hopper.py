"""hopper: gymnasium's Hopper-v5 (MuJoCo) with its thigh and leg capsule half-lengths as parameters.

``thigh`` (0.225 m) and ``leg`` (0.25 m) are the capsule half-lengths of gymnasium's ``thigh_geom``
and ``leg_geom``, the default space, with walker2d's ranges (the hopper is walker2d's right leg);
``foot`` (0.195 m) is the foot capsule's, growing from the heel; ``torso`` (0.2 m) is the torso
capsule's, growing upwards from the hip. Each segment grows from its upper end (``stretch_limb``):
the knee and the foot move with the end they hang from. The torso starts so much higher that
the foot rests where it does at gymnasium's body, and the ``rootz`` reference stays 1.25, so the
height reading ``obs[0]`` and the healthy-height check (z > 0.7) are relative to the body's own
standing height. World parameters: ``friction`` scales every geom's sliding friction, and
``gravity`` is its pull in m/s^2. Episodes are gymnasium's (an alive bonus of 1 per step).
"""

from __future__ import annotations

from typing import Any

import mujoco
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from gymnasium.utils import EzPickle

from morphgen.tasks.base import Morphology, Param, Task
from morphgen.tasks.mujoco_model import MorphologyModelMixin, apply_world, reference, stretch_limb, world_params

THIGH0, LEG0, FOOT0, TORSO0 = 0.225, 0.25, 0.195, 0.2
START0 = 1.25


class MorphHopper(MorphologyModelMixin, HopperEnv):
    """Hopper-v5 at a given (thigh, leg) morphology; gymnasium's env at the default."""

    def __init__(self, morphology: Morphology = None, profile: str = "gymnasium", **kwargs: Any):
        self.morphology = TASK.morphology(morphology)
        HopperEnv.__init__(self, **{**TASK.profile_env(profile), **kwargs})
        EzPickle.__init__(self, self.morphology.tolist(), profile, **kwargs)

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...], body: dict[str, Any]) -> None:
        m = dict(zip(TASK.all_names, morphology, strict=True))
        unedited = reference(spec)
        stretch_limb(spec, unedited, "torso_geom", m["torso"] / TORSO0)
        drop = stretch_limb(spec, unedited, "thigh_geom", m["thigh"] / THIGH0)[2]
        drop += stretch_limb(spec, unedited, "leg_geom", m["leg"] / LEG0)[2]
        stretch_limb(spec, unedited, "foot_geom", m["foot"] / FOOT0)
        spec.body("torso").pos[2] -= drop
        for root in ("rootx", "rootz"):
            spec.joint(root).pos[2] += drop
        tall = START0 - drop + 2 * (m["torso"] - TORSO0)
        spec.camera("track").pos *= max(tall, 0.5) / START0  # films it whole; gymnasium's camera at the default
        apply_world(spec, m)


TASK = Task(
    name="hopper",
    env_id="morphgen/Hopper-v0",
    params=(
        Param("thigh", THIGH0, "m", train=(0.3, 0.425), outer=(0.225, 0.5), step=0.025, limits=(0.05, 1.4)),
        Param("leg", LEG0, "m", train=(0.4, 0.65), outer=(0.25, 0.8), step=0.05, limits=(0.05, 1.4)),
        Param("foot", FOOT0, "m", train=(0.15, 0.3), outer=(0.1, 0.35), step=0.05, limits=(0.07, 0.6)),
        Param("torso", TORSO0, "m", train=(0.15, 0.3), outer=(0.1, 0.4), step=0.05, limits=(0.05, 0.8)),
        *world_params(terrain=(((0.0, 0.05), (0.0, 0.1)), ((0.0, 0.25), (0.0, 0.5)))),
    ),
    space=("thigh", "leg"),
    obs_dim=11,
    act_dim=3,
    env_factory=MorphHopper,
    lockstep="morphgen.tasks.mujoco_lockstep:MujocoLockstep",
    camera="track",
    stdev_init=0.1,
    generations=3000,
)

MorphHopper.task = TASK
