"""Many walker2d or ant episodes stepped together through MuJoCo's own batch module, bit for bit as
each environment's own ``step``.

One ``mujoco.batch.Batch`` call advances every running episode by its frame skip, each on its own
morphology's compiled model (``set_models``), in C with the GIL released; observations, rewards and
termination are computed on the batch's arrays in the single step's order of operations. Resets go
through each environment's own ``reset`` (gymnasium's reset noise from the environment's generator),
whose state the batch then takes over.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np
from gymnasium.envs.mujoco.ant_v5 import AntEnv
from gymnasium.envs.mujoco.half_cheetah_v5 import HalfCheetahEnv
from gymnasium.envs.mujoco.hopper_v5 import HopperEnv
from gymnasium.envs.mujoco.swimmer_v5 import SwimmerEnv
from gymnasium.envs.mujoco.walker2d_v5 import Walker2dEnv
from mujoco import batch as mjbatch

from morphgen.errors import ConfigError
from morphgen.tasks.stepping import OneByOne

THREADS = 1
"""Threads of one batch: one per rollout worker, which already owns a core."""

PHYSICS = ("auto", "batch", "loop")
"""How the running simulations advance (the same bits every way): ``batch``, one ``mujoco.batch``
call that loads each simulation's state row, steps it and saves it back; ``loop``, each env's own
``MjData`` stepped with ``mj_step`` in a Python loop, as the env's own ``step`` does; ``auto``, the
loop where a step needs each simulation's whole ``MjData`` anyway (the ant's contact cost, which
the batch could give only by copying it out each step), else the batch. ``MORPHGEN_MUJOCO_PHYSICS``
chooses on a machine where measurement says otherwise (benchmarks/batch_anatomy.py)."""

PHYSICS_VARIABLE = "MORPHGEN_MUJOCO_PHYSICS"


def physics(contact: bool) -> str:
    """The path ``PHYSICS_VARIABLE`` asks for, ``auto`` resolved for a task with or without contact cost."""
    asked = os.environ.get(PHYSICS_VARIABLE, "auto")
    if asked not in PHYSICS:
        raise ConfigError(f"{PHYSICS_VARIABLE} must be one of {', '.join(PHYSICS)}, got {asked!r}")
    if asked == "auto":
        return "loop" if contact else "batch"
    return asked


class MujocoLockstep:
    """Steps MuJoCo environments of one gymnasium class together, returning exactly what their own
    ``step`` returns.

    A class in ``READINGS`` (walker2d, hopper, half-cheetah, swimmer, ant) has its observations,
    rewards and termination computed on the batch's arrays; any other (the humanoid, whose step
    reads the whole ``MjData``) runs its own ``step`` on each simulation the batch advanced.
    Rendering to a window, the ant's contact forces in the observation and an observation that
    keeps the x position go through ``OneByOne``. MuJoCo's own handling of an unstable body (a
    warning and a reset of that simulation, as in one env) stays with that episode; an error
    MuJoCo raises in a simulation names its morphology.
    """

    def __init__(self, envs: list[Any]):
        self._loop = OneByOne(envs)
        self.envs = self._loop.envs
        first = self.envs[0] if self.envs else None
        self._reading = reading_of(first) if first is not None else None
        self._contact = any(getattr(env, "_contact_cost_weight", 0.0) for env in self.envs)
        self._exact_only = not self.envs or any(
            env.render_mode == "human"
            or (getattr(env, "_include_cfrc_ext_in_observation", False) and self._reading is not None)
            or not getattr(env, "_exclude_current_positions_from_observation", True)
            for env in self.envs
        )
        own = self._reading is None
        if self._exact_only:
            return
        path = physics(self._contact)
        if own and path == "loop":
            self._exact_only = True  # each env's own step on its own MjData: what OneByOne does
            return
        # The contact cost reads cfrc_ext, which mj_step leaves uncomputed: the env runs
        # mj_rnePostConstraint after each step, on each simulation's whole MjData.
        self._main = first.model.body(first._main_body).id if not own and self._reading.x_of_body else None
        kind = _BatchPhysics if own or path == "batch" else _LoopPhysics
        self._physics = kind(first.model, len(self.envs), self._contact or own, self._main)
        self._before = np.zeros(len(self.envs))  # the torso's x before the step, as the ant reads it

    def reset(self, seeds: Sequence[int], obs: np.ndarray) -> None:
        self._loop.reset(seeds, obs)
        if self._exact_only:
            return
        self._sim = np.arange(len(self.envs))  # the simulation each slot's episode runs in
        self._settings = Settings(self.envs)  # by simulation
        self._physics.take_over(self.envs)  # simulation i runs slot i's body, in today's order
        if self._main is not None:
            self._before[:] = [env.data.xpos[self._main, 0] for env in self.envs]

    def swap(self, a: int, b: int) -> None:
        self._loop.swap(a, b)
        if not self._exact_only:
            self._sim[[a, b]] = self._sim[[b, a]]

    def step(self, actions: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._exact_only:
            return self._loop.step(actions, obs)
        sims = self._sim[: len(actions)]
        s, physics, reading = self._settings, self._physics, self._reading
        if reading is None:
            return self._own_step(sims, actions, obs)
        before = self._before[sims] if reading.x_of_body else physics.qpos[sims, 0]
        failed = physics.advance(sims, actions, s.frame_skip)
        if failed:
            self._fail(*failed)
        qpos, qvel = physics.qpos[sims], physics.qvel[sims]
        n = len(sims)
        if reading.x_of_body:
            after = physics.main_x(sims)
            self._before[sims] = after
        else:
            after = qpos[:, 0]
        x_velocity = (after - before) / s.dt[sims]
        ctrl_cost = s.ctrl_weight[sims] * np.sum(np.square(actions), axis=1)
        costs = ctrl_cost + s.contact_cost(physics.contact_forces(sims), sims) if self._contact else ctrl_cost
        forward = s.forward_weight[sims] * x_velocity
        start = reading.skipped
        obs[:n, : qpos.shape[1] - start] = qpos[:, start:]
        obs[:n, qpos.shape[1] - start :] = qvel if reading.clip is None else np.clip(qvel, -reading.clip, reading.clip)
        if reading.healthy is None:
            return forward - costs, np.zeros(n, dtype=bool)
        if reading.relative_height:
            obs[:n, 0] -= s.height_offset[sims]
        healthy = reading.healthy(qpos, qvel, s, sims)
        rewards = forward + healthy * s.healthy_reward[sims] - costs
        return rewards, ~healthy & s.terminate[sims]

    def _own_step(self, sims: np.ndarray, actions: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Each env's own ``step`` on the simulation the batch advanced: its ``do_simulation`` takes the
        batch's result (the whole MjData, then ``mj_rnePostConstraint`` as gymnasium runs it)."""
        failed = self._physics.advance(sims, actions, self._settings.frame_skip)
        if failed:
            self._fail(*failed)
        envs = self.envs[: len(sims)]
        for env, sim in zip(envs, sims.tolist(), strict=True):
            env._step_mujoco_simulation = functools.partial(self._physics.hand_over, sim, env)
        try:
            return self._loop.step(actions, obs)
        finally:
            for env in envs:
                del env._step_mujoco_simulation

    def _fail(self, sims: list[int], message: str) -> None:
        """RuntimeError naming the morphologies of the simulations MuJoCo raised in."""
        slots = [int(np.flatnonzero(self._sim == sim)[0]) for sim in sims]
        task = getattr(self.envs[0], "task", None)
        bodies = [self.envs[slot].morphology for slot in slots]
        named = "; ".join(f"({task.describe(body) if task else ', '.join(f'{v:g}' for v in body)})" for body in bodies)
        raise RuntimeError(f"MuJoCo failed stepping the bodies at morphologies {named}: {message}")


