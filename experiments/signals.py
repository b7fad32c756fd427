"""Signals during a run: SIGTERM as Ctrl-C, and both held while the final files are written."""

from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (``kill``, a cluster's preemption) raises KeyboardInterrupt, like Ctrl-C.

    The optimizers turn KeyboardInterrupt into an "interrupted" result with the
    best point so far, so a killed run still writes its files.
    """
    if not _main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt(f"signal {signum}")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def deferred_interrupts() -> Iterator[list[int]]:
    """Hold Ctrl-C and SIGTERM while the final files are written; yield the held signals."""
    pending: list[int] = []
    if not _main_thread():
        yield pending
        return

    def handler(signum, frame):
        pending.append(signum)

    previous = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield pending
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
