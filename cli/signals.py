"""SIGTERM handled as Ctrl-C, for every command: what systemd, docker and `kill` send.

    with sigterm_as_interrupt() as got: ...   # a SIGTERM raises Terminated (a KeyboardInterrupt)

A command that keeps its work on Ctrl-C (`rsk caption` keeps every clip it captioned, `rsk synth`
every finished video) does the same on SIGTERM, because `Terminated` is a KeyboardInterrupt. A
second SIGTERM while that clean-up runs is ignored, so the clean-up finishes; SIGKILL still stops
the process at once. The command then exits 143 (128 + SIGTERM) instead of Ctrl-C's 130.
"""
from __future__ import annotations

import contextlib
import signal
import threading
from typing import Iterator


class Terminated(KeyboardInterrupt):
    """The process got SIGTERM."""


class Received:
    """Which stop signal arrived during the block (None: none)."""

    signal: int | None = None


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[Received]:
    got = Received()
    if threading.current_thread() is not threading.main_thread():
        yield got  # signal handlers belong to the main thread; elsewhere leave them be
        return

    def on_term(signum, frame):
        if got.signal is None:
            got.signal = signum
            raise Terminated()

    previous = signal.signal(signal.SIGTERM, on_term)
    try:
        yield got
    finally:
        signal.signal(signal.SIGTERM, previous)


def exit_code(got: Received, code: int) -> int:
    """Ctrl-C's 130 becomes 143 when the stop was a SIGTERM."""
    return 128 + signal.SIGTERM if got.signal == signal.SIGTERM and code == 130 else code
