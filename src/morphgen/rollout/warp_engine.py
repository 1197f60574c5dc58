"""The MuJoCo Warp engine: a batch's episodes as the worlds of one MuJoCo Warp model, a body per world.

Every body of a batch is compiled on the host as on the ``mujoco`` engine (the task's own model
editing) and reset there by its environment (gymnasium's reset noise, from the episode's seed);
the model arrays in which the bodies differ are stacked into one warp model with a world dimension
(MuJoCo Warp reads a field of shape ``(nworld, ...)`` per world). From then on an episode lives on
the device: the controller, observations, rewards and termination are torch tensors on warp's
arrays (shared memory, no copy through the host per step), one control step's physics is one call
(a CUDA graph on a GPU), and only the returns and lengths come back. The readings are
gymnasium's v5 steps (``tasks.mujoco_lockstep.READINGS``, and the humanoid's), in float32.
Contact and constraint capacity are MuJoCo Warp's sizes for the model (``make_data``); an overflow
is refused, never clipped.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import logging
import os
from importlib import metadata
from typing import Any

import mujoco
import numpy as np

from morphgen.errors import ConfigError
from morphgen.rollout.episodes import EnvPool, EpisodeBatch, EpisodeResults

DEVICES = ("cuda", "cpu")
NEEDS = ("mujoco_warp", "morphgen[warp]")
"""The module the engine imports and the pip requirement that installs it."""
SERVED = "morphgen.tasks.mujoco_lockstep:MujocoLockstep"
"""The lock-step of the tasks the engine can serve: gymnasium's MuJoCo models."""
PER_EPISODE = ("terrain_roughness", "hill_height")
"""Parameters whose ground is drawn per episode into a height field, which MuJoCo Warp shares by all worlds."""
SDF_ONLY = "bvh_aabb"
"""A field MuJoCo Warp shares by all worlds and reads only for SDF geoms: bodies without one may differ in it."""
CAPACITY: dict[str, int] = {}
"""Contacts and constraints to preallocate (``make_data``'s ``nconmax``, ``njmax``): empty, MuJoCo
Warp's sizes for the model."""
REFUSED_OVERFLOW = ("NEFC", "NJMAX_NNZ", "BROADPHASE", "NARROWPHASE", "CCD", "HFIELD")
"""Overflows of MuJoCo Warp's preallocated contacts and constraints: each drops contacts silently."""
ALIVE_CHECK_EVERY = 16
"""Control steps between two looks (a device synchronisation) at whether any episode still runs."""


def check_installed() -> None:
    """ConfigError naming the extra if MuJoCo Warp is not installed, or not for this MuJoCo."""
    module, install = NEEDS
    if importlib.util.find_spec(module) is None:
        raise ConfigError(f"rollout.engine = 'warp' needs {module}, which is not installed: pip install '{install}'")
    warp_version, mujoco_version = metadata.version("mujoco-warp"), metadata.version("mujoco")
    if warp_version != mujoco_version:
        raise ConfigError(
            f"rollout.engine = 'warp': mujoco-warp {warp_version} goes with mujoco {warp_version}, and mujoco "
            f"{mujoco_version} is installed: pip install '{install}' installs the pair"
        )


def check_env(env: Any) -> None:
    """ConfigError saying why if the engine cannot run ``env``'s episodes (closes ``env``)."""
    try:
        reading_for(env)
        if env.model.opt.solver == mujoco.mjtSolver.mjSOL_PGS:
            raise ConfigError(
                f"rollout.engine = 'warp' cannot simulate {type(env).__name__}: its model uses MuJoCo's PGS "
                "solver, which MuJoCo Warp does not have"
            )
    finally:
        env.close()


_STARTED: list[bool] = []
"""Whether this process started warp (``_loaded``)."""


