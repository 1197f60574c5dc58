"""ant: gymnasium's Ant-v5 (MuJoCo) with upper and lower leg segment extents as parameters.

The paper's ``upper_leg`` and ``lower_leg`` set all four legs: ``upper_leg`` is the x/y extent of
each ``*_leg_geom`` (the segment after the hip joint), ``lower_leg`` that of each ankle segment.
``upper_leg_k`` / ``lower_leg_k`` set leg k alone, k = 1..4 in gymnasium's order (the legs of
``hip_k`` and ``ankle_k``: front left, front right, back left, back right). ``torso`` is the torso
sphere's radius (0.25 m); the hip stubs and the legs move out with it, keeping their length. Masses
follow: MuJoCo computes each body's from its geoms' volume. World parameters: ``friction`` scales
every geom's sliding friction, and ``gravity`` is its pull in m/s^2.

The torso starts at gymnasium's 0.75, raised for a larger torso by its extra radius and for longer
legs by the larger of two extra depths the longest leg reaches: its tip once the ankle settles at
the far end (70 degrees) of its range, and the whole outstretched leg under the largest torso tilt
gymnasium's reset noise can give.

The torso's height is the free joint's own coordinate, so a world-frame reading would tell the
controller its leg length: an ant rests with its ankles at the near end (30 degrees) of their
range, so its standing height grows with the lower leg. By default (``height_obs = "relative"``)
``obs[0]`` and the healthy-height check read the height minus that growth,
``rest_raise(lower_leg)`` of the shortest lower leg, so a body resting on its legs reads the same
at every size and a fall is measured from its own standing height; ``"world"`` reads the world height (the authors').
The start is higher than the rest pose (clearance for the legs to settle), so right after a reset
the reading still differs by size until the legs take the weight.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.utils import EzPickle

from morphgen.core.checks import one_of, positive
from morphgen.tasks.base import Morphology, Param, Task
from morphgen.tasks.mujoco_model import MorphologyModelMixin, RelativeHeightMixin, apply_world, world_params

UPPER0, LOWER0, TORSO0 = 0.2, 0.4, 0.25
START0 = 0.75
ANKLE_MAX = math.radians(70.0)
ANKLE_REST = math.radians(30.0)
# Reset noise of +-0.1 on each quaternion component tilts the torso by at most this angle.
TILT_MAX = 2 * math.atan(math.hypot(0.1, 0.1) / 0.9)
HEIGHT_OBS = ("relative", "world")
LEGS = (
    ("aux_1", "left_leg_geom", "left_ankle_geom"),
    ("aux_2", "right_leg_geom", "right_ankle_geom"),
    ("aux_3", "back_leg_geom", "third_ankle_geom"),
    ("aux_4", "rightback_leg_geom", "fourth_ankle_geom"),
)


def torso_height(upper_leg: float, lower_leg: float, torso: float = TORSO0) -> float:
    """Initial torso z of an ant with four equal legs: see ``start_height``."""
    return start_height([(upper_leg, lower_leg)], torso)


def start_height(legs: list[tuple[float, float]], torso: float = TORSO0) -> float:
    """Initial torso z: 0.75 plus the extra radius of a larger torso and the largest extra drop of
    legs (upper, lower) longer than the default: the longest lower leg hanging, the longest leg tilted."""
    hanging = math.sin(ANKLE_MAX) * max(0.0, max(lower for _, lower in legs) - LOWER0)
    tilted = math.sin(TILT_MAX) * max(0.0, max(upper + lower - UPPER0 - LOWER0 for upper, lower in legs))
    return START0 + max(0.0, torso - TORSO0) + math.sqrt(2.0) * max(hanging, tilted)


def rest_raise(lower_leg: float) -> float:
    """How much higher than the default's a torso rests on lower legs of this extent (ankles at 30 degrees)."""
    return math.sqrt(2.0) * math.sin(ANKLE_REST) * (lower_leg - LOWER0)


def reach(upper_leg: float, lower_leg: float, torso: float = TORSO0) -> float:
    """How far the legs reach from the torso's centre: torso, hip, then the diagonal leg (1.38 m by default)."""
    return (0.25 + 0.28) * torso / TORSO0 + math.sqrt(2.0) * (upper_leg + lower_leg)


def legs_of(m: dict[str, float]) -> list[tuple[float, float]]:
    """(upper, lower) of legs 1..4 of a full morphology, by parameter name."""
    return [(m[f"upper_leg_{k}"], m[f"lower_leg_{k}"]) for k in range(1, 5)]


