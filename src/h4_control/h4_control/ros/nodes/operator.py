"""The operator node: the paper's GUI process, as a ROS client of the controller's services.

``ros2 run h4_control operator`` starts ``/h4/operator`` (:class:`Operator`) with an
interactive shell (:func:`shell`) that takes the commands of ``h4 <command>``
(:mod:`h4_control.operator.cli`); :func:`execute` runs one. Orders and queries go through the
controller's services, the control parameters through its parameter services. More:
``doc/operator.md`` (The operator node).
"""

from __future__ import annotations

import json
import math
import os
import shlex
import sys
import time
from typing import TYPE_CHECKING, Any

import rclpy
from rcl_interfaces.msg import Parameter, ParameterValue
from rcl_interfaces.srv import (
    SetParameters,
    SetParametersAtomically,
)
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from h4_control.errors import CommandError, OperatorError, UsageError
from h4_control.interfaces import STATE_ROW_NAMES
from h4_control.operator.commands import (
    Assignment,
    MoveOrder,
    ParamValue,
    build_parser,
    check_usage,
    coerce_value,
    move_orders,
    parse_assignments,
    speed_fraction,
)
from h4_control.operator.program_client import execute_program
from h4_control.ros import client as operator_client
from h4_control.ros import names
from h4_control.ros.client import (
    CONTROLLER,
    RECORD_SERVICES,
    RECORD_TYPES,
    RECORDER,
    ParamInfo,
    parameter_kind,
    parameter_value,
    python_value,
    record_request,
    recording_unavailable,
)
from h4_control.ros.client import wait_ready as _wait_ready
from h4_interfaces.msg import ControllerState, LoopStats
from h4_interfaces.srv import GetState, Move

if TYPE_CHECKING:
    import argparse
    from collections.abc import Callable, Sequence

    from rclpy.context import Context

MODE_NAMES = {
    ControllerState.MODE_DISABLED: 'DISABLED',
    ControllerState.MODE_IDLE: 'IDLE',
    ControllerState.MODE_MOVING: 'MOVING',
    ControllerState.MODE_HOLDING: 'HOLDING',
    ControllerState.MODE_FAULT: 'FAULT',
    ControllerState.MODE_STOPPING: 'STOPPING',
}
_MOTION_MODES = (ControllerState.MODE_MOVING, ControllerState.MODE_STOPPING)


TOOL_GEAR = 4.0  # tool angle = 4 x theta (h4_kinematics.tool.GEAR_RATIO; not imported here,
#                  the kinematics package would cost the command line half a second)


