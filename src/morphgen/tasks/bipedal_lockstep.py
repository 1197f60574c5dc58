"""Many bipedal walkers stepped together, bit for bit as each one's own ``step``.

Each walker keeps its Box2D world and ``world.Step``; what is shared is done once for the batch:
the lidar of every walker in one vectorised pass against its terrain (``edge_raycast``, Box2D's
float32 arithmetic), and the observation and reward arithmetic in numpy, in the single step's
order of operations.
"""

from __future__ import annotations

import math

import numpy as np
from gymnasium.envs.box2d import bipedal_walker as gbw

from morphgen.tasks import edge_raycast
from morphgen.tasks.bipedal import _LIDAR_OFFSETS, _SPEEDS, MorphBipedalWalker
from morphgen.tasks.stepping import OneByOne

_DX = np.array([dx for dx, _ in _LIDAR_OFFSETS])
_DY = np.array([dy for _, dy in _LIDAR_OFFSETS])
# The terrain edges ray i is tested against: every edge its x-range [x, x + dx_i] touches (the hull
# is at x, in edge floor(x / step)), and one more on each side. Pairs are listed ray by ray.
_REACH = [math.floor(dx / gbw.TERRAIN_STEP) + 1 for dx in _DX.tolist()]
_WINDOW = np.arange(-1, max(_REACH) + 1)[:, None]  # the window's edges, relative to the hull's own edge
_PAD = 2 + max(_REACH)  # the hull's edge is clipped to [-1, n_edges]; its window then stays in the padding
_PAIRS = [reach + 2 for reach in _REACH]  # (ray, edge) pairs of each ray
_PAIR_RAY = np.repeat(np.arange(10), _PAIRS)
_PAIR_EDGE = np.concatenate([np.arange(count) for count in _PAIRS])  # index into the window
_RAY_STARTS = np.concatenate([[0], np.cumsum(_PAIRS)[:-1]])
_SPEED_ROW = np.array(_SPEEDS, dtype=np.float64)
# The state's first 14 entries from the raw readings (hull angle, angular velocity, vx, vy, then per
# leg hip angle, hip speed, knee angle, knee speed, contact) as ((v * a) * b) / c - d: the single
# step's angle, 2 w / FPS, 0.3 vx (W / SCALE) / FPS, 0.3 vy (H / SCALE) / FPS, hip angle, hip speed /
# SPEED_HIP, knee angle + 1, knee speed / SPEED_KNEE, contact, with factors of 1 and a d of 0 where
# it does less (exact: v * 1 = v, v / 1 = v, v - 0 = v, v - (-1) = v + 1).
_W, _H = gbw.VIEWPORT_W / gbw.SCALE, gbw.VIEWPORT_H / gbw.SCALE
_A = np.array([1, 2.0, 0.3, 0.3] + [1] * 10, dtype=np.float64)
_B = np.array([1, 1, _W, _H] + [1] * 10, dtype=np.float64)
_C = np.array([1] + [gbw.FPS] * 3 + [1, gbw.SPEED_HIP, 1, gbw.SPEED_KNEE, 1] * 2, dtype=np.float64)
_D = np.array([0] * 4 + [0, 0, -1.0, 0, 0] * 2, dtype=np.float64)  # columns 2..15 of a step's readings


