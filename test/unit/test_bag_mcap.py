"""The MCAP writer and reader against the mcap library, mcap_ros2 and rosbags."""

from __future__ import annotations

import os
import shutil
import time
import zlib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType
from mcap.writer import Writer as McapLibWriter
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from h4_control import errors
from h4_control.analysis.synthetic import TOPICS, write_synthetic_run
from h4_control.recording.mcap_reader import McapFile
from h4_control.recording.mcap_salvage import salvage
from h4_control.recording.mcap_writer import McapWriter
from h4_control.recording.typestore import h4_typestore, message_definition, new_message
from h4_control.recording.writer import BagSink

ENC = 'h4_interfaces/msg/EncoderCounts'
T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope='module')
def typestore():
    return h4_typestore()


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """A synthetic 2 s run of every topic of the graph, as the recorder writes it."""
    return write_synthetic_run(
        tmp_path_factory.mktemp('bags') / 'run', duration=2.0, flush_period=0.0
    )


def read_both(bag):
    """Every message decoded by rosbags (types from the bag) and by mcap + mcap_ros2."""
    with AnyReader([bag]) as reader:
        by_rosbags = Counter()
        for conn, _t, raw in reader.messages():
            reader.deserialize(raw, conn.msgtype)
            by_rosbags[conn.topic] += 1
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    by_mcap = Counter()
    for name in meta['relative_file_paths']:
        with (bag / name).open('rb') as f:
            reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
            for _schema, channel, _message, decoded in reader.iter_decoded_messages():
                assert decoded is not None
                by_mcap[channel.topic] += 1
    counts = {
        t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']
    }
    return by_rosbags, by_mcap, counts, meta


def test_a_recorded_bag_is_read_whole_by_rosbags_and_mcap(run):
    by_rosbags, by_mcap, counts, meta = read_both(run.path)
    expected = {t: n for t, n in counts.items() if n}
    assert dict(by_rosbags) == expected
    assert dict(by_mcap) == expected
    assert sum(counts.values()) == meta['message_count'] == sum(run.counts.values())
    assert set(counts) == set(TOPICS)
    assert meta['ros_distro'] == 'jazzy'
    assert meta['custom_data']['writer'].startswith('h4_control')
    assert meta['storage_identifier'] == 'mcap'
    assert meta['version'] == 9


