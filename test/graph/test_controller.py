"""The controller against the drive over real DDS: the mailbox services and the typical move.

What the graph does (moves, refusals, stops, gains) is tested on the lockstep clock, where the
drive steps with the controller, so that the outcome is the control law's alone and repeats
run after run (test_lockstep checks that it equals the offline simulation). What the graph
does when a process dies is tested on the realtime clock, with the shipped thresholds.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import SetBool, Trigger

from h4_interfaces.msg import ControllerState, DriveCommand, EncoderCounts, LoopStats
from h4_interfaces.srv import GetState, Move
from harness import GraphError

pytestmark = pytest.mark.graph

SERVICES = [
    ('/h4/move', Move),
    ('/h4/stop', Trigger),
    ('/h4/enable', SetBool),
    ('/h4/get_state', GetState),
]
START = [0.0, 0.0, -0.300, 0.0]
END = [0.025, 0.075, -0.500, math.radians(20.0)]


LOCKSTEP = {'clock': 'lockstep'}


@pytest.fixture
def h4(graph):
    """Drive and controller on the lockstep clock, services discovered."""
    start_graph(graph, LOCKSTEP)
    graph.wait_for_services(SERVICES, timeout=30.0)
    graph.wait_for_topics(['/h4/state', '/h4/drive/encoders'])
    wait_for_samples(graph)
    return graph


def start_graph(graph, parameters=None):
    """Drive and controller with the shipped parameter files (and ``parameters`` for both)."""
    graph.start('h4_control', 'drive', params_file='drive.yaml', parameters=parameters)
    graph.start('h4_control', 'controller', params_file='controller.yaml', parameters=parameters)


def wait_for_samples(graph):
    """Wait until the controller has encoder samples (it has matched the drive)."""
    graph.spin_until(
        lambda: bool(np.all(np.isfinite(state(graph).state.q))),
        20.0,
        'encoder samples at the controller',
    )


def move(graph, target, duration=0.0, space=Move.Request.SPACE_CARTESIAN):
    return graph.call(Move, '/h4/move', Move.Request(target=target, space=space, duration=duration))


def state(graph):
    return graph.call(GetState, '/h4/get_state', GetState.Request(), resend=2.0)


def wait_mode(graph, modes, timeout=10.0):
    box = {}

    def done():
        box['s'] = state(graph)
        return box['s'].state.mode in modes

    try:
        graph.spin_until(done, timeout, f'controller mode in {modes}')
    except GraphError as err:
        last = box.get('s')
        seen = f'; last mode {last.state.mode}, faults {list(last.faults)}' if last else ''
        raise GraphError(f'{err}{seen}') from None
    return box['s']


def enable(graph):
    enabled = graph.call(SetBool, '/h4/enable', SetBool.Request(data=True))
    assert enabled.success, enabled.message
    wait_mode(graph, (ControllerState.MODE_IDLE,))


def settle_in(graph, modes, timeout=10.0):
    """Wait for one of ``modes`` (or FAULT), let 0.3 s pass, return the state then."""
    wait_mode(graph, (*modes, ControllerState.MODE_FAULT), timeout)
    pause(graph, 0.3)
    return state(graph)


def pause(graph, seconds):
    """Spin the test node for ``seconds`` (s)."""
    until = time.monotonic() + seconds
    graph.spin_until(lambda: time.monotonic() > until, seconds + 2.0, f'{seconds:g} s passing')


def assert_no_fault(response):
    """The controller is not in FAULT (the shipped, strict thresholds: no retries)."""
    assert response.state.mode != ControllerState.MODE_FAULT, list(response.faults)
    assert list(response.faults) == []


def test_typical_move_over_the_graph(h4):
    states = h4.collect(ControllerState, '/h4/state', qos=5000)
    stats = h4.collect(LoopStats, '/h4/loop_stats')
    refused = move(h4, END, 0.15)
    assert not refused.accepted
    assert 'disabled' in refused.message.lower()

    enable(h4)
    to_start = move(h4, START)
    assert to_start.accepted, to_start.message
    before = settle_in(h4, (ControllerState.MODE_HOLDING,))
    assert_no_fault(before)
    typical = move(h4, END, 0.15)
    assert typical.accepted, typical.message
    final = settle_in(h4, (ControllerState.MODE_HOLDING,))
    assert_no_fault(final)
    # This process takes the 1 kHz states as it spins: wait until it has taken them all.
    h4.spin_until(
        lambda: states and states[-1].cycle >= final.state.cycle,
        20.0,
        'the states up to the end of the move',
    )
    states = [s for s in states if s.cycle > before.state.cycle]
    assert typical.duration == pytest.approx(0.15)
    assert 2.0 < typical.peak_speed < 3.5  # m/s; the paper: close to 3 m/s
    assert 4.0 * 9.81 < typical.peak_acceleration < 7.0 * 9.81  # the paper: 5 g
    h4.spin_until(lambda: len(stats) >= 1, 5.0, 'a LoopStats message')

    np.testing.assert_allclose(final.state.x[:3], END[:3], atol=0.5e-3)  # m
    assert final.state.x[3] == pytest.approx(END[3], abs=math.radians(0.1))
    moving = [s for s in states if s.mode == ControllerState.MODE_MOVING]
    assert len(moving) >= 140  # lockstep: every state of the move reaches this process
    x = np.array([s.x for s in moving])
    xd = np.array([s.x_desired for s in moving])
    position_error = np.linalg.norm(x[:, :3] - xd[:, :3], axis=1).max()
    theta_error = np.abs(x[:, 3] - xd[:, 3]).max()
    print(
        f'live typical move (lockstep): max position error {position_error * 1e3:.3f} mm,'
        f' theta error {math.degrees(theta_error):.3f} deg'
    )
    # The goal, every run (on the realtime clock it is measured by bench_graph.py).
    assert position_error <= 1e-3
    assert theta_error <= math.radians(0.2)
    cycles = [s.cycle for s in moving]  # samples since the drive started: 1 ms each
    assert 140 <= max(cycles) - min(cycles) <= 151


def test_refusals_leave_the_robot_still(h4):
    enable(h4)
    before = state(h4).state
    cases = {
        'nan': (move(h4, [math.nan, 0.0, -0.3, 0.0]), 'finite'),
        'space': (move(h4, START, space=7), 'space'),
        'negative duration': (move(h4, START, duration=-1.0), 'negative'),
        'outside cube': (move(h4, [0.2, 0.0, -0.4, 0.0]), 'outside'),
        'theta': (move(h4, [0.0, 0.0, -0.4, 1.0]), 'theta'),
        'too fast': (move(h4, END, 0.02), 'minimum feasible duration'),
    }
    for name, (response, words) in cases.items():
        assert not response.accepted, name
        assert words in response.message, (name, response.message)
    after = state(h4).state
    assert after.mode == ControllerState.MODE_IDLE
    np.testing.assert_allclose(after.q, before.q, atol=2e-4)


STOP_MOVE_S = 4.0
"""Duration (s) of the move that the stop test stops 0.3 s in (its end is far away)."""


def test_stop_brakes_a_move_to_rest(h4):
    enable(h4)
    assert move(h4, [0.1, 0.1, -0.5, 0.5], STOP_MOVE_S).accepted
    started = wait_mode(h4, (ControllerState.MODE_MOVING,)).state.cycle
    # 0.3 s into the move on the drive's simulated clock (lockstep), not on the wall clock.
    h4.spin_until(lambda: state(h4).state.cycle >= started + 300, 30.0, '0.3 s of the move')
    stopped = h4.call(Trigger, '/h4/stop', Trigger.Request())
    assert stopped.success, stopped.message
    at_rest = wait_mode(
        h4, (ControllerState.MODE_HOLDING, ControllerState.MODE_FAULT), 10.0
    ).state.cycle
    pause(h4, 0.3)
    final = state(h4)
    assert_no_fault(final)
    assert 'stopping' in stopped.message
    assert np.abs(final.state.qd).max() < 0.05
    # At rest a second before the move would have ended: the stop ended it, not the move.
    end = round(STOP_MOVE_S * 1000)
    assert at_rest - started < end - 1000, f'at rest {at_rest - started} cycles after the start'


def test_gain_changes_are_validated(h4):
    def set_param(name, value):
        p = Parameter(
            name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        )
        request = SetParameters.Request(parameters=[p])
        return h4.call(SetParameters, '/h4/controller/set_parameters', request).results[0]

    bad = set_param('kp_velocity', -1.0)
    assert not bad.successful
    assert 'kp_velocity' in bad.reason
    good = set_param('kp_velocity', 5.0)
    assert good.successful, good.reason
    read_only = set_param('rate', 500.0)
    assert not read_only.successful


def enabled_on_the_realtime_clock(graph) -> int:
    """Start drive and controller on the realtime clock, enable, wait for IDLE; return when
    enable was sent (CLOCK_MONOTONIC ns). A fault on the way is the graph's, and fails the
    test, unless the machine stalled a CPU long enough to explain it (then it is skipped)."""
    graph.watch_machine()
    start_graph(graph)
    graph.wait_for_services(SERVICES, timeout=30.0)
    wait_for_samples(graph)
    with graph.unless_the_machine_stalled('before the injection') as since:
        assert graph.call(SetBool, '/h4/enable', SetBool.Request(data=True)).success
        wait_mode(graph, (ControllerState.MODE_IDLE,))
    return since


def test_drive_takes_the_torque_off_when_the_controller_dies(graph):
    enabled_on_the_realtime_clock(graph)
    encoders = graph.collect(EncoderCounts, '/h4/drive/encoders', qos=1000)
    # The controller dies: the drive's watchdog must take the torque off on its own.
    controller = graph.processes[-1]
    controller.stop()
    graph.spin_until(
        lambda: any(m.status & EncoderCounts.STATUS_WATCHDOG for m in encoders),
        5.0,
        'the drive watchdog after the controller stopped',
    )
    last = encoders[-1]
    assert not last.status & EncoderCounts.STATUS_ENABLED


def test_controller_faults_when_the_drive_dies(graph):
    since = enabled_on_the_realtime_clock(graph)
    graph.processes[0].stop()  # the drive: no more encoder samples
    faulted = wait_mode(graph, (ControllerState.MODE_FAULT,), timeout=5.0)
    if not any('stale' in f for f in faulted.faults):  # a fault before the drive stopped
        graph.skip_if_the_machine_stalled(since, f'before the injection: {list(faulted.faults)}')
    assert any('stale' in f for f in faulted.faults), faulted.faults
    commands = graph.collect(DriveCommand, '/h4/drive/command', qos=100)
    graph.spin_until(lambda: len(commands) >= 10, 5.0, 'commands after the fault')
    assert all(not c.enable and not any(c.voltage) for c in commands)
    refused = move(graph, START)
    assert not refused.accepted
    assert 'faulted' in refused.message
