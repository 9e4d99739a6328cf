"""The operator's client: orders sent once, queries sent again, parameters, waiting for rest.

These run without a graph: the clients are stand-ins that answer (or not) each request, the
futures are rclpy's own.
"""

from __future__ import annotations

import threading
from types import SimpleNamespace

import pytest
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, ParameterValue
from rcl_interfaces.srv import DescribeParameters, GetParameters, ListParameters
from rclpy.task import Future

from h4_control.errors import OperatorError
from h4_control.ros.client import (
    CONTROLLER,
    MOTION_MODES,
    call,
    in_thread,
    parameter_values,
    runtime_parameters,
    wait_until_settled,
)
from h4_interfaces.msg import ControllerState


class _Server:
    """A client whose server answers the requests numbered in ``answers`` (1 = the first)."""

    srv_name = '/h4/get_state'

    def __init__(self, answers: set[int]) -> None:
        self.answers = answers
        self.sent: list[object] = []
        self.withdrawn: list[Future] = []

    def call_async(self, request: object) -> Future:
        self.sent.append(request)
        future = Future()
        if len(self.sent) in self.answers:
            future.set_result(f'response to request {len(self.sent)}')
        return future

    def remove_pending_request(self, future: Future) -> None:
        self.withdrawn.append(future)


def _at_once(future: Future, _seconds: float) -> bool:
    """A waiter that does not wait: the response is there or it is not."""
    return bool(future.done())


def test_an_answered_request_is_sent_once():
    server = _Server({1})
    assert call(server, 'req', timeout=1.0, wait=_at_once) == 'response to request 1'
    assert server.sent == ['req']
    assert server.withdrawn == []


def test_an_order_without_response_is_never_sent_twice():
    server = _Server(set())
    with pytest.raises(OperatorError, match='no response from /h4/get_state within 2 s'):
        call(server, 'move', timeout=2.0, wait=_at_once)
    assert server.sent == ['move']
    assert len(server.withdrawn) == 1  # the pending request is withdrawn


def test_a_lost_query_is_sent_again_and_the_second_answer_returned():
    server = _Server({3})
    response = call(server, 'state?', timeout=5.0, wait=_at_once, resend=True, resend_after=0.0)
    assert response == 'response to request 3'
    assert server.sent == ['state?'] * 3
    assert len(server.withdrawn) == 2


def test_a_query_gives_up_at_its_timeout():
    server = _Server(set())
    with pytest.raises(OperatorError, match=r'within 0\.05 s'):
        call(server, 'state?', timeout=0.05, wait=_at_once, resend=True, resend_after=0.0)
    assert len(server.sent) >= 1
    assert len(server.withdrawn) == len(server.sent)


def test_the_thread_waiter_sees_a_response_set_by_another_thread():
    future = Future()
    threading.Timer(0.01, future.set_result, args=('late',)).start()
    assert in_thread(future, 5.0)
    assert not in_thread(Future(), 0.0)


def _state(mode: int) -> SimpleNamespace:
    return SimpleNamespace(state=SimpleNamespace(mode=mode))


def test_rest_is_the_first_state_out_of_motion():
    modes = iter([ControllerState.MODE_MOVING, ControllerState.MODE_STOPPING, 3, 0])
    asked = []

    def state() -> SimpleNamespace:
        asked.append(1)
        return _state(next(modes))

    assert wait_until_settled(state, 5.0, poll=0.0).state.mode == ControllerState.MODE_HOLDING
    assert len(asked) == 3
    assert set(MOTION_MODES) == {ControllerState.MODE_MOVING, ControllerState.MODE_STOPPING}


def test_still_moving_after_the_timeout_is_an_error():
    with pytest.raises(OperatorError, match='still moving after 0 s'):
        wait_until_settled(lambda: _state(ControllerState.MODE_MOVING), 0.0, poll=0.0)


def _double(v: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)


class _Parameters:
    """The controller's parameter services, as a query (``srv_type, service, request``)."""

    def __init__(self) -> None:
        self.values = {'kp_position': 100.0, 'ki_velocity': 2.0}
        self.asked: list[tuple[str, list[str]]] = []

    def __call__(self, srv_type: type, service: str, request: object) -> object:
        assert service.startswith(f'{CONTROLLER}/')
        if srv_type is ListParameters:
            result = SimpleNamespace(names=['use_sim_time', 'kp_position', 'rate', 'ki_velocity'])
            return SimpleNamespace(result=result)
        if srv_type is DescribeParameters:
            self.asked.append(('describe', list(request.names)))
            return SimpleNamespace(
                descriptors=[
                    ParameterDescriptor(name=n, read_only=n == 'rate') for n in request.names
                ]
            )
        assert srv_type is GetParameters
        self.asked.append(('get', list(request.names)))
        known = [n for n in request.names if n in self.values]  # rclpy drops unknown names
        return SimpleNamespace(values=[_double(self.values[n]) for n in known])


def test_the_runtime_parameters_leave_out_the_read_only_and_the_ros_ones():
    query = _Parameters()
    assert [d.name for d in runtime_parameters(query)] == ['kp_position', 'ki_velocity']
    assert query.asked == [('describe', ['kp_position', 'rate', 'ki_velocity'])]


def test_an_unknown_parameter_has_no_value_and_the_others_keep_their_place():
    query = _Parameters()
    values = parameter_values(query, ['kp_position', 'nope', 'ki_velocity'])
    assert [v.type for v in values] == [
        ParameterType.PARAMETER_DOUBLE,
        ParameterType.PARAMETER_NOT_SET,
        ParameterType.PARAMETER_DOUBLE,
    ]
    assert values[2].double_value == 2.0
    assert query.asked[0] == ('get', ['kp_position', 'nope', 'ki_velocity'])
    assert len(query.asked) == 4  # then one name at a time
