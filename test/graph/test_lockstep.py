"""The lockstep clock over real DDS: the live graph equals the offline simulation.

Drive and controller run as processes with ``clock:=lockstep``: the drive owns time and
steps only once the controller has answered each sample. The paper's typical move is run
through the services; then :func:`h4_control.simulation.simulate` replays the same orders at
the cycles where the live controller took them, on the same plant and settings (the shipped
``config/*.yaml``), and every ``/h4/state`` sample is compared with the simulation's.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from h4_control.control.control_law import Gains
from h4_control.control.core import ControllerConfig
from h4_control.model.robot_params import PlantFactors, load_robot
from h4_control.plant.drive_model import DriveConfig
from h4_control.ros.nodes.loop_parameters import GAIN_NAMES
from h4_control.simulation import PAPER_DURATION, PAPER_START, PAPER_TARGET, enable, move
from h4_control.simulation import simulate as run_simulation
from h4_interfaces.msg import ControllerState
from h4_interfaces.srv import GetState, Move

pytestmark = pytest.mark.graph

CONFIG = Path(__file__).resolve().parents[2] / 'config'
EQUAL = 1e-9  # rad, m, V: the same arithmetic on the same inputs, so equal to rounding
LOCKSTEP = {'clock': 'lockstep'}


def params(name: str) -> dict:
    with open(CONFIG / f'{name}.yaml') as f:
        return yaml.safe_load(f)[f'/h4/{name}']['ros__parameters']


def start(graph, mode: str, factor: float = 1.0) -> None:
    graph.start(
        'h4_control',
        'drive',
        params_file='drive.yaml',
        parameters={**LOCKSTEP, 'real_time_factor': factor},
    )
    graph.start(
        'h4_control',
        'controller',
        params_file='controller.yaml',
        parameters={**LOCKSTEP, 'control_mode': mode, 'use_sim_time': True},
    )
    graph.wait_for_services(
        [('/h4/get_state', GetState), ('/h4/move', Move), ('/h4/enable', SetBool)], 60.0
    )


def state(graph) -> GetState.Response:
    return graph.call(GetState, '/h4/get_state', GetState.Request(), resend=2.0)


def settle(graph, timeout: float = 20.0) -> GetState.Response:
    box = {}

    def done():
        box['s'] = state(graph)
        return box['s'].state.mode in (ControllerState.MODE_HOLDING, ControllerState.MODE_FAULT)

    graph.spin_until(done, timeout, 'the end of the move')
    assert box['s'].state.mode == ControllerState.MODE_HOLDING, list(box['s'].faults)
    return box['s']


def run_typical_move(graph) -> list[ControllerState]:
    """Enable, move to the start point, the typical move, settle; return every state."""
    states = graph.collect(ControllerState, '/h4/state', qos=20000)
    graph.spin_until(
        lambda: all(math.isfinite(v) for v in state(graph).state.q),
        30.0,
        'encoder samples at the controller',
    )
    assert graph.call(SetBool, '/h4/enable', SetBool.Request(data=True)).success
    graph.spin_until(lambda: state(graph).state.mode == ControllerState.MODE_IDLE, 10.0, 'IDLE')
    for target, duration in ((PAPER_START, 0.0), (PAPER_TARGET, PAPER_DURATION)):
        reply = graph.call(Move, '/h4/move', Move.Request(target=list(target), duration=duration))
        assert reply.accepted, reply.message
        settle(graph)
    end = state(graph).state.cycle + 300  # 0.3 s of holding at the target
    graph.spin_until(lambda: state(graph).state.cycle >= end, 20.0, '0.3 s of holding')
    graph.spin_until(lambda: states and states[-1].cycle >= end, 10.0, 'the last states')
    return states


def simulate_like(states: list[ControllerState], mode: str):
    """The offline simulation with the live run's orders at the cycles the loop took them."""
    cycle = np.array([s.cycle for s in states])
    mode_of = np.array([s.mode for s in states])
    assert np.all(np.diff(cycle) == 1), 'this test process lost /h4/state samples'
    enabled = cycle[np.flatnonzero(mode_of != ControllerState.MODE_DISABLED)[0]]
    moving = mode_of == ControllerState.MODE_MOVING
    starts = cycle[1:][moving[1:] & ~moving[:-1]]
    assert len(starts) == 2, starts
    dt = 1e-3
    orders = [
        enable(enabled * dt),
        move(starts[0] * dt, PAPER_START),
        move(starts[1] * dt, PAPER_TARGET, duration=PAPER_DURATION),
    ]
    return offline_like(orders, cycle, mode)