class Operator(Node):
    """Client of the controller's services (the mailbox's "send an order, wait, reply")."""

    def __init__(
        self,
        timeout: float = 5.0,
        context: Context | None = None,
        discovery_timeout: float | None = None,
    ) -> None:
        """Create the node and its clients.

        Args:
            timeout: how long to wait for each response (s); also for discovery unless
                ``discovery_timeout`` is given.
            context: the rclpy context (default: the global one).
            discovery_timeout: how long to wait for a service to appear (s).
        """
        super().__init__(names.OPERATOR_NODE, namespace=names.NAMESPACE, context=context)
        self.timeout = timeout  # s, for each response
        self.discovery_timeout = discovery_timeout  # s, None = timeout
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self)
        self._move = self.create_client(Move, names.absolute(names.MOVE))
        self._stop = self.create_client(Trigger, names.absolute(names.STOP))
        self._enable = self.create_client(SetBool, names.absolute(names.ENABLE))
        self._get_state = self.create_client(GetState, names.absolute(names.GET_STATE))
        self._more_clients: dict[str, Any] = {}  # (rclpy's Node has its own _clients)
        self._matched = False  # a query has been answered: the controller's replies reach us

    def _client(self, srv_type: type, name: str) -> Any:
        """A client of ``name`` (absolute), created on first use."""
        if name not in self._more_clients:
            self._more_clients[name] = self.create_client(srv_type, name)
        return self._more_clients[name]

    def _wait_for(self, client: Any) -> None:
        """Wait until ``client``'s service is there (OperatorError naming it, if not).

        After ``discovery_timeout`` the wait goes on (up to ``timeout``) only if a node of the
        h4 graph is in sight already: discovery is under way (slow on a busy machine), and the
        service may be about to appear; with no h4 node in sight, nothing runs.
        """
        discovery = self.timeout if self.discovery_timeout is None else self.discovery_timeout
        owner = RECORDER if client.srv_name.startswith(RECORDER) else CONTROLLER
        ready = _wait_ready(client, discovery)
        if not ready and discovery < self.timeout and self._graph_seen():
            ready = _wait_ready(client, self.timeout - discovery)
        if not ready:
            domain = os.environ.get('ROS_DOMAIN_ID', '0') or '0'
            msg = (
                f'service {client.srv_name} not available after {discovery:g} s: is'
                f' {owner} running on ROS_DOMAIN_ID={domain}?'
            )
            raise OperatorError(msg)

    def _graph_seen(self) -> bool:
        """Whether this node has discovered another node of the /h4 namespace."""
        me = self.get_fully_qualified_name()
        return any(
            ns == f'/{names.NAMESPACE}' and f'{ns}/{n}' != me
            for n, ns in self.get_node_names_and_namespaces()
        )

    def _call(self, client: Any, request: Any, resend: bool = False) -> Any:
        """Send ``request`` and wait for the response (OperatorError naming what is missing).

        ``resend`` for queries only (:func:`h4_control.ros.client.call`).
        """
        self._wait_for(client)
        wait = operator_client.spinning(self._executor)
        return operator_client.call(client, request, timeout=self.timeout, wait=wait, resend=resend)

    def _query(self, srv_type: type, name: str, request: Any) -> Any:
        """A query of service ``name`` (absolute), sent again if its response is lost."""
        return self._call(self._client(srv_type, name), request, resend=True)

    def _handshake(self, client: Any) -> None:
        """Before the first order, one query (sent again if lost) until the controller answers.

        An order is not sent twice (a lost move must not become two); a query may be. Once
        the controller has answered one, its replies to this node are known to arrive.
        """
        self._wait_for(client)
        if not self._matched:
            self.state()

    def enable(self, on: bool) -> str:
        """Enable (True) or disable the controller; return its message."""
        self._handshake(self._enable)
        response = self._call(self._enable, SetBool.Request(data=on))
        if not response.success:
            raise OperatorError(response.message)
        message: str = response.message
        return message

    def stop(self) -> str:
        """Stop the current move on its path; return the controller's message."""
        return self.trigger(names.STOP)

    def trigger(self, service: str) -> str:
        """Call the controller's Trigger service ``service`` (stop, pause, resume).

        Returns:
            The controller's message (OperatorError when it refused, with its reason).
        """
        client = (
            self._stop if service == names.STOP else self._client(Trigger, names.absolute(service))
        )
        self._handshake(client)
        response = self._call(client, Trigger.Request())
        if not response.success:
            raise OperatorError(response.message)
        message: str = response.message
        return message

    def move(self, order: MoveOrder) -> Move.Response:
        """Send a Move order; return the accepted response (OperatorError when refused)."""
        request = Move.Request(
            target=list(order.target),
            space=order.space,
            duration=order.duration,
            max_speed=order.max_speed,
        )
        self._handshake(self._move)
        response = self._call(self._move, request)
        if not response.accepted:
            raise OperatorError(f'move refused: {response.message}')
        return response

    def state(self) -> GetState.Response:
        """Query the controller's state, faults and loop statistics."""
        response = self._call(self._get_state, GetState.Request(), resend=True)
        self._matched = True
        return response

    def wait_for_samples(self, timeout: float) -> GetState.Response:
        """Poll the state until the controller reads encoder samples (a pose that is finite).

        A graph that was just started needs a moment for DDS to match the drive and the
        controller; an enable before that is refused ("no fresh encoder sample").

        Raises:
            OperatorError: no sample within ``timeout`` (s).
        """
        deadline = time.monotonic() + timeout
        while True:
            response = self.state()
            if all(math.isfinite(v) for v in response.state.q):
                return response
            if time.monotonic() > deadline:
                msg = f'the controller has read no encoder sample after {timeout:g} s'
                raise OperatorError(msg)
            time.sleep(0.05)

    def parameters(self) -> list[ParamInfo]:
        """The controller's run-time parameters (gains and control_mode) with their values.

        The list comes from the controller itself (``list_parameters``, then
        ``describe_parameters``): every parameter that may change while it runs.
        """
        runtime = operator_client.runtime_parameters(self._query)
        values = self.get_parameters([d.name for d in runtime])
        return [
            ParamInfo(d.name, python_value(v), parameter_kind(v), d.description)
            for d, v in zip(runtime, values, strict=True)
        ]

    def get_parameters(self, names_: Sequence[str]) -> list[ParameterValue]:
        """The controller's values of ``names_`` (type NOT_SET where it has no such one)."""
        return operator_client.parameter_values(self._query, names_)

    def set_controller_parameters(self, assignments: Sequence[Assignment]) -> str:
        """Set controller parameters; return what changed (OperatorError: the refusal).

        Each value is converted to the parameter's current type first (``50`` for a double
        parameter is 50.0). One assignment goes through ``set_parameters`` (as
        ``ros2 param set``); several through ``set_parameters_atomically``, so that either
        all change or none. A refusal carries the controller's reason verbatim.
        """
        current = self.get_parameters([a.name for a in assignments])
        params = [
            Parameter(name=a.name, value=parameter_value(coerce_value(a.text, parameter_kind(v))))
            for a, v in zip(assignments, current, strict=True)
        ]
        if len(params) == 1:
            response = self._call(
                self._client(SetParameters, f'{CONTROLLER}/set_parameters'),
                SetParameters.Request(parameters=params),
            )
            result = response.results[0]
        else:
            response = self._call(
                self._client(SetParametersAtomically, f'{CONTROLLER}/set_parameters_atomically'),
                SetParametersAtomically.Request(parameters=params),
            )
            result = response.result
        what = ', '.join(f'{p.name} = {_show(python_value(p.value))}' for p in params)
        if not result.successful:
            raise OperatorError(f'refused {what}: {result.reason}')
        return f'set {what}'

    def record(self, action: str, name: str = '') -> str:
        """Start, stop or ask the recorder (``action``: 'start', 'stop', 'status').

        Args:
            action: a key of ``RECORD_SERVICES``.
            name: the new bag's name (start; '' = the recorder's UTC time).

        Returns:
            The recorder's message (status: what it records, or that it is idle).

        Raises:
            OperatorError: the recorder offers no such service (the message says why), or
                refused (start while recording, stop while idle, a bad name).
        """
        clients = {a: self._client(RECORD_TYPES[a], n) for a, n in RECORD_SERVICES.items()}
        client = clients[action]
        discovery = self.timeout if self.discovery_timeout is None else self.discovery_timeout
        if not _wait_ready(client, discovery):
            raise OperatorError(recording_unavailable(self, clients) or 'the recorder vanished')
        response = self._call(client, record_request(action, name))
        if not response.success and action != 'status':
            raise OperatorError(f'record {action} refused: {response.message}')
        message: str = response.message
        return message

    def wait_until_settled(self, timeout: float) -> GetState.Response:
        """Poll the state until the controller is at rest (OperatorError on timeout)."""
        return operator_client.wait_until_settled(self.state, timeout)


