"""Programs over the graph: the RunProgram action runs the standard cycle; cancel stops it.

On the lockstep clock, so the outcome is the control law's alone.
"""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.action.client import ActionClient
from test_controller import (
    LOCKSTEP,
    SERVICES,
    assert_no_fault,
    enable,
    start_graph,
    state,
    wait_for_samples,
    wait_mode,
)
from test_lockstep import EQUAL, offline_like

from h4_control.control.cycle import standard_cycle
from h4_control.model.robot_params import default_robot_file, load_robot
from h4_control.operator.program_client import program_goal
from h4_control.simulation import enable as enable_order
from h4_control.simulation import program as program_order
from h4_interfaces.action import RunProgram
from h4_interfaces.msg import ControllerState, EncoderCounts

pytestmark = pytest.mark.graph

GEOMETRY = load_robot(default_robot_file()).kin.geometry


@pytest.fixture
def programs(graph):
    start_graph(graph, LOCKSTEP)
    graph.wait_for_services(SERVICES, timeout=30.0)
    wait_for_samples(graph)
    enable(graph)
    client = ActionClient(graph.node, RunProgram, '/h4/run_program')
    graph.spin_until(lambda: client.wait_for_server(timeout_sec=0.01), 20.0, 'the action')
    yield graph, client
    client.destroy()


def send(graph, client, goal, feedback=None):
    sent = client.send_goal_async(goal, feedback_callback=feedback)
    graph.spin_until(sent.done, 30.0, 'the goal accepted')
    return sent.result()


def result_of(graph, handle, timeout=60.0):
    future = handle.get_result_async()
    graph.spin_until(future.done, timeout, 'the result')
    return future.result()


def test_the_standard_cycle_runs_twice_with_the_gripper(programs):
    graph, client = programs
    echo = graph.collect(EncoderCounts, '/h4/drive/encoders', qos=20000)
    program = standard_cycle(GEOMETRY)
    goal = program_goal(program)
    goal.loop = 2
    feedback = []
    handle = send(graph, client, goal, lambda m: feedback.append(m.feedback))
    assert handle.accepted
    result = result_of(graph, handle).result
    assert result.success, result.message
    assert result.cycles == 2
    assert 0.3 < result.cycle_time_mean < 0.6
    assert result.tracking_error_max < 1e-3  # m, feedforward
    assert feedback
    assert max(f.cycle for f in feedback) == 1
    assert feedback[-1].progress > 0.9
    assert_no_fault(state(graph))
    # The drive applied the gripper's vacuum on and off (its echo of the command).
    vacuum = [m.vacuum for m in echo]
    assert any(vacuum)
    assert not vacuum[-1]


def test_a_bad_program_is_refused_before_any_motion(programs):
    graph, client = programs
    before = state(graph).state
    goal = program_goal(standard_cycle(GEOMETRY))
    goal.waypoints[2].target[0] = 5.0  # far outside the cube
    handle = send(graph, client, goal)
    result = result_of(graph, handle).result
    assert not result.success
    assert 'waypoint 2' in result.message
    after = state(graph).state
    assert after.mode == ControllerState.MODE_IDLE
    assert list(after.q_desired) == list(before.q_desired)


def test_cancel_stops_the_program_on_its_path(programs):
    graph, client = programs
    goal = program_goal(standard_cycle(GEOMETRY))
    goal.loop = 20
    handle = send(graph, client, goal)
    assert handle.accepted
    wait_mode(graph, (ControllerState.MODE_MOVING,))
    started = state(graph).state.cycle
    graph.spin_until(lambda: state(graph).state.cycle > started + 500, 30.0, 'the program running')
    cancel = handle.cancel_goal_async()
    graph.spin_until(cancel.done, 10.0, 'the cancel')
    result = result_of(graph, handle).result
    assert not result.success
    assert result.message.startswith('cancelled: stopped on the path'), result.message
    final = wait_mode(graph, (ControllerState.MODE_HOLDING,))
    assert_no_fault(final)
    assert result.cycles < 20


def test_a_program_on_the_lockstep_graph_equals_the_offline_simulation(graph):
    start_graph(graph, LOCKSTEP)
    graph.wait_for_services(SERVICES, timeout=30.0)
    states = graph.collect(ControllerState, '/h4/state', qos=20000)
    wait_for_samples(graph)
    enable(graph)
    client = ActionClient(graph.node, RunProgram, '/h4/run_program')
    try:
        graph.spin_until(lambda: client.wait_for_server(timeout_sec=0.01), 20.0, 'the action')
        program = standard_cycle(GEOMETRY)
        goal = program_goal(program)
        goal.loop = 2
        result = result_of(graph, send(graph, client, goal)).result
    finally:
        client.destroy()
    assert result.success, result.message
    end = state(graph).state.cycle + 100
    graph.spin_until(lambda: bool(states) and states[-1].cycle >= end, 20.0, 'the states')
    cycle = np.array([s.cycle for s in states])
    assert np.all(np.diff(cycle) == 1), 'this test process lost /h4/state samples'
    modes = np.array([s.mode for s in states])
    # The orders at the cycles the loop took them.
    enabled = cycle[np.flatnonzero(modes != ControllerState.MODE_DISABLED)[0]]
    moving = modes == ControllerState.MODE_MOVING
    started = cycle[1:][moving[1:] & ~moving[:-1]]
    assert len(started) == 1, started
    dt = 1e-3
    orders = [enable_order(enabled * dt), program_order(started[0] * dt, program.waypoints, 2)]
    sim, cycle = offline_like(orders, cycle, 'feedforward')
    worst = {}
    for name in ('q', 'q_desired', 'qd_desired', 'x_desired', 'voltage'):
        live = np.array([getattr(s, name) for s in states])
        worst[name] = float(np.max(np.abs(live - getattr(sim, name)[cycle])))
    print('program: largest |live - offline| per field:', {k: f'{v:.1e}' for k, v in worst.items()})
    assert max(worst.values()) <= EQUAL, worst
    np.testing.assert_array_equal(modes, sim.mode[cycle])
