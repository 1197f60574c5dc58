"""Runs trained in lock-step: one process, one engine, every run's episodes of a generation in one batch.

Each run trains in a thread of its own exactly as ``training.run`` trains it alone (its lock, its
files, its checkpoints), but its episodes go through a ``Gate``: a run that asks for episodes
waits until every run still training has asked too, then all their batches run as one (one per
task and episode settings), and each run gets its own rows back. An episode is fixed by its row,
so every run's numbers, and so its files, are those it gives alone; the lock-step changes only how
large the batches are that the engine sees.
"""

from __future__ import annotations

import dataclasses
import json
import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from morphgen.core.stopping import stop_on_signals
from morphgen.errors import Stopped
from morphgen.evolution import training
from morphgen.rollout import EpisodeBatch, backends
from morphgen.rollout.episodes import EpisodeResults

TICK_S = 0.5
"""How often the serving thread calls its ``tick`` while runs compute between batches."""


ROWS = ("morphologies", "weights", "seeds")


def _key(batch: EpisodeBatch) -> tuple[Any, ...]:
    """What episodes must share to run in one batch: everything of a batch but its ``ROWS``."""
    values = (getattr(batch, f.name) for f in dataclasses.fields(batch) if f.name not in ROWS)
    return tuple(json.dumps(v, sort_keys=True, default=repr) if isinstance(v, dict) else v for v in values)


def merged(batches: Sequence[EpisodeBatch]) -> EpisodeBatch:
    """The rows of ``batches`` (which share a ``_key``) as one batch, in the order given."""
    first = batches[0]
    return dataclasses.replace(
        first,
        morphologies=np.concatenate([b.morphologies for b in batches]),
        weights=np.concatenate([b.weights for b in batches]),
        seeds=np.concatenate([b.seeds for b in batches]),
    )


class Gate:
    """Where the runs of a lock-step ask for episodes (``port(i).run``) and the serving thread runs
    them on ``engine`` (``serve``): a flush whenever every run still training is waiting."""

    def __init__(self, engine: backends.Backend, runs: int):
        self.engine = engine
        self._live = runs
        self._asked: dict[int, EpisodeBatch] = {}
        self._answers: dict[int, EpisodeResults] = {}
        self._failed: BaseException | None = None
        self._cond = threading.Condition()
        self._here: backends.Backend | None = None

    def port(self, index: int) -> _Port:
        """Run ``index``'s backend: its ``run`` waits for the flush, its ``close`` does nothing."""
        return _Port(self, index)

    def ask(self, index: int, batch: EpisodeBatch) -> EpisodeResults:
        with self._cond:
            self._raise_if_failed()
            self._asked[index] = batch
            self._cond.notify_all()
            while index not in self._answers:
                self._cond.wait()
                self._raise_if_failed()
            return self._answers.pop(index)

    def leave(self) -> None:
        """A run finished or failed: the flush no longer waits for it."""
        with self._cond:
            self._live -= 1
            self._cond.notify_all()

    def fail(self, exc: BaseException) -> None:
        """Stop every run at its next request for episodes (a run failed, or the lock-step was stopped)."""
        with self._cond:
            if self._failed is None:
                self._failed = exc
            self._cond.notify_all()

    def _raise_if_failed(self) -> None:
        if self._failed is not None:
            raise Stopped("the lock-step stopped", getattr(self._failed, "signal", 0))

    def serve(self, tick: Callable[[], None] = lambda: None) -> None:
        """Run the runs' batches until every run has left (or one failed: then return at once)."""
        while True:
            with self._cond:
                while self._failed is None and self._live and len(self._asked) < self._live:
                    if not self._cond.wait(TICK_S):
                        tick()
                if self._failed is not None or not self._live:
                    return
                asked, self._asked = self._asked, {}
            answers = self._run(asked)
            with self._cond:
                self._answers.update(answers)
                self._cond.notify_all()

    def _run(self, asked: dict[int, EpisodeBatch]) -> dict[int, EpisodeResults]:
        """Every asked batch run as one per ``_key``, the runs in index order; each run's own rows back."""
        groups: dict[tuple[Any, ...], list[int]] = {}
        for index in sorted(asked):
            groups.setdefault(_key(asked[index]), []).append(index)
        out: dict[int, EpisodeResults] = {}
        for indices in groups.values():
            batch = merged([asked[i] for i in indices])
            if batch.engine == "warp":
                if self._here is None:
                    self._here = backends.on_device()
                res = self._here.run(batch)
            else:
                res = self.engine.run(batch)
            start = 0
            for i in indices:
                stop = start + len(asked[i])
                out[i] = EpisodeResults(res.returns[start:stop], res.lengths[start:stop])
                start = stop
        return out


@dataclasses.dataclass
class _Port:
    gate: Gate
    index: int

    def run(self, batch: EpisodeBatch) -> EpisodeResults:
        return self.gate.ask(self.index, batch)

    def close(self, abort: bool = False) -> None:
        """The gate's engine is closed by ``train_together``."""


def train_together(
    prepared: Sequence[training.Prepared],
    engine: backends.Backend,
    *,
    tracks: Sequence[Any] | None = None,
    tick: Callable[[], None] = lambda: None,
) -> list[training.Summary]:
    """Train every ``prepared`` run to its plan's length in lock-step on ``engine`` (which the caller
    starts and closes); ``tracks``: how each run is watched live (``training.run``'s ``track``).

    A run's failure stops the others at their next safe point (each left resumable, as a stopped
    run is) and is raised here; so is a Ctrl-C or SIGTERM, as ``Stopped``."""
    tracks = list(tracks) if tracks is not None else [None] * len(prepared)
    gate = Gate(engine, len(prepared))
    summaries: dict[int, training.Summary] = {}
    errors: dict[int, BaseException] = {}

    def one(index: int) -> None:
        try:
            summaries[index] = training.train_on(prepared[index], gate.port(index), progress=False, track=tracks[index])
        except BaseException as exc:
            errors[index] = exc
            gate.fail(exc)
        finally:
            gate.leave()

    threads = [threading.Thread(target=one, args=(i,), name=f"morphgen-run-{i}") for i in range(len(prepared))]
    try:
        with stop_on_signals():
            for thread in threads:
                thread.start()
            gate.serve(tick)
            for thread in threads:
                while thread.is_alive():
                    thread.join(TICK_S)
    except BaseException as exc:
        gate.fail(exc)
        for thread in threads:
            if thread.ident is not None:
                thread.join()
        raise
    first = [errors[i] for i in sorted(errors) if not isinstance(errors[i], Stopped)]
    if first:
        raise first[0]
    if errors:
        raise errors[min(errors)]
    return [summaries[i] for i in range(len(prepared))]
