"""The drive node over real DDS: commands in, encoder counts out, and the command watchdog."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from h4_interfaces.msg import DriveCommand, EncoderCounts

from h4_control.dynamics import H4Dynamics
from h4_control.robot_params import load_robot

pytestmark = pytest.mark.graph

ENCODERS = '/h4/drive/encoders'
COMMAND = '/h4/drive/command'
ROBOT = Path(__file__).resolve().parents[2] / 'config' / 'h4.yaml'
START = np.array([0.0, 0.0, -0.3, 0.0])


def holding_voltages() -> list[float]:
    """Voltages that hold the nominal robot still at START (gravity compensation)."""
    robot = load_robot(ROBOT)
    q = robot.kin.inverse(START)
    tau = H4Dynamics(robot.kin, robot.dynamics).gravity_torque(q, START)
    return [float(t) / robot.motors.amplifier_gain for t in tau]


def stamp_s(msg: EncoderCounts) -> float:
    return msg.stamp.sec + msg.stamp.nanosec * 1e-9


def test_watchdog_turns_torque_off_within_25_ms(graph):
    graph.start('h4_control', 'drive', parameters={'watchdog_timeout': 0.020})
    graph.wait_for_topics([ENCODERS])
    received = graph.collect(EncoderCounts, ENCODERS, qos=1000)
    pub = graph.node.create_publisher(DriveCommand, COMMAND, 10)
    graph.spin_until(lambda: graph.node.count_subscribers(COMMAND) > 0, 10.0, 'drive subscribed')

    volts = holding_voltages()
    sent: dict = {'n': 0, 'stamps': []}

    def send() -> None:
        sent['n'] += 1
        stamp = graph.node.get_clock().now()
        sent['stamps'].append(stamp.nanoseconds * 1e-9)
        msg = DriveCommand(seq=sent['n'], voltage=volts, enable=sent['n'] > 1)
        msg.stamp = stamp.to_msg()
        pub.publish(msg)

    timer = graph.node.create_timer(0.004, send)
    graph.spin_until(lambda: sent['n'] >= 100, 10.0, '100 commands sent')
    timer.cancel()
    graph.spin_until(
        lambda: any(m.status & EncoderCounts.STATUS_WATCHDOG for m in received), 5.0,
        'the watchdog bit',
    )

    enabled = [m for m in received if m.status & EncoderCounts.STATUS_ENABLED]
    assert enabled, 'the drive never reported torque on'
    # The first trip comes 20 to 25 ms after the last command sent before it: after the last
    # one of all, or earlier if this test process itself stalled for more than 20 ms between
    # two commands. Both stamps are this machine's system clock.
    tripped = next(m for m in received if m.status & EncoderCounts.STATUS_WATCHDOG)
    last_sent = max(t for t in sent['stamps'] if t < stamp_s(tripped))
    reaction = stamp_s(tripped) - last_sent
    print(f'watchdog reaction: {reaction * 1e3:.2f} ms after the last command')
    assert reaction >= 0.019, f'watchdog tripped {reaction * 1e3:.1f} ms after a command'
    assert reaction <= 0.025, f'watchdog took {reaction * 1e3:.1f} ms after the last command'
    assert not tripped.status & EncoderCounts.STATUS_ENABLED, 'torque still on after watchdog'

    # While it held the pose with gravity compensation the arms barely moved.
    counts = np.array([list(m.counts) for m in enabled])
    drift = np.ptp(counts, axis=0) * 2 * math.pi / 654000
    assert np.all(drift < 0.05), f'joints drifted {drift} rad while holding'
    seqs = [m.seq for m in received]
    assert seqs == sorted(seqs)
