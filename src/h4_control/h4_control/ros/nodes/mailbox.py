"""The controller's mailbox: a process of its own that serves the motion services.

The controller node starts it (:class:`MailboxProcess`); it serves ``/h4/move``,
``/h4/stop``, ``/h4/pause``, ``/h4/resume``, ``/h4/enable`` and ``/h4/get_state`` as node
``/h4/mailbox``, reads the loop's state from shared memory
(:class:`~h4_control.control.shared_state.SharedState`) and sends the orders to the loop's
process over a socket, so that no service call takes the loop's GIL. See ``doc/nodes.md``.
"""

from __future__ import annotations

import contextlib
import itertools
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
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

from h4_control.control.orders import OrderDesk
from h4_control.control.planning import Planner, PlannerProcess, PlanningContext
from h4_control.control.shared_state import SharedState
from h4_control.control.time_scaling import PATH_ROWS, predict_rest
from h4_control.errors import PlanningError
from h4_control.interfaces import STATE_ROW_NAMES, Mode
from h4_control.ros import names
from h4_interfaces.action import RunProgram
from h4_interfaces.srv import GetState, Move

if TYPE_CHECKING:
    from collections.abc import Callable

    from h4_control.control.core import ControllerCore
    from h4_interfaces.msg import ControllerState, LoopStats

__all__ = ["MailboxProcess", "ProgramProgress", "fill_state", "fill_stats", "main"]

MAILBOX_NODE = "mailbox"
STARTUP_TIMEOUT = 60.0
"""Longest wait for the planning process to start (s)."""
PROGRESS_PERIOD = 0.02
"""Seconds between two looks at a running program's progress (its feedback rate)."""


def fill_state(msg: ControllerState, snap: Any, stamp_ns: int) -> None:
    """Copy a :class:`~h4_control.control.records.CoreSnapshot` into a ControllerState."""
    msg.stamp.sec, msg.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.cycle = max(int(snap.cycle), 0)
    msg.mode = int(snap.mode)
    for name, row in zip(STATE_ROW_NAMES, snap.block, strict=True):
        target = getattr(msg, name)
        for i in range(4):
            target[i] = float(row[i])
    msg.lateness = float(snap.lateness)
    msg.compute_time = float(snap.compute_time)
    msg.speed_scale = float(snap.speed_scale)


def fill_stats(msg: LoopStats, stats: dict[str, Any], stamp_ns: int) -> None:
    """Copy the loop statistics (``SharedState.stats()``) into a LoopStats message."""
    msg.stamp.sec, msg.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    for key, value in stats.items():
        if hasattr(msg, key):
            setattr(msg, key, value)


class _Sender:
    """Sends ``(kind, order)`` to the loop's process (one sender at a time)."""

    def __init__(self, conn: Connection) -> None:
        self._conn = conn
        self._lock = threading.Lock()

    def post(self, kind: str, order: Any) -> None:
        with self._lock:
            self._conn.send((kind, order))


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
        goal = handle.request
        result = RunProgram.Result()
        answer, plan = self._desk.handle_program(list(goal.waypoints), int(goal.loop))
        if not answer.accepted or plan is None:
            self.get_logger().warning(f'program refused: {answer.message}')
            result.message = answer.message
            handle.abort()
            return result
        self.get_logger().info(f'program {answer.message}')
        period = self._desk.config.period
        progress = ProgramProgress(plan.waypoint_rows, plan.table.n, period)
        feedback = RunProgram.Feedback()
        cancelled = False
        snap = self._shared.snapshot()
        while True:
            snap = self._shared.snapshot()
            mine = snap.trajectory_id == answer.move_id
            moving = snap.mode in (Mode.MOVING, Mode.STOPPING)
            if mine and moving:
                run, waypoint, share = progress.update(snap.cycle, snap.path_position)
                feedback.waypoint, feedback.cycle, feedback.progress = waypoint, run, share
                feedback.tracking_error_max = float(snap.tracking_error_max)
                handle.publish_feedback(feedback)
            if handle.is_cancel_requested and not cancelled:
                cancelled = True
                self._desk.handle_stop()
            if not (moving and mine) and snap.order_ack >= answer.move_id:
                break
            time.sleep(PROGRESS_PERIOD)
        times = progress.cycle_times(snap.cycle)
        done = snap.mode == Mode.HOLDING and not cancelled
        complete = len(times) if done else max(len(times) - 1, 0)
        result.cycles = complete
        result.waypoint = int(feedback.waypoint)
        # The first run starts from where the robot was, the others from the program's end:
        # the cycle time is theirs (the first one's alone when it ran once).
        timed = times[1:complete] if complete > 1 else times[:complete]
        result.cycle_time_mean = float(np.mean(timed)) if timed else 0.0
        result.cycle_time_max = float(np.max(timed)) if timed else 0.0
        result.tracking_error_max = float(snap.tracking_error_max)
        if done:
            result.success = True
            result.message = (
                f'done: {complete} runs, cycle {result.cycle_time_mean:.3f} s (mean), '
                f'tracking {result.tracking_error_max * 1e3:.2f} mm'
            )
            handle.succeed()
        elif cancelled:
            result.message = (
                f'cancelled: stopped on the path in run {feedback.cycle}, heading for '
                f'waypoint {feedback.waypoint}'
            )
            handle.canceled()
        else:
            faults = '; '.join(snap.faults) or f'mode {snap.mode.name}'
            result.message = (
                f'stopped in run {feedback.cycle}, heading for waypoint {feedback.waypoint}: '
                f'{faults}'
            )
            handle.abort()
        self.get_logger().info(f'program: {result.message}')
        return result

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


