"""The operator node: the paper's GUI process, as a ROS client of the controller's services.

``ros2 run h4_control operator`` starts ``/h4/operator`` (:class:`Operator`) with the
interactive shell of :mod:`h4_control.operator.shell`, which takes the commands of
``h4 <command>`` (:mod:`h4_control.operator.cli`). Orders and queries go through the
controller's services, the control parameters through its parameter services. More:
``doc/operator.md`` (The operator node).
"""

from __future__ import annotations

import math
import os
import sys
import time
from typing import TYPE_CHECKING, Any

import rclpy
from rcl_interfaces.msg import Parameter
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from h4_control.errors import OperatorError
from h4_control.operator.commands import Assignment, MoveOrder, coerce_value
from h4_control.operator.formatting import show_value
from h4_control.operator.shell import shell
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
from h4_interfaces.srv import GetState, Move

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rcl_interfaces.msg import ParameterValue
    from rclpy.context import Context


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
        request = operator_client.move_request(order)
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
        what = ', '.join(f'{p.name} = {show_value(python_value(p.value))}' for p in params)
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
