"""The paper's mailbox, recast for a real-time thread and a ROS executor thread.

The paper's Windows NT and RTX processes share a memory "mailbox" with "functions to send an
order, to wait for a response and to reply to an order". Here both sides live in one
process:

* :class:`Mailbox` — a single-slot request/response exchange. The executor thread
  (a service callback) posts an order and waits for the answer with :meth:`Mailbox.request`;
  the real-time thread takes it with :meth:`Mailbox.take` and answers with
  :meth:`Mailbox.reply`. Only one order is in flight at a time: a second order while one is
  pending is refused with :class:`MailboxBusyError`.
* :class:`LatestValue` — a latest-value slot, the "swapped single slot" of ros2_control's
  ``RealtimeBuffer``: a writer replaces the value, a reader gets the newest one.

The real-time side never waits: every real-time method takes the lock with a non-blocking
acquire and, when the other thread holds it at that instant, gives up for this cycle
("Retrying in next cycle", as ros2_control's ``manage_switch()`` does) — :meth:`Mailbox.take`
returns None, :meth:`Mailbox.reply` and :meth:`LatestValue.try_write` return False, and
:meth:`LatestValue.read_rt` returns the value it obtained last. The lock is held by the other
side only to copy a reference, so a retry succeeds on the next cycle. The response is handed
over with :meth:`threading.Lock.release` on a lock the waiter is blocked on, which never
blocks the releasing thread.
"""

from __future__ import annotations

import threading
from enum import IntEnum
from typing import Generic, NamedTuple, TypeVar

__all__ = [
    "LatestValue",
    "Mailbox",
    "MailboxBusyError",
    "MailboxError",
    "MailboxTimeoutError",
    "Sample",
]

T = TypeVar("T")
Req = TypeVar("Req")
Resp = TypeVar("Resp")


class MailboxError(RuntimeError):
    """Base class of mailbox errors."""


class MailboxBusyError(MailboxError):
    """Raised when an order is posted while another one is still pending."""


class MailboxTimeoutError(MailboxError):
    """Raised when no response arrives in time."""


class _State(IntEnum):
    EMPTY = 0
    REQUESTED = 1
    TAKEN = 2
    REPLIED = 3
    ABANDONED = 4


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


class Mailbox(Generic[Req, Resp]):
    """A single-slot order/response mailbox between an ordinary thread and the RT thread.

    Ordinary side: :meth:`request` (send an order and wait for the response). Real-time side:
    :meth:`take` (poll for an order) and :meth:`reply` (answer it); neither waits.

    >>> box = Mailbox()
    >>> import threading
    >>> def rt_side():
    ...     while (order := box.take()) is None:
    ...         pass
    ...     while not box.reply(order * 2):
    ...         pass
    >>> t = threading.Thread(target=rt_side); t.start()
    >>> box.request(21, timeout=2.0)
    42
    >>> t.join()
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._done = threading.Lock()
        self._done.acquire()
        self._state = _State.EMPTY
        self._request: Req | None = None
        self._response: Resp | None = None

    @property
    def pending(self) -> bool:
        """True while an order has been posted and not yet answered or abandoned."""
        return self._state in (_State.REQUESTED, _State.TAKEN)

    def request(self, order: Req, timeout: float) -> Resp:
        """Send an order and wait for its response (the paper's "send" and "wait").

        Args:
            order: the order for the real-time thread.
            timeout: longest wait for the response (s).

        Returns:
            The response given to :meth:`reply`.

        Raises:
            MailboxBusyError: another order is pending.
            MailboxTimeoutError: no response within ``timeout``; the order is withdrawn if the
                real-time thread has not taken it yet, and its late response is discarded
                (a new order may be posted at once).
        """
        with self._lock:
            if self._state not in (_State.EMPTY, _State.ABANDONED):
                msg = f"mailbox busy: an order is already pending ({self._state.name.lower()})"
                raise MailboxBusyError(msg)
            self._request = order
            self._response = None
            self._state = _State.REQUESTED
        answered = self._done.acquire(timeout=timeout)
        with self._lock:
            if not answered and self._state == _State.REPLIED:
                # The reply landed between the timeout and this lock: take it.
                answered = self._done.acquire(blocking=False)
            if answered:
                response = self._response
                self._request = None
                self._response = None
                self._state = _State.EMPTY
                return response  # type: ignore[return-value]
            taken = self._state == _State.TAKEN
            self._state = _State.ABANDONED if taken else _State.EMPTY
            self._request = None
        what = "not answered" if taken else "not taken"
        msg = f"mailbox timeout: order {what} within {timeout:.3f} s"
        raise MailboxTimeoutError(msg)

    def take(self) -> Req | None:
        """Take the pending order without waiting (real-time side, the paper's "receive").

        Returns:
            The order, or None when there is none or the lock is busy (retry next cycle).
        """
        if not self._lock.acquire(blocking=False):
            return None
        try:
            if self._state != _State.REQUESTED:
                return None
            self._state = _State.TAKEN
            return self._request
        finally:
            self._lock.release()

    def reply(self, response: Resp) -> bool:
        """Answer the order taken with :meth:`take` without waiting (the paper's "reply").

        Args:
            response: the answer.

        Returns:
            True when the answer was delivered, or when the order it answers had been
            abandoned by a timed-out :meth:`request` (the answer is then dropped); False if
            the lock was busy: retry next cycle.
        """
        if not self._lock.acquire(blocking=False):
            return False
        try:
            if self._state == _State.TAKEN:
                self._response = response
                self._state = _State.REPLIED
                self._done.release()
            elif self._state == _State.ABANDONED:
                self._state = _State.EMPTY
            # REQUESTED here means a new order replaced an abandoned one: drop this answer.
            return True
        finally:
            self._lock.release()