class ProgramProgress:
    """Where a running program is, from the loop's snapshots: run, waypoint, times.

    Args:
        waypoint_rows: (runs, waypoints) rows of the table at which each waypoint is passed.
        rows: rows of the whole table.
        period: the control period (s).
    """

    def __init__(self, waypoint_rows: np.ndarray, rows: int, period: float) -> None:
        self._rows = np.asarray(waypoint_rows, dtype=np.float64)
        self._n = max(rows - 1, 1)
        self._period = period
        self._starts = [0.0]  # loop cycles at which each run starts, interpolated
        self._last: tuple[float, float] | None = None  # (cycle, path position)

    def update(self, cycle: int, position: float) -> tuple[int, int, float]:
        """Take a snapshot's cycle and path position; return (run, waypoint, progress)."""
        runs, count = self._rows.shape
        if self._last is None:
            self._starts = [float(cycle) - position]
        else:
            c0, s0 = self._last
            while len(self._starts) < runs:
                start = self._rows[len(self._starts), 0] if count else math.inf
                if not s0 < start <= position:
                    break
                share = (start - s0) / (position - s0)
                self._starts.append(c0 + share * (cycle - c0))
        self._last = (float(cycle), position)
        run = max(len(self._starts) - 1, 0)
        ahead = np.flatnonzero(self._rows[run] > position)
        waypoint = int(ahead[0]) if ahead.size else count - 1
        return run, waypoint, min(position / self._n, 1.0)

    def cycle_times(self, end_cycle: int) -> list[float]:
        """The duration of each run seen complete (s), the last one ending at ``end_cycle``."""
        edges = [*self._starts, float(end_cycle)]
        return [(b - a) * self._period for a, b in itertools.pairwise(edges)]


class _StartingPlanner(Planner):
    """A :class:`~.planning.PlannerProcess` started in the background.

    The services come up at once; a plan asked for before the child is ready waits for it.
    """

    def __init__(self, context: PlanningContext) -> None:
        super().__init__(context)
        self._ready = threading.Event()
        self._child: PlannerProcess | None = None
        self._error = ''
        threading.Thread(target=self._start, name='planner-start', daemon=True).start()

    def _start(self) -> None:
        try:
            self._child = PlannerProcess(self.context)
        except Exception as err:
            self._error = f'{type(err).__name__}: {err}'
        finally:
            self._ready.set()

    def _started(self) -> PlannerProcess:
        self._ready.wait(STARTUP_TIMEOUT)
        if self._child is None:
            why = self._error or f'not started within {STARTUP_TIMEOUT:g} s'
            msg = f'the planning process is not available: {why}'
            raise PlanningError(msg)
        return self._child

    def _plan(self, name: str, *args: Any, **kwargs: Any) -> Any:
        return self._started()._plan(name, *args, **kwargs)

    def describe(self) -> str:
        """Where the planning runs, for the log."""
        return self._started().describe()

    def close(self) -> None:
        """End the child once it has started."""
        self._ready.wait(STARTUP_TIMEOUT)
        if self._child is not None:
            self._child.close()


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
        self._process = subprocess.Popen(
            [sys.executable, '-m', __name__, *(str(fd) for fd in fds), str(priority), *ros_args],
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
                kind, order = self._conn.recv()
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
    _raise_priority(int(args[2]))
    config, planning, scale = conn.recv()
    predict_rest(np.zeros((2, PATH_ROWS, 4)), 0.0, 1.0, 0.0, scale)  # load the kernel now
    planner = _StartingPlanner(planning)
    desk = OrderDesk(config, planner, _Sender(conn).post, shared.snapshot, scale)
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
