"""The recorder over real DDS: a bag that rosbags and the mcap reader open, nothing lost."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import time
import urllib.request

import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader

from h4_bringup.processes import executable, ros_environment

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


# --- start and stop from the operator ------------------------------------------------------
def h4(graph, *args):
    """The ``h4`` command line on the graph's domain."""
    env = ros_environment(graph.domain_id)
    env['H4_DISCOVERY_TIMEOUT'] = '20'
    return subprocess.run(
        [str(executable('h4_control', 'h4')), *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def idle_recorder(graph, bags, label='recorder'):
    rec = graph.start(
        'h4_control', 'recorder', parameters={'idle': True, 'bags_dir': str(bags)}, label=label
    )
    wait_until_recording(graph, rec)
    return rec


def read_by_both(bag):
    """Messages of the heartbeat's topic as rosbags and as the mcap library read them."""
    with AnyReader([bag]) as reader:
        by_rosbags = [t for c, t, _raw in reader.messages() if c.topic == TOPIC]
    with next(bag.glob('*.mcap')).open('rb') as f:
        by_mcap = [m.log_time for _s, ch, m in make_reader(f).iter_messages() if ch.topic == TOPIC]
    assert by_rosbags == sorted(by_mcap)
    return by_rosbags


def test_start_stop_start_stop_makes_two_bags_and_bad_orders_are_refused(graph, tmp_path):
    bags = tmp_path / 'bags'
    graph.start('h4_control', 'heartbeat', parameters={'rate': 1000.0})
    rec = idle_recorder(graph, bags)
    status = h4(graph, 'record', 'status')
    assert status.returncode == 0, status.stderr
    assert 'idle' in status.stdout
    stop = h4(graph, 'record', 'stop')  # nothing to stop
    assert stop.returncode != 0
    assert 'not recording' in stop.stderr
    for bad in ('a/b', '..', '../up'):
        out = h4(graph, 'record', 'start', bad)
        assert out.returncode != 0, out.stdout
        assert 'bag name' in out.stderr
    assert not bags.exists()  # nothing was created for them

    start = h4(graph, 'record', 'start', 'a')
    assert start.returncode == 0, start.stderr
    assert f'recording to {bags / "a"}' in start.stdout
    again = h4(graph, 'record', 'start', 'c')  # while recording
    assert again.returncode != 0
    assert 'already recording' in again.stderr
    record_seconds(graph, 1.0)
    status = h4(graph, 'record', 'status')
    assert f'recording to {bags / "a"}' in status.stdout
    stop = h4(graph, 'record', 'stop')
    assert stop.returncode == 0, stop.stderr
    assert 'closed on request' in stop.stdout
    again = h4(graph, 'record', 'start', 'a')  # a bag is never overwritten
    assert again.returncode != 0
    assert 'exists already' in again.stderr

    assert h4(graph, 'record', 'start', 'b').returncode == 0
    record_seconds(graph, 1.0)
    assert h4(graph, 'record', 'stop').returncode == 0
    rec.signal(signal.SIGINT)
    assert rec.wait(15.0) == 0, rec.log()
    assert 'Traceback' not in rec.log()
    assert sorted(p.name for p in bags.iterdir()) == ['a', 'b']
    a, b = read_by_both(bags / 'a'), read_by_both(bags / 'b')
    assert len(a) > 500
    assert len(b) > 500
    assert a[-1] < b[0]  # the second bag starts after the first one stopped
    for bag, n in ((bags / 'a', len(a)), (bags / 'b', len(b))):
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        counts = {
            t['topic_metadata']['name']: t['message_count']
            for t in info['topics_with_message_count']
        }
        assert counts[TOPIC] == n


@pytest.fixture
def small_disk(tmp_path):
    """A 3 MiB tmpfs mounted for the test (root only), unmounted after it."""
    disk = tmp_path / 'disk'
    disk.mkdir()
    mounted = subprocess.run(
        ['mount', '-t', 'tmpfs', '-o', 'size=3m', 'tmpfs', str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs: {mounted.stderr.decode().strip()}')
    try:
        yield disk
    finally:
        subprocess.run(['umount', '-l', str(disk)], check=False)


def test_a_full_disk_closes_the_bag_whole_and_the_recorder_says_so(graph, small_disk):
    graph.start('h4_control', 'heartbeat', parameters={'rate': 1000.0})
    rec = idle_recorder(graph, small_disk)
    assert h4(graph, 'record', 'start', 'full').returncode == 0

    def idle_again():
        return 'idle' in h4(graph, 'record', 'status').stdout

    graph.spin_until(idle_again, 60.0, 'the disk to fill')  # about 3 MB at 100 kB/s
    status = h4(graph, 'record', 'status').stdout
    assert 'the disk is full' in status
    stop = h4(graph, 'record', 'stop')
    assert stop.returncode != 0
    assert 'not recording' in stop.stderr
    rec.signal(signal.SIGINT)
    assert rec.wait(15.0) == 0, rec.log()
    assert 'Traceback' not in rec.log()
    info = h4(graph, 'bag', 'info', str(small_disk / 'full'))
    assert info.returncode == 0, info.stderr
    written = int(re.search(r'Messages:\s+(\d+)', info.stdout)[1])
    assert written == len(read_by_both(small_disk / 'full')) > 1000
    received, on_disk = counts_in_log(rec.log())[TOPIC]
    assert on_disk == written < received  # what came after the disk filled was not written


def test_the_panels_record_buttons_start_and_stop_a_named_bag(graph, tmp_path):
    bags = tmp_path / 'bags'
    graph.start('h4_control', 'heartbeat', parameters={'rate': 1000.0})
    panel = graph.start('h4_control', 'panel', parameters={'port': 0}, label='panel')
    rec = idle_recorder(graph, bags)
    found = {}

    def said_where():
        m = re.search(r'panel on (http://127\.0\.0\.1:\d+/)', panel.log())
        found['url'] = m.group(1) if m else None
        return m is not None

    graph.spin_until(said_where, 30.0, 'the panel saying where it serves')

    def post(action, **body):
        req = urllib.request.Request(
            f'{found["url"]}api/record',
            data=json.dumps({'action': action, **body}).encode(),
            headers={'Content-Type': 'application/json'},
        )
        with urllib.request.urlopen(req, timeout=30) as response:
            return json.loads(response.read())

    def frame_recording():
        with urllib.request.urlopen(f'{found["url"]}api/state', timeout=10) as response:
            return json.loads(response.read())['recording']

    graph.spin_until(lambda: frame_recording()['available'], 30.0, 'the panel seeing it')
    assert not frame_recording()['recording']
    started = post('start', name='from-panel')
    assert started['ok'], started
    graph.spin_until(lambda: frame_recording()['recording'], 30.0, 'the panel showing it')
    assert not post('start', name='again')['ok']  # one bag at a time
    record_seconds(graph, 1.0)
    stopped = post('stop')
    assert stopped['ok'], stopped
    assert 'closed on request' in stopped['message']
    rec.signal(signal.SIGINT)
    assert rec.wait(15.0) == 0, rec.log()
    assert [p.name for p in bags.iterdir()] == ['from-panel']
    assert len(read_by_both(bags / 'from-panel')) > 500
