"""A node process's stop signals (SIGINT, SIGTERM), caught from its first instant.

:func:`install` (before the heavy imports) turns a signal into a stop request: remembered
while the process starts, raised as :class:`StopRequested` while it spins
(:func:`spinning`), ignored once a stop has begun. This module imports nothing heavy. See
``doc/nodes.md`` (Stop signals).
"""

from __future__ import annotations

import contextlib
import os
import signal
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from collections.abc import Iterator
    from types import FrameType

__all__ = ["StopRequested", "install", "requested", "spinning"]

STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class StopRequested(BaseException):
    """Raised in the main thread by a stop signal while the node spins.

    Args:
        signum: the signal that asked for the stop.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


class _State:
    """The process's stop request (module-level: there is one per process)."""

    installed = False
    spinning = False
    stopping = False
    signum: int | None = None


def _handler(signum: int, _frame: FrameType | None) -> None:
    if _State.signum is not None or _State.stopping:
        return  # a stop is under way
    _State.signum = signum
    if _State.spinning:
        raise StopRequested(signum)
    # The main thread may be inside a buffered write of its own: write to the fd directly.
    name = signal.Signals(signum).name
    with contextlib.suppress(OSError):
        os.write(2, f"[INFO] {name} during start-up: stopping once the node is built\n".encode())


def install() -> None:
    """Catch SIGINT and SIGTERM from now on (idempotent; the main thread only)."""
    if _State.installed:
        return
    for sig in STOP_SIGNALS:
        signal.signal(sig, _handler)
    _State.installed = True


def requested() -> str | None:
    """The name of the signal that asked for a stop (``"SIGINT"``), or None."""
    return None if _State.signum is None else signal.Signals(_State.signum).name


@contextlib.contextmanager
def spinning() -> Iterator[None]:
    """While inside: a stop signal raises :class:`StopRequested` in the main thread.

    A request that came before the block raises at once, on entry. After the block every
    signal is ignored: the stop has begun.

    Raises:
        StopRequested: when a stop signal arrives (or had arrived).
    """
    _State.spinning = True
    try:
        if _State.signum is not None:
            raise StopRequested(_State.signum)
        yield
    finally:
        _State.spinning = False
        _State.stopping = True
