"""ray: slices of a batch as Ray tasks, on a local Ray or an existing cluster (``address``).

Ray reuses its worker processes, so each keeps its environments between batches. A task whose
worker or node dies is retried by Ray itself (``max_retries``); an episode is fixed by its row,
so a retried slice returns what the lost one would have. A node whose C library rounds sin, exp,
pow, ... otherwise than the driver's (``kernels.libm_fingerprint``) refuses its slices, so a mixed
cluster stops the run instead of mixing episodes of two kinds into it.
"""

from __future__ import annotations

import platform
import socket

from morphgen.core import kernels
from morphgen.errors import ConfigError, ReproducibilityError
from morphgen.rollout.backends import split_batch
from morphgen.rollout.episodes import EnvPool, EpisodeBatch, EpisodeResults, run_batch

MAX_RETRIES = 5
CONNECT_TIMEOUT_S = 3.0

_POOL: EnvPool | None = None


def _run_slice(batch: EpisodeBatch, libm_fingerprint: str) -> EpisodeResults:
    global _POOL
    here = kernels.libm_fingerprint()
    if here != libm_fingerprint:
        raise ReproducibilityError(
            f"Ray node {platform.node()}: its C library rounds sin, exp, pow, ... otherwise than the driver's "
            f"(libm_fingerprint {here}, the driver's {libm_fingerprint}), so its episodes would differ; "
            "run on nodes of one kind"
        )
    if _POOL is None:
        _POOL = EnvPool()
    return run_batch(batch, _POOL)


def check_reachable(address: str) -> None:
    """ConfigError within seconds if nothing answers at ``address`` (HOST:PORT), instead of Ray's long wait."""
    host, sep, port = address.rpartition(":")
    if not sep or not port.isdigit():
        raise ConfigError(f"rollout.ray_address must be 'auto' or HOST:PORT, got {address!r}")
    try:
        with socket.create_connection((host, int(port)), timeout=CONNECT_TIMEOUT_S):
            pass
    except OSError as exc:
        raise ConfigError(
            f"rollout.ray_address: no Ray cluster answers at {address} ({exc}); "
            "start one with `ray start --head` or drop --ray-address for a local Ray"
        ) from None


class RayBackend:
    needs = ("ray", "morphgen[ray]")

    def __init__(self, workers: int, address: str | None = None):
        import ray

        self._ray = ray
        self._owns_ray = False
        if not ray.is_initialized():
            if address is None:
                ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False)
            else:
                if address != "auto":
                    check_reachable(address)
                try:
                    ray.init(address=address, log_to_driver=False, configure_logging=False)
                except ConnectionError as exc:
                    raise ConfigError(f"rollout.ray_address: {exc}") from None
            self._owns_ray = True
        self.workers = workers if address is None else max(1, int(ray.cluster_resources().get("CPU", workers)))
        self._remote = ray.remote(num_cpus=1, max_retries=MAX_RETRIES, retry_exceptions=False)(_run_slice)

    def run(self, batch: EpisodeBatch) -> EpisodeResults:
        slices = split_batch(batch, self.workers)
        libm = kernels.libm_fingerprint()
        refs = [self._remote.remote(batch.rows(start, stop), libm) for start, stop in slices]
        try:
            return EpisodeResults.concat(self._ray.get(refs))
        except ReproducibilityError as exc:  # Ray's wrapper carries the node's traceback: keep one line
            raise ReproducibilityError(str(getattr(exc, "cause", exc))) from None

    def close(self, abort: bool = False) -> None:
        if self._owns_ray:
            self._ray.shutdown()
            self._owns_ray = False
