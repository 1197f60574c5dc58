"""swimmer: gymnasium's Swimmer-v5 (MuJoCo) with its three segments' lengths as parameters.

``front`` (the torso), ``mid`` and ``back`` are the lengths of the swimmer's three capsules (1 m
each in gymnasium's model); ``mid`` and ``back`` are the default space. The front segment grows
forwards from the joint to the middle one, the middle and back ones backwards from their joints,
and the back segment's joint moves with the middle one's end. Masses follow (density 1000). The
swimmer floats in a viscous fluid without contacts, so its world parameter is the fluid's
``viscosity`` (gymnasium's 0.1), not friction or gravity. Episodes are gymnasium's (no termination).
"""

from __future__ import annotations

from typing import Any

import mujoco
from gymnasium.envs.mujoco.swimmer_v5 import SwimmerEnv
from gymnasium.utils import EzPickle

from morphgen.tasks.base import Morphology, Param, Task
from morphgen.tasks.mujoco_model import MorphologyModelMixin

SEGMENT0 = 1.0


def _capsules(spec: mujoco.MjSpec) -> list[Any]:
    """The torso's, the middle body's and the back body's capsules (the model names none of them)."""
    return [spec.body(name).geoms[0] for name in ("torso", "mid", "back")]


class MorphSwimmer(MorphologyModelMixin, SwimmerEnv):
    """Swimmer-v5 at a given (mid, back) morphology; gymnasium's env at the default."""

    def __init__(self, morphology: Morphology = None, profile: str = "gymnasium", **kwargs: Any):
        self.morphology = TASK.morphology(morphology)
        SwimmerEnv.__init__(self, **{**TASK.profile_env(profile), **kwargs})
        EzPickle.__init__(self, self.morphology.tolist(), profile, **kwargs)

    @staticmethod
    def _spec_editor(spec: mujoco.MjSpec, morphology: tuple[float, ...], body: dict[str, Any]) -> None:
        m = dict(zip(TASK.all_names, morphology, strict=True))
        front, mid, back = _capsules(spec)
        if m["front"] != SEGMENT0:
            front.fromto[0] = front.fromto[3] + m["front"]
        if m["mid"] != SEGMENT0:
            mid.fromto[3] = -m["mid"]
            spec.body("back").pos[0] = -m["mid"]
        if m["back"] != SEGMENT0:
            back.fromto[3] = -m["back"]
        spec.option.viscosity = m["viscosity"]


TASK = Task(
    name="swimmer",
    env_id="morphgen/Swimmer-v0",
    params=(
        *(
            Param(part, SEGMENT0, "m", train=(1.2, 1.7), outer=(1.0, 2.0), step=0.1, limits=(0.2, 4.0))
            for part in ("front", "mid", "back")
        ),
        Param("viscosity", 0.1, "Pa s", (0.05, 0.2), (0.025, 0.4), 0.025, (0.001, 10.0), role="world"),
    ),
    space=("mid", "back"),
    obs_dim=8,
    act_dim=2,
    env_factory=MorphSwimmer,
    lockstep="morphgen.tasks.mujoco_lockstep:MujocoLockstep",
    camera="track",
    stdev_init=0.1,
    generations=2000,
)

MorphSwimmer.task = TASK