def offline_like(orders, cycle, mode: str):
    """The offline simulation of ``orders`` with the shipped parameters, up to ``cycle[-1]``."""
    dt = 1e-3
    c, d = params('controller'), params('drive')
    gains = Gains.from_dict(
        {k: v for k, v in c.items() if k in GAIN_NAMES} | {'control_mode': mode}
    )
    config = ControllerConfig(
        gains=gains,
        margin=c['margin'],
        program_margin=c['program_margin'],
        following_error_limit=c['following_error_limit'],
        stale_limit=c['stale_limit'],
        feedforward_lookahead=c['feedforward_lookahead'],
    )
    drive = DriveConfig(
        initial_pose=tuple(d['initial_pose']),
        brake=d['brake'],
        watchdog_timeout=d['watchdog_timeout'],
        substep_rate=d['substep_rate'],
    )
    factors = PlantFactors(
        nacelle_mass=d['nacelle_mass_factor'],
        arm_inertia=d['arm_inertia_factor'],
        extra_viscous=d['extra_viscous_friction'],
        extra_coulomb=d['extra_coulomb_friction'],
    )
    robot = load_robot(CONFIG / 'h4.yaml')
    sim = run_simulation(
        orders,
        (cycle[-1] + 1) * dt,
        robot=robot,
        config=config,
        drive_config=drive,
        factors=factors,
    )
    return sim, cycle


@pytest.mark.parametrize('mode', ['feedforward', 'paper'])
def test_lockstep_graph_equals_the_offline_simulation(graph, mode):
    start(graph, mode)
    clock = graph.collect(Clock, '/clock', qos=100)
    graph.spin_until(lambda: bool(clock), 30.0, 'the first /clock of the lockstep drive')
    states = run_typical_move(graph)
    sim, cycle = simulate_like(states, mode)
    fields = ('q', 'q_desired', 'qd', 'qd_desired', 'x', 'x_desired', 'voltage')
    worst = {}
    for name in fields:
        live = np.array([getattr(s, name) for s in states])
        offline = getattr(sim, name)[cycle]
        both = np.isfinite(live) & np.isfinite(offline)
        assert np.array_equal(both, np.isfinite(live)), f'{name}: NaN in one run only'
        worst[name] = float(np.max(np.abs(live[both] - offline[both]), initial=0.0))
    print(f'{mode}: largest |live - offline| per field:', {k: f'{v:.1e}' for k, v in worst.items()})
    assert max(worst.values()) <= EQUAL, worst
    np.testing.assert_array_equal([s.mode for s in states], sim.mode[cycle])
    # Every node on simulated time: the states and /clock carry k * 1 ms.
    stamps = np.array([s.stamp.sec + s.stamp.nanosec * 1e-9 for s in states])
    np.testing.assert_allclose(stamps, cycle * 1e-3, atol=1e-9)
    ticks = np.array([c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in clock])
    assert np.all(ticks % 1_000_000 == 0), 'a /clock that is not a whole step of 1 ms'
    assert np.all(np.diff(ticks) >= 0), '/clock went backwards'
    # The tracking goal, on the live graph, every run.
    moving = [s for s in states if s.mode == ControllerState.MODE_MOVING]
    x = np.array([s.x for s in moving])
    xd = np.array([s.x_desired for s in moving])
    position = np.linalg.norm(x[:, :3] - xd[:, :3], axis=1).max()
    theta = np.abs(x[:, 3] - xd[:, 3]).max()
    print(f'{mode}: max tracking error {position * 1e3:.3f} mm, {math.degrees(theta):.3f} deg')
    if mode == 'feedforward':
        assert position <= 1e-3
        assert theta <= math.radians(0.2)
