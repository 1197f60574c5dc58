"""ant: gymnasium's Ant-v5 (MuJoCo) with upper and lower leg segment extents as parameters.

All four legs change together. ``upper_leg`` is the x/y extent of each ``*_leg_geom`` (the
segment after the hip joint), ``lower_leg`` that of each ankle segment. The torso starts at
gymnasium's 0.75, raised for longer legs by the larger of two extra depths a longer leg reaches:
its tip once the ankle settles at the far end (70 degrees) of its range, and the whole
outstretched leg under the largest torso tilt gymnasium's reset noise can give.
"""

from __future__ import annotations

import math

import mujoco
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.utils import EzPickle

from morphgen.tasks.base import Morphology, Param, Task
from morphgen.tasks.mujoco_model import MorphologyModelMixin

UPPER0, LOWER0 = 0.2, 0.4
ANKLE_MAX = math.radians(70.0)
# Reset noise of +-0.1 on each quaternion component tilts the torso by at most this angle.
TILT_MAX = 2 * math.atan(math.hypot(0.1, 0.1) / 0.9)
LEGS = (
    ("aux_1", "left_leg_geom", "left_ankle_geom"),
    ("aux_2", "right_leg_geom", "right_ankle_geom"),
    ("aux_3", "back_leg_geom", "third_ankle_geom"),
    ("aux_4", "rightback_leg_geom", "fourth_ankle_geom"),
)


def torso_height(upper_leg: float, lower_leg: float) -> float:
    """Initial torso z: 0.75 plus the largest extra drop of legs longer than the default."""
    hanging = math.sin(ANKLE_MAX) * max(0.0, lower_leg - LOWER0)
    tilted = math.sin(TILT_MAX) * max(0.0, upper_leg + lower_leg - UPPER0 - LOWER0)
    return 0.75 + math.sqrt(2.0) * max(hanging, tilted)


class MorphAnt(MorphologyModelMixin, AntEnv):
    """Ant-v5 at a given (upper_leg, lower_leg) morphology; gymnasium's env at the default."""

    def __init__(self, morphology: Morphology = None, **kwargs):
        self.morphology = TASK.morphology(morphology)
        kwargs = {**ENV_KWARGS, **kwargs}
        AntEnv.__init__(self, **kwargs)
        EzPickle.__init__(self, self.morphology.tolist(), **kwargs)

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...]) -> None:
        upper, lower = morphology
        spec.body("torso").pos[2] += torso_height(upper, lower) - torso_height(UPPER0, LOWER0)
        for hip_body, leg_geom, ankle_geom in LEGS:
            spec.geom(leg_geom).fromto[3:5] *= upper / UPPER0
            ankle_body = spec.body(hip_body).first_body()
            ankle_body.pos[0:2] *= upper / UPPER0
            spec.geom(ankle_geom).fromto[3:5] *= lower / LOWER0


TASK = Task(
    name="ant",
    env_id="morphgen/Ant-v0",
    params=(
        Param("upper_leg", UPPER0, "m", train=(0.5, 1.5), outer=(0.2, 1.9), step=0.1, limits=(0.05, 3.0)),
        Param("lower_leg", LOWER0, "m", train=(0.7, 1.7), outer=(0.4, 2.1), step=0.1, limits=(0.05, 3.0)),
    ),
    obs_dim=27,
    act_dim=8,
    env_factory=MorphAnt,
    stdev_init=0.01,
)

ENV_KWARGS: dict[str, object] = {
    "healthy_reward": 0.0,
    "healthy_z_range": (0.2, 5.0),
    "include_cfrc_ext_in_observation": False,
}
