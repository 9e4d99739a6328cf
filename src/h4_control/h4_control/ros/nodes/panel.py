"""The panel node: the paper's GUI process as a local web page on the live graph.

``ros2 run h4_control panel`` (or ``h4 panel``) starts ``/h4/panel`` (:class:`Panel`) and
serves a page on http://127.0.0.1:8044 (parameters ``port`` and ``address``) that shows the
state, plots the tracking errors and gives the orders, through the same ROS API as the ``h4``
command line; the 1 kHz ``/h4/state`` is polled by the frame thread, never dispatched by the
executor. More: ``doc/operator.md`` (The panel node).
"""

from __future__ import annotations

import argparse
import math
import threading
import time
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np
from rcl_interfaces.msg import Parameter
from rcl_interfaces.srv import (
    DescribeParameters,
    GetParameters,
    ListParameters,
    SetParameters,
)
from rclpy.action.client import ActionClient
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool, Trigger

from h4_control.control.cycle import standard_cycle
from h4_control.errors import CommandError, OperatorError
from h4_control.model.robot_params import default_robot_file
from h4_control.operator.commands import (
    PANEL_ADDRESS,
    PANEL_PORT,
    SPACE_CARTESIAN,
    SPACE_JOINT,
    MoveOrder,
    cartesian_to_si,
    check_duration,
    check_finite,
    coerce_value,
    joints_to_si,
    move_orders,
)
from h4_control.operator.formatting import (
    controller_state_record,
    format_move,
    loop_stats_record,
)
from h4_control.operator.panel.drawing import robot_drawing, view_boxes
from h4_control.operator.panel.history import TrackingHistory
from h4_control.operator.panel.server import PanelServer
from h4_control.operator.program_client import program_goal
from h4_control.ros import client as operator_client
from h4_control.ros import names, wire
from h4_control.ros.client import (
    CONTROLLER,
    RECORD_SERVICES,
    RECORD_TYPES,
    parameter_kind,
    parameter_value,
    python_value,
    record_request,
    recording_unavailable,
)
from h4_control.ros.nodes.parameters import declare
from h4_control.ros.nodes.polled import PolledGroup
from h4_control.ros.nodes.runner import run_node
from h4_control.validation import ParameterSpec
from h4_interfaces.action import RunProgram
from h4_interfaces.msg import ControllerState, LoopStats
from h4_interfaces.srv import GetState, Move
from h4_kinematics import H4Geometry

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.client import Client

PANEL_NODE = 'panel'
STATE_SOURCES = ('polled', 'service')
CALL_TIMEOUT = 5.0  # s for a response of the controller
SERVICE_WAIT = 3.0  # s a service that is not there yet may take to appear (a new controller)
PARAMS_EVERY = 2.0  # s between parameter refreshes while the controller answers
# The wire layout of ControllerState (h4_control.ros.wire, which has an encoder only; the test
# of the panel checks this view against it): stamp at byte 4, then from byte 28 the seven
# float64[4] arrays q, q_desired, qd, qd_desired, x, x_desired, voltage.
STATE_VIEW = np.dtype(
    {
        'names': ['sec', 'nanosec', 'cycle', 'mode', 'arrays', 'timing'],
        'formats': ['<i4', '<u4', '<u8', 'u1', ('<f8', (7, 4)), ('<f8', 3)],
        'offsets': [4, 8, 12, 20, 28, 252],
        'itemsize': wire.CONTROLLER_STATE_SIZE,
    }
)
X, X_DESIRED = 4, 5  # rows of 'arrays'
_ARRAYS = ('q', 'q_desired', 'qd', 'qd_desired', 'x', 'x_desired', 'voltage')


class _Stamp(NamedTuple):
    sec: int
    nanosec: int


class SampleView:
    """One /h4/state sample read from its bytes, with the fields of a ControllerState.

    What :func:`~h4_control.operator.formatting.controller_state_record` reads: ``stamp``,
    ``cycle``, ``mode``, the seven arrays, ``lateness``, ``compute_time``.
    """

    def __init__(self, row: np.void) -> None:
        self.stamp = _Stamp(int(row['sec']), int(row['nanosec']))
        self.cycle = int(row['cycle'])
        self.mode = int(row['mode'])
        arrays = row['arrays']
        for k, name in enumerate(_ARRAYS):
            setattr(self, name, arrays[k].tolist())
        self.lateness, self.compute_time, self.speed_scale = (float(v) for v in row['timing'])