@dataclass(frozen=True)
class Reading:
    """How one gymnasium class's ``step`` reads a simulation's state: where its x comes from (the
    main body's, else ``qpos[0]``), how many leading ``qpos`` its observation skips, the clip of its
    velocities, its healthy check (None: never unhealthy, no alive bonus), and whether its first
    observation is the torso's height less the env's ``height_offset`` (``RelativeHeightMixin``)."""

    x_of_body: bool
    skipped: int
    clip: float | None
    healthy: Callable[[np.ndarray, np.ndarray, Settings, np.ndarray], np.ndarray] | None
    relative_height: bool = False
    check: str | None = None
    """The healthy check's name, for engines that compute it themselves (the warp engine)."""


def _upright(qpos: np.ndarray, qvel: np.ndarray, s: Settings, sims: np.ndarray) -> np.ndarray:
    """Walker2d-v5: torso height and angle inside their ranges."""
    z, angle = qpos[:, 1], qpos[:, 2]
    healthy = (s.z_range[sims, 0] < z) & (z < s.z_range[sims, 1])
    return healthy & (s.angle_range[sims, 0] < angle) & (angle < s.angle_range[sims, 1])


def _upright_and_bounded(qpos: np.ndarray, qvel: np.ndarray, s: Settings, sims: np.ndarray) -> np.ndarray:
    """Hopper-v5: upright as the walker, and every state value after the first two inside its range."""
    low, high = s.state_range[sims, 0, None], s.state_range[sims, 1, None]
    bounded = ((low < qpos[:, 2:]) & (qpos[:, 2:] < high)).all(axis=1) & ((low < qvel) & (qvel < high)).all(axis=1)
    return bounded & _upright(qpos, qvel, s, sims)