def format_state(response: GetState.Response, si: bool = False) -> str:
    """Render a GetState response for people (mm and deg unless ``si``)."""
    s = response.state
    lin, ang, lu, au = (1.0, 1.0, 'm', 'rad') if si else (1000.0, 180.0 / math.pi, 'mm', 'deg')
    x = [s.x[0] * lin, s.x[1] * lin, s.x[2] * lin, s.x[3] * ang]
    q = [v * ang for v in s.q]
    stats = response.loop_stats
    lines = [
        f'mode      {MODE_NAMES.get(s.mode, s.mode)}   cycle {s.cycle}'
        f'   speed scale {s.speed_scale * 100.0:.0f} %',
        f'pose      x {x[0]:.3f} {lu}  y {x[1]:.3f} {lu}  z {x[2]:.3f} {lu}'
        f'  theta {x[3]:.3f} {au} (tool {TOOL_GEAR * x[3]:.3f} {au})',
        'joints    ' + '  '.join(f'q{i + 1} {v:.4f} {au}' for i, v in enumerate(q)),
        'voltage   ' + '  '.join(f'{v:+.3f}' for v in s.voltage) + ' V',
        f'loop      {stats.cycles} cycles, {stats.overruns} overruns, lateness p99'
        f' {stats.lateness_p99 * 1e6:.1f} us, compute p99 {stats.compute_p99 * 1e6:.1f} us',
        f'clock     {stats.clock or "realtime"}, real-time factor {stats.real_time_factor:.3f}'
        if math.isfinite(stats.real_time_factor)
        else f'clock     {stats.clock or "realtime"}, real-time factor not measured yet',
        'faults    ' + ('; '.join(response.faults) if response.faults else 'none'),
    ]
    return '\n'.join(lines)


