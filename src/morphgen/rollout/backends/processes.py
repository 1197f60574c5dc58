"""processes: persistent worker processes, one per core, fed slices of a batch on demand.

Each worker keeps its environments between batches and steps its slice in lock-step; a slice
goes to whichever worker is free (``backends.split_batch`` says how a batch is cut). A worker that
dies (killed, out of memory) is replaced and its slice re-run; since an episode is fixed by its
row, the results are the same as without the fault. Workers that keep dying before they answer
are an error, not a fault to retry.

Workers are fresh interpreters that import only the rollout code (``python -c``, talking over a
socket pair), never the parent's ``__main__``: a script that calls ``morphgen.train`` at top level
is not re-run in each of them, nothing of the parent process is changed to start them (so a run
started from a thread races no other thread), and a worker carries numpy, gymnasium and the
simulators, not torch or the training loop. A worker sees its parent's environment and ``sys.path``.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import traceback
from collections import deque
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait

from morphgen.errors import WorkerError
from morphgen.rollout.backends import split_batch
from morphgen.rollout.episodes import EnvPool, EpisodeBatch, EpisodeResults, run_batch

MAX_START_FAILURES = 3
"""Workers that die before answering this many times in a row stop the run."""

_MODULES = "modules"

_START = "from morphgen.rollout.backends.processes import serve; serve({fd})"


def serve(fd: int) -> None:
    """A worker process's life: answer batches on the connection ``fd`` until told to stop or orphaned."""
    _worker_main(Connection(fd))


def _worker_main(conn: Connection) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the run; workers just end
    pool = EnvPool()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            break
        if msg is None:
            break
        if msg == _MODULES:
            conn.send(sorted(sys.modules))
            continue
        key, batch = msg
        try:
            answer = (key, run_batch(batch, pool))
        except Exception as exc:
            exc.add_note(f"raised in a morphgen worker process:\n{traceback.format_exc()}")
            answer = (key, exc)
        try:
            conn.send(answer)
        except OSError:  # the parent is gone (stopped, or killed): nothing is waiting for the answer
            break
    pool.close()


@dataclass
class _Worker:
    process: subprocess.Popen
    conn: Connection
    answered: bool = False


class ProcessBackend:
    def __init__(self, workers: int, address: str | None = None):
        self.workers = workers
        self._pool = [self._spawn() for _ in range(workers)]
        self.restarts = 0
        self._start_failures = 0

    @staticmethod
    def _spawn() -> _Worker:
        parent, child = mp.Pipe()
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
        try:
            proc = subprocess.Popen(
                [sys.executable, "-c", _START.format(fd=child.fileno())],
                pass_fds=(child.fileno(),),
                stdin=subprocess.DEVNULL,
                env=env,
                process_group=0,  # a terminal's Ctrl-C is the parent's to handle; a worker ends with it
            )
        finally:
            child.close()
        return _Worker(proc, parent)

    def worker_pids(self) -> list[int]:
        return [w.process.pid for w in self._pool]

    def worker_modules(self) -> list[list[str]]:
        """The modules each live worker has imported (asked between batches; waits for start-up)."""
        for worker in self._pool:
            worker.conn.send(_MODULES)
        return [worker.conn.recv() for worker in self._pool]

    def _replace(self, index: int) -> None:
        old = self._pool[index]
        old.conn.close()
        with contextlib.suppress(subprocess.TimeoutExpired):
            old.process.wait(timeout=1)
        if not old.answered:
            self._start_failures += 1
            if self._start_failures >= MAX_START_FAILURES:
                raise WorkerError(
                    f"episode workers died before answering {self._start_failures} times in a row "
                    f"(last exit code {old.process.returncode}); see the messages above"
                )
        self._pool[index] = self._spawn()
        self.restarts += 1

    def run(self, batch: EpisodeBatch) -> EpisodeResults:
        slices = split_batch(batch, self.workers)
        todo = deque(range(len(slices)))
        results: dict[int, EpisodeResults] = {}
        busy: dict[int, int] = {}  # worker index -> slice index
        error: Exception | None = None
        while busy or (error is None and len(results) < len(slices)):
            if error is None:
                self._dispatch(batch, slices, todo, busy)
            if not busy:
                continue
            waitables = {self._pool[w].conn: w for w in busy}  # a dead worker's end reads as closed
            for ready in wait(list(waitables)):
                w = waitables[ready]
                if w not in busy:
                    continue
                worker = self._pool[w]
                try:
                    if not worker.conn.poll():
                        raise EOFError
                    key, result = worker.conn.recv()
                except (EOFError, OSError):
                    todo.appendleft(busy.pop(w))
                    self._replace(w)
                    continue
                del busy[w]
                worker.answered = True
                self._start_failures = 0
                if isinstance(result, Exception):
                    error = error or result  # raised once every other worker has answered
                else:
                    results[key] = result
        if error is not None:
            raise error
        return EpisodeResults.concat([results[k] for k in range(len(slices))])

    def _dispatch(self, batch: EpisodeBatch, slices: list[tuple[int, int]], todo: deque, busy: dict) -> None:
        """Give every idle worker the next slice; a worker found dead is replaced first."""
        for w in range(len(self._pool)):
            if w in busy or not todo:
                continue
            key = todo.popleft()
            start, stop = slices[key]
            try:
                self._pool[w].conn.send((key, batch.rows(start, stop)))
                busy[w] = key
            except (BrokenPipeError, OSError):
                todo.appendleft(key)
                self._replace(w)

    def close(self, abort: bool = False) -> None:
        for worker in self._pool:
            if abort:
                worker.process.kill()
            else:
                with contextlib.suppress(BrokenPipeError, OSError):
                    worker.conn.send(None)
        for worker in self._pool:
            try:
                worker.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                worker.process.kill()
                worker.process.wait()
            worker.conn.close()
        self._pool = []
