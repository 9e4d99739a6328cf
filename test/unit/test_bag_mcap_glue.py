"""The glue around the mcap library: files of other writers, the reserve, a cut chunk."""

from __future__ import annotations

import pytest
from mcap.writer import CompressionType
from mcap.writer import Writer as McapLibWriter

from h4_control import errors
from h4_control.recording.mcap_reader import McapFile
from h4_control.recording.mcap_salvage import salvage
from h4_control.recording.mcap_writer import McapWriter

T0 = 1_700_000_000_000_000_000


def library_file(path, **options):
    with path.open('wb') as fh:
        w = McapLibWriter(fh, **options)
        w.start('ros2', 'test')
        sid = w.register_schema('a/msg/B', 'ros2msg', b'uint8 x')
        cid = w.register_channel('/a', 'cdr', sid)
        for k in range(20):
            w.add_message(cid, log_time=T0 + k, data=bytes([k, k]), publish_time=T0 + k)
        w.finish()
    return cid


def test_a_file_without_statistics_is_refused_and_salvaged(tmp_path):
    path = tmp_path / 'nostats.mcap'
    library_file(path, use_statistics=False)
    with pytest.raises(errors.McapFormatError, match='h4 bag recover'):
        McapFile(path)
    found = salvage(path)
    assert [m[3] for m in found.messages] == [bytes([k, k]) for k in range(20)]
    assert found.complete


def test_compressed_chunks_give_lists_through_the_library(tmp_path):
    path = tmp_path / 'zstd.mcap'
    cid = library_file(path, compression=CompressionType.ZSTD)
    with McapFile(path) as f:
        records = f.channel_records([cid])[cid]
    assert records.data == [bytes([k, k]) for k in range(20)]
    assert records.log_time.tolist() == [T0 + k for k in range(20)]


def test_the_reserve_is_allocated_beside_the_bag_and_gone_at_close(tmp_path):
    w = McapWriter(tmp_path / 'x.mcap', reserve=1 << 20)
    sid = w.add_schema('a/msg/B', 'ros2msg', b'uint8 x')
    cid = w.add_channel(sid, '/a')
    w.write_many(cid, [b'ab'] * 10, [T0 + k for k in range(10)])
    w.flush()
    assert not w.full
    assert sorted(p.name for p in tmp_path.iterdir()) == ['x.mcap']  # the spool is anonymous
    stats = w.close()
    assert stats.messages == 10
    assert stats.chunks == 1
    assert stats.bytes_written == (tmp_path / 'x.mcap').stat().st_size
    with McapFile(tmp_path / 'x.mcap') as f:
        assert f.counts() == {cid: 10}
        assert [m[3] for m in f.messages()] == [b'ab'] * 10


def test_a_cut_chunk_keeps_its_complete_messages(tmp_path):
    w = McapWriter(tmp_path / 'x.mcap', flush_period=0.0, chunk_size=1 << 20)
    sid = w.add_schema('a/msg/B', 'ros2msg', b'uint8 x')
    cid = w.add_channel(sid, '/a')
    w.write_many(cid, [bytes([k]) * 30 for k in range(10)], [T0 + k for k in range(10)])
    w.close()
    raw = (tmp_path / 'x.mcap').read_bytes()
    with McapFile(tmp_path / 'x.mcap') as f:
        chunk = f.chunk_indexes[0]
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(raw[: chunk.chunk_start_offset + chunk.chunk_length - 20])  # the last is cut
    found = salvage(cut)
    assert found.partial_messages == 9
    assert [m[3] for m in found.messages] == [bytes([k]) * 30 for k in range(9)]
    assert 'inside the chunk' in found.error
    assert not found.complete
