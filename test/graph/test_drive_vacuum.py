"""The drive's gripper over real DDS: the command's vacuum is echoed and carries the payload."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_drive import COMMAND, ENCODERS, holding_voltages

from h4_interfaces.msg import DriveCommand, EncoderCounts

pytestmark = pytest.mark.graph


def test_vacuum_is_echoed_and_the_payload_pulls_the_nacelle_down(graph):
    graph.start('h4_control', 'drive', parameters={'payload_mass': 2.0})
    graph.wait_for_topics([ENCODERS])
    received = graph.collect(EncoderCounts, ENCODERS, qos=1000)
    pub = graph.node.create_publisher(DriveCommand, COMMAND, 10)
    graph.spin_until(lambda: graph.node.count_subscribers(COMMAND) > 0, 10.0, 'drive subscribed')
    volts = holding_voltages()
    state = {'seq': 0, 'vacuum': False}

    def send() -> None:
        state['seq'] += 1
        msg = DriveCommand(seq=state['seq'], voltage=volts, enable=True, vacuum=state['vacuum'])
        msg.stamp = graph.node.get_clock().now().to_msg()
        pub.publish(msg)

    graph.node.create_timer(0.002, send)
    graph.spin_until(
        lambda: any(m.status & EncoderCounts.STATUS_ENABLED for m in received), 10.0, 'torque on'
    )
    assert not any(m.vacuum for m in received)
    start = np.array(received[-1].counts)
    state['vacuum'] = True
    graph.spin_until(lambda: any(m.vacuum for m in received), 5.0, 'the vacuum echoed')
    first = next(i for i, m in enumerate(received) if m.vacuum)
    # 2 kg more at the nacelle against the empty robot's holding torques: the arms turn down
    # (q > 0 is arm down).
    graph.spin_until(lambda: len(received) > first + 30, 5.0, '30 samples with the vacuum on')
    after = np.array(received[first + 30].counts)
    drop = (after - start) * 2 * math.pi / 654000
    assert np.all(drop[:2] > 1e-3), f'joints moved {drop} rad with the payload on'
    state['vacuum'] = False
    graph.spin_until(lambda: not received[-1].vacuum, 5.0, 'the vacuum off echoed')
