"""Unfinished bags: what the tools say about them, and ``h4 bag recover``."""

from __future__ import annotations

import io
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import pytest
import yaml
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from h4_control import errors
from h4_control.analysis.analyze_command import main as analyze_main
from h4_control.analysis.bag_command import main as bag_main
from h4_control.analysis.bag_series import read_bag
from h4_control.analysis.synthetic import write_synthetic_run
from h4_control.recording.bagdir import open_bag
from h4_control.recording.mcap_reader import McapFile
from h4_control.recording.recover import recover_bag
from h4_control.recording.writer import BagSink

SRC = Path(__file__).resolve().parents[2] / 'src'


@pytest.fixture(scope='module')
def whole(tmp_path_factory):
    """A finished bag of 2 s."""
    path = tmp_path_factory.mktemp('bags') / 'whole'
    write_synthetic_run(path, duration=2.0, flush_period=0.0)
    return path


@pytest.fixture(scope='module')
def chunky(tmp_path_factory):
    """A finished bag in small chunks (16 KiB, about 40 ms of the graph's traffic each)."""
    path = tmp_path_factory.mktemp('bags') / 'chunky'
    write_synthetic_run(path, duration=2.0, flush_period=0.0, chunk_size=16 * 1024)
    return path


def killed_copy(src, dst, cut):
    """A copy of bag ``src`` as a killed recorder leaves it: the file cut, no metadata."""
    dst.mkdir()
    name = f'{src.name}_0.mcap'
    data = (src / name).read_bytes()
    (dst / f'{dst.name}_0.mcap').write_bytes(data[:cut])
    return dst / f'{dst.name}_0.mcap'


def layout(bag):
    with McapFile(next(bag.glob('*.mcap'))) as f:
        return f.chunk_indexes, f.data_end, f.message_count


def messages_before(bag, cut):
    """Messages of the chunks that lie whole before byte ``cut``."""
    chunks, _end, _n = layout(bag)
    return sum(
        count_in_chunk(bag, ci) for ci in chunks if ci.chunk_start_offset + ci.chunk_length <= cut
    )


def count_in_chunk(bag, ci):
    raw = next(bag.glob('*.mcap')).read_bytes()[
        ci.chunk_start_offset : ci.chunk_start_offset + ci.chunk_length
    ]
    chunk = Chunk.read(ReadDataStream(io.BytesIO(raw[9:])))
    return sum(1 for r in breakup_chunk(chunk, validate_crc=True) if isinstance(r, Message))


