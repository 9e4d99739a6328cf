"""The controller's mailbox: a process of its own that serves the motion services.

The controller node starts it (:class:`~h4_control.ros.mailbox_process.MailboxProcess`); it
serves ``/h4/move``, ``/h4/stop``, ``/h4/pause``, ``/h4/resume``, ``/h4/enable``,
``/h4/get_state`` and the ``/h4/run_program`` action as node ``/h4/mailbox``
(:class:`Mailbox`), reads the loop's state from shared memory
(:class:`~h4_control.control.shared_state.SharedState`) and sends the orders to the loop's
process over a socket, so that no service call takes the loop's GIL. See ``doc/nodes.md``.
"""

from __future__ import annotations

import os
import signal
import socket
import sys
import threading
from multiprocessing.connection import Connection
from typing import TYPE_CHECKING, Any

import numpy as np
import rclpy
from rclpy.action.server import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.executors import MultiThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import SetBool, Trigger

from h4_control.control.order_link import send_order
from h4_control.control.orders import OrderDesk
from h4_control.control.planner_start import StartingPlanner
from h4_control.control.shared_state import SharedState
from h4_control.control.time_scaling import PATH_ROWS, predict_rest
from h4_control.ros import names
from h4_control.ros.loop_reports import fill_state, fill_stats
from h4_control.ros.program_action import run_program
from h4_interfaces.action import RunProgram
from h4_interfaces.srv import GetState, Move

if TYPE_CHECKING:
    from collections.abc import Callable

__all__ = ["MAILBOX_NODE", "Mailbox", "main"]

MAILBOX_NODE = "mailbox"


class _Sender:
    """Sends ``(kind, order)`` to the loop's process (one sender at a time)."""

    def __init__(self, sock: socket.socket) -> None:
        self._socket = sock
        self._lock = threading.Lock()

    def post(self, kind: str, order: Any) -> None:
        with self._lock:
            send_order(self._socket, (kind, order))


class Mailbox(Node):
    """The motion services, answered by an :class:`~.orders.OrderDesk` over shared memory."""

    def __init__(self, desk: OrderDesk, shared: SharedState) -> None:
        super().__init__(MAILBOX_NODE, namespace=names.NAMESPACE)
        self._desk = desk
        self._shared = shared
        orders = MutuallyExclusiveCallbackGroup()
        self.create_service(Move, names.MOVE, self._move_cb, callback_group=orders)
        self.create_service(SetBool, names.ENABLE, self._enable_cb, callback_group=orders)
        # Stop, pause and resume never wait behind a move being planned: a group of their own.
        motion = MutuallyExclusiveCallbackGroup()
        self.create_service(Trigger, names.STOP, self._stop_cb, callback_group=motion)
        self.create_service(Trigger, names.PAUSE, self._pause_cb, callback_group=motion)
        self.create_service(Trigger, names.RESUME, self._resume_cb, callback_group=motion)
        self.create_service(
            GetState,
            names.GET_STATE,
            self._get_state_cb,
            callback_group=MutuallyExclusiveCallbackGroup(),
        )
        self._program = ActionServer(
            self,
            RunProgram,
            names.RUN_PROGRAM,
            self._run_program,
            callback_group=MutuallyExclusiveCallbackGroup(),
            goal_callback=lambda _goal: GoalResponse.ACCEPT,
            cancel_callback=lambda _handle: CancelResponse.ACCEPT,
        )
        threading.Thread(  # once the planning process is up
            target=lambda: self.get_logger().info(desk.planner.describe()), daemon=True
        ).start()

    def _run_program(self, handle: Any) -> Any:
        """Plan the program, run it in the loop, report its progress; cancel = the stop."""
        return run_program(handle, self._desk, self._shared, self.get_logger())

    def _move_cb(self, request: Move.Request, response: Move.Response) -> Move.Response:
        result = self._desk.handle_move(
            list(request.target),
            int(request.space),
            float(request.duration),
            float(request.max_speed),
        )
        response.accepted = result.accepted
        response.message = result.message
        response.duration = float(result.duration)
        response.peak_speed = float(result.peak_speed)
        response.peak_acceleration = float(result.peak_acceleration)
        if result.accepted:
            self.get_logger().info(f'move accepted: {result.message}')
        else:
            self.get_logger().warning(f'move refused: {result.message}')
        return response

    def _trigger(self, what: str, call: Callable[[], tuple[bool, str]], response: Any) -> Any:
        response.success, response.message = call()
        self.get_logger().info(f'{what}: {response.message}')
        return response

    def _stop_cb(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        return self._trigger('stop', self._desk.handle_stop, response)

    def _pause_cb(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        return self._trigger('pause', lambda: self._desk.handle_pause(True), response)

    def _resume_cb(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        return self._trigger('resume', lambda: self._desk.handle_pause(False), response)

    def _enable_cb(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        what = 'enable' if request.data else 'disable'
        return self._trigger(what, lambda: self._desk.handle_enable(bool(request.data)), response)

    def _get_state_cb(
        self, _request: GetState.Request, response: GetState.Response
    ) -> GetState.Response:
        snap = self._shared.snapshot()
        now = self.get_clock().now().nanoseconds
        fill_state(response.state, snap, now)
        fill_stats(response.loop_stats, self._shared.stats(), now)
        response.faults = list(snap.faults)
        return response


def _raise_priority(priority: int) -> None:
    """Run this process's threads (those made from now on) under SCHED_FIFO ``priority``."""
    if priority <= 0:
        return
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as err:
        print(f'h4 mailbox: SCHED_FIFO {priority} refused ({err}); default policy', flush=True)


def main(argv: list[str] | None = None) -> int:
    """The child: ``python -m h4_control.ros.nodes.mailbox SOCKET_FD STATE_FD PRIORITY [ROS]``."""
    args = sys.argv[1:] if argv is None else argv
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the node stops it: its socket closes
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    conn = Connection(int(args[0]))
    shared = SharedState(int(args[1]))
    config, planning, scale = conn.recv()
    predict_rest(np.zeros((2, PATH_ROWS, 4)), 0.0, 1.0, 0.0, scale)  # load the kernel now
    _raise_priority(int(args[2]))  # once the start-up's CPU is spent (doc/nodes.md)
    planner = StartingPlanner(planning)
    orders = socket.socket(fileno=os.dup(int(args[0])))  # the orders' way: arrays out of band
    desk = OrderDesk(config, planner, _Sender(orders).post, shared.snapshot, scale)
    rclpy.init(args=['mailbox', *args[3:]], signal_handler_options=SignalHandlerOptions.NO)
    node = Mailbox(desk, shared)
    executor = MultiThreadedExecutor(num_threads=3)
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, name='mailbox-executor', daemon=True)
    spinner.start()
    try:
        while True:  # the controller's settings, until it closes the socket
            name, value = conn.recv()
            if name == 'payload_mass':
                desk.payload_mass = float(value)
    except (EOFError, OSError):
        pass
    finally:
        # The context's shutdown wakes the executor (its spin returns) and leaves the graph
        # (the other nodes see the services go at once, not after a lease).
        planner.close()
        rclpy.try_shutdown()
        spinner.join(timeout=2.0)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
