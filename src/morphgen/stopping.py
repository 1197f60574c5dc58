"""Ctrl-C and SIGTERM as ``Stopped``: long work stops at a safe point and says how to continue."""

from __future__ import annotations

import signal
from collections.abc import Iterator
from contextlib import contextmanager

from morphgen.errors import Stopped


@contextmanager
def stop_on_signals() -> Iterator[None]:
    """Turn SIGINT and SIGTERM into ``Stopped`` in the main thread (elsewhere: leave them alone)."""

    def stop(signum: int, _frame: object) -> None:
        raise Stopped("stopped", signum)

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