def assert_readable(bag, expected_messages):
    """rosbags, mcap + mcap_ros2 and read_bag agree with metadata.yaml."""
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {
        t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']
    }
    assert meta['message_count'] == sum(counts.values()) == expected_messages
    with AnyReader([bag]) as reader:
        seen = Counter(
            c.topic
            for c, _t, raw in reader.messages()
            if reader.deserialize(raw, c.msgtype) is not None
        )
    assert dict(seen) == {t: n for t, n in counts.items() if n}
    with (bag / meta['relative_file_paths'][0]).open('rb') as fh:
        lib = Counter(
            ch.topic
            for _s, ch, _m, _d in make_reader(
                fh, validate_crcs=True, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages()
        )
    assert lib == seen
    data = read_bag(bag)
    assert sum(n for _, n in data.topics.values()) == expected_messages
    return meta


def test_between_two_chunks_every_chunk_is_recovered(chunky, tmp_path):
    chunks, _data_end, total = layout(chunky)
    last = chunks[-1]
    cut = last.chunk_start_offset + last.chunk_length + last.message_index_length
    killed_copy(chunky, tmp_path / 'k', cut)
    report = recover_bag(tmp_path / 'k')
    assert report.changed
    (f,) = report.files
    assert f.rewritten
    assert f.messages == total
    assert f.partial_messages == 0
    assert f.discarded_bytes == 0
    assert f.backup == 'k_0.mcap.orig'
    assert (tmp_path / 'k' / 'k_0.mcap.orig').stat().st_size == cut
    meta = assert_readable(tmp_path / 'k', total)
    assert meta['custom_data']['synthetic'] == 'h4 run'  # stored at the file's start
    assert meta['custom_data']['writer'].startswith('h4_control')
    assert 'recovered' in meta['custom_data']
    assert meta['ros_distro'] == 'jazzy'
    qos = meta['topics_with_message_count'][0]['topic_metadata']
    assert qos['type_description_hash'].startswith('RIHS01_')


def test_a_chunk_cut_short_keeps_its_complete_messages(chunky, tmp_path):
    chunks, _end, _total = layout(chunky)
    mid = chunks[len(chunks) // 2]
    cut = mid.chunk_start_offset + mid.chunk_length // 2
    killed_copy(chunky, tmp_path / 'k', cut)
    before = messages_before(chunky, cut)
    (f,) = recover_bag(tmp_path / 'k').files
    assert f.partial_messages > 0
    assert f.messages == before + f.partial_messages
    assert f.messages < count_in_chunk(chunky, mid) + before
    assert 0 < f.discarded_bytes < 400  # at most one message record is lost in the cut
    assert 'inside the chunk' in f.problem
    assert_readable(tmp_path / 'k', f.messages)


def test_a_cut_message_index_loses_nothing(chunky, tmp_path):
    chunks, _end, _total = layout(chunky)
    ci = chunks[3]
    cut = ci.chunk_start_offset + ci.chunk_length + ci.message_index_length // 2
    killed_copy(chunky, tmp_path / 'k', cut)
    (f,) = recover_bag(tmp_path / 'k').files
    assert f.messages == messages_before(chunky, cut)
    assert_readable(tmp_path / 'k', f.messages)


def test_a_bag_with_only_its_header_recovers_empty(chunky, tmp_path):
    with McapFile(chunky / 'chunky_0.mcap') as f:
        first = f.chunk_indexes[0].chunk_start_offset
    killed_copy(chunky, tmp_path / 'k', first)
    (f,) = recover_bag(tmp_path / 'k').files
    assert f.messages == 0
    meta = assert_readable(tmp_path / 'k', 0)
    # the channels are written with the first chunk's messages (the mcap library's way)
    assert meta['topics_with_message_count'] == []
    assert analyze_main([str(tmp_path / 'k')]) == 1


def test_nothing_to_recover_in_an_empty_file(tmp_path, capsys):
    (tmp_path / 'k').mkdir()
    (tmp_path / 'k' / 'k_0.mcap').write_bytes(b'')
    assert bag_main(['recover', str(tmp_path / 'k')]) == 1
    err = capsys.readouterr().err
    assert 'k_0.mcap is empty (0 bytes)' in err
    assert 'nothing to recover' in err
    assert bag_main(['info', str(tmp_path / 'k')]) == 1
    assert 'h4 bag recover' in capsys.readouterr().err


def test_a_whole_bag_is_left_alone_and_force_rewrites_it(whole, tmp_path, capsys):
    bag = tmp_path / 'w'
    shutil.copytree(whole, bag)
    bag_file = next(bag.glob('*.mcap'))
    before = bag_file.read_bytes()
    assert bag_main(['recover', str(bag)]) == 0
    assert 'nothing to recover' in capsys.readouterr().out
    assert bag_file.read_bytes() == before
    total = layout(bag)[2]
    report = recover_bag(bag, force=True, backup=False)
    assert report.files[0].rewritten
    assert report.files[0].messages == total
    assert not list(bag.glob('*.orig'))
    assert_readable(bag, total)


def test_a_missing_metadata_is_rebuilt_from_the_summary(whole, tmp_path):
    bag = tmp_path / 'w'
    shutil.copytree(whole, bag)
    old = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    (bag / 'metadata.yaml').unlink()
    with pytest.raises(errors.IncompleteBagError, match=r'metadata\.yaml is missing'):
        open_bag(bag)
    bag_file = next(bag.glob('*.mcap'))
    before = bag_file.read_bytes()
    report = recover_bag(bag)
    assert report.metadata_written
    assert not report.files[0].rewritten
    assert bag_file.read_bytes() == before
    new = assert_readable(bag, old['message_count'])
    assert new['duration'] == old['duration']
    assert new['starting_time'] == old['starting_time']
    assert [t['message_count'] for t in new['topics_with_message_count']] == [
        t['message_count'] for t in old['topics_with_message_count']
    ]


@pytest.mark.parametrize('tool', ['info', 'analyze'])
def test_the_tools_name_the_file_and_say_what_to_do(chunky, tmp_path, capsys, tool):
    chunks, _end, _total = layout(chunky)
    mid = chunks[2]
    run = (
        (lambda p: bag_main(['info', str(p)]))
        if tool == 'info'
        else (lambda p: analyze_main([str(p)]))
    )
    # 1. killed: no metadata.yaml
    killed_copy(chunky, tmp_path / 'k', mid.chunk_start_offset + 100)
    assert run(tmp_path / 'k') == 1
    err = capsys.readouterr().err
    assert f'{tmp_path / "k" / "metadata.yaml"} is missing, beside k_0.mcap' in err
    assert f'h4 bag recover {tmp_path / "k"}' in err
    # 2. a copy cut short inside a chunk, metadata.yaml present
    bag = tmp_path / 'cut'
    shutil.copytree(chunky, bag)
    data = (bag / 'chunky_0.mcap').read_bytes()
    (bag / 'chunky_0.mcap').write_bytes(data[: mid.chunk_start_offset + 100])
    assert run(bag) == 1
    err = capsys.readouterr().err
    assert f'{bag / "chunky_0.mcap"} is incomplete' in err
    assert f'in the middle of a chunk that starts at byte {mid.chunk_start_offset}' in err
    assert f'h4 bag recover {bag}' in err
    assert 'Traceback' not in err
    # 3. an empty bag
    BagSink(tmp_path / 'empty').close()
    status = run(tmp_path / 'empty')
    out = capsys.readouterr()
    if tool == 'info':
        assert status == 0
        assert 'Messages:          0' in out.out
        assert 'empty_0.mcap holds no messages' in out.out
    else:
        assert status == 1
        assert 'is empty' in out.err
        assert 'empty_0.mcap' in out.err
        assert 'record again' in out.err


def test_a_writer_killed_with_sigkill_loses_at_most_its_flush_period(tmp_path):
    """A process writing through BagSink at 3 kHz, killed: what reached the disk."""
    bag = tmp_path / 'k'
    child = textwrap.dedent(f'''
        import sys, time
        sys.path.insert(0, {str(SRC / 'h4_control')!r})
        from h4_control.recording.writer import BagSink
        sink = BagSink({str(bag)!r}, flush_period=0.05)
        sink.add_topic('/a', 'std_msgs/msg/UInt64', 'uint64 data', 'RIHS01_' + '0' * 64)
        print('ready', flush=True)
        while True:
            now = time.time_ns()
            sink.put_many('/a', [b'\\x00\\x01\\x00\\x00' + now.to_bytes(8, 'little')] * 30,
                          [now] * 30)
            time.sleep(0.01)
    ''')
    proc = subprocess.Popen([sys.executable, '-c', child], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == 'ready'
        time.sleep(1.0)
        killed_ns = time.time_ns()
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(10)
    assert not (bag / 'metadata.yaml').exists()
    report = recover_bag(bag)
    (f,) = report.files
    lost_ms = (killed_ns - f.end_ns) * 1e-6
    print(
        f'SIGKILL of a BagSink writer: {f.messages} messages kept, newest {lost_ms:.1f} ms '
        f'before the kill, {f.discarded_bytes} bytes discarded'
    )
    assert f.messages > 1000
    assert 0 <= lost_ms < 1000  # sanity only; bench_bags.py measures it
