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


class Held:
    """A SIGTERM that arrived inside `held_sigterm`, delivered by `release()`."""

    def __init__(self, previous):
        self.previous = previous
        self.pending: int | None = None
        self.released = False

    def release(self) -> None:
        """Put the usual handler back and deliver a SIGTERM that came while held (it raises
        Terminated here, inside the caller's try, where the clean-up is in place)."""
        if self.released:
            return
        self.released = True
        signal.signal(signal.SIGTERM, self.previous)
        if self.pending is not None:
            self.pending = None
            signal.raise_signal(signal.SIGTERM)


@contextlib.contextmanager
def held_sigterm() -> Iterator[Held]:
    """Hold SIGTERM while something is set up that must be torn down as a whole (a server that
    writes its note last): a SIGTERM then is delivered at `release()`, which the caller calls
    inside the try whose finally tears it down, instead of between the set-up and that try."""
    if threading.current_thread() is not threading.main_thread():
        held = Held(None)
        held.released = True
        yield held
        return

    def hold(signum, frame):
        held.pending = signum

    held = Held(signal.signal(signal.SIGTERM, hold))
    try:
        yield held
    finally:
        held.release()
