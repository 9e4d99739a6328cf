"""Subscriptions that a real-time thread polls, the way it would read an I/O board's registers.

A subscription in a :class:`PolledGroup` is never put in an executor's wait set; the loop
thread takes from its reader queue once per cycle (:func:`take_latest`), without waiting.
See ``doc/realtime.md`` (Polled subscriptions).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.subscription import Subscription


REGISTER_QOS = QoSProfile(
    depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT
)
"""QoS of a subscription read like a register: the reader keeps only the newest message, so
:func:`take_latest` needs one take (a deeper queue needs a second one to find it empty).

Best effort: a lost sample or command is replaced by the next one a period later, and a
reliable reader of a 1 kHz writer costs that writer's loop: the acknowledgements it sends
are processed under the writer's lock, which the loop's next publish waits for (2-3 ms about
every 0.8 s with the writers' 1000-deep histories; doc/realtime.md)."""


class PolledGroup(CallbackGroup):
    """A callback group no executor runs: its subscriptions are read with :func:`take_latest`."""

    def can_execute(self, entity: Any) -> bool:
        """Never: the executor leaves these entities out of its wait set."""
        return False

    def beginning_execution(self, entity: Any) -> bool:
        """Never begins an execution."""
        return False

    def ending_execution(self, entity: Any) -> None:
        """Nothing to end."""


def never_called(_msg: object) -> None:
    """The callback of a polled subscription: no executor runs it (the owner takes instead)."""


def take_latest(sub: Subscription) -> tuple[Any, int] | None:
    """Take every message waiting on ``sub``; return the newest with its receive time.

    Never blocks. Older messages in the queue are dropped (the newest command or sample is
    the one that counts, like a register that holds the last value written).

    Args:
        sub: a subscription created with ``callback_group=PolledGroup()``.

    Returns:
        ``(message, received_ns)`` with the middleware's receive time (ns, system clock), or
        None when nothing arrived since the last call.
    """
    newest = None
    with sub.handle:
        if sub.qos_profile.depth == 1 and sub.qos_profile.history == HistoryPolicy.KEEP_LAST:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            return None if taken is None else (taken[0], int(taken[1]['received_timestamp']))
        while True:
            taken = sub.handle.take_message(sub.msg_type, sub.raw)
            if taken is None:
                return newest
            msg, info = taken
            newest = (msg, int(info['received_timestamp']))


class SampleWaiter:
    """Block until a polled subscription has a message (the lockstep clock's "next sample").

    An rcl wait set holding only ``sub``: :meth:`wait` sleeps in the middleware (the GIL
    released) until a message is there or ``timeout`` passes, without an executor and
    without busy polling. Then :func:`take_latest` takes it.

    Args:
        sub: a subscription created with ``callback_group=PolledGroup()``.
        context: the context of the subscription's node.
    """

    def __init__(self, sub: Subscription, context: Context) -> None:
        self._sub = sub
        self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, context.handle)

    def wait(self, timeout: float) -> bool:
        """Wait up to ``timeout`` (s) for a message; True when one is waiting."""
        ws = self._wait_set
        with self._sub.handle:
            ws.clear_entities()
            ws.add_subscription(self._sub.handle)
            ws.wait(max(int(timeout * 1e9), 0))
            return bool(ws.get_ready_entities('subscription'))
