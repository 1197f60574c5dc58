"""walker2d: gymnasium's Walker2d-v5 (MuJoCo) with thigh and shin capsule half-lengths as parameters.

The paper's ``thigh`` and ``shin`` set both legs; ``thigh_right`` / ``shin_right`` (gymnasium's
``thigh``, ``leg``, ``foot`` bodies) and ``thigh_left`` / ``shin_left`` set one leg each. ``foot`` is
both feet's capsule half-length (0.1 m): each foot grows forward from the heel under its shin, its
body moving with its tip and its ankle hinge staying at the heel, the shin's lower end. Each child
body moves to its new segment end and the torso starts so high that the longer leg's foot rests
just above the floor (torso z = 0.1 + 2 shin + 2 thigh + 0.2). Masses follow: MuJoCo computes each
body's from its geoms' volume (density 1000). World parameters: ``friction`` scales every geom's
sliding friction (``foot_friction`` first), and ``gravity`` is its pull in m/s^2. The ``rootz``
reference stays gymnasium's 1.25 at every size, as in the authors' model files, so the height
reading ``obs[0]`` and the fall check are relative to the body's own standing height: no
observation tells the controller how long its legs are.
"""

from __future__ import annotations

from typing import Any

import mujoco
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv
from gymnasium.utils import EzPickle

from morphgen.core.checks import positive
from morphgen.tasks.base import Morphology, Param, Task
from morphgen.tasks.mujoco_model import MorphologyModelMixin, apply_world, world_params

THIGH0, SHIN0, FOOT0 = 0.225, 0.25, 0.1
SIDES = (("", "right"), ("_left", "left"))
"""Each leg's suffix in gymnasium's model, and in the parameter names."""
FEET = ("foot_geom", "foot_left_geom")


def standing_height(thigh: float, shin: float) -> float:
    """From the feet to the top of the torso, standing straight (1.45 m at gymnasium's body)."""
    return 0.5 + 2 * (thigh + shin)


class MorphWalker2d(MorphologyModelMixin, Walker2dEnv):
    """Walker2d-v5 at a given (thigh, shin) morphology; gymnasium's env at the default.

    ``foot_friction`` (default: v5's 1.9) sets the sliding friction of both feet; the ``authors``
    profile uses 0.9, as the authors' model files do.
    """

    def __init__(self, morphology: Morphology = None, profile: str = "gymnasium", **kwargs: Any):
        self.morphology = TASK.morphology(morphology)
        settings = {**ENV_KWARGS, **TASK.profile_env(profile), **kwargs}
        friction = settings.pop("foot_friction", None)
        if friction is not None:
            self.body = (("foot_friction", positive("env.foot_friction", friction)),)
        Walker2dEnv.__init__(self, **settings)
        EzPickle.__init__(self, self.morphology.tolist(), profile, **kwargs)

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...], body: dict[str, Any]) -> None:
        m = dict(zip(TASK.all_names, morphology, strict=True))
        legs = {side: (m[f"thigh_{name}"], m[f"shin_{name}"]) for side, name in SIDES}
        lift = max(2 * (thigh - THIGH0) + 2 * (shin - SHIN0) for thigh, shin in legs.values())
        spec.body("torso").pos[2] += lift
        tallest = max(standing_height(*leg) for leg in legs.values())
        spec.camera("track").pos *= tallest / standing_height(THIGH0, SHIN0)  # films it whole
        for root in ("rootx", "rootz"):
            spec.joint(root).pos[2] -= lift
        foot = m["foot"] / FOOT0
        for side, (thigh, shin) in legs.items():
            d_thigh, d_shin = thigh - THIGH0, shin - SHIN0
            thigh_geom = spec.geom(f"thigh{side}_geom")
            thigh_geom.pos[2] *= thigh / THIGH0
            thigh_geom.size[1] *= thigh / THIGH0
            spec.body(f"leg{side}").pos[2] -= 2 * d_thigh + d_shin
            spec.joint(f"leg{side}_joint").pos[2] *= shin / SHIN0
            spec.geom(f"leg{side}_geom").size[1] *= shin / SHIN0
            spec.body(f"foot{side}").pos[2] -= d_shin
            if foot != 1.0:
                spec.body(f"foot{side}").pos[0] *= foot
                spec.joint(f"foot{side}_joint").pos[0] *= foot  # the ankle stays at the shin's end
                spec.geom(f"foot{side}_geom").pos[0] *= foot
                spec.geom(f"foot{side}_geom").size[1] *= foot
        if "foot_friction" in body:
            for foot_geom in FEET:
                spec.geom(foot_geom).friction[0] = body["foot_friction"]
        apply_world(spec, m)


TASK = Task(
    name="walker2d",
    env_id="morphgen/Walker2d-v0",
    params=(
        Param("thigh", THIGH0, "m", train=(0.3, 0.425), outer=(0.225, 0.5), step=0.025, limits=(0.05, 1.4)),
        Param("shin", SHIN0, "m", train=(0.4, 0.65), outer=(0.25, 0.8), step=0.05, limits=(0.05, 1.4)),
        *(
            Param(f"{part}_{name}", default, "m", train, outer, step, (0.05, 1.4), follows=part)
            for _, name in SIDES
            for part, default, train, outer, step in (
                ("thigh", THIGH0, (0.3, 0.425), (0.225, 0.5), 0.025),
                ("shin", SHIN0, (0.4, 0.65), (0.25, 0.8), 0.05),
            )
        ),
        Param("foot", FOOT0, "m", train=(0.075, 0.15), outer=(0.05, 0.2), step=0.025, limits=(0.02, 0.5)),
        *world_params(terrain=(((0.0, 0.05), (0.0, 0.1)), ((0.0, 0.25), (0.0, 0.5)))),
    ),
    space=("thigh", "shin"),
    obs_dim=17,
    act_dim=6,
    own_settings=("foot_friction",),
    env_factory=MorphWalker2d,
    lockstep="morphgen.tasks.mujoco_lockstep:MujocoLockstep",
    camera="track",
    stdev_init=0.1,
    profiles={"authors": {"foot_friction": 0.9}},  # Walkers.zip: friction="0.9 0.1 0.1" on every geom
    profile_settings={"authors": {"controller.hidden": 10}},  # walker.json: "NN-struc": [17, 10, 6, 1]
)

MorphWalker2d.task = TASK

ENV_KWARGS: dict[str, object] = {"healthy_reward": 0.0, "healthy_z_range": (0.8, 6.0)}
