"""The recorder's core without ROS: the queue-fed bag writer, topic selection, type lookup."""

from __future__ import annotations

import contextlib
import os
import subprocess
import threading
import time

import numpy as np
import pytest

pytest.importorskip('rosbags')

from rosbags.highlevel import AnyReader

from h4_control.errors import BagExistsError, RecordingError, UnknownTypeError
from h4_control.recording.bagdir import open_bag
from h4_control.recording.typestore import (
    ensure_registered,
    h4_typestore,
    message_definition,
    new_message,
)
from h4_control.recording.writer import DEFAULT_TOPICS, BagSink, TopicSelection

ENC = 'h4_interfaces/msg/EncoderCounts'
T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope='module')
def typestore():
    return h4_typestore()


def encoder_bytes(typestore, seq):
    msg = new_message(
        typestore,
        ENC,
        seq=seq,
        command_seq=seq,
        status=1,
        counts=np.array([seq, -seq, 0, 1], dtype=np.int64),
    )
    return bytes(typestore.serialize_cdr(msg, ENC))


def test_sink_writes_every_message_from_several_threads(tmp_path, typestore):
    sink = BagSink(tmp_path / 'run', custom_data={'purpose': 'test'})
    msgdef, digest = message_definition(typestore, ENC)
    topics = ['/h4/a', '/h4/b', '/h4/c']
    for topic in topics:
        sink.add_topic(topic, ENC, msgdef, digest)
    n = 3000

    def produce(topic):
        for seq in range(n):
            sink.put(topic, 1_000_000_000 + seq * 1_000_000, encoder_bytes(typestore, seq))

    threads = [threading.Thread(target=produce, args=(t,)) for t in topics]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    report = sink.close()
    assert report.complete
    assert [(t.topic, t.received, t.written) for t in report.topics] == [(t, n, n) for t in topics]
    assert sink.put('/h4/a', 0, b'') is False  # closed: refused, not counted
    assert sink.close() == report  # idempotent

    assert sorted(p.name for p in (tmp_path / 'run').iterdir()) == ['metadata.yaml', 'run_0.mcap']
    with AnyReader([tmp_path / 'run']) as reader:
        assert reader.message_count == 3 * n
        for topic in topics:
            conns = [c for c in reader.connections if c.topic == topic]
            seqs = [reader.deserialize(raw, ENC).seq for _, _, raw in reader.messages(conns)]
            assert seqs == list(range(n))
    assert 'purpose: test' in (tmp_path / 'run' / 'metadata.yaml').read_text()


def test_an_empty_bag_is_still_a_bag(tmp_path):
    report = BagSink(tmp_path / 'empty').close()
    assert report.complete
    assert report.received == 0
    with AnyReader([tmp_path / 'empty']) as reader:
        assert reader.message_count == 0
        assert reader.start_time > 1_000_000_000_000_000_000  # when it was opened, not 2**63


def test_sink_never_overwrites(tmp_path):
    (tmp_path / 'run').mkdir()
    with pytest.raises(BagExistsError, match='exists already'):
        BagSink(tmp_path / 'run')


def test_sink_refuses_a_topic_twice(tmp_path, typestore):
    sink = BagSink(tmp_path / 'run')
    msgdef, digest = message_definition(typestore, ENC)
    sink.add_topic('/h4/a', ENC, msgdef, digest)
    with pytest.raises(RecordingError, match='already recorded'):
        sink.add_topic('/h4/a', ENC, msgdef, digest)
    sink.close()
    with pytest.raises(RecordingError, match='closed'):
        sink.add_topic('/h4/b', ENC, msgdef, digest)


def test_default_selection():
    sel = TopicSelection(DEFAULT_TOPICS)
    selected = ['/h4/state', '/h4/drive/command', '/joint_states', '/diagnostics']
    assert all(sel.matches(t) for t in selected)
    for t in ['/rosout', '/parameter_events', '/h4x/state', '/h4/_hidden/x', '/tf']:
        assert not sel.matches(t), t
    assert TopicSelection(['/h4/_hidden/x']).matches('/h4/_hidden/x')


@pytest.mark.parametrize('entries', [[], [''], ['/h4/a b']])
def test_bad_selection_is_refused(entries):
    with pytest.raises(RecordingError, match='topic'):
        TopicSelection(entries)


