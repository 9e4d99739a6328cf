"""Motion in the loop over the graph: stop, pause and resume, the speed override.

Behaviour on the lockstep clock (the outcome is the control law's alone); on the realtime
clock, that every stop succeeds and comes to rest within its predicted time. The reaction
times of the stop are measured by ``test/benchmarks/bench_stop.py``, not asserted here.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import Trigger
from test_controller import (
    LOCKSTEP,
    SERVICES,
    assert_no_fault,
    enable,
    move,
    start_graph,
    state,
    wait_for_samples,
    wait_mode,
)

from h4_interfaces.msg import ControllerState
from h4_interfaces.srv import Move

pytestmark = pytest.mark.graph

MOTION_SERVICES = [*SERVICES, ('/h4/pause', Trigger), ('/h4/resume', Trigger)]
START = (0.0, 0.0, -0.45, 0.0)
END = (0.1, 0.1, -0.5, 0.4)
"""A Cartesian line of 151 mm the tests run along (m, rad)."""
MOVING, STOPPING, HOLDING = (
    ControllerState.MODE_MOVING,
    ControllerState.MODE_STOPPING,
    ControllerState.MODE_HOLDING,
)
PREDICTED = re.compile(r'at rest in (\d+\.\d+) s after (\d+\.\d+) mm')


def ready(graph, parameters):
    start_graph(graph, parameters)
    graph.wait_for_services(MOTION_SERVICES, timeout=30.0)
    graph.wait_for_topics(['/h4/state', '/h4/drive/encoders'])
    wait_for_samples(graph)
    enable(graph)
    assert move(graph, list(START)).accepted
    wait_mode(graph, (HOLDING,))


@pytest.fixture
def lockstep(graph):
    ready(graph, LOCKSTEP)
    return graph


@pytest.fixture
def realtime(graph):
    graph.watch_machine()  # to tell the machine's stalls from the graph's faults
    with graph.unless_the_machine_stalled('setting up the graph'):  # a fault there too
        ready(graph, None)
    return graph


def set_speed(graph, value):
    """Set the controller's ``speed_scaling``; return the SetParametersResult."""
    kind = (
        ParameterType.PARAMETER_STRING if isinstance(value, str) else ParameterType.PARAMETER_DOUBLE
    )
    pv = ParameterValue(type=kind)
    if isinstance(value, str):
        pv.string_value = value
    else:
        pv.double_value = float(value)
    request = SetParameters.Request(parameters=[Parameter(name='speed_scaling', value=pv)])
    return graph.call(SetParameters, '/h4/controller/set_parameters', request).results[0]


def after(graph, states, cycles):
    """Spin until the collected states reach ``cycles`` past the newest now."""
    end = state(graph).state.cycle + cycles
    graph.spin_until(lambda: bool(states) and states[-1].cycle >= end, 30.0, 'the states')


def line_offset(x):
    """Distance (m) of each pose's point from the START-END line."""
    a, b = np.asarray(START[:3]), np.asarray(END[:3])
    u = (b - a) / np.linalg.norm(b - a)
    d = np.asarray(x)[:, :3] - a
    return np.linalg.norm(d - np.outer(d @ u, u), axis=1)


def stop_mid_move(graph, states, into_cycles):
    """A 1 s move, stopped ``into_cycles`` cycles in; return the reply and the stop's states."""
    reply = move(graph, list(END), 1.0)
    assert reply.accepted, reply.message
    started = wait_mode(graph, (MOVING,)).state.cycle
    graph.spin_until(
        lambda: state(graph).state.cycle >= started + into_cycles, 30.0, 'the move under way'
    )
    stopped = graph.call(Trigger, '/h4/stop', Trigger.Request())
    wait_mode(graph, (HOLDING, ControllerState.MODE_FAULT))
    after(graph, states, 20)
    run = [s for s in states if s.cycle >= started]
    return stopped, run


def assert_stopped_as_predicted(stopped, run):
    assert stopped.success, stopped.message
    found = PREDICTED.search(stopped.message)
    assert found, stopped.message
    modes = np.array([s.mode for s in run])
    cycles = np.array([s.cycle for s in run])
    first = int(np.argmax(modes == STOPPING))
    assert modes[first] == STOPPING, 'no STOPPING state'
    rest = first + int(np.argmax(modes[first:] != STOPPING))
    assert modes[rest] == HOLDING, f'mode {modes[rest]} after STOPPING'
    # At rest within the predicted time (from the first STOPPING state) + 2 ms.
    predicted = round(float(found.group(1)) * 1000)
    assert cycles[rest] - cycles[first] <= predicted + 2
    # On the move's line all the way, within 0.01 mm.
    x_desired = [s.x_desired for s in run[first : rest + 1]]
    assert np.max(line_offset(x_desired)) < 1e-5
    return first, rest


def test_a_stop_ramps_to_rest_on_the_line_as_predicted(lockstep):
    states = lockstep.collect(ControllerState, '/h4/state', qos=20000)
    stopped, run = stop_mid_move(lockstep, states, 300)
    first, rest = assert_stopped_as_predicted(stopped, run)
    final = state(lockstep)
    assert_no_fault(final)
    assert np.abs(final.state.qd).max() < 0.05
    # It stopped where the ramp said, short of the end.
    assert np.linalg.norm(np.asarray(final.state.x_desired[:3]) - END[:3]) > 0.01
    # The time scale falls from its first STOPPING state on, never rising again.
    speeds = np.array([s.speed_scale for s in run[first:rest]])
    assert speeds[0] < 1.0
    assert np.all(np.diff(speeds) <= 0.0)


