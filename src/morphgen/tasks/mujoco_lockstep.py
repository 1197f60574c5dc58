"""Many walker2d or ant episodes stepped together through MuJoCo's own batch module, bit for bit as
each environment's own ``step``.

One ``mujoco.batch.Batch`` call advances every running episode by its frame skip, each on its own
morphology's compiled model (``set_models``), in C with the GIL released; observations, rewards and
termination are computed on the batch's arrays in the single step's order of operations. Resets go
through each environment's own ``reset`` (gymnasium's reset noise from the environment's generator),
whose state the batch then takes over.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from morphgen.tasks.stepping import OneByOne

THREADS = 1
"""Threads of one batch: one per rollout worker, which already owns a core."""


class MujocoLockstep:
    """Steps MorphWalker2d or MorphAnt environments together, returning exactly what their own
    ``step`` returns.

    Rendering to a window and the ant's contact forces in the observation go through ``OneByOne``.
    MuJoCo's own handling of an unstable body (a warning and a reset of that simulation, as in one
    env) stays with that episode; an error MuJoCo raises in a simulation names its morphology.
    """

    def __init__(self, envs: list[Any]):
        self._loop = OneByOne(envs)
        self.envs = self._loop.envs
        first = self.envs[0] if self.envs else None
        self._ant = first is not None and hasattr(first, "height_offset")
        self._exact_only = not self.envs or any(
            env.render_mode == "human" or getattr(env, "_include_cfrc_ext_in_observation", False) for env in self.envs
        )
        if self._exact_only:
            return
        # The contact cost reads cfrc_ext, which mj_step leaves uncomputed: the env runs
        # mj_rnePostConstraint after each step, so then each simulation keeps its MjData to run it on.
        self._contact = any(getattr(env, "_contact_cost_weight", 0.0) for env in self.envs)
        self._batch = mjbatch.Batch(first.model, nsim=len(self.envs), nthread=THREADS, persistent=self._contact)
        self._qpos, self._qvel = self._batch.bind("qpos"), self._batch.bind("qvel")
        self._ctrl = self._batch.bind("ctrl")
        if self._ant:
            self._xpos = self._batch.bind("xpos")
            self._before = np.zeros(len(self.envs))  # the torso's x before the step, as the env reads it

    def reset(self, seeds: Sequence[int], obs: np.ndarray) -> None:
        self._loop.reset(seeds, obs)
        if self._exact_only:
            return
        self._models = [env.model for env in self.envs]  # simulation i runs slot i's body, in today's order
        self._batch.set_models(self._models)
        self._data = [mujoco.MjData(model) for model in self._models] if self._contact else []
        self._sim = np.arange(len(self.envs))  # the batch simulation each slot's episode runs in
        self._settings = _Settings(self.envs)  # by simulation
        self._batch.reset(stage=mujoco.mjtStage.mjSTAGE_NONE)
        for i, env in enumerate(self.envs):
            self._qpos[i] = env.data.qpos
            self._qvel[i] = env.data.qvel
            if self._ant:
                self._before[i] = env.data.body(env._main_body).xpos[0]

    def swap(self, a: int, b: int) -> None:
        self._loop.swap(a, b)
        if not self._exact_only:
            self._sim[[a, b]] = self._sim[[b, a]]

    def step(self, actions: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self._exact_only:
            return self._loop.step(actions, obs)
        sims = self._sim[: len(actions)]
        s = self._settings
        self._ctrl[sims] = actions
        before = self._before[sims] if self._ant else self._qpos[sims, 0]
        try:
            self._batch.step(np.sort(sims), nstep=s.frame_skip)  # the batch takes its ids in order
        except mjbatch.SimulationError as exc:  # MuJoCo raised in some simulations; the others ran on
            bodies = [self.envs[int(np.flatnonzero(sims == sim)[0])].morphology for sim in exc.ids.tolist()]
            task = getattr(self.envs[0], "task", None)
            named = "; ".join(
                f"({task.describe(body) if task else ', '.join(f'{v:g}' for v in body)})" for body in bodies
            )
            raise RuntimeError(f"MuJoCo failed stepping the bodies at morphologies {named}: {exc}") from None
        qpos, qvel = self._qpos[sims], self._qvel[sims]
        n = len(sims)
        if self._ant:
            after = self._xpos[sims, s.main_body, 0]
            self._before[sims] = after
            x_velocity = (after - before) / s.dt[sims]
        else:
            x_velocity = (qpos[:, 0] - before) / s.dt[sims]
        ctrl_cost = s.ctrl_weight[sims] * np.sum(np.square(actions), axis=1)
        if self._ant:
            healthy = _ant_healthy(qpos, qvel, s.z_range[sims], s.height_offset[sims])
            costs = ctrl_cost + s.contact_cost(self._contact_forces(sims), sims) if self._contact else ctrl_cost
            forward = x_velocity * s.forward_weight[sims]
            obs[:n, : qpos.shape[1] - 2] = qpos[:, 2:]
            obs[:n, qpos.shape[1] - 2 :] = qvel
            obs[:n, 0] -= s.height_offset[sims]
        else:
            z, angle = qpos[:, 1], qpos[:, 2]
            healthy = (s.z_range[sims, 0] < z) & (z < s.z_range[sims, 1])
            healthy &= (s.angle_range[sims, 0] < angle) & (angle < s.angle_range[sims, 1])
            costs = ctrl_cost
            forward = s.forward_weight[sims] * x_velocity
            obs[:n, : qpos.shape[1] - 1] = qpos[:, 1:]
            obs[:n, qpos.shape[1] - 1 :] = np.clip(qvel, -10, 10)
        rewards = forward + healthy * s.healthy_reward[sims] - costs
        return rewards, ~healthy & s.terminate[sims]

    def _contact_forces(self, sims: np.ndarray) -> np.ndarray:
        """cfrc_ext of each simulation as the env computes it after its step (mj_rnePostConstraint)."""
        out = np.empty((len(sims), *self._data[0].cfrc_ext.shape))
        for k, sim in enumerate(sims.tolist()):
            data = self._batch.get_data(sim, self._data[sim])
            mujoco.mj_rnePostConstraint(self._models[sim], data)
            out[k] = data.cfrc_ext
        return out


def _ant_healthy(qpos: np.ndarray, qvel: np.ndarray, z_range: np.ndarray, offset: np.ndarray) -> np.ndarray:
    height = qpos[:, 2] - offset
    finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
    return finite & (z_range[:, 0] <= height) & (height <= z_range[:, 1])


class _Settings:
    """Each simulation's reward and termination settings, read from its environment at reset."""

    def __init__(self, envs: list[Any]):
        first = envs[0]
        self.frame_skip = first.frame_skip
        self.main_body = first.model.body(first._main_body).id if hasattr(first, "_main_body") else 0
        self.dt = np.array([env.dt for env in envs])
        self.forward_weight = np.array([env._forward_reward_weight for env in envs])
        self.ctrl_weight = np.array([env._ctrl_cost_weight for env in envs])
        self.healthy_reward = np.array([env._healthy_reward for env in envs])
        self.terminate = np.array([env._terminate_when_unhealthy for env in envs])
        self.z_range = np.array([env._healthy_z_range for env in envs], dtype=float)
        self.angle_range = np.array([getattr(env, "_healthy_angle_range", (0.0, 0.0)) for env in envs], dtype=float)
        self.height_offset = np.array([getattr(env, "height_offset", 0.0) for env in envs])
        self.contact_weight = np.array([getattr(env, "_contact_cost_weight", 0.0) for env in envs])
        self.contact_range = np.array([getattr(env, "_contact_force_range", (-1.0, 1.0)) for env in envs], dtype=float)

    def contact_cost(self, cfrc: np.ndarray, sims: np.ndarray) -> np.ndarray:
        lo, hi = self.contact_range[sims, 0], self.contact_range[sims, 1]
        forces = np.clip(cfrc, lo[:, None, None], hi[:, None, None])
        return self.contact_weight[sims] * np.sum(np.square(forces).reshape(len(sims), -1), axis=1)
