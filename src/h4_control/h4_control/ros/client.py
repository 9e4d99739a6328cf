"""The operator's client of the controller and the recorder: calls, parameters, waiting for rest.

:func:`call` sends a request and waits for its response within a timeout, sending a query
again when its response is lost; the CLI, the panel and the graph tests' harness all call
through it, each with the :data:`Waiter` of its thread (:func:`spinning`, :func:`in_thread`).
See ``doc/operator_client.md``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, NamedTuple

from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.task import Future
from std_srvs.srv import Trigger

from h4_control.errors import OperatorError
from h4_control.ros import names
from h4_interfaces.msg import ControllerState
from h4_interfaces.srv import Move, StartRecording

if TYPE_CHECKING:
    from collections.abc import Collection, Mapping, Sequence

    from rcl_interfaces.msg import ParameterDescriptor
    from rclpy.client import Client
    from rclpy.executors import Executor
    from rclpy.node import Node

    from h4_control.operator.commands import MoveOrder, ParamValue
    from h4_interfaces.srv import GetState

__all__ = [
    "CONTROLLER",
    "MOTION_MODES",
    "RECORDER",
    "RECORD_SERVICES",
    "RECORD_TYPES",
    "RESEND_AFTER",
    "ROS_PARAMETERS",
    "ParamInfo",
    "Query",
    "Waiter",
    "call",
    "in_thread",
    "parameter_kind",
    "parameter_value",
    "parameter_values",
    "python_value",
    "record_request",
    "recording_unavailable",
    "runtime_parameters",
    "spinning",
    "wait_ready",
    "wait_until_settled",
]

CONTROLLER = names.absolute(names.CONTROLLER_NODE)
"""The controller's full name (``/h4/controller``), the prefix of its parameter services."""
RECORDER = names.absolute(names.RECORDER_NODE)
"""The recorder's full name (``/h4/recorder``)."""
RESEND_AFTER = 1.0
"""Time without a response before a query is sent again (s)."""
RECORD_SERVICES = {
    'start': f'{RECORDER}/start',
    'stop': f'{RECORDER}/stop',
    'status': f'{RECORDER}/status',
}
"""The recorder's services: ``start`` (``h4_interfaces/srv/StartRecording``, a bag name),
``stop`` and ``status`` (``std_srvs/srv/Trigger``)."""
RECORD_TYPES: dict[str, Any] = {'start': StartRecording, 'stop': Trigger, 'status': Trigger}
"""The service type of each of :data:`RECORD_SERVICES`."""


def move_request(order: MoveOrder) -> Move.Request:
    """The /h4/move request of ``order`` (SI: m, rad, s; ``max_speed`` m/s or rad/s)."""
    return Move.Request(
        target=list(order.target),
        space=order.space,
        duration=order.duration,
        max_speed=order.max_speed,
    )


def record_request(action: str, name: str = '') -> Any:
    """The request of the recorder's service ``action``; ``name``: the new bag's (start)."""
    if action == 'start':
        return StartRecording.Request(name=name)
    return Trigger.Request()


ROS_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})
"""Parameters every rclpy node declares, not the controller's own."""
MOTION_MODES = (ControllerState.MODE_MOVING, ControllerState.MODE_STOPPING)
"""The controller's modes in which the robot is in motion (not at rest)."""

_KIND = {
    ParameterType.PARAMETER_BOOL: 'bool',
    ParameterType.PARAMETER_INTEGER: 'int',
    ParameterType.PARAMETER_DOUBLE: 'double',
    ParameterType.PARAMETER_STRING: 'string',
    ParameterType.PARAMETER_DOUBLE_ARRAY: 'double_array',
}

Waiter = Callable[[Future, float], bool]
"""``wait(future, seconds) -> done``: how the calling thread waits for a response."""
Query = Callable[[type, str, Any], Any]
"""``query(srv_type, service, request) -> response``: a call that resends (a query)."""


def spinning(executor: Executor) -> Waiter:
    """The waiter of a thread that spins ``executor`` itself (the CLI's main thread)."""

    def wait(future: Future, seconds: float) -> bool:
        executor.spin_until_future_complete(future, timeout_sec=max(seconds, 0.0))
        return bool(future.done())

    return wait


def in_thread(future: Future, seconds: float) -> bool:
    """The waiter of a thread while another one spins the node (the panel's HTTP threads)."""
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    return done.wait(max(seconds, 0.0))


def call(
    client: Client,
    request: Any,
    *,
    timeout: float,
    wait: Waiter,
    resend: bool = False,
    resend_after: float = RESEND_AFTER,
) -> Any:
    """Send ``request`` on ``client`` and return the response.

    An order (``resend=False``) is sent once: a lost move must not become two. A query
    (``resend=True``) is sent again after ``resend_after`` without a response: a request sent
    just as the client matched the server can be lost (the server is seen before its
    responses can reach this client).

    Args:
        client: an rclpy client whose service is there.
        request: the request.
        timeout: the longest wait for a response, resends included (s).
        wait: how this thread waits for a future (:func:`spinning`, :func:`in_thread`).
        resend: send again when no response came within ``resend_after`` (queries only).
        resend_after: time before a query is sent again (s).

    Raises:
        OperatorError: no response within ``timeout``, naming the service.
    """
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        left = deadline - time.monotonic()
        if wait(future, min(resend_after, left) if resend else left):
            return future.result()
        client.remove_pending_request(future)
        if not resend or time.monotonic() >= deadline:
            msg = f'no response from {client.srv_name} within {timeout:g} s'
            raise OperatorError(msg)