class MorphAnt(RelativeHeightMixin, MorphologyModelMixin, AntEnv):
    """Ant-v5 at a given (upper_leg, lower_leg) morphology; gymnasium's env at the default.

    ``start_height`` (default: ``torso_height`` of the morphology) sets the torso's initial z;
    ``height_obs`` is "relative" (default) or "world" (see the module docstring).
    """

    def __init__(self, morphology: Morphology = None, profile: str = "gymnasium", **kwargs: Any):
        self.morphology = TASK.morphology(morphology)
        settings = {**ENV_KWARGS, **TASK.profile_env(profile), **kwargs}
        start = settings.pop("start_height", None)
        m = dict(zip(TASK.all_names, self.morphology.tolist(), strict=True))
        legs = legs_of(m)
        start = start_height(legs, m["torso"]) if start is None else positive("env.start_height", start)
        relative = one_of("env.height_obs", settings.pop("height_obs", "relative"), HEIGHT_OBS) == "relative"
        self.body = (("start_height", start),)
        self.height_offset = rest_raise(min(leg[1] for leg in legs)) if relative else 0.0
        AntEnv.__init__(self, **settings)
        EzPickle.__init__(self, self.morphology.tolist(), profile, **kwargs)

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...], body: dict[str, Any]) -> None:
        m = dict(zip(TASK.all_names, morphology, strict=True))
        legs = legs_of(m)
        torso = m["torso"] / TORSO0
        spec.body("torso").pos[2] = body["start_height"]
        if torso != 1.0:
            spec.geom("torso_geom").size[0] *= torso
        for k, ((hip_body, leg_geom, ankle_geom), (upper, lower)) in enumerate(zip(LEGS, legs, strict=True), 1):
            if torso != 1.0:
                spec.geom(f"aux_{k}_geom").fromto[0:2] = spec.body(hip_body).pos[0:2] * (torso - 1.0)
                spec.geom(f"aux_{k}_geom").fromto[3:5] *= torso
                spec.body(hip_body).pos[0:2] *= torso
            spec.geom(leg_geom).fromto[3:5] *= upper / UPPER0
            ankle_body = spec.body(hip_body).first_body()
            ankle_body.pos[0:2] *= upper / UPPER0
            spec.geom(ankle_geom).fromto[3:5] *= lower / LOWER0
        longest = max(reach(upper, lower, m["torso"]) for upper, lower in legs)
        spec.camera("track").pos *= longest / reach(UPPER0, LOWER0)  # films it whole
        apply_world(spec, m)

    @property
    def is_healthy(self) -> bool:
        state = self.state_vector()
        min_z, max_z = self._healthy_z_range
        return bool(np.isfinite(state).all() and min_z <= state[2] - self.height_offset <= max_z)


TASK = Task(
    name="ant",
    env_id="morphgen/Ant-v0",
    params=(
        Param("upper_leg", UPPER0, "m", train=(0.5, 1.5), outer=(0.2, 1.9), step=0.1, limits=(0.05, 3.0)),
        Param("lower_leg", LOWER0, "m", train=(0.7, 1.7), outer=(0.4, 2.1), step=0.1, limits=(0.05, 3.0)),
        *(
            Param(f"{part}_{k}", default, "m", train, outer, 0.1, (0.05, 3.0), follows=part)
            for k in range(1, 5)
            for part, default, train, outer in (
                ("upper_leg", UPPER0, (0.5, 1.5), (0.2, 1.9)),
                ("lower_leg", LOWER0, (0.7, 1.7), (0.4, 2.1)),
            )
        ),
        Param("torso", TORSO0, "m", train=(0.2, 0.4), outer=(0.15, 0.5), step=0.05, limits=(0.05, 1.0)),
        *world_params(terrain=(((0.0, 0.1), (0.0, 0.2)), ((0.0, 0.5), (0.0, 1.0)))),
    ),
    space=("upper_leg", "lower_leg"),
    obs_dim=27,
    act_dim=8,
    own_settings=("start_height", "height_obs"),
    env_factory=MorphAnt,
    lockstep="morphgen.tasks.mujoco_lockstep:MujocoLockstep",
    camera="track",
    stdev_init=0.01,
    # Ants.zip: torso at z = 2 in every model file; ant_v4_modified.py: no contact cost without contact
    # forces in the observation, and the world-frame torso height in obs[0].
    profiles={"authors": {"start_height": 2.0, "contact_cost_weight": 0.0, "height_obs": "world"}},
)

MorphAnt.task = TASK

ENV_KWARGS: dict[str, object] = {
    "healthy_reward": 0.0,
    "healthy_z_range": (0.2, 5.0),
    "include_cfrc_ext_in_observation": False,
}
