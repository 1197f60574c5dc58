"""bipedal: gymnasium's BipedalWalker (Box2D) with leg width and leg height as parameters.

The paper's ``leg_width`` and ``leg_height`` set both legs; ``leg_width_1`` / ``leg_height_1`` (the
leg gymnasium observes first, obs[4:9]) and ``leg_width_2`` / ``leg_height_2`` (obs[9:14]) set one
leg each, for asymmetric walkers. Each leg is an upper box ``width x height`` and a lower box
``0.8 width x height`` (gymnasium's shapes, pixels before /SCALE), density 1, so its mass follows its
area; the hull starts ``2 height`` above the ground, the taller leg's. ``terrain_roughness`` scales the
random slope kicks of gymnasium's grass terrain, the same draws (1: gymnasium's; 0: flat ground). The
pull back to the mean height stays gymnasium's, so the ground does not scale with it: at 0.5 the
slope's spread is 0.55 of gymnasium's and the height's 0.32, at 2 they are 1.9 and 3.3 (standard
deviations over 20 seeds).

gymnasium builds the legs from module constants; here each instance owns its leg fixtures, so
walkers of many morphologies can live in one process. Hull, motors, terrain, lidar and reward
are gymnasium's own; so is the hip offset (LEG_DOWN = -8/30) unless ``hip_offset = "authors"``,
the authors' -(width/30)/30 (bipedal_walker_modified.py divides by SCALE twice), which moves the
hip anchors and the legs' start positions with the leg width. Batches of walkers are stepped
together by ``bipedal_lockstep`` (same results).
"""

from __future__ import annotations

import math

import Box2D
import numpy as np
from Box2D.b2 import fixtureDef, polygonShape, revoluteJointDef
from gymnasium.envs.box2d import bipedal_walker as gbw
from gymnasium.utils import EzPickle

from morphgen.core.checks import one_of
from morphgen.errors import ConfigError
from morphgen.tasks.base import Morphology, Param, Task

HIP_OFFSETS = ("gymnasium", "authors")


class _LidarCallback(Box2D.b2.rayCastCallback):
    def ReportFixture(self, fixture, point, normal, fraction):
        if (fixture.filterData.categoryBits & 1) == 0:
            return -1
        self.p2 = point
        self.fraction = fraction
        return fraction


# Lidar ray ends relative to the hull, exactly as gymnasium computes them at every step.
_LIDAR_OFFSETS = [
    (math.sin(1.5 * i / 10.0) * gbw.LIDAR_RANGE, math.cos(1.5 * i / 10.0) * gbw.LIDAR_RANGE) for i in range(10)
]
_SPEEDS = (gbw.SPEED_HIP, gbw.SPEED_KNEE, gbw.SPEED_HIP, gbw.SPEED_KNEE)


def _sign(a: float) -> float:
    return float((a > 0) - (a < 0)) if a == a else a


def _leg_fixture(width: float, height: float) -> fixtureDef:
    return fixtureDef(
        shape=polygonShape(box=(width / 2, height / 2)),
        density=1.0,
        restitution=0.0,
        categoryBits=0x0020,
        maskBits=0x001,
    )


def _unit_clip(a: float) -> float:
    return min(max(abs(a), 0.0), 1.0)