def test_types_are_found_with_their_dependencies(tmp_path, typestore):
    msg_dir = tmp_path / 'demo_msgs' / 'msg'
    msg_dir.mkdir(parents=True)
    (msg_dir / 'Outer.msg').write_text('demo_msgs/Inner[] items\nstd_msgs/Header header\n')
    (msg_dir / 'Inner.msg').write_text('float64 value  # m\n')

    def find(name):
        path = msg_dir / f'{name.rsplit("/", 1)[-1]}.msg'
        return path if name.startswith('demo_msgs/') and path.is_file() else None

    ensure_registered(typestore, 'demo_msgs/msg/Outer', find)
    text, digest = message_definition(typestore, 'demo_msgs/msg/Outer')
    assert 'MSG: demo_msgs/Inner' in text
    assert 'float64 value' in text
    assert digest.startswith('RIHS01_')

    (msg_dir / 'Broken.msg').write_text('demo_msgs/Missing m\n')
    with pytest.raises(UnknownTypeError, match=r"'demo_msgs/msg/Missing'.*used by"):
        ensure_registered(typestore, 'demo_msgs/msg/Broken', find)
    with pytest.raises(UnknownTypeError, match='nope_msgs'):
        message_definition(typestore, 'nope_msgs/msg/Nothing')


def test_new_message_fills_every_field(typestore):
    msg = new_message(typestore, 'h4_interfaces/msg/ControllerState', cycle=7)
    assert msg.cycle == 7
    assert msg.q.shape == (4,)
    assert msg.stamp.sec == 0
    data = typestore.serialize_cdr(msg, 'h4_interfaces/msg/ControllerState')
    assert typestore.deserialize_cdr(data, 'h4_interfaces/msg/ControllerState').cycle == 7
    with pytest.raises(UnknownTypeError, match='no field'):
        new_message(typestore, ENC, nonsense=1)


def test_h4_type_hashes_match_rosidl(typestore):
    """The hash in the bag is the one rosidl computed for the installed interfaces."""
    import json
    from pathlib import Path

    share = Path(__file__).resolve().parents[2] / 'install' / 'h4_interfaces' / 'share'
    found = sorted((share / 'h4_interfaces' / 'msg').glob('*.json'))
    if not found:
        pytest.skip('h4_interfaces is not built')
    for path in found:
        name = f'h4_interfaces/msg/{path.stem}'
        hashes = {
            h['type_name']: h['hash_string'] for h in json.loads(path.read_text())['type_hashes']
        }
        assert message_definition(typestore, name)[1] == hashes[name]


