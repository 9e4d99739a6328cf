"""The panel's parts without a graph: its frames, its orders, its refreshes, its parameters."""

from __future__ import annotations

import math
import threading
from types import SimpleNamespace

import numpy as np
import pytest

from h4_control.errors import CommandError, OperatorError
from h4_control.interfaces import Mode, Space
from h4_control.model.robot_params import default_robot_file
from h4_control.operator.panel.actions import PanelActions, cycle_count, move_order
from h4_control.operator.panel.frames import PAGE_FIELDS, PanelFrames, plain
from h4_control.operator.panel.refresh import PanelRefresh
from h4_control.operator.panel.settings import PARAMETERS, validate
from h4_control.ros import wire
from h4_kinematics import H4Geometry

GEOMETRY = H4Geometry.from_yaml(default_robot_file())


def _frames(source='polled', timeout=1.0):
    return PanelFrames(
        GEOMETRY, rate=20.0, source=source, window=10.0, timeout=timeout, query_every=2.0
    )


def _sample(n, mode=Mode.IDLE, x=(0.0, 0.0, -0.5, 0.0), qd=(0.0,) * 4):
    block = np.zeros((7, 4))
    block[2] = qd
    block[4] = x
    block[5] = x
    return wire.encode_controller_state(1_000_000_000 + n * 1_000_000, n, int(mode), block, 0, 0)


class FakeCalls:
    """The node's calls, answered from tables (no ROS)."""

    def __init__(self):
        self.sent = []
        self.accept = True
        self.unavailable = None
        self.params = {'kp_position': (100.0, 'double'), 'control_mode': ('paper', 'string')}

    def _ok(self, message='done'):
        return SimpleNamespace(success=True, message=message)

    def enable(self, on):
        self.sent.append(('enable', on))
        return self._ok('enabled' if on else 'disabled')

    def trigger(self, service):
        self.sent.append(('trigger', service))
        return self._ok(service)

    def move(self, order):
        self.sent.append(('move', order))
        return SimpleNamespace(
            accepted=self.accept,
            message='' if self.accept else 'outside the workspace',
            duration=0.15,
            peak_speed=2.0,
            peak_acceleration=50.0,
        )

    def wait_until_settled(self, timeout):
        self.sent.append(('settle', timeout))

    def runtime_parameters(self):
        self.sent.append(('runtime',))
        return [(n, f'the {n}') for n in self.params]

    def parameter_values(self, names_):
        return [self.params.get(n, (None, None)) for n in names_]

    def set_parameter(self, name, value):
        self.sent.append(('set', name, value))
        ok = name in self.params
        return SimpleNamespace(successful=ok, reason='' if ok else f'no parameter {name}')

    def recording_unavailable(self):
        return self.unavailable

    def record(self, action, name):
        self.sent.append(('record', action, name))
        return SimpleNamespace(success=action != 'status', message=f'{action} {name}'.strip())

    def program_ready(self):
        return False

    def run_program(self, goal, timeout):
        raise AssertionError('not reached')


def test_a_move_body_becomes_an_si_order():
    order = move_order({'target': [25, 75, -500, 20], 'duration': 0.15, 'max_speed': 2})
    assert order.space == Space.CARTESIAN
    assert order.target == pytest.approx((0.025, 0.075, -0.5, math.radians(20.0)))
    assert (order.duration, order.max_speed) == (0.15, 2.0)
    joint = move_order({'space': 'joint', 'target': [10, 10, 0, 0], 'max_speed': 90})
    assert joint.space == Space.JOINT
    assert joint.target[0] == pytest.approx(math.radians(10.0))
    assert joint.max_speed == pytest.approx(math.pi / 2)


@pytest.mark.parametrize(
    ('body', 'match'),
    [
        ({'target': ['a', 0, 0, 0]}, 'must be numbers'),
        ({'target': [0, 0, 0]}, '4 values'),
        ({'target': [0, 0, 0, 0], 'space': 'polar'}, '4 values'),
        ({'target': [0, 0, math.nan, 0]}, 'target values'),
        ({'target': [0, 0, 0, 0], 'duration': -1}, 'duration'),
        ({'target': [0, 0, 0, 0], 'max_speed': -1}, 'max speed'),
    ],
)
def test_a_bad_move_body_is_refused(body, match):
    with pytest.raises(CommandError, match=match):
        move_order(body)


def test_a_cycle_count_is_a_whole_number_in_range():
    assert cycle_count({}) == 1
    assert cycle_count({'count': '3'}) == 3
    for bad in (0, 1001, 'x', None):
        with pytest.raises(CommandError, match=r'1\.\.1000'):
            cycle_count({'count': bad})


def test_the_orders_go_through_the_calls_and_come_back_as_data():
    calls, frames = FakeCalls(), _frames()
    actions = PanelActions(calls, frames)
    assert actions.act('enable', {'on': False}) == {'ok': True, 'message': 'disabled'}
    assert actions.act('pause', {})['message'] == 'pause'
    moved = actions.act('move', {'target': [25, 75, -500, 20]})
    assert moved['ok']
    assert moved['message'].startswith('accepted: 150.0 ms')
    assert frames.target == pytest.approx([0.025, 0.075, -0.5, math.radians(20.0)])
    calls.accept = False
    refused = actions.act('move', {'target': [0, 0, 0, 0]})
    assert refused == {
        'ok': False,
        'message': 'move refused: outside the workspace',
        'refusal': 'outside the workspace',
    }
    assert actions.act('move', {'target': [0]})['ok'] is False  # a CommandError, as data
    with pytest.raises(KeyError):
        actions.act('dance', {})