def _ant_healthy(qpos: np.ndarray, qvel: np.ndarray, s: Settings, sims: np.ndarray) -> np.ndarray:
    height = qpos[:, 2] - s.height_offset[sims]
    finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
    return finite & (s.z_range[sims, 0] <= height) & (height <= s.z_range[sims, 1])


READINGS: dict[type, Reading] = {
    Walker2dEnv: Reading(x_of_body=False, skipped=1, clip=10.0, healthy=_upright, check="upright"),
    HopperEnv: Reading(x_of_body=False, skipped=1, clip=10.0, healthy=_upright_and_bounded, check="bounded"),
    HalfCheetahEnv: Reading(x_of_body=False, skipped=1, clip=None, healthy=None),
    SwimmerEnv: Reading(x_of_body=False, skipped=2, clip=None, healthy=None),
    AntEnv: Reading(x_of_body=True, skipped=2, clip=None, healthy=_ant_healthy, relative_height=True, check="ant"),
}
"""The gymnasium classes whose step the lock-step computes on the batch's arrays."""


def reading_of(env: Any) -> Reading | None:
    """How the lock-step reads ``env``'s class (the nearest gymnasium class it derives from); None:
    it runs the env's own step."""
    return next((READINGS[cls] for cls in type(env).__mro__ if cls in READINGS), None)


class _BatchPhysics:
    """The simulations as rows of one ``mujoco.batch.Batch`` (persistent where contact forces are
    needed, so that each keeps the MjData they are computed on). ``main_body``: the body whose x
    the reward reads (None: none, so no body position is copied out)."""

    def __init__(self, model: mujoco.MjModel, nsim: int, contact: bool, main_body: int | None):
        self._batch = mjbatch.Batch(model, nsim=nsim, nthread=THREADS, persistent=contact)
        self.qpos, self.qvel, self._ctrl = self._batch.bind("qpos"), self._batch.bind("qvel"), self._batch.bind("ctrl")
        self._xpos = self._batch.bind("xpos") if main_body is not None else None
        self._contact, self._main = contact, main_body

    def take_over(self, envs: list[Any]) -> None:
        self._models = [env.model for env in envs]
        self._batch.set_models(self._models)
        self._data = [mujoco.MjData(model) for model in self._models] if self._contact else []
        self._batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        for i, env in enumerate(envs):
            self.qpos[i], self.qvel[i] = env.data.qpos, env.data.qvel

    def main_x(self, sims: np.ndarray) -> np.ndarray:
        return self._xpos[sims, self._main, 0]

    def advance(self, sims: np.ndarray, actions: np.ndarray, skip: int) -> tuple[list[int], str] | None:
        self._ctrl[sims] = actions
        try:
            self._batch.step(np.sort(sims), nstep=skip)  # the batch takes its ids in order
        except mjbatch.SimulationError as exc:  # MuJoCo raised in some simulations; the others ran on
            return exc.ids.tolist(), str(exc)
        return None

    def hand_over(self, sim: int, env: Any, ctrl: np.ndarray, n_frames: int) -> None:
        """Simulation ``sim``'s whole MjData into ``env.data``, as its own step would leave it (stands in
        for gymnasium's ``_step_mujoco_simulation``)."""
        self._batch.get_data(sim, env.data)
        mujoco.mj_rnePostConstraint(env.model, env.data)

    def contact_forces(self, sims: np.ndarray) -> np.ndarray:
        """cfrc_ext of each simulation as the env computes it after its step (mj_rnePostConstraint)."""
        out = np.empty((len(sims), *self._data[0].cfrc_ext.shape))
        for k, sim in enumerate(sims.tolist()):
            data = self._batch.get_data(sim, self._data[sim])
            mujoco.mj_rnePostConstraint(self._models[sim], data)
            out[k] = data.cfrc_ext
        return out