PARAMETERS = (
    ParameterSpec(
        'port', PANEL_PORT, 'TCP port of the page (0 = any free port)', 0, 65535, read_only=True
    ),
    ParameterSpec(
        'address',
        PANEL_ADDRESS,
        'address the page listens on: 127.0.0.1 = this machine only; another address'
        ' (0.0.0.0: every interface) opens the robot to that network, on purpose only',
        read_only=True,
    ),
    ParameterSpec(
        'rate', 20.0, 'frames per second sent to each open page (Hz)', 1.0, 60.0, read_only=True
    ),
    ParameterSpec('window', 10.0, 'length of the plotted history (s)', 1.0, 60.0, read_only=True),
    ParameterSpec(
        'state_source',
        'polled',
        "'polled': take every /h4/state sample (1 kHz) at each frame, no executor"
        " callback; 'service': query /h4/get_state at the frame rate only",
        read_only=True,
    ),
    ParameterSpec(
        'fault_query_period',
        2.0,
        'with state_source polled: /h4/get_state is asked for the faults at each change'
        ' of mode, and this often while a page is open (s)',
        0.2,
        60.0,
        read_only=True,
    ),
    ParameterSpec(
        'controller_timeout',
        1.0,
        'time without news from the controller before the page says it is gone (s)',
        0.1,
        10.0,
        read_only=True,
    ),
)


def _validate(values: dict[str, Any]) -> str | None:
    if values['state_source'] not in STATE_SOURCES:
        return (
            f"state_source = {values['state_source']!r} is not one of"
            f" {', '.join(repr(s) for s in STATE_SOURCES)}"
        )
    return None


def _never_called(_msg: object) -> None:
    """Callback of the polled state subscription (the frame thread takes instead)."""


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