def test_pause_waits_on_the_path_and_resume_ends_on_the_target(lockstep):
    g = lockstep
    states = g.collect(ControllerState, '/h4/state', qos=20000)
    refused = g.call(Trigger, '/h4/pause', Trigger.Request())
    assert not refused.success
    assert 'no move is running' in refused.message
    assert move(g, list(END), 1.0).accepted
    started = wait_mode(g, (MOVING,)).state.cycle
    g.spin_until(lambda: state(g).state.cycle >= started + 200, 30.0, 'the move under way')
    paused = g.call(Trigger, '/h4/pause', Trigger.Request())
    assert paused.success, paused.message
    g.spin_until(lambda: state(g).state.speed_scale == 0.0, 10.0, 'paused at rest')
    waiting = state(g).state
    assert waiting.mode == MOVING
    busy = move(g, list(START))
    assert not busy.accepted
    assert busy.message.startswith('paused')
    again = g.call(Trigger, '/h4/pause', Trigger.Request())
    assert not again.success
    resumed = g.call(Trigger, '/h4/resume', Trigger.Request())
    assert resumed.success, resumed.message
    final = wait_mode(g, (HOLDING, ControllerState.MODE_FAULT))
    assert_no_fault(final)
    np.testing.assert_allclose(final.state.x_desired, END, atol=1e-9)
    after(g, states, 300)
    final = state(g)
    np.testing.assert_allclose(final.state.x[:3], END[:3], atol=1e-4)
    run = [s for s in states if s.cycle >= started]
    assert np.max(line_offset([s.x_desired for s in run])) < 1e-5
    assert not g.call(Trigger, '/h4/resume', Trigger.Request()).success


def test_half_speed_mid_move_halves_the_speed_and_ends_on_the_target(lockstep):
    g = lockstep
    states = g.collect(ControllerState, '/h4/state', qos=20000)
    assert move(g, list(END), 0.5).accepted
    started = wait_mode(g, (MOVING,)).state.cycle
    g.spin_until(lambda: state(g).state.cycle >= started + 150, 30.0, 'the move under way')
    assert set_speed(g, 0.5).successful
    final = wait_mode(g, (HOLDING, ControllerState.MODE_FAULT), 20.0)
    assert_no_fault(final)
    after(g, states, 100)
    run = [s for s in states if s.cycle >= started]
    cycles = np.array([s.cycle for s in run])
    assert np.all(np.diff(cycles) == 1), 'this test process lost /h4/state samples'
    x_desired = np.array([s.x_desired for s in run])
    x = np.array([s.x for s in run])
    scale = np.array([s.speed_scale for s in run])
    # Where the scale has settled at 0.5, the nacelle moves at half the planned speed at the
    # same place on the line (the planned speed: the quintic of the 0.5 s move).
    a, b = np.asarray(START[:3]), np.asarray(END[:3])
    length = np.linalg.norm(b - a)
    u = (b - a) / length
    s = (x_desired[:, :3] - a) @ u / length
    speed = np.linalg.norm(np.diff(x_desired[:, :3], axis=0), axis=1) / 1e-3
    settled = np.flatnonzero((scale[1:] == 0.5) & (s[1:] > 0.55) & (s[1:] < 0.75))
    assert settled.size > 20
    tau = np.linspace(0.0, 1.0, 100001)
    profile = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    rate = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) * length / 0.5
    planned = np.interp(s[1:][settled], profile, rate)
    np.testing.assert_allclose(speed[settled], 0.5 * planned, rtol=0.05)
    np.testing.assert_allclose(x_desired[-1], END, atol=1e-9)
    assert np.max(np.linalg.norm(x[:, :3] - x_desired[:, :3], axis=1)) < 1e-3
    assert set_speed(g, 1.0).successful


@pytest.mark.parametrize('value', [-1.0, math.nan, 2.0, 'fast'])
def test_a_bad_speed_scaling_is_refused_with_the_reason(lockstep, value):
    result = set_speed(lockstep, value)
    assert not result.successful
    # A number out of range names the parameter and its range; a string, rclpy's type check.
    assert ('DOUBLE' if isinstance(value, str) else 'speed_scaling') in result.reason
    assert move(lockstep, list(END), 0.5).accepted
    moving = wait_mode(lockstep, (MOVING,))
    assert moving.state.speed_scale == 1.0


def test_move_max_speed_is_the_bound_of_the_fastest_move(lockstep):
    request = Move.Request(target=list(END), space=0, duration=0.0, max_speed=0.5)
    reply = lockstep.call(Move, '/h4/move', request)
    assert reply.accepted, reply.message
    assert reply.peak_speed <= 0.5 * (1 + 1e-6)
    wait_mode(lockstep, (HOLDING,))
    bad = lockstep.call(
        Move, '/h4/move', Move.Request(target=list(START), space=0, duration=0.0, max_speed=-1.0)
    )
    assert not bad.accepted
    assert 'max_speed' in bad.message


def test_every_stop_on_the_realtime_clock_comes_to_rest_as_predicted(realtime):
    states = realtime.collect(ControllerState, '/h4/state', qos=20000)
    for into in (100, 400):
        # A fault (refusing the move, or during it) is a failure unless a stall of the
        # machine itself explains it (then the run has nothing to measure: skipped).
        with realtime.unless_the_machine_stalled(f'the stop {into} ms into the move'):
            stopped, run = stop_mid_move(realtime, states, into)
            assert_stopped_as_predicted(stopped, run)
            assert_no_fault(state(realtime))
            assert move(realtime, list(START)).accepted
            wait_mode(realtime, (HOLDING,))