class MorphBipedalWalker(gbw.BipedalWalker):
    """BipedalWalker whose legs are ``leg_width`` x ``leg_height`` pixels (before /SCALE).

    ``step`` takes a float64 action through a path that does gymnasium's arithmetic on Python
    floats instead of numpy scalars (same results, a fraction of the overhead); any other action
    goes through gymnasium's own ``step``. ``reset`` builds grass terrain and clouds with the same
    random draws as gymnasium in fewer calls.
    """

    def __init__(
        self,
        morphology: Morphology = None,
        profile: str = "gymnasium",
        render_mode: str | None = None,
        hardcore: bool = False,
        hip_offset: str | None = None,
    ):
        self.morphology = TASK.morphology(morphology)
        hip_offset = TASK.profile_env(profile).get("hip_offset", "gymnasium") if hip_offset is None else hip_offset
        one_of("env.hip_offset", hip_offset, HIP_OFFSETS)
        super().__init__(render_mode=render_mode, hardcore=hardcore)
        EzPickle.__init__(self, self.morphology.tolist(), profile, render_mode, hardcore, hip_offset)
        m = dict(zip(TASK.all_names, self.morphology.tolist(), strict=True))
        self.roughness = m["terrain_roughness"]
        if hardcore and self.roughness != 1.0:
            raise ConfigError("terrain_roughness scales the grass terrain; with env.hardcore = true it must stay 1")
        # (width, height) per leg, in gymnasium's order: legs[0:2] is leg 1, legs[2:4] leg 2
        self.leg_sizes = [(m[f"leg_width_{k}"] / gbw.SCALE, m[f"leg_height_{k}"] / gbw.SCALE) for k in (1, 2)]
        self.leg_downs = [gbw.LEG_DOWN if hip_offset == "gymnasium" else -w / gbw.SCALE for w, _ in self.leg_sizes]
        self.leg_down = self.leg_downs[0]  # the hip offset of leg 1 (both, but under the authors' offset)
        self._leg_fds = [(_leg_fixture(w, h), _leg_fixture(0.8 * w, h)) for w, h in self.leg_sizes]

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

        init_x = gbw.TERRAIN_STEP * gbw.TERRAIN_STARTPAD / 2
        init_y = gbw.TERRAIN_HEIGHT + 2 * max(h for _, h in self.leg_sizes)
        self.hull = self.world.CreateDynamicBody(position=(init_x, init_y), fixtures=gbw.HULL_FD)
        self.hull.color1 = (127, 51, 229)
        self.hull.color2 = (76, 76, 127)
        self.hull.ApplyForceToCenter((self.np_random.uniform(-gbw.INITIAL_RANDOM, gbw.INITIAL_RANDOM), 0), True)

        self.legs = []
        self.joints = []
        for i, (_, leg_h), leg_down, (upper_fd, lower_fd) in zip(
            [-1, +1], self.leg_sizes, self.leg_downs, self._leg_fds, strict=True
        ):
            leg = self.world.CreateDynamicBody(
                position=(init_x, init_y - leg_h / 2 - leg_down), angle=(i * 0.05), fixtures=upper_fd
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
                position=(init_x, init_y - leg_h * 3 / 2 - leg_down), angle=(i * 0.05), fixtures=lower_fd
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
        # gymnasium steps np.array([0, 0, 0, 0]) here; zeros in float64 take the fast step, to the same state.
        return self.step(np.zeros(4))[0], {}

    def _generate_terrain(self, hardcore: bool) -> None:
        """gymnasium's terrain, built faster when it is all grass (not hardcore).

        Same random draws in the same order, same vertices, same bodies created in the same order;
        the uniform draws of a stretch of grass are taken in one call, and the bodies are created
        from one reused definition instead of through pybox2d's keyword arguments.
        """
        if hardcore:
            super()._generate_terrain(hardcore)
            return
        rng, length = self.np_random, gbw.TERRAIN_LENGTH
        xs = [i * gbw.TERRAIN_STEP for i in range(length)]
        ys: list[float] = []
        velocity, y, counter, oneshot = 0.0, gbw.TERRAIN_HEIGHT, gbw.TERRAIN_STARTPAD, False
        kicks: list[float] = []
        for i in range(length):
            if not oneshot:
                velocity = 0.8 * velocity + 0.01 * _sign(gbw.TERRAIN_HEIGHT - y)
                if i > gbw.TERRAIN_STARTPAD:
                    if not kicks:  # the rest of this stretch: `counter` points, or up to the end
                        draws = rng.uniform(-1, 1, size=min(counter, length - i)) / gbw.SCALE
                        kicks = (draws * self.roughness if self.roughness != 1.0 else draws).tolist()[::-1]
                    velocity += kicks.pop()
                y += velocity
            oneshot = False
            ys.append(y)
            counter -= 1
            if counter == 0:
                counter = rng.integers(gbw.TERRAIN_GRASS // 2, gbw.TERRAIN_GRASS)
                oneshot = True
        self.terrain_x, self.terrain_y = xs, ys
        self.terrain, self.terrain_poly = [], []
        body_def = Box2D.b2BodyDef()
        body_def.type = Box2D.b2_staticBody
        edge = self.fd_edge.shape
        for i in range(length - 1):
            edge.vertex1, edge.vertex2 = (xs[i], ys[i]), (xs[i + 1], ys[i + 1])
            body = self.world.CreateBody(body_def)
            body.CreateFixture(self.fd_edge)
            body.color1 = body.color2 = (76, 255 if i % 2 == 0 else 204, 76)
            self.terrain.append(body)
            poly = [(xs[i], ys[i]), (xs[i + 1], ys[i + 1]), (xs[i + 1], 0), (xs[i], 0)]
            self.terrain_poly.append((poly, (102, 153, 76)))
        self.terrain.reverse()

    def _generate_clouds(self) -> None:
        """gymnasium's clouds (drawn only), their 110 uniform draws taken in one call."""
        n = gbw.TERRAIN_LENGTH // 20
        highs = np.tile([gbw.TERRAIN_LENGTH] + [5 * gbw.TERRAIN_STEP] * 10, n)
        draws = iter(self.np_random.uniform(0, highs).tolist())
        y = gbw.VIEWPORT_H / gbw.SCALE * 3 / 4
        self.cloud_poly = []
        for _ in range(n):
            x = next(draws) * gbw.TERRAIN_STEP
            poly = []
            for a in range(5):
                px = x + 15 * gbw.TERRAIN_STEP * math.sin(3.14 * 2 * a / 5) + next(draws)
                poly.append((px, y + 5 * gbw.TERRAIN_STEP * math.cos(3.14 * 2 * a / 5) + next(draws)))
            self.cloud_poly.append((poly, min(p[0] for p in poly), max(p[0] for p in poly)))

    def robot_box(self) -> tuple[float, float, float, float] | None:
        """Where the walker stands in a picture ``render`` draws now: (left, top, right, bottom) in
        pixels, from its hull's and legs' fixtures as gymnasium's renderer places them (the picture
        is the last ``VIEWPORT_W`` columns of a surface as wide as the scroll, flipped upright)."""
        if self.hull is None:
            return None
        offset = max(0.0, self.scroll) * gbw.SCALE
        points = [
            f.body.transform * v for body in (self.hull, *self.legs) for f in body.fixtures for v in f.shape.vertices
        ]
        xs = [p[0] * gbw.SCALE - offset for p in points]
        ys = [gbw.VIEWPORT_H - p[1] * gbw.SCALE for p in points]
        return min(xs), min(ys), max(xs), max(ys)

    def box2d_lidar(self) -> list[float]:
        """The ten lidar fractions from the hull's position, cast by Box2D as gymnasium casts them."""
        pos = self.hull.position
        x, y = pos[0], pos[1]
        for lidar, (dx, dy) in zip(self.lidar, _LIDAR_OFFSETS, strict=True):
            lidar.fraction = 1.0
            lidar.p1 = pos
            lidar.p2 = (x + dx, y - dy)
            self.world.RayCast(lidar, lidar.p1, lidar.p2)
        return [lidar.fraction for lidar in self.lidar]

    def step(self, action: np.ndarray):
        if not (isinstance(action, np.ndarray) and action.dtype == np.float64) or self.render_mode == "human":
            return super().step(action)
        acts = action.tolist()
        for joint, speed, a in zip(self.joints, _SPEEDS, acts, strict=True):
            joint.motorSpeed = speed * _sign(a)
            joint.maxMotorTorque = gbw.MOTORS_TORQUE * _unit_clip(a)

        self.world.Step(1.0 / gbw.FPS, 6 * 30, 2 * 30)

        pos = self.hull.position
        vel = self.hull.linearVelocity
        x = pos[0]
        fractions = self.box2d_lidar()
        joints, legs = self.joints, self.legs
        state = [
            self.hull.angle,
            2.0 * self.hull.angularVelocity / gbw.FPS,
            0.3 * vel.x * (gbw.VIEWPORT_W / gbw.SCALE) / gbw.FPS,
            0.3 * vel.y * (gbw.VIEWPORT_H / gbw.SCALE) / gbw.FPS,
            joints[0].angle,
            joints[0].speed / gbw.SPEED_HIP,
            joints[1].angle + 1.0,
            joints[1].speed / gbw.SPEED_KNEE,
            1.0 if legs[1].ground_contact else 0.0,
            joints[2].angle,
            joints[2].speed / gbw.SPEED_HIP,
            joints[3].angle + 1.0,
            joints[3].speed / gbw.SPEED_KNEE,
            1.0 if legs[3].ground_contact else 0.0,
        ]
        state += fractions
        self.scroll = x - gbw.VIEWPORT_W / gbw.SCALE / 5

        shaping = 130 * x / gbw.SCALE
        shaping -= 5.0 * abs(state[0])
        reward = 0
        if self.prev_shaping is not None:
            reward = shaping - self.prev_shaping
        self.prev_shaping = shaping
        for a in acts:
            reward -= 0.00035 * gbw.MOTORS_TORQUE * _unit_clip(a)

        terminated = False
        if self.game_over or x < 0:
            reward = -100
            terminated = True
        if x > (gbw.TERRAIN_LENGTH - gbw.TERRAIN_GRASS) * gbw.TERRAIN_STEP:
            terminated = True
        return np.array(state, dtype=np.float32), reward, terminated, False, {}


TASK = Task(
    name="bipedal",
    env_id="morphgen/BipedalWalker-v0",
    params=(
        Param("leg_width", 8.0, "px", train=(7.0, 17.0), outer=(3.0, 21.0), step=2.0, limits=(1.0, 40.0)),
        Param("leg_height", 34.0, "px", train=(24.0, 44.0), outer=(16.0, 52.0), step=4.0, limits=(4.0, 100.0)),
        *(
            Param(f"{name}_{k}", default, "px", train, outer, step, limits, follows=name)
            for k in (1, 2)
            for name, default, train, outer, step, limits in (
                ("leg_width", 8.0, (7.0, 17.0), (3.0, 21.0), 2.0, (1.0, 40.0)),
                ("leg_height", 34.0, (24.0, 44.0), (16.0, 52.0), 4.0, (4.0, 100.0)),
            )
        ),
        Param("terrain_roughness", 1.0, "x gymnasium's", (0.5, 1.5), (0.25, 2.0), 0.25, (0.0, 10.0), role="world"),
    ),
    space=("leg_width", "leg_height"),
    obs_dim=24,
    act_dim=4,
    env_factory=MorphBipedalWalker,
    stdev_init=0.1,
    generations=3000,
    profiles={"authors": {"hip_offset": "authors"}},
    lockstep="morphgen.tasks.bipedal_lockstep:BipedalLockstep",
    renderer="pygame",
)
