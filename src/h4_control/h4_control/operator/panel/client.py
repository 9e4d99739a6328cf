"""The panel's client of the controller and the recorder, called from its own threads.

:class:`PanelClient` creates the panel node's service and action clients and makes the calls
the page's orders and the slow refreshes need (:class:`~h4_control.operator.panel.actions.
PanelCalls`), through :func:`h4_control.ros.client.call` from threads that do not spin the
node: it waits for a service that is not there yet (:data:`SERVICE_WAIT`), then for the
response (:data:`CALL_TIMEOUT`). More: ``doc/operator.md`` (The panel node) and
``doc/operator_client.md``.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import Parameter
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters, SetParameters
from rclpy.action.client import ActionClient
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from std_srvs.srv import SetBool, Trigger

from h4_control.errors import OperatorError
from h4_control.ros import client as operator_client
from h4_control.ros import names
from h4_control.ros.client import CONTROLLER, RECORD_SERVICES, RECORD_TYPES
from h4_interfaces.action import RunProgram
from h4_interfaces.srv import GetState, Move

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rcl_interfaces.msg import SetParametersResult
    from rclpy.client import Client
    from rclpy.node import Node

    from h4_control.operator.commands import MoveOrder, ParamValue

__all__ = ["CALL_TIMEOUT", "SERVICE_WAIT", "PanelClient"]

CALL_TIMEOUT = 5.0  # s for a response of the controller
SERVICE_WAIT = 3.0  # s a service that is not there yet may take to appear (a new controller)


class PanelClient:
    """The clients of the panel ``node`` (one callback group), and its calls through them.

    ``get_state`` and ``enable`` are the node's clients of /h4/get_state (its frame thread
    queries it too) and /h4/enable. Each call raises OperatorError when the service is not
    there, or did not answer within :data:`CALL_TIMEOUT`.
    """

    def __init__(self, node: Node) -> None:
        self._node = node
        self._group = MutuallyExclusiveCallbackGroup()
        self._move = self._client(Move, names.absolute(names.MOVE))
        self._stop = self._client(Trigger, names.absolute(names.STOP))
        self._program = ActionClient(
            node, RunProgram, names.absolute(names.RUN_PROGRAM), callback_group=self._group
        )
        self.enable_client = self._client(SetBool, names.absolute(names.ENABLE))
        self.get_state = self._client(GetState, names.absolute(names.GET_STATE))
        self._list_params = self._client(ListParameters, f'{CONTROLLER}/list_parameters')
        self._describe_params = self._client(
            DescribeParameters, f'{CONTROLLER}/describe_parameters'
        )
        self._get_params = self._client(GetParameters, f'{CONTROLLER}/get_parameters')
        self._set_params = self._client(SetParameters, f'{CONTROLLER}/set_parameters')
        self._record = {a: self._client(RECORD_TYPES[a], s) for a, s in RECORD_SERVICES.items()}

    def _client(self, srv_type: type, name: str) -> Client:
        return self._node.create_client(srv_type, name, callback_group=self._group)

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

    def enable(self, on: bool) -> SetBool.Response:
        """Call /h4/enable (True) or disable; return the response."""
        return self._call(self.enable_client, SetBool.Request(data=on))

    def trigger(self, service: str) -> Trigger.Response:
        """Call the controller's Trigger service ``service`` (stop, pause, resume)."""
        stop = service == names.STOP
        client = self._stop if stop else self._client(Trigger, names.absolute(service))
        return self._call(client, Trigger.Request())

    def move(self, order: MoveOrder) -> Move.Response:
        """Send ``order`` to /h4/move; return the response."""
        request = operator_client.move_request(order)
        return self._call(self._move, request)

    def wait_until_settled(self, timeout: float) -> GetState.Response:
        """Query the state until the controller is at rest (as ``h4 typical``)."""
        return operator_client.wait_until_settled(
            lambda: self._call(self.get_state, GetState.Request(), resend=True), timeout
        )

    def runtime_parameters(self) -> list[tuple[str, str]]:
        """The controller's parameters that may change while it runs: name, description."""
        runtime = operator_client.runtime_parameters(self._parameter_query)
        return [(d.name, d.description) for d in runtime]

    def parameter_values(self, names_: Sequence[str]) -> list[tuple[ParamValue | None, str | None]]:
        """The controller's values of ``names_`` and their types (None, None: no such one)."""
        values = operator_client.parameter_values(self._parameter_query, names_)
        return [
            (operator_client.python_value(v), operator_client.parameter_kind(v)) for v in values
        ]

    def set_parameter(self, name: str, value: ParamValue) -> SetParametersResult:
        """Set the controller's parameter ``name``; return the result (refused: its reason)."""
        parameter = Parameter(name=name, value=operator_client.parameter_value(value))
        request = SetParameters.Request(parameters=[parameter])
        result: SetParametersResult = self._call(self._set_params, request).results[0]
        return result

    def recording_unavailable(self) -> str | None:
        """Why recording cannot be started or stopped from here, or None when it can."""
        return operator_client.recording_unavailable(self._node, self._record)

    def record(self, action: str, name: str) -> Any:
        """Call the recorder's service ``action`` (start: a new bag ``name``)."""
        return self._call(self._record[action], operator_client.record_request(action, name))

    def program_ready(self) -> bool:
        """Whether the controller's /h4/run_program action is there."""
        return bool(self._program.server_is_ready())

    def run_program(self, goal: RunProgram.Goal, timeout: float) -> RunProgram.Result:
        """Send a program goal; return its result, ended within ``timeout`` (s)."""
        sent = self._program.send_goal_async(goal)
        if not operator_client.in_thread(sent, CALL_TIMEOUT):
            raise OperatorError('no answer from the program action')
        handle = sent.result()
        if handle is None or not handle.accepted:
            raise OperatorError('the program was not accepted')
        done = handle.get_result_async()
        if not operator_client.in_thread(done, timeout):
            raise OperatorError('the program did not end in time')
        result: RunProgram.Result = done.result().result
        return result


def _ready_within(client: Client, seconds: float) -> bool:
    """Whether ``client``'s service is there, or appears within ``seconds`` (polled)."""
    deadline = time.monotonic() + seconds
    while not client.service_is_ready():
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.05)
    return True
