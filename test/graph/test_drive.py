"""The drive node over real DDS: commands in, encoder counts out, and the command watchdog."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from drive_clock import first_past, ns, since_arrival_ns

from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import load_robot
from h4_interfaces.msg import DriveCommand, EncoderCounts

pytestmark = pytest.mark.graph

ENCODERS = '/h4/drive/encoders'
COMMAND = '/h4/drive/command'
ROBOT = Path(__file__).resolve().parents[2] / 'config' / 'h4.yaml'
START = np.array([0.0, 0.0, -0.3, 0.0])
PERIOD_NS = 1_000_000  # the drive's default rate, 1 kHz
WATCHDOG_NS = 20_000_000  # as the watchdog test sets it


def holding_voltages() -> list[float]:
    """Voltages that hold the nominal robot still at START (gravity compensation)."""
    robot = load_robot(ROBOT)
    q = robot.kin.inverse(START)
    tau = H4Dynamics(robot.kin, robot.dynamics).gravity_torque(q, START)
    return [float(t) / robot.motors.amplifier_gain for t in tau]


def time_s(t) -> float:
    return t.sec + t.nanosec * 1e-9


def stamp_s(msg: EncoderCounts) -> float:
    return time_s(msg.stamp)


def test_watchdog_turns_torque_off_in_the_first_sample_20_ms_after_the_last_command(graph):
    graph.start('h4_control', 'drive', parameters={'watchdog_timeout': 0.020, 'rt_priority': 50})
    graph.wait_for_topics([ENCODERS])
    received = graph.collect(EncoderCounts, ENCODERS, qos=1000)
    pub = graph.node.create_publisher(DriveCommand, COMMAND, 10)
    graph.spin_until(lambda: graph.node.count_subscribers(COMMAND) > 0, 10.0, 'drive subscribed')
    volts = holding_voltages()
    sent: dict = {'n': 0, 'stamps': {}, 'burst': 0, 'warmup': False, 'clearing': 0}

    def send() -> None:
        if sent['burst'] <= 0:
            return
        # Each burst starts with enable = false, which clears the previous trip, until the
        # drive's samples echo one of those commands: the drive latches the newest command
        # once a cycle, like an I/O board's register, so a single enable = false that came
        # within the same cycle as the next command (the drive stalled 4 ms) cleared nothing.
        if sent['clearing'] and any(m.command_seq >= sent['clearing'] for m in received):
            sent['clearing'] = 0
        enable = not sent['warmup'] and not sent['clearing']
        if enable:
            sent['burst'] -= 1
        sent['n'] += 1
        stamp = graph.node.get_clock().now()
        sent['stamps'][sent['n']] = stamp.nanoseconds * 1e-9
        msg = DriveCommand(seq=sent['n'], voltage=volts, enable=enable)
        msg.stamp = stamp.to_msg()
        pub.publish(msg)

    graph.node.create_timer(0.004, send)
    # Until the drive has matched this publisher, commands are lost: wait until one arrives.
    sent.update(warmup=True, burst=10**6)
    graph.spin_until(lambda: any(m.command_seq for m in received), 10.0, 'a command applied')
    sent.update(warmup=False, burst=0)
    trips = []
    for _ in range(5):  # five bursts of 50 enabling commands, each followed by silence
        del received[:]
        sent.update(burst=50, clearing=sent['n'] + 1)  # then 50 commands with enable = true
        graph.spin_until(  # the previous trip stays latched until enable false -> true
            lambda: any(m.status & EncoderCounts.STATUS_ENABLED for m in received),
            5.0,
            'torque on',
        )
        del received[: next(i for i, m in enumerate(received) if m.status & 1)]
        graph.spin_until(
            lambda: any(m.status & EncoderCounts.STATUS_WATCHDOG for m in received),
            5.0,
            'the watchdog bit',
        )
        samples = sorted(received, key=lambda m: m.seq)
        enabled = [m for m in samples if m.status & EncoderCounts.STATUS_ENABLED]
        assert enabled, 'the drive never reported torque on'
        tripped = next(m for m in samples if m.status & EncoderCounts.STATUS_WATCHDOG)
        assert not tripped.status & EncoderCounts.STATUS_ENABLED, 'torque on after the trip'
        # On the drive's clock the torque goes off in the first sample more than 20 ms after
        # the last command arrived: exactly, whatever the machine's stalls.
        upto = samples[: samples.index(tripped) + 1]
        elapsed = since_arrival_ns(upto, ns(tripped.command_received), PERIOD_NS)
        assert first_past(elapsed, WATCHDOG_NS) == len(upto) - 1, elapsed[-3:]
        trips.append((tripped, elapsed[-1] * 1e-9))
        # While it held the pose with gravity compensation the arms barely moved.
        counts = np.array([list(m.counts) for m in enabled])
        drift = np.ptp(counts, axis=0) * 2 * math.pi / 654000
        assert np.all(drift < 0.05), f'joints drifted {drift} rad while holding'

    # The drive's own reaction, from the arrival of the last command it applied, on its clock
    # and on the wall clock (which also holds the simulator's own stalls), and end to end from
    # this process sending that command (the same system clock).
    on_drive_clock = np.array([t for _, t in trips])
    own = np.array([stamp_s(m) - time_s(m.command_received) for m, _ in trips])
    end_to_end = np.array([stamp_s(m) - sent['stamps'][m.command_seq] for m, _ in trips])
    print('watchdog reaction after receipt, drive clock (ms):', np.round(on_drive_clock * 1e3, 2))
    print('watchdog reaction after receipt, wall clock (ms):', np.round(own * 1e3, 2))
    print('watchdog reaction after sending, wall clock (ms):', np.round(end_to_end * 1e3, 2))
    assert np.all(own >= 0.020), 'the watchdog tripped before 20 ms of silence'


def test_a_command_of_another_layout_is_ignored_and_said(graph):
    # A 56-byte DriveCommand, the layout before the commands planned ahead (a bag of an
    # older definition played into the graph), then commands of this one.
    drive = graph.start('h4_control', 'drive', parameters={'rt_priority': 50})
    graph.wait_for_topics([ENCODERS])
    received = graph.collect(EncoderCounts, ENCODERS, qos=1000)
    pub = graph.node.create_publisher(DriveCommand, COMMAND, 10)
    graph.spin_until(lambda: graph.node.count_subscribers(COMMAND) > 0, 10.0, 'drive subscribed')
    volts = holding_voltages()
    old = struct.pack('<4siIQ4d??2x', b'\x00\x01\x00\x00', 0, 0, 7, *volts, True, False)
    sent = {'n': 0}

    def send() -> None:
        sent['n'] += 1
        if sent['n'] % 2:
            pub.publish(old)
        else:
            pub.publish(DriveCommand(seq=sent['n'], voltage=volts, enable=True))

    graph.node.create_timer(0.004, send)
    graph.spin_until(lambda: any(m.command_seq >= 20 for m in received), 10.0, 'commands applied')
    graph.spin_until(lambda: 'of another layout' in drive.log(), 5.0, 'the drive says so')
    # The drive ran on and applied only the commands it could read (even seqs), never 7.
    assert {m.command_seq for m in received} <= set(range(0, sent['n'] + 1, 2))
    assert received[-1].status & EncoderCounts.STATUS_ENABLED
