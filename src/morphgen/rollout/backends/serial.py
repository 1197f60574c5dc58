"""serial: every episode in this process, all of a batch in lock-step."""

from __future__ import annotations

from morphgen.rollout.episodes import EnvPool, EpisodeBatch, EpisodeResults, run_batch


class SerialBackend:
    def __init__(self, workers: int = 1, address: str | None = None):
        self.workers = 1
        self._pool = EnvPool()

    def run(self, batch: EpisodeBatch) -> EpisodeResults:
        return run_batch(batch, self._pool)

    def close(self, abort: bool = False) -> None:
        self._pool.close()
