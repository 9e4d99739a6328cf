"""The foundation over real DDS: a node process publishes EncoderCounts and serves GetState."""

from __future__ import annotations

import signal
import time

import pytest

from h4_interfaces.msg import EncoderCounts
from h4_interfaces.srv import GetState

pytestmark = pytest.mark.graph

TOPIC = '/h4/heartbeat/encoders'
SERVICE = '/h4/heartbeat/get_state'


def test_encoder_counts_and_get_state_cross_processes(graph):
    graph.start('h4_control', 'heartbeat', parameters={'rate': 50.0})
    graph.wait_for_topics([TOPIC])
    received = graph.collect(EncoderCounts, TOPIC)
    graph.spin_until(lambda: len(received) >= 5, 10.0, 'five EncoderCounts samples')

    seqs = [m.seq for m in received]
    assert seqs == sorted(seqs)
    assert len(set(seqs)) == len(seqs)
    assert all(list(m.counts) == [0, 0, 0, 0] for m in received)

    response = graph.call(GetState, SERVICE, GetState.Request())
    assert response.state.cycle >= seqs[-1] + 1
    assert list(response.faults) == []


def test_bad_parameter_is_refused_at_start(graph):
    proc = graph.start('h4_control', 'heartbeat', parameters={'rate': -1.0}, expected_status=1)
    assert proc.wait(20.0) == 1
    assert 'rate' in proc.log()


@pytest.mark.parametrize('sigints', [1, 2])
def test_node_exits_cleanly_on_sigint(graph, sigints):
    proc = graph.start('h4_control', 'heartbeat')
    graph.wait_for_topics([TOPIC])
    for _ in range(sigints):
        proc.signal(signal.SIGINT)
        time.sleep(0.05)
    assert proc.wait(10.0) == 0, proc.log()
    assert 'Traceback' not in proc.log()