def format_move(response: Move.Response) -> str:
    """Render an accepted Move response."""
    return (
        f'accepted: {response.duration * 1000:.1f} ms, peak speed {response.peak_speed:.3f} m/s,'
        f' peak acceleration {response.peak_acceleration:.2f} m/s^2'
        f' ({response.peak_acceleration / 9.80665:.2f} g)'
    )


def _show(value: ParamValue | None) -> str:
    """A parameter value as ``ros2 param get`` would show it (repr of strings)."""
    if value is None:
        return '(not set)'
    if isinstance(value, str):
        return repr(value)
    return f'{value:g}' if isinstance(value, float) else str(value)


def format_parameters(params: Sequence[ParamInfo]) -> str:
    """Render the controller's run-time parameters, one per line: name, value, description."""
    width = max((len(p.name) for p in params), default=0)
    return '\n'.join(f'{p.name:<{width}}  {_show(p.value):<12}  {p.description}' for p in params)


def _number(value: float) -> float | None:
    """A float for JSON: None where it is not finite (JSON has no NaN)."""
    v = float(value)
    return v if math.isfinite(v) else None


def controller_state_record(s: ControllerState) -> dict[str, Any]:
    """A ``ControllerState`` as plain data, SI units (m, rad, s, V), None where unknown.

    The keys are the message's fields, plus ``mode`` by name, ``mode_code`` (the number)
    and ``tool_angle`` (rad, 4 x theta after the gear).
    """
    record: dict[str, Any] = {
        'stamp': s.stamp.sec + s.stamp.nanosec * 1e-9,
        'cycle': int(s.cycle),
        'mode': MODE_NAMES.get(s.mode, str(s.mode)),
        'mode_code': int(s.mode),
    }
    for field in STATE_ROW_NAMES:
        record[field] = [_number(v) for v in getattr(s, field)]
    theta = record['x'][3]
    record['tool_angle'] = None if theta is None else TOOL_GEAR * theta
    record['lateness'] = _number(s.lateness)
    record['compute_time'] = _number(s.compute_time)
    record['speed_scale'] = _number(s.speed_scale)
    return record


def loop_stats_record(stats: LoopStats) -> dict[str, Any]:
    """A ``LoopStats`` as plain data (s; counts), None where unknown."""
    return {
        'cycles': int(stats.cycles),
        'overruns': int(stats.overruns),
        **{
            k: _number(getattr(stats, k))
            for k in (
                'period',
                'lateness_p50',
                'lateness_p99',
                'lateness_max',
                'compute_p50',
                'compute_p99',
                'compute_max',
            )
        },
    }


def state_record(response: GetState.Response) -> dict[str, Any]:
    """A GetState response as plain data (``h4 state --json``), SI units, None where unknown.

    The keys of :func:`controller_state_record`, plus ``loop_stats`` and ``faults``.
    """
    record = controller_state_record(response.state)
    record['loop_stats'] = loop_stats_record(response.loop_stats)
    record['faults'] = list(response.faults)
    return record


def format_watch_line(response: GetState.Response, si: bool = False) -> str:
    """One line of ``h4 watch``: mode, pose, tracking error, voltages, loop lateness, faults."""
    s = response.state
    lin, ang, lu, au = (1.0, 1.0, 'm', 'rad') if si else (1000.0, 180.0 / math.pi, 'mm', 'deg')
    x = [s.x[0] * lin, s.x[1] * lin, s.x[2] * lin, s.x[3] * ang]
    error = math.dist(s.x[:3], s.x_desired[:3]) * lin
    theta_error = abs(s.x[3] - s.x_desired[3]) * ang
    stats = response.loop_stats
    faults = '; '.join(response.faults) if response.faults else 'none'
    return (
        f'{MODE_NAMES.get(s.mode, str(s.mode)):<8} x {x[0]:8.3f} y {x[1]:8.3f} z {x[2]:8.3f}'
        f' {lu}  theta {x[3]:7.3f} {au} (tool {TOOL_GEAR * x[3]:7.3f})'
        f'  err {error:.3f} {lu} {theta_error:.3f} {au}'
        f'  V '
        + ' '.join(f'{v:+.2f}' for v in s.voltage)
        + f'  p99 {stats.lateness_p99 * 1e6:.0f} us  faults: {faults}'
    )