def wait_ready(client: Client, timeout: float) -> bool:
    """Poll ``client`` until its service is there, ``timeout`` s of wall time at most.

    (``Client.wait_for_service`` polls every 0.25 s and counts its sleeps, not the time that
    passed: on a busy machine it waits longer than asked, and sees a service late.)
    """
    deadline = time.monotonic() + timeout
    while not client.service_is_ready():
        if time.monotonic() >= deadline or not client.context.ok():
            return False
        time.sleep(0.02)
    return True


def wait_until_settled(
    state: Callable[[], GetState.Response],
    timeout: float,
    moving: Collection[int] = MOTION_MODES,
    poll: float = 0.05,
) -> GetState.Response:
    """Query the state until the controller is at rest (no longer in one of ``moving``).

    Args:
        state: a ``GetState`` query.
        timeout: the longest wait (s).
        moving: the modes that count as motion.
        poll: time between two queries (s).

    Returns:
        The first response at rest.

    Raises:
        OperatorError: still in motion after ``timeout``.
    """
    deadline = time.monotonic() + timeout
    while True:
        response = state()
        if response.state.mode not in moving:
            return response
        if time.monotonic() > deadline:
            msg = f'still moving after {timeout:g} s'
            raise OperatorError(msg)
        time.sleep(poll)


class ParamInfo(NamedTuple):
    """One run-time parameter of the controller, as its parameter services describe it."""

    name: str
    value: ParamValue | None  # None when not set
    kind: str | None  # 'bool', 'int', 'double', 'string', 'double_array', None = unknown
    description: str


def parameter_value(value: ParamValue) -> ParameterValue:
    """Wrap a Python value in an ``rcl_interfaces/msg/ParameterValue`` of the matching type."""
    if isinstance(value, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    if isinstance(value, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    if isinstance(value, list):
        return ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[float(v) for v in value]
        )
    return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(value))


def python_value(value: ParameterValue) -> ParamValue | None:
    """The Python value of an ``rcl_interfaces/msg/ParameterValue`` (None when not set)."""
    kind = _KIND.get(value.type)
    if kind is None:
        return None
    if kind == 'double_array':
        return [float(v) for v in value.double_array_value]
    result: ParamValue = getattr(value, f'{"integer" if kind == "int" else kind}_value')
    return result


def parameter_kind(value: ParameterValue) -> str | None:
    """The type of a ParameterValue, named as ``coerce_value`` (``operator.commands``) takes it."""
    return _KIND.get(value.type)


def recording_unavailable(node: Node, clients: Mapping[str, Client]) -> str | None:
    """Why recording cannot be started or stopped from here, or None when it can.

    Recording control needs the recorder's ``start``/``stop`` services
    (:data:`RECORD_SERVICES`, ``std_srvs/srv/Trigger``), with a server behind each of
    ``clients`` (by action); the graph is taken as ``node`` has discovered it so far.
    """
    if all(client.service_is_ready() for client in clients.values()):
        return None
    running = any(
        f'{ns.rstrip("/")}/{n}' == RECORDER for n, ns in node.get_node_names_and_namespaces()
    )
    how = (
        'start one, idle until `h4 record start NAME`, with `ros2 run h4_control recorder'
        ' --ros-args -p idle:=true` or `ros2 run h4_bringup launch --idle`'
    )
    if running:
        return (
            f'recording control is unavailable: {RECORDER} runs but does not answer on'
            f' {RECORD_SERVICES["start"]} / {RECORD_SERVICES["stop"]} (yet)'
        )
    return (
        f'recording control is unavailable: no recorder ({RECORDER}) is running, so no'
        f' {RECORD_SERVICES["start"]} / {RECORD_SERVICES["stop"]} service; {how}'
    )


def runtime_parameters(query: Query, node: str = CONTROLLER) -> list[ParameterDescriptor]:
    """The descriptors of ``node``'s parameters that may change while it runs.

    The list comes from the node itself (``list_parameters``, then ``describe_parameters``),
    without the parameters every rclpy node declares (:data:`ROS_PARAMETERS`).
    """
    listed = query(ListParameters, f'{node}/list_parameters', ListParameters.Request())
    candidates = [n for n in listed.result.names if n not in ROS_PARAMETERS]
    described = query(
        DescribeParameters,
        f'{node}/describe_parameters',
        DescribeParameters.Request(names=candidates),
    )
    return [d for d in described.descriptors if not d.read_only]


def parameter_values(
    query: Query, names_: Sequence[str], node: str = CONTROLLER
) -> list[ParameterValue]:
    """``node``'s values of ``names_``, in order (type NOT_SET where it has no such one)."""
    service = f'{node}/get_parameters'
    values = list(query(GetParameters, service, GetParameters.Request(names=list(names_))).values)
    if len(values) != len(names_):  # rclpy leaves out the names it does not know
        values = []
        for name in names_:
            one = query(GetParameters, service, GetParameters.Request(names=[name]))
            values.append(one.values[0] if one.values else ParameterValue())
    return values