def _loaded() -> tuple[Any, Any]:
    """warp (started quietly: no banner, no line per kernel loaded, no warning that this machine has no
    CUDA driver, which ``rollout.device`` says already) and mujoco_warp."""
    import warp as wp

    if not _STARTED:
        wp.config.log_level = logging.ERROR
        stderr, null = os.dup(2), os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 2)  # the warning comes from warp's C++, straight to the process's stderr
        try:
            wp.init()
        finally:
            os.dup2(stderr, 2)
            os.close(stderr)
            os.close(null)
        wp.config.log_level = logging.WARNING
        _STARTED.append(True)
    import mujoco_warp as mjw

    return wp, mjw


def default_device() -> str:
    """The GPU where warp sees one, else the CPU (for testing: warp's CPU device is slow)."""
    wp, _ = _loaded()
    return "cuda" if wp.is_cuda_available() else "cpu"


def check_device(device: str) -> None:
    """ConfigError if warp cannot run on ``device`` here."""
    if device == "cuda" and default_device() != "cuda":
        raise ConfigError("rollout.device = 'cuda': warp sees no CUDA GPU on this machine; use rollout.device = 'cpu'")


@dataclasses.dataclass(frozen=True)
class Reading:
    """How an episode reads its world: ``lockstep``, the ``mujoco`` engine's reading of the env's class
    (None: the humanoid's, from its centre of mass and actuator forces)."""

    lockstep: Any
    humanoid: bool

    @property
    def healthy(self) -> str | None:
        """Which healthy check: upright (walker2d), bounded (hopper), ant, humanoid, or None (never unhealthy)."""
        return "humanoid" if self.humanoid else self.lockstep.check


def reading_for(env: Any) -> Reading:
    """The reading of ``env``'s episodes, or ConfigError saying why the engine cannot read them."""
    from gymnasium.envs.mujoco.humanoid_v5 import HumanoidEnv

    from morphgen.tasks import mujoco_lockstep as lock

    reading = lock.reading_of(env)
    humanoid = isinstance(env, HumanoidEnv) and not any(
        getattr(env, f"_include_{part}_in_observation") for part in ("cinert", "cvel", "cfrc_ext")
    )
    unread = (
        env.render_mode == "human"
        or getattr(env, "_include_cfrc_ext_in_observation", False)
        or not getattr(env, "_exclude_current_positions_from_observation", True)
    )
    if (reading is None and not humanoid) or unread:
        raise ConfigError(
            f"rollout.engine = 'warp' cannot step {type(env).__name__} with these settings: the engine "
            "reads observations and rewards from the worlds' arrays (walker2d, hopper, halfcheetah, swimmer, "
            "ant and humanoid, without contact forces, body inertias or velocities in the observation)"
        )
    return Reading(reading, reading is None)


def differing(models: list[Any]) -> list[str]:
    """The MjModel arrays in which ``models`` (of one topology) differ."""
    first, out = models[0], []
    distinct = list({id(m): m for m in models}.values())
    if len(distinct) == 1:
        return out
    for name in dir(first):
        value = getattr(first, name, None)
        if isinstance(value, np.ndarray) and value.dtype != object:
            if any(getattr(m, name).shape != value.shape for m in distinct[1:]):
                raise ConfigError(
                    f"the warp engine batches bodies of one topology; these differ in the shape of {name}"
                )
            if any(not np.array_equal(getattr(m, name), value) for m in distinct[1:]):
                out.append(name)
    return out


