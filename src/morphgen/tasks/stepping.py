"""How the rollout engine steps the environments of one batch together.

A task may give its ``Task`` a ``lockstep`` factory (the callable, or its ``"module:attr"`` entry
point, loaded when first used): given the batch's environments, it returns an object with the
three methods of ``OneByOne`` that steps all still-running episodes at once (shared arithmetic,
vectorised sensors). It must return exactly what ``env.reset`` and ``env.step`` return, one
environment at a time; ``OneByOne`` is that reference and what every other task uses.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from morphgen.core.registry import check_call, check_methods, load_entry


class Stepper(Protocol):
    """Steps environments 0..n-1 of its list together; slots can be swapped to keep live ones first."""

    def reset(self, seeds: Sequence[int], obs: np.ndarray) -> None:
        """Reset environment i with ``seeds[i]``, writing its first observation into ``obs[i]``."""

    def step(self, actions: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Step environments 0..n-1 (n = len(actions)); observations into ``obs[:n]``.

        Returns rewards (n,) float64 and done (n,) bool (terminated or truncated).
        """

    def swap(self, a: int, b: int) -> None:
        """Exchange slots a and b."""


def stepper_for(factory: str | Callable[[list[Any]], Stepper] | None, envs: Sequence[Any]) -> Stepper:
    """The Stepper ``factory`` (a task's ``lockstep``) builds for ``envs``; ``OneByOne`` without one."""
    if factory is None:
        return OneByOne(envs)
    if isinstance(factory, str):
        factory = load_entry(factory)
    return factory(list(envs))


class OneByOne:
    """The reference Stepper: ``env.reset`` and ``env.step``, one environment after another."""

    def __init__(self, envs: Sequence[Any]):
        self.envs = list(envs)

    def reset(self, seeds: Sequence[int], obs: np.ndarray) -> None:
        for i, (env, seed) in enumerate(zip(self.envs, seeds, strict=True)):
            obs[i] = env.reset(seed=int(seed))[0]

    def step(self, actions: np.ndarray, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = len(actions)
        rewards = np.empty(n)
        done = np.empty(n, dtype=bool)
        for i in range(n):
            obs[i], rewards[i], terminated, truncated, _ = self.envs[i].step(actions[i])
            done[i] = terminated or truncated
        return rewards, done

    def swap(self, a: int, b: int) -> None:
        self.envs[a], self.envs[b] = self.envs[b], self.envs[a]


# method: how a batch of episodes calls it (arguments after self, keywords), as the error shows it
_CALLS = {
    "reset": ((None, None), {}, "reset(seeds, obs)"),
    "step": ((None, None), {}, "step(actions, obs)"),
    "swap": ((0, 1), {}, "swap(a, b)"),
}
_PROTOCOL = "morphgen.tasks.stepping.Stepper"


def check_stepper(what: str, factory: Any) -> None:
    """PluginError naming the task (``what``) if its lockstep cannot be built as ``factory(envs)`` or,
    when it is a class, lacks a method of the ``Stepper`` protocol or takes other arguments."""
    check_call(what, factory, "lockstep(envs)", ([],), protocol=_PROTOCOL)
    if isinstance(factory, type):
        check_methods(what, factory, _CALLS, _PROTOCOL)