def test_the_file_is_valid_record_by_record_with_every_crc(run):
    path = run.path / 'run_0.mcap'
    with path.open('rb') as f:
        records = list(StreamReader(f, validate_crcs=True, emit_chunks=True).records)
    with path.open('rb') as f:  # and the records inside the chunks, their CRCs checked
        inner = Counter(type(r).__name__ for r in StreamReader(f, validate_crcs=True).records)
    assert inner['Message'] == sum(run.counts.values())
    kinds = Counter(type(r).__name__ for r in records)
    assert kinds['Header'] == kinds['Footer'] == kinds['DataEnd'] == kinds['Statistics'] == 1
    assert kinds['Chunk'] == kinds['ChunkIndex'] >= 1
    # in the data section (inside the first chunk, as the mcap library writes it) and the summary
    assert inner['Schema'] == 2 * len(TOPICS)
    chunks = [r for r in records if type(r).__name__ == 'Chunk']
    assert all(c.uncompressed_crc == zlib.crc32(c.data) for c in chunks)
    with path.open('rb') as f:
        summary = make_reader(f).get_summary()
    channel = next(c for c in summary.channels.values() if c.topic == '/h4/state')
    assert channel.message_encoding == 'cdr'
    assert set(channel.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
    assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    assert summary.schemas[channel.schema_id].encoding == 'ros2msg'


def test_messages_come_in_log_time_order_with_their_publish_time(tmp_path):
    w = McapWriter(tmp_path / 'x.mcap', flush_period=0.0, chunk_size=200)
    sid = w.add_schema('a/msg/B', 'ros2msg', b'uint8 x')
    a, b = w.add_channel(sid, '/a'), w.add_channel(sid, '/b')
    rng = np.random.default_rng(0)
    expected = []
    for k in range(300):  # two channels, interleaved, chunks of a few messages
        cid = a if k % 3 else b
        log = T0 + k * 1000 + int(rng.integers(0, 500))
        data = bytes([k % 256]) * int(rng.integers(1, 40))
        w.write(cid, log, data, publish_time=log - 7)
        expected.append((cid, log, log - 7, data))
    w.close()
    with McapFile(tmp_path / 'x.mcap') as f:
        got = list(f.messages())
        assert f.counts() == {a: 200, b: 100}
        assert len(f.chunk_indexes) > 10
        late = list(f.messages([b], start=T0 + 150_000))
    assert got == sorted(expected, key=lambda m: m[1])
    assert late == [
        m for m in sorted(expected, key=lambda m: m[1]) if m[0] == b and m[1] >= T0 + 150_000
    ]
    with (tmp_path / 'x.mcap').open('rb') as fh:
        lib = [
            (m.channel_id, m.log_time, m.publish_time, m.data)
            for _s, _c, m in make_reader(fh, validate_crcs=True).iter_messages()
        ]
    assert lib == got


def test_channel_records_cut_fixed_and_variable_sizes(tmp_path):
    w = McapWriter(tmp_path / 'x.mcap', flush_period=0.0, chunk_size=1000)
    sid = w.add_schema('a/msg/B', 'ros2msg', b'uint8 x')
    fixed, varied = w.add_channel(sid, '/fixed'), w.add_channel(sid, '/varied')
    for k in range(100):
        w.write(fixed, T0 + k, bytes([k]) * 12)
        w.write(varied, T0 + k, bytes([k]) * (k % 5 + 1))
    w.close()
    with McapFile(tmp_path / 'x.mcap') as f:
        got = f.channel_records([fixed, varied])
    assert got[fixed].data.shape == (100, 12)
    assert np.array_equal(got[fixed].data[:, 0], np.arange(100))
    assert got[fixed].log_time.tolist() == [T0 + k for k in range(100)]
    assert got[varied].data == [bytes([k]) * (k % 5 + 1) for k in range(100)]


def test_chunks_reach_the_disk_within_the_flush_period(tmp_path):
    w = McapWriter(tmp_path / 'x.mcap', flush_period=0.05)
    sid = w.add_schema('a/msg/B', 'ros2msg', b'uint8 x')
    cid = w.add_channel(sid, '/a')
    w.write(cid, T0, b'\x00\x01\x00\x00\x07')
    assert w.time_to_flush() is not None
    assert not w.flush_if_due(now=time.monotonic())  # not due yet
    assert w.flush_if_due(now=time.monotonic() + 0.06)
    copy = tmp_path / 'copy.mcap'
    shutil.copy(tmp_path / 'x.mcap', copy)  # what a SIGKILL now would leave
    found = salvage(copy)
    assert [m[3] for m in found.messages] == [b'\x00\x01\x00\x00\x07']
    assert found.error is None
    assert not found.complete
    w.close()


def test_without_a_flush_period_nothing_is_written_before_the_chunk_fills(tmp_path):
    w = McapWriter(tmp_path / 'x.mcap', flush_period=0.0, chunk_size=10_000)
    sid = w.add_schema('a/msg/B', 'ros2msg', b'uint8 x')
    cid = w.add_channel(sid, '/a')
    for k in range(10):
        w.write(cid, T0 + k, b'abcd')
    assert w.time_to_flush() is None
    assert w.stats().messages == 0
    w.abort()
    assert salvage(tmp_path / 'x.mcap').messages == []


def test_the_reader_takes_files_of_other_writers(tmp_path, typestore):
    """Unchunked, zstd and lz4 files written by the mcap library (rosbag2's options)."""
    msgdef, _ = message_definition(typestore, ENC)
    data = bytes(typestore.serialize_cdr(new_message(typestore, ENC, seq=5), ENC))
    for name, options in (
        ('plain', {'use_chunking': False}),
        ('zstd', {'compression': CompressionType.ZSTD}),
        ('lz4', {'compression': CompressionType.LZ4}),
    ):
        path = tmp_path / f'{name}.mcap'
        with path.open('wb') as fh:
            w = McapLibWriter(fh, **options)
            w.start('ros2', 'test')
            sid = w.register_schema(ENC, 'ros2msg', msgdef.encode())
            cid = w.register_channel('/enc', 'cdr', sid)
            for k in range(50):
                w.add_message(cid, log_time=T0 + k, data=data, publish_time=T0 + k)
            w.finish()
        with McapFile(path) as f:
            assert f.message_count == 50, name
            assert [m[1] for m in f.messages()] == [T0 + k for k in range(50)]
            records = f.channel_records([cid])[cid]
            assert records.log_time.size == 50


def test_sink_batches_and_publish_times_are_kept(tmp_path, typestore):
    sink = BagSink(tmp_path / 'run')
    sink.add_topic('/h4/enc', ENC, *message_definition(typestore, ENC))
    data = [
        bytes(typestore.serialize_cdr(new_message(typestore, ENC, seq=k), ENC)) for k in range(20)
    ]
    assert sink.put_many(
        '/h4/enc', data[:10], [T0 + k for k in range(10)], [T0 + k - 3 for k in range(10)]
    )
    assert sink.put('/h4/enc', T0 + 10, data[10])
    report = sink.close()
    assert report.complete
    assert report.written == 11
    with (tmp_path / 'run' / 'run_0.mcap').open('rb') as fh:
        msgs = [m for _s, _c, m in make_reader(fh).iter_messages()]
    assert [m.publish_time - m.log_time for m in msgs] == [-3] * 10 + [0]
    assert [m.sequence for m in msgs] == list(range(1, 12))


def test_an_empty_recording_is_read_by_everyone(tmp_path):
    BagSink(tmp_path / 'empty').close()
    by_rosbags, by_mcap, counts, meta = read_both(tmp_path / 'empty')
    assert not by_rosbags
    assert not by_mcap
    assert counts == {}
    assert meta['message_count'] == 0


def test_bad_files_are_refused_with_their_name(tmp_path):
    (tmp_path / 'zero.mcap').write_bytes(b'')
    (tmp_path / 'text.mcap').write_bytes(b'hello world, this is not MCAP at all, really')
    with pytest.raises(errors.IncompleteMcapError, match=r'zero\.mcap is empty'):
        McapFile(tmp_path / 'zero.mcap')
    with pytest.raises(errors.McapFormatError, match=r'text\.mcap is not an MCAP file'):
        McapFile(tmp_path / 'text.mcap')
    with pytest.raises(errors.McapFormatError, match='nothing to recover'):
        salvage(tmp_path / 'zero.mcap')
    with pytest.raises(errors.RecordingError, match='cannot create'):
        McapWriter(tmp_path / 'zero.mcap')  # never overwrites


def test_a_corrupt_chunk_is_caught_by_its_crc(run, tmp_path):
    path = tmp_path / 'bad.mcap'
    shutil.copy(run.path / 'run_0.mcap', path)
    with McapFile(path) as f:
        ci = f.chunk_indexes[0]
    with path.open('r+b') as fh:
        fh.seek(ci.chunk_start_offset + ci.chunk_length - 10)
        byte = fh.read(1)
        fh.seek(-1, os.SEEK_CUR)
        fh.write(bytes([byte[0] ^ 0xFF]))
    with McapFile(path) as f, pytest.raises(errors.McapFormatError, match='CRC'):
        list(f.messages())
    assert 'corrupt' in salvage(path).error


def test_the_synthetic_run_counts(run):
    assert run.counts['/h4/state'] == 2000
    assert run.counts['/joint_states'] == 200
    assert run.counts['/diagnostics'] == 2
    assert run.moves == 2
    assert Path(run.path / 'metadata.yaml').is_file()