def world_model(models: list[Any], device: str) -> tuple[Any, Any]:
    """One MuJoCo Warp model and data on ``device`` with world i simulating ``models[i]``: the fields in
    which they differ given a world dimension and filled per world (each exactly as ``put_model`` puts
    that body alone). ConfigError if they differ where MuJoCo Warp keeps one value for all worlds."""
    from mujoco_warp._src import types, warp_util

    wp, mjw = _loaded()
    fields = {f.name: f.type for f in dataclasses.fields(types.Model) if warp_util.is_array_spec(f.type)}
    batchable = {name for name, spec in fields.items() if getattr(spec, "shape", ())[:1] == ("*",)}
    names = differing(models)
    sdf = any((m.geom_type == mujoco.mjtGeom.mjGEOM_SDF).any() for m in models)
    shared = [name for name in names if name in fields and name not in batchable and (sdf or name != SDF_ONLY)]
    if shared:
        raise ConfigError(
            f"the warp engine cannot batch these bodies: they differ in {', '.join(shared)}, which MuJoCo Warp "
            "keeps one for all worlds"
        )
    per_world = [name for name in names if name in batchable]
    n = len(models)
    with wp.ScopedDevice(device):
        try:
            model = mjw.put_model(models[0], batch_sizes=dict.fromkeys(per_world, n))
        except NotImplementedError as exc:
            raise ConfigError(f"rollout.engine = 'warp' cannot simulate this model: MuJoCo Warp says {exc}") from None
        for name in per_world:
            target = getattr(model, name)
            shape = tuple(target.shape) + tuple(getattr(target.dtype, "_shape_", ()))
            stacked = np.stack([np.asarray(getattr(m, name)).reshape(shape[1:]) for m in models])
            target.assign(wp.array(stacked, dtype=target.dtype, shape=target.shape))
        data = mjw.make_data(models[0], nworld=n, **CAPACITY)
    return model, data


