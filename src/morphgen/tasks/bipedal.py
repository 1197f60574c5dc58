"""bipedal: gymnasium's BipedalWalker (Box2D) with leg width and leg height as parameters.

gymnasium builds the legs from module constants; here each instance owns its leg fixtures, so
walkers of many morphologies can live in one process. Hull, hip offset (LEG_DOWN), motors,
terrain, lidar and reward are gymnasium's own.
"""

from __future__ import annotations

import Box2D
import numpy as np
from Box2D.b2 import fixtureDef, polygonShape, revoluteJointDef
from gymnasium.envs.box2d import bipedal_walker as gbw
from gymnasium.utils import EzPickle

from morphgen.tasks.base import Morphology, Param, Task


class _LidarCallback(Box2D.b2.rayCastCallback):
    def ReportFixture(self, fixture, point, normal, fraction):
        if (fixture.filterData.categoryBits & 1) == 0:
            return -1
        self.p2 = point
        self.fraction = fraction
        return fraction


class MorphBipedalWalker(gbw.BipedalWalker):
    """BipedalWalker whose legs are ``leg_width`` x ``leg_height`` pixels (before /SCALE)."""

    def __init__(self, morphology: Morphology = None, render_mode: str | None = None, hardcore: bool = False):
        self.morphology = TASK.morphology(morphology)
        super().__init__(render_mode=render_mode, hardcore=hardcore)
        EzPickle.__init__(self, self.morphology.tolist(), render_mode, hardcore)
        width, height = self.morphology
        self.leg_w, self.leg_h = width / gbw.SCALE, height / gbw.SCALE
        self._leg_fd = fixtureDef(
            shape=polygonShape(box=(self.leg_w / 2, self.leg_h / 2)),
            density=1.0,
            restitution=0.0,
            categoryBits=0x0020,
            maskBits=0x001,
        )
        self._lower_fd = fixtureDef(
            shape=polygonShape(box=(0.8 * self.leg_w / 2, self.leg_h / 2)),
            density=1.0,
            restitution=0.0,
            categoryBits=0x0020,
            maskBits=0x001,
        )

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super(gbw.BipedalWalker, self).reset(seed=seed)
        self._destroy()
        # A fresh world per episode: a reused b2World keeps broad-phase state that makes an
        # episode depend on the episodes before it.
        self.world = Box2D.b2World()
        self.world.contactListener_bug_workaround = gbw.ContactDetector(self)
        self.world.contactListener = self.world.contactListener_bug_workaround
        self.game_over = False
        self.prev_shaping = None
        self.scroll = 0.0
        self.lidar_render = 0

        self._generate_terrain(self.hardcore)
        self._generate_clouds()

        leg_h, leg_down = self.leg_h, gbw.LEG_DOWN
        init_x = gbw.TERRAIN_STEP * gbw.TERRAIN_STARTPAD / 2
        init_y = gbw.TERRAIN_HEIGHT + 2 * leg_h
        self.hull = self.world.CreateDynamicBody(position=(init_x, init_y), fixtures=gbw.HULL_FD)
        self.hull.color1 = (127, 51, 229)
        self.hull.color2 = (76, 76, 127)
        self.hull.ApplyForceToCenter((self.np_random.uniform(-gbw.INITIAL_RANDOM, gbw.INITIAL_RANDOM), 0), True)

        self.legs = []
        self.joints = []
        for i in [-1, +1]:
            leg = self.world.CreateDynamicBody(
                position=(init_x, init_y - leg_h / 2 - leg_down), angle=(i * 0.05), fixtures=self._leg_fd
            )
            leg.color1 = (153 - i * 25, 76 - i * 25, 127 - i * 25)
            leg.color2 = (102 - i * 25, 51 - i * 25, 76 - i * 25)
            hip = revoluteJointDef(
                bodyA=self.hull,
                bodyB=leg,
                localAnchorA=(0, leg_down),
                localAnchorB=(0, leg_h / 2),
                enableMotor=True,
                enableLimit=True,
                maxMotorTorque=gbw.MOTORS_TORQUE,
                motorSpeed=i,
                lowerAngle=-0.8,
                upperAngle=1.1,
            )
            self.legs.append(leg)
            self.joints.append(self.world.CreateJoint(hip))

            lower = self.world.CreateDynamicBody(
                position=(init_x, init_y - leg_h * 3 / 2 - leg_down), angle=(i * 0.05), fixtures=self._lower_fd
            )
            lower.color1 = (153 - i * 25, 76 - i * 25, 127 - i * 25)
            lower.color2 = (102 - i * 25, 51 - i * 25, 76 - i * 25)
            knee = revoluteJointDef(
                bodyA=leg,
                bodyB=lower,
                localAnchorA=(0, -leg_h / 2),
                localAnchorB=(0, leg_h / 2),
                enableMotor=True,
                enableLimit=True,
                maxMotorTorque=gbw.MOTORS_TORQUE,
                motorSpeed=1,
                lowerAngle=-1.6,
                upperAngle=-0.1,
            )
            lower.ground_contact = False
            self.legs.append(lower)
            self.joints.append(self.world.CreateJoint(knee))

        self.drawlist = self.terrain + self.legs + [self.hull]
        self.lidar = [_LidarCallback() for _ in range(10)]
        if self.render_mode == "human":
            self.render()
        return self.step(np.array([0, 0, 0, 0]))[0], {}


TASK = Task(
    name="bipedal",
    env_id="morphgen/BipedalWalker-v0",
    params=(
        Param("leg_width", 8.0, "px", train=(7.0, 17.0), outer=(3.0, 21.0), step=2.0, limits=(1.0, 40.0)),
        Param("leg_height", 34.0, "px", train=(24.0, 44.0), outer=(16.0, 52.0), step=4.0, limits=(4.0, 100.0)),
    ),
    obs_dim=24,
    act_dim=4,
    env_factory=MorphBipedalWalker,
    stdev_init=0.1,
    generations=3000,
)