class BipedalLockstep:
    """Steps MorphBipedalWalkers together, returning exactly what their own ``step`` returns.

    Rays the vectorised lidar cannot settle (a hit at t = 0, a hull beyond 1e6 or not finite) are
    cast by Box2D. Hardcore terrain and human rendering go through ``OneByOne``. The lidar
    callbacks' fields, which only rendering draws, are left as they are.
    """

    def __init__(self, envs: list[MorphBipedalWalker]):
        self._loop = OneByOne(envs)
        self.envs = self._loop.envs
        self._exact_only = any(env.hardcore or env.render_mode == "human" for env in envs)

    def reset(self, seeds, obs: np.ndarray) -> None:
        self._loop.reset(seeds, obs)
        if self._exact_only:
            return
        self._parts = [(env, env.world.Step, env.hull, *env.joints, env.legs[1], env.legs[3]) for env in self.envs]
        edges = edge_raycast.polyline_edges(
            np.array([env.terrain_x for env in self.envs]), np.array([env.terrain_y for env in self.envs])
        )
        # Never-hit edges (zero normal) around each terrain, so that a hull's window needs no clipping.
        table = np.zeros((len(self.envs), _PAD + edges.shape[1] + _PAD, 7), dtype=np.float32)
        table[:, _PAD:-_PAD] = edges
        self._table = table.reshape(-1, 7)
        self._n_edges = edges.shape[1]
        self._base = np.arange(len(self.envs)) * table.shape[1] + _PAD

    def swap(self, a: int, b: int) -> None:
        self._loop.swap(a, b)
        if not self._exact_only:
            self._parts[a], self._parts[b] = self._parts[b], self._parts[a]
            self._base[[a, b]] = self._base[[b, a]]

    def step(self, actions: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._exact_only:
            return self._loop.step(actions, obs)
        n = len(actions)
        speeds = (_SPEED_ROW * np.sign(actions)).tolist()
        clipped = np.minimum(np.abs(actions), 1.0)  # _unit_clip: max(|a|, 0) is |a|, NaN included
        torques = (gbw.MOTORS_TORQUE * clipped).tolist()
        raw: list[float] = []
        for (env, world_step, hull, j0, j1, j2, j3, leg1, leg3), speed, torque in zip(
            self._parts[:n], speeds, torques, strict=True
        ):
            j0.motorSpeed, j0.maxMotorTorque = speed[0], torque[0]
            j1.motorSpeed, j1.maxMotorTorque = speed[1], torque[1]
            j2.motorSpeed, j2.maxMotorTorque = speed[2], torque[2]
            j3.motorSpeed, j3.maxMotorTorque = speed[3], torque[3]
            world_step(1.0 / gbw.FPS, 6 * 30, 2 * 30)
            pos, vel = hull.position, hull.linearVelocity
            raw += (
                pos.x,
                pos.y,
                *(hull.angle, hull.angularVelocity, vel.x, vel.y),
                *(j0.angle, j0.speed, j1.angle, j1.speed, leg1.ground_contact),
                *(j2.angle, j2.speed, j3.angle, j3.speed, leg3.ground_contact),
                env.game_over,
                env.prev_shaping,
            )
        r = np.array(raw, dtype=np.float64).reshape(n, 18)
        x = r[:, 0]
        obs[:n, :14] = ((((r[:, 2:16] * _A) * _B) / _C) - _D).astype(np.float32)
        obs[:n, 14:] = self._lidar(r[:, :2])

        shaping = 130 * x / gbw.SCALE
        shaping -= 5.0 * np.abs(r[:, 2])
        terms = np.empty((5, n))
        np.subtract(shaping, r[:, 17], out=terms[0])
        np.multiply(0.00035 * gbw.MOTORS_TORQUE, clipped.T, out=terms[1:])
        reward = np.subtract.reduce(terms, axis=0)  # shaping - prev, then each cost in turn
        fallen = (r[:, 16] != 0) | (x < 0)
        reward[fallen] = -100
        done = fallen | (x > (gbw.TERRAIN_LENGTH - gbw.TERRAIN_GRASS) * gbw.TERRAIN_STEP)
        scroll = x - gbw.VIEWPORT_W / gbw.SCALE / 5
        for env, value, sc in zip(self.envs[:n], shaping.tolist(), scroll.tolist(), strict=True):
            env.prev_shaping, env.scroll = value, sc
        return reward, done

    def _lidar(self, xy: np.ndarray) -> np.ndarray:
        """(n, 10) lidar fractions of walkers 0..n-1 whose hulls are at ``xy`` (n, 2)."""
        n = len(xy)
        # Beyond 1e6 a ray's float32 ends may coincide (Box2D then raises, as it does for NaN).
        near = (np.abs(xy) < 1e6).all(axis=1)
        if not near.all():
            xy = np.where(near[:, None], xy, 0.0)
        x, y = xy[:, 0], xy[:, 1]
        # Column 0: the rays' start (the hull); columns 1..10: their ends, rounded to float32 as pybox2d does.
        points = np.empty((2, 11, n))
        points[:, 0] = xy.T
        np.add(x, _DX[:, None], out=points[0, 1:])
        np.subtract(y, _DY[:, None], out=points[1, 1:])
        points = edge_raycast.to_static_frame(points.astype(np.float32))
        start, ends = points[:, :1], points[:, 1:]
        # The hull's window of terrain edges, each with its numerator for this hull, then per pair.
        hull_edge = np.minimum(np.maximum(np.floor(x / gbw.TERRAIN_STEP), -1), self._n_edges)
        window = np.empty((8, len(_WINDOW), n), dtype=np.float32)
        window[:7] = self._table[hull_edge.astype(np.int64) + self._base[:n] + _WINDOW].transpose(2, 0, 1)
        window[7] = edge_raycast.numerators(start, window[:7])
        pairs = np.take(window, _PAIR_EDGE, axis=1)
        hits = edge_raycast.hit_fractions(start, np.take(ends, _PAIR_RAY, axis=1), pairs[:7], pairs[7])
        fraction = np.minimum(np.minimum.reduceat(hits, _RAY_STARTS, axis=0), edge_raycast.F32(1.0)).T
        if not (fraction.all() and near.all()):
            for i in np.flatnonzero((fraction == 0).any(axis=1) | ~near).tolist():
                fraction[i] = self.envs[i].box2d_lidar()
        return fraction