class DeviceEpisodes:
    """Episodes of ``envs`` (one gymnasium class, each its own body) as MuJoCo Warp worlds on ``device``,
    stepped together on the device: ``reset`` from the envs' own resets, then ``step`` returns
    (observations, rewards, done) as device tensors, acting with the given actions or the policy's."""

    def __init__(self, envs: list[Any], device: str):
        import torch

        from morphgen.tasks.mujoco_lockstep import Settings

        self.envs, self.device = envs, device
        self.reading = reading_for(envs[0])
        self._wp, self._mjw = _loaded()
        self._torch = torch
        self._model, self._data = world_model([env.model for env in envs], device)
        # torch's views of warp's arrays (shared memory, made once: the arrays stay where they are)
        views = ("qpos", "qvel", "ctrl", "xpos", "xipos", "cfrc_ext", "qfrc_actuator", "overflow")
        self._view = {name: self._wp.to_torch(getattr(self._data, name)) for name in views}
        self.qpos, self.qvel = self._view["qpos"], self._view["qvel"]
        # on a GPU, warp launches on torch's stream, so each side sees the other's writes in order
        self._stream = self._wp.stream_from_torch(torch.cuda.current_stream()) if device == "cuda" else None
        s = Settings(envs)
        self.s = {
            k: self.tensor(v, torch.bool if k == "terminate" else torch.float32)
            for k, v in vars(s).items()
            if k != "frame_skip"
        }
        self.frame_skip = s.frame_skip
        first = envs[0]
        self._contact = bool(any(getattr(env, "_contact_cost_weight", 0.0) for env in envs))
        self._main = (
            first.model.body(first._main_body).id
            if not self.reading.humanoid and self.reading.lockstep.x_of_body
            else None
        )
        self._mass = self.tensor([env.model.body_mass for env in envs])
        self._graph: Any = None
        self._stepped = False
        self._refused = sum(int(self._mjw.OverflowType[name]) for name in REFUSED_OVERFLOW)
        self.overflowed = torch.zeros(len(envs), dtype=torch.bool, device=self.qpos.device)

    def tensor(self, values: Any, dtype: Any = None) -> Any:
        """``values`` as a tensor on the engine's device (float32 unless ``dtype``)."""
        dtype = self._torch.float32 if dtype is None else dtype
        return self._torch.as_tensor(np.asarray(values), dtype=dtype, device=self.qpos.device)

    def reset(self, seeds: Any, obs: np.ndarray) -> Any:
        """Reset env i with ``seeds[i]`` (its first observation into ``obs[i]``) and world i to its state."""
        for i, (env, seed) in enumerate(zip(self.envs, seeds, strict=True)):
            obs[i] = env.reset(seed=int(seed))[0]
        self.qpos.copy_(self.tensor([env.data.qpos for env in self.envs]))
        self.qvel.copy_(self.tensor([env.data.qvel for env in self.envs]))
        self._x = self._x_of(
            self.tensor([env.data.xpos for env in self.envs]), self.tensor([env.data.xipos for env in self.envs])
        )
        return self.tensor(obs)

    def _x_of(self, xpos: Any, xipos: Any) -> Any:
        """Each world's x as its reward reads it: the main body's, the centre of mass's, or ``qpos[0]``."""
        if self.reading.humanoid:
            return (self._mass * xipos[:, :, 0]).sum(dim=1) / self._mass.sum(dim=1)
        if self._main is not None:
            return xpos[:, self._main, 0].clone()  # not a view of warp's array, which the next step rewrites
        return self.qpos[:, 0].clone()

    def physics(self) -> None:
        """One control step of every world: ``frame_skip`` physics steps (captured once as a CUDA graph on a GPU)."""
        wp = self._wp
        with wp.ScopedDevice(self.device), wp.ScopedStream(self._stream):
            if self._graph is not None:
                wp.capture_launch(self._graph)
            elif self.device == "cuda" and self._stepped:  # the kernels are loaded: capture them
                with wp.ScopedCapture() as capture:
                    self._control_step()
                self._graph = capture.graph
                wp.capture_launch(self._graph)
            else:
                self._control_step()
        self._stepped = True

    def _control_step(self) -> None:
        for _ in range(self.frame_skip):
            self._mjw.step(self._model, self._data)
        if self._contact or self.reading.humanoid:
            self._mjw.rne_postconstraint(self._model, self._data)

    def step(self, actions: Any, alive: Any) -> tuple[Any, Any, Any]:
        """Every world one control step under ``actions`` (n, act) on the device: the observations, the
        rewards and whether each episode ended; ``alive``: the worlds whose episodes still run, where
        an overflow of the preallocated contacts is recorded (``overflowed``)."""
        torch, s, view = self._torch, self.s, self._view
        view["ctrl"].copy_(actions)
        self.physics()
        self.overflowed |= ((view["overflow"] & self._refused) != 0) & alive
        qpos, qvel = self.qpos, self.qvel
        x = self._x_of(view["xpos"], view["xipos"])
        forward = s["forward_weight"] * ((x - self._x) / s["dt"])
        self._x = x
        costs = s["ctrl_weight"] * (actions * actions).sum(dim=1)
        cfrc = view["cfrc_ext"].reshape(len(self.envs), -1)
        if self.reading.humanoid:
            forces = view["qfrc_actuator"][:, 6:]
            obs = torch.cat([qpos[:, 2:], qvel, forces], dim=1)
            contact = torch.clamp(
                s["contact_weight"] * (cfrc * cfrc).sum(dim=1),
                s["contact_cost_range"][:, 0],
                s["contact_cost_range"][:, 1],
            )
            costs = costs + contact
        else:
            r = self.reading.lockstep
            vel = qvel if r.clip is None else torch.clamp(qvel, -r.clip, r.clip)
            obs = torch.cat([qpos[:, r.skipped :], vel], dim=1)
            if self._contact:
                lo, hi = s["contact_range"][:, :1], s["contact_range"][:, 1:]
                clipped = torch.clamp(cfrc, lo, hi)
                costs = costs + s["contact_weight"] * (clipped * clipped).sum(dim=1)
        if self.reading.humanoid or self.reading.lockstep.relative_height:
            obs[:, 0] -= s["height_offset"]
        healthy = self._healthy(qpos, qvel)
        if healthy is None:
            return obs, forward - costs, torch.zeros_like(alive)
        rewards = forward + healthy * s["healthy_reward"] - costs
        return obs, rewards, ~healthy & s["terminate"]

    def _healthy(self, qpos: Any, qvel: Any) -> Any:
        """gymnasium's healthy checks, on the device."""
        s, kind = self.s, self.reading.healthy
        z_lo, z_hi = s["z_range"][:, 0], s["z_range"][:, 1]
        if kind is None:
            return None
        if kind in ("upright", "bounded"):
            z, angle = qpos[:, 1], qpos[:, 2]
            out = (z_lo < z) & (z < z_hi) & (s["angle_range"][:, 0] < angle) & (angle < s["angle_range"][:, 1])
            if kind == "bounded":
                lo, hi = s["state_range"][:, :1], s["state_range"][:, 1:]
                out &= ((lo < qpos[:, 2:]) & (qpos[:, 2:] < hi)).all(dim=1) & ((lo < qvel) & (qvel < hi)).all(dim=1)
            return out
        height = qpos[:, 2] - s["height_offset"]
        if kind == "humanoid":
            return (z_lo < height) & (height < z_hi)
        finite = self._torch.isfinite(qpos).all(dim=1) & self._torch.isfinite(qvel).all(dim=1)
        return finite & (z_lo <= height) & (height <= z_hi)


