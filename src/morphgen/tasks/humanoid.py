"""humanoid: gymnasium's Humanoid-v5 (MuJoCo) with its limbs' capsule lengths as parameters.

``thigh`` (0.34 m), ``shin`` (0.3 m), ``upper_arm`` and ``lower_arm`` (0.277 m) set both sides'
capsules (``*_thigh1``, ``*_shin1``, ``*_uarm1``, ``*_larm``); ``thigh_right`` ... ``lower_arm_left``
set one side's. Thigh and shin are the default space. Each capsule grows from its joint
(``stretch_limb``), and what hangs below it (the shin, the foot, the hand) moves with its end,
keeping its own offset. Masses follow: MuJoCo computes each body's from its geoms' volume.
World parameters: ``friction`` scales every geom's sliding friction, and ``gravity`` is its pull.

The torso starts so much higher (or lower) that the longer leg's foot is where gymnasium's is, and
the height the controller reads (``obs[0]``) and the healthy-height check (1.0 < z < 2.0) are
measured from that start (``height_offset``): no observation tells the controller how long its
legs are. For the same reason the task leaves out the observation's body inertias, body
velocities and contact forces (``include_cinert`` / ``cvel`` / ``cfrc_ext_in_observation``:
inertias tell the shape outright; env settings bring any of them back), 62 numbers in all.
Episodes are gymnasium's otherwise (an alive bonus of 5 per step, the contact cost).
"""

from __future__ import annotations

from typing import Any

import mujoco
from gymnasium.envs.mujoco.humanoid_v5 import HumanoidEnv
from gymnasium.utils import EzPickle

from morphgen.tasks.base import Morphology, Param, Task
from morphgen.tasks.mujoco_model import (
    MorphologyModelMixin,
    RelativeHeightMixin,
    apply_world,
    reference,
    stretch_limb,
    world_params,
)

LIMBS = {"thigh": ("thigh1", 0.34), "shin": ("shin1", 0.3), "upper_arm": ("uarm1", 0.277), "lower_arm": ("larm", 0.277)}
"""Each limb parameter: its capsule's name after ``right_`` / ``left_``, and its length in gymnasium's model."""
SIDES = ("right", "left")


def _geom(part: str, side: str) -> str:
    return f"{side}_{LIMBS[part][0]}"


def start_raise(m: dict[str, float]) -> float:
    """How much higher than gymnasium's the torso starts: the longer leg's extra length downwards
    (gymnasium's thigh and shin hang straight down, so their length is their depth)."""
    return max(m[f"thigh_{side}"] - LIMBS["thigh"][1] + m[f"shin_{side}"] - LIMBS["shin"][1] for side in SIDES)


class MorphHumanoid(RelativeHeightMixin, MorphologyModelMixin, HumanoidEnv):
    """Humanoid-v5 at a given (thigh, shin) morphology; gymnasium's env at the default."""

    def __init__(self, morphology: Morphology = None, profile: str = "gymnasium", **kwargs: Any):
        self.morphology = TASK.morphology(morphology)
        settings = {**ENV_KWARGS, **TASK.profile_env(profile), **kwargs}
        self.height_offset = start_raise(dict(zip(TASK.all_names, self.morphology.tolist(), strict=True)))
        HumanoidEnv.__init__(self, **settings)
        EzPickle.__init__(self, self.morphology.tolist(), profile, **kwargs)

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...], body: dict[str, Any]) -> None:
        m = dict(zip(TASK.all_names, morphology, strict=True))
        unedited = reference(spec)
        for part, (_, length) in LIMBS.items():
            for side in SIDES:
                stretch_limb(spec, unedited, _geom(part, side), m[f"{part}_{side}"] / length)
        spec.body("torso").pos[2] += start_raise(m)
        apply_world(spec, m)

    @property
    def is_healthy(self) -> bool:
        min_z, max_z = self._healthy_z_range
        return bool(min_z < self.data.qpos[2] - self.height_offset < max_z)


TASK = Task(
    name="humanoid",
    env_id="morphgen/Humanoid-v0",
    params=(
        Param("thigh", 0.34, "m", train=(0.4, 0.525), outer=(0.325, 0.6), step=0.025, limits=(0.1, 1.0)),
        Param("shin", 0.3, "m", train=(0.35, 0.475), outer=(0.275, 0.55), step=0.025, limits=(0.1, 1.0)),
        *(
            Param(f"{part}_{side}", length, "m", train, outer, 0.025, (0.1, 1.0), follows=part)
            for side in SIDES
            for part, length, train, outer in (
                ("thigh", 0.34, (0.4, 0.525), (0.325, 0.6)),
                ("shin", 0.3, (0.35, 0.475), (0.275, 0.55)),
            )
        ),
        *(
            Param(part, 0.277, "m", train=(0.25, 0.35), outer=(0.2, 0.4), step=0.025, limits=(0.08, 0.8))
            for part in ("upper_arm", "lower_arm")
        ),
        *(
            Param(f"{part}_{side}", 0.277, "m", (0.25, 0.35), (0.2, 0.4), 0.025, (0.08, 0.8), follows=part)
            for side in SIDES
            for part in ("upper_arm", "lower_arm")
        ),
        *world_params(terrain=(((0.0, 0.05), (0.0, 0.1)), ((0.0, 0.2), (0.0, 0.4)))),
    ),
    space=("thigh", "shin"),
    obs_dim=62,
    act_dim=17,
    env_factory=MorphHumanoid,
    lockstep="morphgen.tasks.mujoco_lockstep:MujocoLockstep",
    camera="track",
    stdev_init=0.1,
    generations=5000,
)

MorphHumanoid.task = TASK

ENV_KWARGS: dict[str, object] = {
    "include_cinert_in_observation": False,
    "include_cvel_in_observation": False,
    "include_cfrc_ext_in_observation": False,
}
