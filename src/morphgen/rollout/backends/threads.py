"""threads: a batch's slices on threads of this process, one pool of environments per thread.

MuJoCo's batch module steps its simulations with the GIL released, so walker2d and ant slices
run side by side on a run's cores without worker processes; Box2D holds the GIL, so bipedal gains
nothing. Each episode is fixed by its row, so the results are serial's.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

from morphgen import tasks
from morphgen.rollout.backends import split_batch
from morphgen.rollout.episodes import EnvPool, EpisodeBatch, EpisodeResults, run_batch


class ThreadBackend:
    def __init__(self, workers: int = 1, address: str | None = None):
        self.workers = workers
        self._pools = [EnvPool() for _ in range(workers)]
        self._threads = ThreadPoolExecutor(workers, thread_name_prefix="morphgen-rollout")

    def run(self, batch: EpisodeBatch) -> EpisodeResults:
        tasks.get(batch.task)  # loaded here, so that the threads only read the registry
        slices = split_batch(batch, self.workers)
        futures = [
            self._threads.submit(run_batch, batch.rows(start, stop), pool)
            for (start, stop), pool in zip(slices, self._pools, strict=False)
        ]
        return EpisodeResults.concat([future.result() for future in futures])

    def close(self, abort: bool = False) -> None:
        self._threads.shutdown(wait=True, cancel_futures=abort)
        for pool in self._pools:
            pool.close()