def test_metadata_names_the_distribution_the_writer_and_the_topics(tmp_path, typestore):
    import yaml
    from rosbags.interfaces import (
        Qos,
        QosDurability,
        QosHistory,
        QosLiveliness,
        QosReliability,
        QosTime,
    )

    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)
    offered = Qos(
        QosHistory.KEEP_LAST,
        10,
        QosReliability.RELIABLE,
        QosDurability.VOLATILE,
        never,
        never,
        QosLiveliness.AUTOMATIC,
        never,
        False,
    )
    sink = BagSink(tmp_path / 'run', custom_data={'recorded_by': '/h4/recorder'})
    msgdef, digest = message_definition(typestore, ENC)
    sink.add_topic('/h4/enc', ENC, msgdef, digest, [offered])
    sink.put_many(
        '/h4/enc',
        [encoder_bytes(typestore, k) for k in range(5)],
        [2_000_000_000 + k for k in range(5)],
    )
    assert sink.close().complete
    meta = yaml.safe_load((tmp_path / 'run' / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    assert info['ros_distro'] == 'jazzy'
    assert info['custom_data'] == {
        'recorded_by': '/h4/recorder',
        'writer': info['custom_data']['writer'],
    }
    assert info['custom_data']['writer'].startswith('h4_control')
    assert info['duration'] == {'nanoseconds': 4}
    assert info['starting_time'] == {'nanoseconds_since_epoch': 2_000_000_000}
    (topic,) = info['topics_with_message_count']
    assert topic['message_count'] == 5
    assert topic['topic_metadata']['type_description_hash'] == digest
    assert topic['topic_metadata']['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert topic['topic_metadata']['offered_qos_profiles'][0]['depth'] == 10
    assert info['files'] == [
        {
            'path': 'run_0.mcap',
            'starting_time': {'nanoseconds_since_epoch': 2_000_000_000},
            'duration': {'nanoseconds': 4},
            'message_count': 5,
        }
    ]


def test_a_negative_flush_period_is_refused(tmp_path):
    with pytest.raises(RecordingError, match='flush_period -1 s'):
        BagSink(tmp_path / 'run', flush_period=-1)
    assert not (tmp_path / 'run').exists()


@pytest.fixture
def small_disk(tmp_path):
    """A 4 MiB tmpfs mounted for the test (root only), unmounted after it."""
    disk = tmp_path / 'disk'
    disk.mkdir()
    mounted = subprocess.run(
        ['mount', '-t', 'tmpfs', '-o', 'size=4m', 'tmpfs', str(disk)], capture_output=True
    )
    if mounted.returncode != 0:
        pytest.skip(f'cannot mount a tmpfs: {mounted.stderr.decode().strip()}')
    try:
        yield disk
    finally:
        subprocess.run(['umount', str(disk)], check=True)


def _fill(disk, typestore):
    """Record big encoder messages into ``disk/full`` until the disk is full (or 5000 are
    sent); return the sink's report and the count sent."""
    sink = BagSink(disk / 'full', flush_period=0.001)
    sink.add_topic('/h4/drive/encoders', ENC, *message_definition(typestore, ENC))
    data = encoder_bytes(typestore, 1) + b'\0' * 4000  # big messages fill the disk quickly
    sent = 0
    while sent < 5000 and sink.error is None:
        sink.put_many('/h4/drive/encoders', [data] * 10, [T0 + sent + k for k in range(10)])
        sent += 10
        time.sleep(0.002)
    # Messages keep coming after the disk filled (a graph does not stop publishing): they are
    # received and not written, whether or not any came while the bag was being closed.
    sink.put_many('/h4/drive/encoders', [data] * 10, [T0 + sent + k for k in range(10)])
    sent += 10
    return sink.close(), sent


def test_a_full_disk_closes_the_bag_with_every_message_written_until_then(small_disk, typestore):
    report, sent = _fill(small_disk, typestore)
    assert report.error is not None
    assert 'is full' in report.error
    (topic,) = report.topics
    assert 0 < topic.written < topic.received == sent
    bag = open_bag(small_disk / 'full')  # whole: metadata.yaml and an indexed file
    assert bag.info.message_count == topic.written
    with AnyReader([small_disk / 'full']) as reader:
        assert sum(1 for _ in reader.messages()) == topic.written
    assert not list(small_disk.glob('full/.*reserve'))


def test_a_full_disk_that_leaves_the_bag_unfinished_says_so(small_disk, typestore, monkeypatch):
    import errno

    import h4_control.recording.writer as writer_module

    def no_room(directory, info):
        raise OSError(errno.ENOSPC, 'No space left on device')

    monkeypatch.setattr(writer_module, 'write_metadata', no_room)
    report, _ = _fill(small_disk, typestore)
    assert report.error is not None
    assert 'is full, and the bag could not be closed whole' in report.error
    assert 'No space left on device' in report.error
    assert f'h4 bag recover {small_disk / "full"}' in report.error
    assert not (small_disk / 'full' / 'metadata.yaml').exists()


def test_a_reserve_that_cannot_grow_on_a_full_disk_closes_the_file_at_once(small_disk):
    # The disk fills to its last block between two chunks: the next chunk's index does not fit
    # in the reserve any more, and the writer must close on what it holds (not raise).
    from h4_control.recording.mcap_writer import _Disk

    disk = _Disk(small_disk / 'run.mcap', reserve=64 * 1024)
    try:
        disk.write(b'\1' * 40_000, disk._spool)  # chunk indexes, inside the reserve
        with (small_disk / 'filler').open('wb', buffering=0) as filler:
            for block in (1 << 16, 1):
                with contextlib.suppress(OSError):
                    while True:
                        filler.write(b'\0' * block)
        disk.grow_reserve()  # 80 kB more: refused
        assert disk.full
        disk.write(b'\2' * 5_000)  # the summary: written on the reserve it frees
        assert os.path.getsize(small_disk / 'run.mcap') == 5_000
    finally:
        disk.close()
