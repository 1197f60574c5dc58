"""One writer per run directory (``RunLock``, also across hosts) and one scorer per experiment."""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from morphgen.errors import RunDirError
from morphgen.store.layout import LOCK, SCORES_LOCK, json_bytes

LOCK_STALE_S = 900.0
"""A lock held from another host counts as abandoned once its heartbeat is this old."""


def _process_start(pid: int) -> str | None:
    """When process ``pid`` started (clock ticks since boot), to tell a live holder from a reused pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class RunLock:
    """An exclusive lock on a run directory for the life of the writing process.

    ``run.lock`` holds the holder's host, pid and start time. Locally an ``flock`` on it is the
    lock (the kernel drops it when the process dies); on storage shared by several hosts where
    flock does not reach, the holder's record and its heartbeat (the file's mtime, refreshed every
    generation) stand in: a record from another host is honoured until it is ``LOCK_STALE_S`` old,
    one from this host until its process is gone.
    """

    def __init__(self, path: str | Path):
        self.file = Path(path) / LOCK
        self._fd: int | None = None

    def acquire(self) -> None:
        while True:
            fd = os.open(self.file, os.O_RDWR | os.O_CREAT, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                os.close(fd)
                raise RunDirError(self._busy(self._holder(), "")) from None
            if os.path.exists(self.file) and os.stat(self.file).st_ino == os.fstat(fd).st_ino:
                break
            os.close(fd)  # the holder removed the file as we opened it: try again on the new one
        holder = self._holder()
        if holder and not self._abandoned(holder):
            os.close(fd)
            raise RunDirError(self._busy(holder, " (its lock record is current)"))
        record = {
            "host": socket.gethostname(),
            "pid": os.getpid(),
            "process_start": _process_start(os.getpid()),
            "since": time.strftime("%Y-%m-%d %H:%M:%S"),
        }
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, json_bytes(record), 0)
            os.fsync(fd)
        except OSError as exc:
            os.close(fd)
            exc.filename = exc.filename or str(self.file)  # a failed write names no file of its own
            raise
        self._fd = fd

    def heartbeat(self) -> None:
        """Show other hosts that the holder is alive; RunDirError naming the file if it was taken away."""
        if self._fd is None:
            return
        try:
            os.utime(self.file)
        except FileNotFoundError:
            raise RunDirError(
                f"{self.file} was deleted while this process held it, so another process may be writing the "
                f"run too; the run stopped here: check that none is, then `morphgen train --resume {self.file.parent}`"
            ) from None

    def release(self) -> None:
        if self._fd is None:
            return
        with contextlib.suppress(OSError):
            self.file.unlink()
        os.close(self._fd)
        self._fd = None

    def _holder(self) -> dict[str, Any]:
        try:
            holder = json.loads(self.file.read_text() or "{}")
            return holder if isinstance(holder, dict) else {}
        except (OSError, ValueError):
            return {}

    def _abandoned(self, holder: dict[str, Any]) -> bool:
        if holder.get("host") != socket.gethostname():
            try:
                return time.time() - self.file.stat().st_mtime > LOCK_STALE_S
            except OSError:
                return True
        pid = holder.get("pid")
        if not isinstance(pid, int) or pid == os.getpid() or not alive(pid):
            return True
        return holder.get("process_start") != _process_start(pid)

    def _busy(self, holder: dict[str, Any], why: str) -> str:
        who = f"pid {holder.get('pid', '?')} on host {holder.get('host', '?')} since {holder.get('since', '?')}"
        return (
            f"run directory {self.file.parent} is in use by {who}{why}; wait for it to finish or stop it "
            f"(if that process is gone for good, delete {self.file})"
        )


@contextlib.contextmanager
def held(file: str | Path) -> Iterator[None]:
    """Hold the lock file ``file`` (made if missing), waiting for any process of this machine that holds it."""
    with open(file, "a+") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def scores_lock(exp: str | Path) -> contextlib.AbstractContextManager[None]:
    """Hold the experiment's scoring lock: two scorers at once would each write only their own rows."""
    return held(Path(exp) / SCORES_LOCK)