class DevicePolicy:
    """K networks of ``controller`` acting on K observations on the device (float32 torch, each
    episode's products summed over its own inputs, so a row's actions do not depend on the batch)."""

    def __init__(self, controller: Any, weights: np.ndarray, tensor: Any):
        import torch

        self.w1, self.b1, self.w2, self.b2 = (tensor(layer) for layer in controller.layers(weights))
        self._tanh_hidden = controller.hidden_activation == "tanh"
        self._torch = torch

    def act(self, obs: Any) -> Any:
        hid = (obs[:, :, None] * self.w1).sum(dim=1) + self.b1
        if self._tanh_hidden:
            hid = self._torch.tanh(hid)
        return self._torch.tanh((hid[:, :, None] * self.w2).sum(dim=1) + self.b2)


def run_on_device(batch: EpisodeBatch, pool: EnvPool) -> EpisodeResults:
    """Every episode of ``batch`` on MuJoCo Warp, to termination or ``max_steps`` (``run_batch``'s
    contract): the episodes that ended stay in their worlds, masked, until every one has."""
    import torch

    envs = pool.take(batch.task, batch.env_kwargs, batch.morphologies)
    episodes = DeviceEpisodes(envs, batch.device or "cpu")
    k = len(batch)
    obs = episodes.reset(batch.seeds, np.zeros((k, batch.controller.obs_dim)))
    policy = DevicePolicy(batch.controller, batch.weights, episodes.tensor)
    returns = torch.zeros(k, dtype=torch.float64, device=obs.device)
    lengths = torch.zeros(k, dtype=torch.int64, device=obs.device)
    alive = torch.ones(k, dtype=torch.bool, device=obs.device)
    for t in range(batch.max_steps):
        obs, rewards, done = episodes.step(policy.act(obs), alive)
        returns += torch.where(alive, rewards.double(), 0.0)
        lengths += alive
        alive &= ~done
        if (t + 1) % ALIVE_CHECK_EVERY == 0 and not bool(alive.any()):
            break
    if bool(episodes.overflowed.any()):
        bad = torch.nonzero(episodes.overflowed)[:, 0].tolist()
        task = getattr(envs[0], "task", None)
        named = "; ".join(f"({task.describe(envs[i].morphology)})" if task else str(i) for i in bad[:3])
        raise RuntimeError(
            f"MuJoCo Warp's preallocated contacts or constraints overflowed for the bodies at morphologies {named}, "
            "which would drop contacts; the warp engine refuses such a step (rollout.engine = 'mujoco' runs them)"
        )
    return EpisodeResults(returns.cpu().numpy(), lengths.cpu().numpy())