def test_a_typical_move_waits_for_rest_between_its_two_moves():
    calls = FakeCalls()
    typical = PanelActions(calls, _frames()).act('typical', {})
    assert typical['ok']
    assert typical['message'].startswith('to the start: accepted')
    assert [s[0] for s in calls.sent] == ['move', 'settle', 'move']


def test_a_parameter_change_is_typed_by_the_controller_and_read_again():
    calls, frames = FakeCalls(), _frames()
    frames.params_at = 5.0
    actions = PanelActions(calls, frames)
    assert actions.act('param', {'name': 'kp_position', 'value': '50'}) == {
        'ok': True,
        'message': 'set kp_position = 50.0',
    }
    assert calls.sent[-1] == ('set', 'kp_position', 50.0)
    assert frames.params_at == -math.inf
    refused = actions.act('param', {'name': 'kq', 'value': 'x'})
    assert refused['refusal'] == 'no parameter kq'
    assert actions.act('param', {'name': ''})['ok'] is False


def test_record_and_cycle_say_why_they_cannot():
    calls = FakeCalls()
    actions = PanelActions(calls, _frames())
    assert 'start' in actions.act('record', {'action': 'nap'})['message']
    calls.unavailable = 'no recorder'
    assert actions.act('record', {'action': 'start'}) == {'ok': False, 'message': 'no recorder'}
    calls.unavailable = None
    assert actions.act('record', {'action': 'start', 'name': 'run1'})['message'] == 'start run1'
    cycle = actions.act('cycle', {'count': 2})
    assert not cycle['ok']
    assert 'run_program not available' in cycle['message']


def test_samples_taken_from_their_bytes_make_the_frame():
    frames = _frames()
    frames.take([_sample(n, x=(0.001 * n, 0.0, -0.5, 0.0)) for n in range(40)], now=100.0)
    assert frames.state_at == 100.0
    assert frames.mode == Mode.IDLE
    assert frames.query_due(100.0, -math.inf)  # the first mode seen
    assert not frames.query_due(100.0, -math.inf)  # no page open, no change
    frames.publish(100.0, lambda: True, lambda: True)
    assert frames.base['controller'] == {
        'up': True,
        'samples': True,
        'message': 'the controller answers',
    }
    assert set(frames.base['state']) == set(PAGE_FIELDS)
    frame = frames.frame(0, -1)
    assert frame['tick'] == 1
    assert frame['params'] == []
    assert frame['cursor'] == len(frame['rows']) > 0
    assert frames.viewed(frames.viewed_at)
    assert frames.wait_tick(0, 0.0) == 1


def test_the_frame_says_why_the_controller_cannot_be_enabled_or_is_gone():
    frames = _frames()
    frames.publish(10.0, lambda: True, lambda: False)
    gone = frames.base['controller']
    assert not gone['up']
    assert '/h4/state never' in gone['message']
    assert 'is not available' in gone['message']
    frames.take([_sample(0, qd=(math.nan,) * 4)], now=10.0)
    frames.publish(10.5, lambda: True, lambda: True)
    assert 'no fresh encoder sample' in frames.base['controller']['message']
    frames.take([_sample(1)], now=11.0)
    frames.publish(11.0, lambda: False, lambda: True)
    assert 'services are not up yet' in frames.base['controller']['message']


def test_a_query_answer_is_the_state_when_the_topic_is_silent():
    frames = _frames(source='service')
    assert frames.query_due(1.0, 0.9)
    assert not frames.query_due(1.0, 0.99)
    from h4_interfaces.srv import GetState

    response = GetState.Response()
    response.state.x[:] = [0.0, 0.0, -0.5, 0.0]
    response.faults = ['following error']
    frames.answered(response, now=3.0)
    assert frames.state is response.state
    assert frames.faults == ['following error']
    assert frames.fresh_samples is True
    assert frames.loop_stats['cycles'] == 0


def test_the_refresh_reads_the_recorder_and_the_parameters_once_named():
    calls, frames = FakeCalls(), _frames()
    refresh = PanelRefresh(calls, frames)
    refresh.step()
    assert frames.recording == {'available': True, 'recording': False, 'message': 'status'}
    assert frames.params == []  # the controller is not up: nothing asked
    frames.base = {'controller': {'up': True}}
    refresh.step()
    assert [p['name'] for p in frames.params] == ['kp_position', 'control_mode']
    assert frames.params[0] == {
        'name': 'kp_position',
        'value': 100.0,
        'kind': 'double',
        'description': 'the kp_position',
    }
    assert frames.params_version == 1
    frames.params_at = -math.inf
    refresh.step()
    assert calls.sent.count(('runtime',)) == 1
    assert frames.params_version == 1
    calls.unavailable = 'no recorder'
    refresh.step()
    assert frames.recording == {'available': False, 'message': 'no recorder'}


def test_parameter_values_reach_the_page_as_json():
    assert plain([1.0, math.inf]) == [1.0, None]
    assert plain(math.nan) is None
    assert plain('paper') == 'paper'


def test_the_panel_parameters_refuse_an_unknown_state_source():
    defaults = {p.name: p.default for p in PARAMETERS}
    assert validate(defaults) is None
    assert 'not one of' in validate({**defaults, 'state_source': 'telepathy'})


def test_the_streams_are_woken_when_the_server_closes():
    frames = _frames()
    woken = []
    waiter = threading.Thread(target=lambda: woken.append(frames.wait_tick(0, 5.0)))
    waiter.start()
    frames.wake()
    waiter.join(2.0)
    assert woken == [1]


def test_an_order_that_fails_is_answered_not_raised():
    class Failing(FakeCalls):
        def enable(self, on):
            raise OperatorError('service /h4/enable not available')

    reply = PanelActions(Failing(), _frames()).act('enable', {})
    assert reply == {'ok': False, 'message': 'service /h4/enable not available'}
