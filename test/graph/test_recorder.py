"""The recorder over real DDS: a bag that rosbags and the mcap reader open, nothing lost."""

from __future__ import annotations

import re
import signal
import time

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

pytestmark = pytest.mark.graph

TOPIC = '/h4/heartbeat/encoders'
ENC = 'h4_interfaces/msg/EncoderCounts'


def wait_until_recording(graph, proc, topic=TOPIC, timeout=15.0):
    """Wait for the heartbeat's topic and for the recorder's subscription to it."""
    graph.wait_for_topics([topic])

    def subscribed():
        subs = graph.node.get_subscriptions_info_by_topic(topic)
        return f'recording {topic}' in proc.log() and any(s.node_name == 'recorder' for s in subs)

    graph.spin_until(subscribed, timeout, f'the recorder subscribing to {topic}')


def record_seconds(graph, seconds):
    deadline = time.monotonic() + seconds
    graph.spin_until(lambda: time.monotonic() > deadline, seconds + 5.0, 'recording')


def counts_in_log(log):
    """{topic: (received, written)} from the recorder's closing lines."""
    return {
        m[1]: (int(m[2]), int(m[3]))
        for m in re.finditer(r'(/\S+)\s+(\d+) received\s+(\d+) written', log)
    }


def test_records_a_1khz_topic_completely(graph, tmp_path):
    bag = tmp_path / 'bag'
    graph.start('h4_control', 'heartbeat', parameters={'rate': 1000.0})
    rec = graph.start('h4_control', 'recorder', parameters={'output': str(bag)})
    wait_until_recording(graph, rec)
    record_seconds(graph, 2.0)
    rec.signal(signal.SIGINT)
    assert rec.wait(15.0) == 0, rec.log()
    log = rec.log()
    assert 'Traceback' not in log

    # metadata.yaml names the topic, its type and its count; the log agrees.
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['bag_0.mcap']
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert topics[TOPIC]['topic_metadata']['type'] == ENC
    count = topics[TOPIC]['message_count']
    assert count > 500
    assert counts_in_log(log)[TOPIC] == (count, count)

    # rosbags reads every message back; seq is contiguous: nothing lost in between.
    with AnyReader([bag]) as reader:
        conns = [c for c in reader.connections if c.topic == TOPIC]
        seqs = [reader.deserialize(raw, ENC).seq for _, _, raw in reader.messages(conns)]
    assert len(seqs) == count
    assert seqs == list(range(seqs[0], seqs[0] + count))

    # The MCAP file embeds the definition as a ros2msg schema.
    with (bag / 'bag_0.mcap').open('rb') as f:
        summary = make_reader(f).get_summary()
    schemas = {s.name: s for s in summary.schemas.values()}
    assert schemas[ENC].encoding == 'ros2msg'
    text = schemas[ENC].data.decode()
    for field in (
        'builtin_interfaces/Time stamp',
        'uint64 seq',
        'int64[4] counts',
        'uint64 command_seq',
        'uint8 status',
        'STATUS_WATCHDOG=2',
    ):
        assert field in text
    channel = next(c for c in summary.channels.values() if c.topic == TOPIC)
    assert channel.message_encoding == 'cdr'
    assert summary.statistics.channel_message_counts[channel.id] == count


def test_two_quick_sigints_still_close_the_bag(graph, tmp_path):
    bag = tmp_path / 'bag'
    graph.start('h4_control', 'heartbeat', parameters={'rate': 500.0})
    rec = graph.start('h4_control', 'recorder', parameters={'output': str(bag)})
    wait_until_recording(graph, rec)
    record_seconds(graph, 0.5)
    rec.signal(signal.SIGINT)
    time.sleep(0.05)
    rec.signal(signal.SIGINT)
    assert rec.wait(15.0) == 0, rec.log()
    received, written = counts_in_log(rec.log())[TOPIC]
    assert received == written > 0
    with AnyReader([bag]) as reader:
        assert reader.message_count == written


def test_max_duration_stops_by_itself(graph, tmp_path):
    bag = tmp_path / 'bag'
    graph.start('h4_control', 'heartbeat', parameters={'rate': 100.0})
    rec = graph.start(
        'h4_control',
        'recorder',
        parameters={'output': str(bag), 'max_duration': 3.0, 'topics': ['heartbeat/encoders']},
    )
    assert rec.wait(20.0) == 0, rec.log()
    assert 'max_duration reached' in rec.log()
    with AnyReader([bag]) as reader:
        assert [c.topic for c in reader.connections] == [TOPIC]


def test_refuses_to_overwrite_a_bag(graph, tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    rec = graph.start('h4_control', 'recorder', parameters={'output': str(bag)}, expected_status=1)
    assert rec.wait(20.0) == 1
    assert 'exists already' in rec.log()
    assert list(bag.iterdir()) == []
