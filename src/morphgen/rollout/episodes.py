"""Batched episodes: K environments stepped in lock-step, one network call per step for all of them.

An episode is fixed by (morphology, weights, reset seed) alone, so any split of a batch over
workers, and any reuse of environments, gives the same returns and lengths.
"""

from __future__ import annotations

import dataclasses
import json
from collections import OrderedDict
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from morphgen import tasks
from morphgen.controller import Controller
from morphgen.tasks.stepping import stepper_for


@dataclass(frozen=True)
class EpisodeBatch:
    """K episodes to run: row k is morphology k with weights k from reset seed k."""

    task: str
    controller: Controller
    morphologies: np.ndarray  # (K, n_params)
    weights: np.ndarray  # (K, n_weights)
    seeds: np.ndarray  # (K,) integers
    max_steps: int
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    task_entry: str = ""
    """The task's entry point (filled in from the registry): how a worker process finds a user's task."""
    engine: str = "mujoco"
    """What steps the simulations: ``mujoco`` (the task's own stepping) or ``warp`` (MuJoCo Warp worlds)."""
    device: str | None = None
    """Where the warp engine runs: ``cuda`` or ``cpu``."""

    def __post_init__(self) -> None:
        if not self.task_entry:
            object.__setattr__(self, "task_entry", tasks.REGISTRY.entry(self.task))

    def __len__(self) -> int:
        return len(self.seeds)

    def rows(self, start: int, stop: int) -> EpisodeBatch:
        """Episodes start..stop-1 as a batch of their own."""
        return dataclasses.replace(
            self,
            morphologies=self.morphologies[start:stop],
            weights=self.weights[start:stop],
            seeds=self.seeds[start:stop],
        )


@dataclass
class EpisodeResults:
    returns: np.ndarray  # (K,) float64
    lengths: np.ndarray  # (K,) int64

    @staticmethod
    def concat(parts: list[EpisodeResults]) -> EpisodeResults:
        return EpisodeResults(np.concatenate([p.returns for p in parts]), np.concatenate([p.lengths for p in parts]))


class EnvPool:
    """Environments kept across batches, keyed by task, settings and morphology (least recent evicted)."""

    def __init__(self, max_morphologies: int = 96):
        self.max_morphologies = max_morphologies
        self._envs: OrderedDict[tuple, list[Any]] = OrderedDict()

    def take(self, task: str, env_kwargs: dict[str, Any], morphologies: np.ndarray) -> list[Any]:
        """One environment per row of ``morphologies``, built only when none is free to reuse."""
        needed: dict[tuple, int] = {}
        out = []
        settings = json.dumps(env_kwargs, sort_keys=True, default=repr)
        for morph in morphologies:
            key = (task, settings, tuple(float(v) for v in morph))
            envs = self._envs.setdefault(key, [])
            self._envs.move_to_end(key)
            used = needed.get(key, 0)
            if used == len(envs):
                envs.append(tasks.get(task).make_env(morphology=morph, **env_kwargs))
            out.append(envs[used])
            needed[key] = used + 1
        while len(self._envs) > self.max_morphologies:
            _, evicted = self._envs.popitem(last=False)
            for env in evicted:
                env.close()
        return out

    def close(self) -> None:
        for envs in self._envs.values():
            for env in envs:
                env.close()
        self._envs.clear()


def run_batch(batch: EpisodeBatch, pool: EnvPool) -> EpisodeResults:
    """Run every episode of ``batch`` to termination or ``max_steps``; finished ones leave the batch.

    All episodes start together, so every one still running has taken the same number of steps.
    The task's ``lockstep`` (``OneByOne`` if it has none) steps the running ones together.
    """
    tasks.REGISTRY.adopt({batch.task: batch.task_entry})
    if batch.engine == "warp":
        from morphgen.rollout.warp_engine import run_on_device

        return run_on_device(batch, pool)
    k = len(batch)
    task = tasks.get(batch.task)
    envs = pool.take(batch.task, batch.env_kwargs, batch.morphologies)
    stepper = stepper_for(task.lockstep, envs)
    policy = batch.controller.policy(batch.weights)
    obs_rows = policy.obs[:, 0]
    stepper.reset(batch.seeds, obs_rows)
    returns, lengths = np.zeros(k), np.zeros(k, dtype=np.int64)
    running = np.zeros(k)  # the return so far of the episode in each slot
    slot_episode = list(range(k))  # which episode each slot of the running prefix holds
    active, t = k, 0
    while active:
        rewards, done = stepper.step(policy.act(active), obs_rows)
        running[:active] += rewards
        t += 1
        if t >= batch.max_steps:
            done[:] = True
        if not done.any():
            continue
        for slot in np.flatnonzero(done)[::-1].tolist():
            episode = slot_episode[slot]
            returns[episode], lengths[episode] = running[slot], t
            active -= 1
            if slot != active:
                stepper.swap(slot, active)
                policy.swap(slot, active)
                slot_episode[slot] = slot_episode[active]
                running[slot] = running[active]
    return EpisodeResults(returns, lengths)