def watch(
    operator: Operator,
    args: argparse.Namespace,
    write: Callable[[str], object],
    refresh: bool,
) -> None:
    """Query the state ``args.rate`` times a second and write one line each (until Ctrl-C).

    Args:
        operator: the node.
        args: parsed ``watch`` arguments (``rate``, ``si``, ``count``).
        write: where text goes (``sys.stdout.write``).
        refresh: rewrite one line in place (a terminal) instead of one line per refresh.

    Raises:
        OperatorError: the controller was not there at the first query.
    """
    period = 1.0 / args.rate
    line = format_watch_line(operator.state(), si=args.si)  # fails fast when it is absent
    shown = 0
    next_at = time.monotonic()
    while True:
        write(f'\r{line}\x1b[K' if refresh else f'{line}\n')
        shown += 1
        if args.count and shown >= args.count:
            break
        next_at += period
        time.sleep(max(0.0, next_at - time.monotonic()))
        try:
            line = format_watch_line(operator.state(), si=args.si)
        except OperatorError as err:  # the controller went away: say so, keep watching
            line = f'-- {err}'
    if refresh:
        write('\n')


def _write_stdout(text: str) -> None:
    sys.stdout.write(text)
    sys.stdout.flush()


def execute(
    operator: Operator,
    args: argparse.Namespace,
    write: Callable[[str], object] | None = None,
) -> str:
    """Carry out one parsed operator command; return what to print.

    ``watch`` writes its lines through ``write`` (default: standard output) as they come,
    and returns an empty string.
    """
    check_usage(args)
    if args.command in ('enable', 'disable'):
        return operator.enable(args.command == 'enable')
    if args.command == 'stop':
        return operator.stop()
    if args.command in ('pause', 'resume'):
        return operator.trigger(names.PAUSE if args.command == 'pause' else names.RESUME)
    if args.command == 'speed':
        value = speed_fraction(args.percent)
        return operator.set_controller_parameters([Assignment('speed_scaling', str(value))])
    if args.command == 'state':
        response = operator.state()
        if args.json:
            return json.dumps(state_record(response), indent=2)
        return format_state(response, si=args.si)
    if args.command == 'watch':
        watch(operator, args, write or _write_stdout, refresh=write is None and sys.stdout.isatty())
        return ''
    if args.command == 'wait':
        return format_state(operator.wait_until_settled(args.timeout))
    if args.command == 'gains':
        if args.gains_command == 'set':
            return operator.set_controller_parameters(parse_assignments(args.assignments))
        return format_parameters(operator.parameters())
    if args.command == 'mode':
        return operator.set_controller_parameters([Assignment('control_mode', args.mode)])
    if args.command == 'record':
        return operator.record(args.action, args.name or '')
    if args.command in ('cycle', 'program'):
        return execute_program(operator, args)
    if args.command == 'panel':
        msg = 'the panel is a process of its own: run `h4 panel` (or `ros2 run h4_control panel`)'
        raise UsageError(msg)
    out = []
    orders = move_orders(args)
    for k, order in enumerate(orders):
        if k:  # a sequence (typical): each move starts once the previous one has ended
            operator.wait_until_settled(30.0)
        out.append(format_move(operator.move(order)))
    return '\n'.join(out)


def shell(operator: Operator, stream: Any = sys.stdin) -> int:
    """Read commands from ``stream`` until EOF or ``quit``; return the exit status."""
    parser = build_parser(prog='', exit_on_error=False)
    interactive = stream.isatty()
    while True:
        if interactive:
            print('h4> ', end='', flush=True)
        line = stream.readline()
        if not line or line.strip() in ('quit', 'exit'):
            return 0
        if not line.strip() or line.lstrip().startswith('#'):
            continue
        if line.strip() in ('help', '?'):
            print(parser.format_help())
            continue
        try:
            text = execute(operator, parser.parse_args(shlex.split(line)))
            if text:
                print(text, flush=True)
        except (CommandError, OperatorError) as err:
            print(f'error: {err}', flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control operator`` (the interactive shell)."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(args=list(args) if args is not None else sys.argv)
    operator = Operator()
    try:
        return shell(operator)
    except KeyboardInterrupt:
        return 0
    finally:
        operator.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
