"""The controller's end of its mailbox process: start the child, take its orders, end it.

:class:`MailboxProcess` starts ``python -m h4_control.ros.nodes.mailbox`` (the node that
serves the motion services), shares the loop's state with it and hands each order it sends
to the step's slots. Why the services run in a process of their own: ``doc/nodes.md`` (The
controller's mailbox process).
"""

from __future__ import annotations

import contextlib
import os
import socket
import subprocess
import sys
import threading
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING

from h4_control.child_processes import children_at_default_policy
from h4_control.control.order_link import recv_order
from h4_control.control.shared_state import SharedState

if TYPE_CHECKING:
    from collections.abc import Callable

    from h4_control.control.core import ControllerCore

__all__ = ["CHILD_MODULE", "MailboxProcess"]

CHILD_MODULE = 'h4_control.ros.nodes.mailbox'
"""The module the child runs (its ``main``)."""


class MailboxProcess:
    """The mailbox process of a controller node: started with it, ended with it.

    Args:
        core: the controller's core (its config, planning context and time-scaling
            parameters are sent to the child; its orders come back to :meth:`post_order`).
        priority: SCHED_FIFO priority of the child's threads (0 = the default policy).
        ros_args: ROS arguments of the child (e.g. ``use_sim_time``).
        log: where to report a failure of the order thread.
    """

    def __init__(
        self,
        core: ControllerCore,
        priority: int,
        ros_args: list[str],
        log: Callable[[str], None],
    ) -> None:
        self.shared = SharedState()
        ours, theirs = socket.socketpair()
        fds = (theirs.fileno(), self.shared.fd)
        with children_at_default_policy():  # it raises its own threads once it is set up
            self._process = subprocess.Popen(
                [
                    sys.executable,
                    '-m',
                    CHILD_MODULE,
                    *(str(fd) for fd in fds),
                    str(priority),
                    *ros_args,
                ],
                pass_fds=fds,
                stdin=subprocess.DEVNULL,
                env={**os.environ, 'PYTHONPATH': os.pathsep.join(p for p in sys.path if p)},
            )
        theirs.close()
        self._socket = ours  # kept to shut it down: that wakes the order thread's read
        self._conn = Connection(os.dup(ours.fileno()))
        self._conn.send((core.config, core.planning, core.scale_params))
        self._send_lock = threading.Lock()
        self._core = core
        self._log = log
        self._thread = threading.Thread(target=self._orders, name='mailbox-orders', daemon=True)
        self._thread.start()

    @property
    def pid(self) -> int:
        """The child's process id."""
        return self._process.pid

    def _orders(self) -> None:
        """Hand each order from the child to the step's slots, until the child goes."""
        while True:
            try:
                kind, order = recv_order(self._socket)
            except (EOFError, OSError):
                return
            try:
                self._core.post_order(kind, order)
            except Exception as err:
                self._log(f'mailbox order {kind!r} dropped: {type(err).__name__}: {err}')

    def set(self, name: str, value: float) -> None:
        """Pass a setting of the controller to the child's desk (``payload_mass``, kg)."""
        with self._send_lock:
            self._conn.send((name, value))

    def close(self) -> None:
        """End the child (it exits when its socket closes) and wait for it."""
        with contextlib.suppress(OSError):
            self._socket.shutdown(socket.SHUT_RDWR)  # EOF for the child and the order thread
        self._socket.close()
        self._conn.close()
        try:
            self._process.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            self._process.kill()
            self._process.wait(timeout=2.0)
        self._thread.join(timeout=1.0)
        self.shared.close()