class Panel(Node):
    """The GUI node: a view of the graph and the controller's orders, served as a web page."""

    def __init__(self) -> None:
        super().__init__(PANEL_NODE, namespace=names.NAMESPACE)
        p = declare(self, PARAMETERS, validate=_validate)
        self.rate = float(p['rate'])
        self.source = str(p['state_source'])
        self._timeout = float(p['controller_timeout'])
        self._query_every = float(p['fault_query_period'])
        self._history = TrackingHistory(window=float(p['window']))
        # The robot drawn on the page: the design's skeleton, the last Cartesian target sent.
        self._geometry = H4Geometry.from_yaml(default_robot_file())
        self._views = view_boxes(self._geometry)
        self._target: list[float] | None = None

        self._clients_group = MutuallyExclusiveCallbackGroup()
        self._move = self._client(Move, names.absolute(names.MOVE))
        self._stop = self._client(Trigger, names.absolute(names.STOP))
        self._program = ActionClient(
            self,
            RunProgram,
            names.absolute(names.RUN_PROGRAM),
            callback_group=self._clients_group,
        )
        self._enable = self._client(SetBool, names.absolute(names.ENABLE))
        self._get_state = self._client(GetState, names.absolute(names.GET_STATE))
        self._list_params = self._client(ListParameters, f'{CONTROLLER}/list_parameters')
        self._describe_params = self._client(
            DescribeParameters, f'{CONTROLLER}/describe_parameters'
        )
        self._get_params = self._client(GetParameters, f'{CONTROLLER}/get_parameters')
        self._set_params = self._client(SetParameters, f'{CONTROLLER}/set_parameters')
        self._record = {a: self._client(RECORD_TYPES[a], s) for a, s in RECORD_SERVICES.items()}

        self._state_sub = None
        if self.source == 'polled':
            qos = QoSProfile(
                depth=max(100, round(2000 / self.rate)),
                history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.BEST_EFFORT,
            )
            self._state_sub = self.create_subscription(
                ControllerState,
                names.absolute(names.STATE),
                _never_called,
                qos,
                callback_group=PolledGroup(),
            )
        self.create_subscription(LoopStats, names.absolute(names.LOOP_STATS), self._stats_cb, 10)

        # Shared with the HTTP threads (each value replaced whole, read without a lock).
        self._lock = threading.Lock()
        self._tick = 0
        self._tick_changed = threading.Condition(self._lock)
        self._base: dict[str, Any] = {}
        self._state: ControllerState | SampleView | None = None
        self._state_at = -math.inf  # monotonic s of the newest state
        self._faults: list[str] | None = None
        self._faults_at = -math.inf
        self._fresh_samples: bool | None = None  # the last get_state: qd known (a fresh sample)
        self._loop_stats: dict[str, Any] | None = None
        self._query: Any = None  # the pending get_state future
        self._query_sent = -math.inf
        self._mode: int | None = None  # of the newest sample
        self._mode_changed = False
        self._viewed_at = -math.inf  # monotonic s of the last frame a page took
        self._params: list[dict[str, Any]] = []
        self._params_version = 0
        self._params_at = -math.inf
        self._param_names: list[str] = []
        self._param_descriptions: dict[str, str] = {}
        self._recording: dict[str, Any] = {'available': False, 'message': 'not checked yet'}
        self._busy = threading.Lock()  # one typical move at a time

        self._closing = threading.Event()
        self._worker = threading.Thread(target=self._worker_loop, name='panel-worker', daemon=True)
        # The frames are made by a thread of their own, not an rclpy timer: the executor
        # then wakes only for the responses and the 1 Hz topic (a timer callback in the
        # multi-threaded executor keeps its spinning thread busy while the callback runs).
        self._framer = threading.Thread(target=self._frame_loop, name='panel-frames', daemon=True)
        try:
            self._server = self.make_server(str(p['address']), int(p['port']))
        except OSError as err:
            msg = f'cannot serve the panel on {p["address"]}:{p["port"]}: {err.strerror or err}'
            raise ValueError(msg) from None
        self._server.start()
        self._worker.start()
        self._framer.start()
        where = '' if self._server.loopback_only else ' (open to the network: on purpose?)'
        self.get_logger().info(
            f'panel on {self._server.url}{where}; state from /h4/state ({self.source}),'
            f' {self.rate:g} frames/s'
        )

    def make_server(self, address: str, port: int) -> PanelServer:
        """The web server of the page (a benchmark may put another one in its place)."""
        return PanelServer(address, port, self, log=self.get_logger().error)

    def _client(self, srv_type: type, name: str) -> Client:
        return self.create_client(srv_type, name, callback_group=self._clients_group)

    @property
    def url(self) -> str:
        """The page's address."""
        return self._server.url

    # --- the frames (a thread of their own) -----------------------------------------------
    def _frame_loop(self) -> None:
        period = 1.0 / self.rate
        next_at = time.monotonic()
        while not self._closing.is_set():
            try:
                self._make_frame()
            except Exception as err:  # keep the page alive; say what went wrong
                if not self.context.ok():
                    return
                self.get_logger().error(
                    f'panel frame: {type(err).__name__}: {err}', throttle_duration_sec=5.0
                )
            next_at += period
            delay = next_at - time.monotonic()
            if delay < -period:  # fell behind (a stall): do not catch up in a burst
                next_at = time.monotonic()
                delay = 0.0
            self._closing.wait(max(delay, 0.0))

    def _make_frame(self) -> None:
        now = time.monotonic()
        if self._state_sub is not None:
            self._take_states(now)
        if self._query is not None and now - self._query_sent > CALL_TIMEOUT:
            self._get_state.remove_pending_request(self._query)  # lost, or its server gone
            self._query = None
        if self._query is None and self._query_due(now):
            self._send_query(now)
        self._publish_frame(now)

    def _query_due(self, now: float) -> bool:
        """Whether to ask /h4/get_state now.

        Each query costs the controller a callback in its executor thread, which competes
        with its loop for the GIL: with the polled state the panel asks only when the mode
        changed (a fault comes with a mode), and now and then while a page is open.
        """
        if self.source == 'service':
            return now - self._query_sent >= 1.0 / self.rate
        if self._mode_changed:
            self._mode_changed = False
            return True
        viewed = now - self._viewed_at < 2.0
        return viewed and now - self._query_sent >= self._query_every

    def _take_states(self, now: float) -> None:
        """Take every /h4/state sample that arrived since the last frame, without waiting.

        The samples are taken raw and read together through :data:`STATE_VIEW` (a numpy view
        of their bytes: no message object per sample, where one costs tens of µs).
        """
        sub = self._state_sub
        assert sub is not None
        raws = []
        with sub.handle:
            while True:
                taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                if len(taken[0]) == STATE_VIEW.itemsize:
                    raws.append(taken[0])
        if not raws:
            return
        v = np.frombuffer(b''.join(raws), dtype=STATE_VIEW)
        t = v['sec'] + v['nanosec'] * 1e-9
        self._history.add_many(t, v['arrays'][:, X], v['arrays'][:, X_DESIRED])
        modes = v['mode']
        if self._mode is None or (modes != self._mode).any():
            self._mode_changed = True
        self._mode = int(modes[-1])
        self._state = SampleView(v[-1])
        self._state_at = now

    def _send_query(self, now: float) -> None:
        if not self._get_state.service_is_ready():
            return
        self._query_sent = now
        self._query = self._get_state.call_async(GetState.Request())
        self._query.add_done_callback(self._query_done)

    def _query_done(self, future: Any) -> None:
        self._query = None
        response = future.result()
        if response is None:
            return
        now = time.monotonic()
        self._faults = list(response.faults)
        self._faults_at = now
        self._loop_stats = loop_stats_record(response.loop_stats)
        s = response.state
        self._fresh_samples = all(math.isfinite(v) for v in s.qd)
        if self.source == 'service':
            self._history.add(s.stamp.sec + s.stamp.nanosec * 1e-9, s.x, s.x_desired)
            self._state = s
            self._state_at = now
        elif now - self._state_at > self._timeout:
            # /h4/state is silent (a lockstep controller without samples does not cycle): show
            # the state the controller answers, never the last one of a controller now gone.
            self._state = s

    def _stats_cb(self, msg: LoopStats) -> None:
        self._loop_stats = loop_stats_record(msg)

    def _controller_status(self, now: float, record: dict[str, Any] | None) -> dict[str, Any]:
        """Whether the controller answers, and whether it has encoder samples (``samples``).

        A controller that answers but has no fresh encoder sample (its ``qd`` is unknown: none
        received yet, or none for longer than its stale limit) cannot be enabled: the page
        says so rather than offer an enable that would be refused.
        """
        age = now - max(self._state_at, self._faults_at)
        if age <= self._timeout:
            unknown_qd = record is not None and any(v is None for v in record['qd'])
            if unknown_qd or self._fresh_samples is False:
                return {
                    'up': True,
                    'samples': False,
                    'message': (
                        'the controller answers but has no fresh encoder sample (is the drive'
                        f' running, on this ROS_DOMAIN_ID?): {names.absolute(names.ENABLE)}'
                        ' is refused until it has'
                    ),
                }
            if not self._enable.service_is_ready():  # its mailbox process still starting
                return {
                    'up': True,
                    'samples': False,
                    'message': (
                        'the controller runs but its services are not up yet'
                        f' ({names.absolute(names.ENABLE)} is not available)'
                    ),
                }
            return {'up': True, 'samples': True, 'message': 'the controller answers'}
        seen = 'never' if math.isinf(age) else f'not for {age:.1f} s'
        ready = self._get_state.service_is_ready()
        return {
            'up': False,
            'message': (
                f'the controller does not answer: /h4/state {seen};'
                f' {names.absolute(names.GET_STATE)}'
                f' {"does not respond" if ready else "is not available"}'
                f' (is {CONTROLLER} running on this ROS_DOMAIN_ID?)'
            ),
        }

    def _publish_frame(self, now: float) -> None:
        state = self._state
        record = controller_state_record(state) if state is not None else None
        status = self._controller_status(now, record)
        up = status['up']
        base = {
            'time': time.time(),
            'rate': self.rate,
            'source': self.source,
            'controller': status,
            'state': _page_fields(record) if record is not None and up else None,
            'faults': self._faults if up else None,
            'loop_stats': self._loop_stats if up else None,
            'recording': self._recording,
            'robot': robot_drawing(self._geometry, record if up else None, self._target),
            'views': self._views,
        }
        with self._tick_changed:
            self._tick += 1
            base['tick'] = self._tick
            self._base = base
            self._tick_changed.notify_all()

    # --- the slow work (a thread of its own: it waits on responses) ------------------------
    def _worker_loop(self) -> None:
        while not self._closing.wait(0.5):
            try:
                self._slow_work()
            except Exception as err:  # never let the page lose its updates over one failure
                if not self.context.ok():
                    return  # shutting down
                self.get_logger().warning(
                    f'panel refresh: {type(err).__name__}: {err}', throttle_duration_sec=5.0
                )

    def _slow_work(self) -> None:
        reason = recording_unavailable(self, self._record)
        if reason is None:
            status = self._call(self._record['status'], Trigger.Request())
            self._recording = {
                'available': True,
                'recording': bool(status.success),
                'message': status.message,
            }
        else:
            self._recording = {'available': False, 'message': reason}
        up = self._base.get('controller', {}).get('up', False)
        if not up:
            self._param_names = []  # a controller that comes back is asked afresh
            return
        now = time.monotonic()
        viewed = now - self._viewed_at < 2.0  # only a page that is open needs them
        if (viewed or not self._params) and now - self._params_at >= PARAMS_EVERY:
            self._refresh_params()

    def _call(self, client: Client, request: Any, resend: bool = False) -> Any:
        """Call a service from a thread that is not the executor's; wait for the response.

        ``resend`` for queries only (:func:`h4_control.ros.client.call`).

        Raises:
            OperatorError: the service is not there, or did not answer within
                :data:`CALL_TIMEOUT`.
        """
        if not _ready_within(client, SERVICE_WAIT):
            msg = (
                f'service {client.srv_name} not available: is {CONTROLLER} running on'
                ' this ROS_DOMAIN_ID?'
            )
            raise OperatorError(msg)
        wait = operator_client.in_thread
        return operator_client.call(client, request, timeout=CALL_TIMEOUT, wait=wait, resend=resend)

    def _parameter_query(self, srv_type: type, name: str, request: Any) -> Any:
        """A query of one of the controller's parameter services, sent again if lost."""
        clients = (self._list_params, self._describe_params, self._get_params)
        client = next(c for c in clients if c.srv_name == name and c.srv_type is srv_type)
        return self._call(client, request, resend=True)

    def _refresh_params(self) -> None:
        """Read the controller's run-time parameters (names and descriptions once)."""
        if not self._param_names:
            runtime = operator_client.runtime_parameters(self._parameter_query)
            self._param_descriptions = {d.name: d.description for d in runtime}
            self._param_names = [d.name for d in runtime]
        values = operator_client.parameter_values(self._parameter_query, self._param_names)
        params = [
            {
                'name': n,
                'value': _plain(python_value(v)),
                'kind': parameter_kind(v),
                'description': self._param_descriptions.get(n, ''),
            }
            for n, v in zip(self._param_names, values, strict=True)
        ]
        self._params_at = time.monotonic()
        if params != self._params:
            self._params = params
            self._params_version += 1

    # --- the server's backend (HTTP threads) -----------------------------------------------
    def wait_tick(self, last: int, timeout: float) -> int:
        """Block until a frame newer than ``last`` was made, or ``timeout`` (s) passed."""
        with self._tick_changed:
            self._tick_changed.wait_for(lambda: self._tick != last, timeout)
            return self._tick

    def frame(self, cursor: int, params_version: int) -> dict[str, Any]:
        """The newest frame, with the plot rows after ``cursor`` and changed parameters."""
        self._viewed_at = time.monotonic()
        frame = dict(self._base)
        new_cursor, rows = self._history.since(cursor)
        frame['cursor'] = new_cursor
        frame['rows'] = [[r.t, r.position_error, r.theta_error, _finite(r.speed)] for r in rows]
        frame['window'] = self._history.window
        version = self._params_version
        frame['params_version'] = version
        if version != params_version:
            frame['params'] = self._params
        return frame

    def act(self, action: str, body: dict[str, Any]) -> dict[str, Any]:
        """Carry out one order of the page (KeyError: no such order)."""
        handler = {
            'enable': self._act_enable,
            'stop': self._act_stop,
            'pause': self._act_pause,
            'resume': self._act_resume,
            'move': self._act_move,
            'typical': self._act_typical,
            'cycle': self._act_cycle,
            'param': self._act_param,
            'record': self._act_record,
        }[action]
        try:
            return handler(body)
        except (OperatorError, CommandError) as err:
            return {'ok': False, 'message': str(err)}

    def _act_enable(self, body: dict[str, Any]) -> dict[str, Any]:
        on = bool(body.get('on', True))
        response = self._call(self._enable, SetBool.Request(data=on))
        return {'ok': bool(response.success), 'message': response.message}

    def _act_stop(self, _body: dict[str, Any]) -> dict[str, Any]:
        response = self._call(self._stop, Trigger.Request())
        return {'ok': bool(response.success), 'message': response.message}

    def _act_pause(self, _body: dict[str, Any]) -> dict[str, Any]:
        client = self._client(Trigger, names.absolute(names.PAUSE))
        response = self._call(client, Trigger.Request())
        return {'ok': bool(response.success), 'message': response.message}

    def _act_resume(self, _body: dict[str, Any]) -> dict[str, Any]:
        client = self._client(Trigger, names.absolute(names.RESUME))
        response = self._call(client, Trigger.Request())
        return {'ok': bool(response.success), 'message': response.message}

    def _send_move(self, order: MoveOrder) -> dict[str, Any]:
        request = Move.Request(
            target=list(order.target),
            space=order.space,
            duration=order.duration,
            max_speed=order.max_speed,
        )
        response = self._call(self._move, request)
        if response.accepted and order.space == SPACE_CARTESIAN:
            self._target = list(order.target)
        if not response.accepted:
            return {
                'ok': False,
                'message': f'move refused: {response.message}',
                'refusal': response.message,
            }
        return {
            'ok': True,
            'message': format_move(response),
            'duration': response.duration,
            'peak_speed': response.peak_speed,
            'peak_acceleration': response.peak_acceleration,
        }

    def _act_move(self, body: dict[str, Any]) -> dict[str, Any]:
        space = body.get('space', 'cartesian')
        try:
            values = [float(v) for v in body.get('target', [])]
            duration = float(body.get('duration', 0.0) or 0.0)
            max_speed = float(body.get('max_speed', 0.0) or 0.0)
        except (TypeError, ValueError):
            msg = f'target and duration must be numbers, got {body!r}'
            raise CommandError(msg) from None
        if len(values) != 4 or space not in ('cartesian', 'joint'):
            msg = f"a move is 4 values in space 'cartesian' or 'joint', got {body!r}"
            raise CommandError(msg)
        check_finite(values, 'target values')
        check_duration(duration)
        if not (math.isfinite(max_speed) and max_speed >= 0.0):
            msg = f'max speed must be >= 0 (0 = the motors\' limits only), got {max_speed}'
            raise CommandError(msg)
        if space == 'cartesian':  # m/s at the nacelle
            target = cartesian_to_si(values, si=False)
            order = MoveOrder(target, SPACE_CARTESIAN, duration, max_speed)
        else:  # deg/s per joint
            target = joints_to_si(values, si=False)
            order = MoveOrder(target, SPACE_JOINT, duration, math.radians(max_speed))
        return self._send_move(order)

    def _act_typical(self, _body: dict[str, Any]) -> dict[str, Any]:
        if not self._busy.acquire(blocking=False):
            return {'ok': False, 'message': 'a typical move is already under way'}
        try:
            first, second = move_orders(argparse.Namespace(command='typical', duration=0.0))
            to_start = self._send_move(first)
            if not to_start['ok']:
                return to_start
            self._wait_until_settled(30.0)
            typical = self._send_move(second)
            typical['message'] = f'to the start: {to_start["message"]}\n{typical["message"]}'
            return typical
        finally:
            self._busy.release()

    def _act_cycle(self, body: dict[str, Any]) -> dict[str, Any]:
        """The standard pick-and-place cycle ``count`` times (the /h4/run_program action)."""
        try:
            count = int(body.get('count', 1))
        except (TypeError, ValueError):
            count = -1
        if not 1 <= count <= 1000:
            msg = f'a cycle count is a whole number in 1..1000, got {body.get("count")!r}'
            raise CommandError(msg)
        if not self._program.server_is_ready():
            msg = f'action {names.absolute(names.RUN_PROGRAM)} not available: is {CONTROLLER} up?'
            raise OperatorError(msg)
        goal = program_goal(standard_cycle(self._geometry))
        goal.loop = count
        sent = self._program.send_goal_async(goal)
        if not operator_client.in_thread(sent, CALL_TIMEOUT):
            raise OperatorError('no answer from the program action')
        handle = sent.result()
        if handle is None or not handle.accepted:
            raise OperatorError('the program was not accepted')
        done = handle.get_result_async()
        if not operator_client.in_thread(done, 30.0 + 2.0 * count):
            raise OperatorError('the program did not end in time')
        result = done.result().result
        return {
            'ok': bool(result.success),
            'message': result.message,
            'cycle_time': float(result.cycle_time_mean),
            'cycles': int(result.cycles),
        }

    def _wait_until_settled(self, timeout: float) -> None:
        """Query the state until the controller is at rest (as ``h4 typical``)."""
        operator_client.wait_until_settled(
            lambda: self._call(self._get_state, GetState.Request(), resend=True), timeout
        )

    def _act_param(self, body: dict[str, Any]) -> dict[str, Any]:
        name = str(body.get('name', ''))
        text = str(body.get('value', '')).strip()
        if not name or not text:
            msg = f'a parameter change needs a name and a value, got {body!r}'
            raise CommandError(msg)
        # type NOT_SET when the controller has no such parameter
        (current,) = operator_client.parameter_values(self._parameter_query, [name])
        value = coerce_value(text, parameter_kind(current))
        request = SetParameters.Request(
            parameters=[Parameter(name=name, value=parameter_value(value))]
        )
        result = self._call(self._set_params, request).results[0]
        self._params_at = -math.inf  # read them again at the next refresh
        if not result.successful:
            return {'ok': False, 'message': result.reason, 'refusal': result.reason}
        return {'ok': True, 'message': f'set {name} = {value!r}'}

    def _act_record(self, body: dict[str, Any]) -> dict[str, Any]:
        action = body.get('action')
        if action not in ('start', 'stop'):
            msg = f"record takes action 'start' or 'stop', got {action!r}"
            raise CommandError(msg)
        reason = recording_unavailable(self, self._record)
        if reason is not None:
            return {'ok': False, 'message': reason}
        name = str(body.get('name') or '')
        response = self._call(self._record[action], record_request(action, name))
        return {'ok': bool(response.success), 'message': response.message}

    def close(self) -> None:
        """Stop the web server and the worker (called by the runner before destruction)."""
        self._closing.set()
        self._server.close()
        with self._tick_changed:
            self._tick += 1  # wake the event streams: they see the server closing
            self._tick_changed.notify_all()
        self._worker.join(timeout=2.0)
        self._framer.join(timeout=2.0)


PAGE_FIELDS = (
    'stamp',
    'cycle',
    'mode',
    'mode_code',
    'q',
    'x',
    'x_desired',
    'voltage',
    'tool_angle',
)  # what the page shows of a state record: the rest is not sent


def _page_fields(record: dict[str, Any]) -> dict[str, Any]:
    return {k: record[k] for k in PAGE_FIELDS}


def _plain(value: Any) -> Any:
    """A parameter value JSON can carry (non-finite floats as None)."""
    if isinstance(value, float):
        return _finite(value)
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control panel``."""
    return run_node(Panel, args)


def _ready_within(client: Client, seconds: float) -> bool:
    """Whether ``client``'s service is there, or appears within ``seconds`` (polled)."""
    deadline = time.monotonic() + seconds
    while not client.service_is_ready():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)
    return True


if __name__ == '__main__':
    raise SystemExit(main())
