"""SIGINT and SIGTERM as one exception, ``Interrupted``, so that an interrupted run exits 128 + N.

Schedulers send SIGTERM on preemption or time-out, a terminal sends SIGINT on Ctrl-C. Inside
``raise_on_signals()`` each raises ``Interrupted`` in the main thread, wherever that is, inside
Lightning's ``trainer.fit`` too (Lightning calls the handler it finds after its own, and
re-raises what it raises), so a training cut short can never pass for a finished one. A second
signal while the first one winds the run down ends the process at once.
"""

from __future__ import annotations

import os
import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

SIGNALS = (signal.SIGINT, signal.SIGTERM)

# The process whose handlers these are, and the signals it received while they were in.
_owner: int | None = None
_received: list[int] = []


class Interrupted(BaseException):
    """A SIGINT or SIGTERM stopped the run; the command exits with ``exit_code`` (128 + N).

    A BaseException, like KeyboardInterrupt: ``except Exception`` (a failing cell must not stop
    the others) must not turn an interrupt into a failed result.
    """

    def __init__(self, signum: int, context: str = "") -> None:
        super().__init__(signum, context)
        self.signum = signum
        # Appended to the message: what was running and what to do next, from the caller.
        self.context = context

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    @property
    def signal_name(self) -> str:
        return signal.Signals(self.signum).name

    def __str__(self) -> str:
        return f"interrupted by {self.signal_name}{self.context}"


def _handle(signum: int, frame: FrameType | None) -> None:
    if os.getpid() != _owner:
        # A forked child (a DataLoader worker) inherits this handler: behave as if it were not
        # there, so that the child stops the way it always did.
        if signum == signal.SIGINT:
            signal.default_int_handler(signum, frame)
        signal.signal(signum, signal.SIG_DFL)
        os.kill(os.getpid(), signum)
        return
    if _received:
        os._exit(128 + signum)  # the second signal: the user insists, stop without cleanup
    _received.append(signum)
    raise Interrupted(signum)


@contextmanager
def raise_on_signals() -> Iterator[None]:
    """Inside, SIGINT and SIGTERM raise ``Interrupted``; the previous handlers come back after.

    Does nothing outside the main thread (only it can set handlers) and where the handlers are
    in already; leaves an ignored signal ignored (``nohup``, a pool worker that leaves Ctrl-C
    to its parent).
    """
    global _owner
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    if all(signal.getsignal(signum) is not _handle for signum in SIGNALS):
        _owner = os.getpid()  # the outermost: a fresh start
        _received.clear()
    previous: dict[int, Any] = {}
    for signum in SIGNALS:
        current = signal.getsignal(signum)
        # None: a handler that C code set, which cannot be put back once replaced.
        if current not in (signal.SIG_IGN, None, _handle):
            previous[signum] = current
            signal.signal(signum, _handle)
    try:
        yield
    finally:
        for signum, handler in previous.items():
            signal.signal(signum, handler)


def received() -> int | None:
    """The first signal that arrived inside ``raise_on_signals`` in this process, if any."""
    return _received[0] if _received and _owner == os.getpid() else None


def raise_if_received() -> None:
    """Raise ``Interrupted`` if a signal arrived: an error it caused is no error of the run."""
    signum = received()
    if signum is not None:
        raise Interrupted(signum)