class _LoopPhysics:
    """Each simulation as its env's own ``MjData``, stepped with ``mj_step`` (and, for the contact
    cost, ``mj_rnePostConstraint``) as the env's ``step`` steps it."""

    def __init__(self, model: mujoco.MjModel, nsim: int, contact: bool, main_body: int | None):
        self.qpos, self.qvel = np.zeros((nsim, model.nq)), np.zeros((nsim, model.nv))
        self._x = np.zeros(nsim)
        self._cfrc = np.zeros((nsim, model.nbody, 6)) if contact else None
        self._contact, self._main = contact, main_body

    def take_over(self, envs: list[Any]) -> None:
        self._models, self._datas = [env.model for env in envs], [env.data for env in envs]
        for i, data in enumerate(self._datas):
            self.qpos[i], self.qvel[i] = data.qpos, data.qvel

    def main_x(self, sims: np.ndarray) -> np.ndarray:
        return self._x[sims]

    def advance(self, sims: np.ndarray, actions: np.ndarray, skip: int) -> tuple[list[int], str] | None:
        for sim, action in zip(sims.tolist(), actions, strict=True):
            model, data = self._models[sim], self._datas[sim]
            data.ctrl[:] = action
            try:
                mujoco.mj_step(model, data, nstep=skip)
            except mujoco.FatalError as exc:
                return [sim], str(exc)
            if self._contact:
                mujoco.mj_rnePostConstraint(model, data)
                self._cfrc[sim] = data.cfrc_ext
            self.qpos[sim], self.qvel[sim] = data.qpos, data.qvel
            if self._main is not None:
                self._x[sim] = data.xpos[self._main, 0]
        return None

    def contact_forces(self, sims: np.ndarray) -> np.ndarray:
        return self._cfrc[sims]


class Settings:
    """Each simulation's reward and termination settings, read from its environment at reset (the
    warp engine reads them too)."""

    def __init__(self, envs: list[Any]):
        first = envs[0]
        self.frame_skip = first.frame_skip
        self.dt = np.array([env.dt for env in envs])
        self.forward_weight = np.array([env._forward_reward_weight for env in envs])
        self.ctrl_weight = np.array([env._ctrl_cost_weight for env in envs])
        self.healthy_reward = np.array([getattr(env, "_healthy_reward", 0.0) for env in envs])
        self.terminate = np.array([getattr(env, "_terminate_when_unhealthy", False) for env in envs])
        self.z_range = np.array([getattr(env, "_healthy_z_range", (0.0, 0.0)) for env in envs], dtype=float)
        self.state_range = np.array([getattr(env, "_healthy_state_range", (0.0, 0.0)) for env in envs], dtype=float)
        self.angle_range = np.array([getattr(env, "_healthy_angle_range", (0.0, 0.0)) for env in envs], dtype=float)
        self.height_offset = np.array([getattr(env, "height_offset", 0.0) for env in envs])
        self.contact_weight = np.array([getattr(env, "_contact_cost_weight", 0.0) for env in envs])
        self.contact_range = np.array([getattr(env, "_contact_force_range", (-1.0, 1.0)) for env in envs], dtype=float)
        self.contact_cost_range = np.array(
            [getattr(env, "_contact_cost_range", (-np.inf, np.inf)) for env in envs], dtype=float
        )

    def contact_cost(self, cfrc: np.ndarray, sims: np.ndarray) -> np.ndarray:
        lo, hi = self.contact_range[sims, 0], self.contact_range[sims, 1]
        forces = np.clip(cfrc, lo[:, None, None], hi[:, None, None])
        return self.contact_weight[sims] * np.sum(np.square(forces).reshape(len(sims), -1), axis=1)
