"""Ctrl-C and SIGTERM as ``Stopped``: long work stops at a safe point and says how to continue."""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

from morphgen.errors import Stopped

REDELIVER_S = 0.01
"""How soon a signal that arrived inside a finaliser is sent again."""


def raise_outside_finalisers(exc: BaseException, signum: int, frame: FrameType | None) -> None:
    """Raise ``exc`` from a signal handler, unless the signal interrupted a ``__del__`` (such as
    Box2D's), where Python would print the exception and drop it, and the stop would be lost: then
    send the signal again in a moment, to be raised once the finaliser has returned."""
    while frame is not None:
        if frame.f_code.co_name == "__del__":
            threading.Timer(REDELIVER_S, os.kill, (os.getpid(), signum)).start()
            return
        frame = frame.f_back
    raise exc


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Turn SIGINT and SIGTERM into ``Stopped`` in the main thread (elsewhere: leave them alone)."""

    def stop(signum: int, frame: FrameType | None) -> None:
        raise_outside_finalisers(Stopped("stopped", signum), signum, frame)

    try:
        previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
