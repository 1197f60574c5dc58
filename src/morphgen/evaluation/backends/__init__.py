"""Backends run an EpisodeBatch somewhere: ``serial`` (this process), ``processes`` (the default:
persistent workers on every core) or ``ray`` (a local or existing Ray cluster).

Every backend returns the same results for the same batch: an episode is fixed by its row.
Adding a backend is one new module defining a class ``(workers, address)`` with ``run``/``close``,
plus one line in ``_BACKENDS``.
"""

from __future__ import annotations

import importlib
import os
from typing import Protocol

from morphgen.checks import ConfigError, int_at_least
from morphgen.evaluation.rollout import EpisodeBatch, EpisodeResults

# name: (module, class)
_BACKENDS = {
    "serial": ("morphgen.evaluation.backends.serial", "SerialBackend"),
    "processes": ("morphgen.evaluation.backends.processes", "ProcessBackend"),
    "ray": ("morphgen.evaluation.backends.ray_cluster", "RayBackend"),
}


class Backend(Protocol):
    workers: int

    def run(self, batch: EpisodeBatch) -> EpisodeResults: ...

    def close(self, abort: bool = False) -> None:
        """Release the workers; ``abort``: the run is stopping, do not wait for work under way."""


def names() -> tuple[str, ...]:
    return tuple(_BACKENDS)


MAX_WORKERS_PER_CORE = 4


def check(name: str, workers: int | None, ray_address: str | None = None) -> None:
    """ConfigError naming the field if ``name`` or ``workers`` is not allowed.

    Workers on this machine are bounded by ``MAX_WORKERS_PER_CORE`` per core: far more only
    thrash (a cluster's size comes from the cluster, not from this setting).
    """
    if name not in _BACKENDS:
        raise ConfigError(f"evaluation.backend: unknown backend {name!r}; allowed: {', '.join(_BACKENDS)}")
    if workers is not None:
        int_at_least("evaluation.workers", workers, 1)
        cores = default_workers()
        if ray_address is None and workers > MAX_WORKERS_PER_CORE * cores:
            raise ConfigError(
                f"evaluation.workers = {workers} is more than {MAX_WORKERS_PER_CORE} per core "
                f"({cores} cores here); use at most {MAX_WORKERS_PER_CORE * cores}"
            )


def default_workers() -> int:
    """The cores this process may use."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def make(name: str, workers: int | None = None, ray_address: str | None = None) -> Backend:
    """Start backend ``name`` with ``workers`` workers (default: every core)."""
    check(name, workers, ray_address)
    module, cls = _BACKENDS[name]
    backend_cls = getattr(importlib.import_module(module), cls)
    return backend_cls(workers=workers or default_workers(), address=ray_address)


def guided_chunks(n: int, workers: int) -> list[tuple[int, int]]:
    """Split range(n) into shrinking slices: each takes 1/(2 x workers) of what is left.

    Large slices first keep batches big; small ones last let every worker finish together.
    """
    out, start = [], 0
    while start < n:
        size = max(1, -(-(n - start) // (2 * workers)))
        out.append((start, start + size))
        start += size
    return out
