"""Backends run an EpisodeBatch somewhere: ``serial`` (this process), ``threads`` (threads of this
process, for the MuJoCo tasks), ``processes`` (the default: persistent workers on every core) or
``ray`` (a local or existing Ray cluster).

Every backend returns the same results for the same batch: an episode is fixed by its row.
Adding a backend is one module defining a class ``(workers, address)`` with ``run``/``close``
(the ``Backend`` protocol) and ``register(name, "module:Class")``; installed packages can add
theirs through the ``morphgen.backends`` entry-point group.
"""

from __future__ import annotations

import importlib.util
import itertools
import os
from typing import Any, Protocol

from morphgen import tasks
from morphgen.core.checks import int_at_least
from morphgen.core.registry import Registry, check_call, check_methods
from morphgen.core.renames import renamed_attribute
from morphgen.errors import ConfigError
from morphgen.rollout.episodes import EpisodeBatch, EpisodeResults

# method: how a run calls it (arguments after self, keywords), as the error shows it
_CALLS = {
    "run": ((None,), {}, "run(batch)"),
    "close": ((), {"abort": False}, "close(abort=False)"),
}


def _check_backend(name: str, cls: Any) -> None:
    """PluginError naming the backend if it cannot be built as ``cls(workers=N, address=A)`` or lacks
    a method of the ``Backend`` protocol, or takes other arguments."""
    what, protocol = REGISTRY.describe(name), "morphgen.rollout.backends.Backend"
    check_call(what, cls, "cls(workers=N, address=A)", kwargs={"workers": 1, "address": None}, protocol=protocol)
    check_methods(what, cls, _CALLS, protocol)


REGISTRY = Registry(
    "backend",
    "morphgen.backends",
    {
        "serial": "morphgen.rollout.backends.serial:SerialBackend",
        "threads": "morphgen.rollout.backends.threads:ThreadBackend",
        "processes": "morphgen.rollout.backends.processes:ProcessBackend",
        "ray": "morphgen.rollout.backends.ray_cluster:RayBackend",
    },
    check=_check_backend,
)


class Backend(Protocol):
    """Where a batch of episodes runs. Built as ``cls(workers=N, address=A)``; then any number of
    ``run`` calls and one ``close``.

    What must hold: ``run`` returns exactly what ``serial`` returns for the same batch (an episode
    is fixed by its row: morphology, weights, reset seed), whatever the split over workers, the
    reuse of environments or the faults survived on the way.
    """

    workers: int
    needs: tuple[str, str]
    """Optional: (a module the backend imports, the pip requirement that installs it), e.g.
    ``("ray", "morphgen[ray]")``; asking for the backend without it is a one-line error naming it."""

    def run(self, batch: EpisodeBatch) -> EpisodeResults:
        """Returns and lengths of every episode of ``batch``, in its row order."""

    def close(self, abort: bool = False) -> None:
        """Release the workers; ``abort``: the run is stopping, do not wait for work under way."""


def register(name: str, target: str | type | None = None) -> Any:
    """Add backend ``name``: ``register("slurm", "mypkg.slurm:SlurmBackend")`` or ``@register("slurm")``."""
    return REGISTRY.register(name, target)


def names() -> tuple[str, ...]:
    return REGISTRY.names()


MAX_WORKERS_PER_CORE = 4


def check(name: str, workers: int | None, ray_address: str | None = None) -> None:
    """ConfigError naming the field if ``name`` or ``workers`` is not allowed.

    Workers on this machine are bounded by ``MAX_WORKERS_PER_CORE`` per core: far more only
    thrash (a cluster's size comes from the cluster, not from this setting).
    """
    if workers is not None:
        int_at_least("rollout.workers", workers, 1)
        cores = default_workers()
        if ray_address is None and workers > MAX_WORKERS_PER_CORE * cores:
            raise ConfigError(
                f"rollout.workers = {workers} is more than {MAX_WORKERS_PER_CORE} per core "
                f"({cores} cores here); use at most {MAX_WORKERS_PER_CORE * cores}"
            )
    try:
        name = REGISTRY.canonical(name)
    except ConfigError as exc:
        raise ConfigError(f"rollout.backend: {exc}") from None
    module, install = getattr(REGISTRY.load(name), "needs", (None, None))
    if module is not None and importlib.util.find_spec(module) is None:
        raise ConfigError(f"rollout.backend = {name!r} needs {module}, which is not installed: pip install '{install}'")


def default_workers() -> int:
    """The cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def start(name: str, workers: int | None = None, ray_address: str | None = None) -> Backend:
    """Start backend ``name`` with ``workers`` workers (default: every core), checked first."""
    check(name, workers, ray_address)
    return start_checked(name, workers, ray_address)


def start_checked(name: str, workers: int | None, ray_address: str | None) -> Backend:
    """Start a plan's backend (its ``rollout.backend``, ``.workers``, ``.ray_address``), which the plan
    checked on the machine it runs on (``config.plan``, ``config.derived``), without checking it again."""
    return REGISTRY.load(name)(workers=workers or default_workers(), address=ray_address)


def on_device() -> Backend:
    """Where the warp engine's batches run: this process, whose device is the parallel part (each
    worker process would compile the engine's kernels again, and share the one device)."""
    return start_checked("serial", 1, None)


def split_batch(batch: EpisodeBatch, workers: int) -> list[tuple[int, int]]:
    """How a backend splits ``batch`` over ``workers``: as ``(start, stop)`` row ranges.

    A task with a lockstep pays fixed costs per step, shared by its batch, so large batches are
    cheapest: one slice per worker (measured on bipedal: a third more steps per second than
    shrinking slices). Stepped one env at a time, the cost is per episode, and shrinking slices
    let every worker finish together.
    """
    n = len(batch)
    if tasks.get(batch.task).lockstep is not None:
        parts = min(n, workers)
        bounds = [n * i // parts for i in range(parts + 1)] if parts else [0]
        return list(itertools.pairwise(bounds))
    out, start = [], 0
    while start < n:  # each slice takes 1/(2 x workers) of what is left
        size = max(1, -(-(n - start) // (2 * workers)))
        out.append((start, start + size))
        start += size
    return out


def __getattr__(name: str) -> Any:
    return globals()[renamed_attribute(__name__, name)]
