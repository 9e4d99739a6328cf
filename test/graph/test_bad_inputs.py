"""Bad input on the live graph: Move requests, parameter files and parameter sets.

A sample of the requests of the offline sweep (``test/property/test_move_sweep.py``) goes over
real DDS to a controller on the lockstep clock: each one is executed to its end without a
fault, or refused with a reason while the robot stays where it was. Parameter files with a
bad value stop the node at start-up with the key, the value and the reason; bad values set on
a running controller through its ``set_parameters`` service (what ``ros2 param set`` calls)
are refused the same way, and nothing changes.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from test_controller import (
    LOCKSTEP,
    enable,
    move,
    settle_in,
    start_graph,
    state,
    wait_for_samples,
)

from h4_interfaces.msg import ControllerState
from h4_interfaces.srv import GetState, Move

pytestmark = pytest.mark.graph

START = [0.0, 0.0, -0.300, 0.0]  # the drive's start pose (m, m, m, rad)
STILL = 2e-4  # rad: a joint that moved less than this after a refusal has not moved
NAN, INF = math.nan, math.inf
CARTESIAN, JOINT = Move.Request.SPACE_CARTESIAN, Move.Request.SPACE_JOINT

ORDINARY = [
    ([0.01, 0.0, -0.31, 0.0], CARTESIAN, 0.0),
    ([0.02, -0.01, -0.29, 0.1], CARTESIAN, 0.2),
    ([0.0, 0.0, -0.3, 0.0], CARTESIAN, 0.0),  # back to the start
]
"""Short feasible moves: each one executed."""
# (target (m, rad), space, duration (s)): malformed, outside, at the edge, near-singular,
# too fast, and a few ordinary short moves between them.
REQUESTS = [
    ([NAN, 0.0, -0.3, 0.0], CARTESIAN, 0.0),
    ([0.0, INF, -0.3, 0.0], CARTESIAN, 0.0),
    ([1e300, 0.0, -0.3, 0.0], CARTESIAN, 0.0),
    ORDINARY[0],
    (START, 2, 0.0),
    (START, 255, 0.0),
    ([0.0, 0.0, -0.32, 0.0], CARTESIAN, -1.0),
    ([0.0, 0.0, -0.32, 0.0], CARTESIAN, NAN),
    ([0.0, 0.0, -0.32, 0.0], CARTESIAN, 1e300),
    ([0.0, 0.0, -0.32, 0.0], CARTESIAN, 1e-300),
    ORDINARY[1],
    ([0.15 + 1e-6, 0.0, -0.4, 0.0], CARTESIAN, 0.0),  # just outside a face of the cube
    ([0.0, 0.0, -0.4, math.radians(45.0) + 1e-6], CARTESIAN, 0.0),  # just beyond theta
    ([0.24, 0.21, -0.55, -0.628], CARTESIAN, 0.0),  # near-singular, outside the cube
    ([0.09, -0.03, -0.16, 0.942], CARTESIAN, 0.0),  # near-singular
    ([2.0, 0.0, 0.0, 0.0], JOINT, 0.0),  # beyond joint 1's range
    ([1.21, 1.21, 1.83, 1.83], JOINT, 0.0),  # the forward model has no solution on the way
    ([0.025, 0.075, -0.5, math.radians(20.0)], CARTESIAN, 0.02),  # too fast
    ORDINARY[2],
    ([NAN, NAN, NAN, NAN], JOINT, INF),
]


@pytest.fixture
def h4(graph):
    """Drive and controller on the lockstep clock, enabled."""
    start_graph(graph, LOCKSTEP)
    graph.wait_for_services([('/h4/move', Move), ('/h4/get_state', GetState)], timeout=30.0)
    wait_for_samples(graph)
    enable(graph)
    return graph


def test_a_sample_of_bad_requests_executes_or_refuses_and_refusals_do_not_move(h4):
    accepted = refused = 0
    for target, space, duration in REQUESTS:
        what = f'{target}, space {space}, {duration} s'
        before = state(h4).state
        reply = move(h4, target, duration, space)
        assert reply.message.strip(), f'empty message for {what}'
        assert 'internal error' not in reply.message, (what, reply.message)
        assert reply.accepted == ((target, space, duration) in ORDINARY), (what, reply.message)
        if reply.accepted:
            accepted += 1
            end = settle_in(h4, (ControllerState.MODE_HOLDING,), timeout=20.0)
            assert end.state.mode == ControllerState.MODE_HOLDING, (what, list(end.faults))
            np.testing.assert_allclose(end.state.x_desired, target, atol=1e-9, err_msg=what)
            np.testing.assert_allclose(end.state.x[:3], target[:3], atol=0.5e-3, err_msg=what)
        else:
            refused += 1
            after = state(h4)
            assert after.state.mode == before.mode, (what, reply.message, list(after.faults))
            moved = np.abs(np.array(after.state.q) - np.array(before.q)).max()
            assert moved < STILL, f'{what}: refused ({reply.message}) but moved {moved} rad'
    assert accepted == len(ORDINARY)
    assert refused == len(REQUESTS) - len(ORDINARY)


# --------------------------------------------------------------------------- parameter files
@pytest.mark.parametrize(
    ('node', 'key', 'value', 'words'),
    [
        ('controller', 'stale_limit', '0', ['stale_limit', '0', 'out of range']),
        ('controller', 'margin', '1.5', ['margin', '1.5', 'out of range']),
        ('controller', 'control_mode', '"pid"', ['control_mode', 'pid']),
        ('drive', 'initial_pose', '[0.0, 0.0, -0.3]', ['initial_pose', '4 values']),
        ('drive', 'watchdog_timeout', '0.0', ['watchdog_timeout', '0.0', 'out of range']),
    ],
)
def test_a_bad_parameter_file_stops_the_node_with_key_value_and_reason(
    graph, tmp_path, node, key, value, words
):
    from harness import CONFIG

    lines = (CONFIG / f'{node}.yaml').read_text().splitlines()
    (i,) = [k for k, line in enumerate(lines) if line.startswith(f'    {key}:')]
    lines[i] = f'    {key}: {value}'
    path = tmp_path / f'{node}.yaml'
    path.write_text('\n'.join(lines) + '\n')
    proc = graph.start('h4_control', node, params_file=str(path), expected_status=1)
    status = proc.wait(120.0)
    log = proc.log()
    assert status == 1, log
    fatal = [line for line in log.splitlines() if 'FATAL' in line]
    assert fatal, log
    for word in words:
        assert word in fatal[-1], (word, fatal[-1])
    assert 'Traceback' not in log  # one line that says why, not a stack


# --------------------------------------------------------------------------- parameter sets
def _value(value: object) -> ParameterValue:
    if isinstance(value, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    if isinstance(value, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=value)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))


def _get(graph, names):
    request = GetParameters.Request(names=list(names))
    reply = graph.call(GetParameters, '/h4/controller/get_parameters', request)
    return [
        v.double_value
        if v.type == ParameterType.PARAMETER_DOUBLE
        else v.string_value
        if v.type == ParameterType.PARAMETER_STRING
        else v.integer_value
        for v in reply.values
    ]


BAD_SETS = [
    ('kp_velocity', -1.0, ['kp_velocity', '-1', 'out of range']),
    ('kp_position', math.nan, ['kp_position', 'nan']),
    ('velocity_cutoff', 1e9, ['velocity_cutoff', 'out of range']),
    ('control_mode', 'pid', ['control_mode', 'pid']),
    ('rate', 500.0, ['rate', 'read-only']),
    ('stale_limit', 3, ['stale_limit', 'read-only']),
]
"""(name, value, words of the reason): what a user might type into ``ros2 param set``."""


def test_bad_parameter_sets_are_refused_and_change_nothing(h4):
    names = sorted({name for name, _, _ in BAD_SETS})
    before = _get(h4, names)
    for name, value, words in BAD_SETS:
        p = Parameter(name=name, value=_value(value))
        request = SetParameters.Request(parameters=[p])
        (result,) = h4.call(SetParameters, '/h4/controller/set_parameters', request).results
        assert not result.successful, (name, value)
        for word in words:
            assert word in result.reason, (name, value, word, result.reason)
    assert _get(h4, names) == before
    assert state(h4).state.mode == ControllerState.MODE_IDLE  # still enabled, no fault


@pytest.mark.xfail(strict=True, reason="rclpy's type check refuses without the name or value")
def test_a_parameter_set_of_the_wrong_type_names_the_key_and_the_value(h4):
    p = Parameter(name='kp_velocity', value=_value('fast'))
    request = SetParameters.Request(parameters=[p])
    (result,) = h4.call(SetParameters, '/h4/controller/set_parameters', request).results
    assert not result.successful
    assert 'kp_velocity' in result.reason, result.reason
    assert 'fast' in result.reason, result.reason
