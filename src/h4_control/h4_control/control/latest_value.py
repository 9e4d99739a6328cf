"""The paper's mailbox, recast for a real-time thread and a ROS executor thread.

:class:`LatestValue` is one slot per kind of order, the "swapped single slot" of
ros2_control's ``RealtimeBuffer``: a writer replaces the value, a reader gets the newest one
and its write count. The real-time side never waits: :meth:`LatestValue.try_write` and
:meth:`LatestValue.read_rt` give up for this cycle when the other thread holds the lock.
Why: ``doc/controller.md`` (The order slots).
"""

from __future__ import annotations

import threading
from typing import Generic, NamedTuple, TypeVar

__all__ = ["LatestValue", "Sample"]

T = TypeVar("T")


class Sample(NamedTuple, Generic[T]):
    """A value read from a :class:`LatestValue` and the write count it belongs to.

    Attributes:
        value: the value (None before the first write when no initial value was given).
        seq: number of writes the value reflects (0 = the initial value).
    """

    value: T | None
    seq: int


class LatestValue(Generic[T]):
    """A latest-value slot: a writer swaps in a value, a reader gets the newest one.

    Use :meth:`write` and :meth:`read` from ordinary threads (they may wait for the lock for
    the few instructions the other side holds it) and :meth:`try_write` and :meth:`read_rt`
    from the real-time thread (they never wait).

    Args:
        initial: the value read before the first write.

    >>> slot = LatestValue(0)
    >>> slot.write(5)
    >>> slot.read_rt()
    Sample(value=5, seq=1)
    """

    def __init__(self, initial: T | None = None) -> None:
        self._lock = threading.Lock()
        self._value: T | None = initial
        self._seq = 0
        self._rt_value: T | None = initial
        self._rt_seq = 0

    def write(self, value: T) -> None:
        """Replace the value (may wait briefly for the lock; not for the real-time thread).

        Args:
            value: the new value; treat it as immutable once written.
        """
        with self._lock:
            self._value = value
            self._seq += 1

    def try_write(self, value: T) -> bool:
        """Replace the value without waiting (for the real-time thread).

        Args:
            value: the new value; treat it as immutable once written.

        Returns:
            False if the lock was busy: nothing was written, retry next cycle.
        """
        if not self._lock.acquire(blocking=False):
            return False
        try:
            self._value = value
            self._seq += 1
        finally:
            self._lock.release()
        return True

    def read(self) -> Sample[T]:
        """The newest value (may wait briefly for the lock; not for the real-time thread).

        Returns:
            The value and its write count.
        """
        with self._lock:
            return Sample(self._value, self._seq)

    def read_rt(self) -> Sample[T]:
        """The newest value without waiting (for the real-time thread).

        Returns:
            The newest value, or, if the lock was busy at this instant, the value this method
            returned last (its ``seq`` tells the reader it is not new).
        """
        if self._lock.acquire(blocking=False):
            try:
                self._rt_value = self._value
                self._rt_seq = self._seq
            finally:
                self._lock.release()
        return Sample(self._rt_value, self._rt_seq)
