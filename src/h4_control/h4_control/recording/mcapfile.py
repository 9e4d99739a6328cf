"""MCAP files of rosbag2 bags: a crash-safe streaming writer, an indexed reader, a salvager.

The format is MCAP version 0 (https://mcap.dev/spec), ``ros2`` profile, as rosbag2's MCAP
storage plugin writes it: one ``Schema`` per message type (``ros2msg`` definition text), one
``Channel`` per topic (``cdr`` encoding, metadata ``offered_qos_profiles`` and
``topic_type_hash``), messages in uncompressed chunks, each chunk followed by its message
indexes, and a summary section (schemas, channels, chunk indexes, metadata index,
statistics, summary offsets) that readers use to seek. Every chunk and the summary carry
their CRC; the optional data-section CRC is left at 0 (not computed, as the mcap library's
writer does by default: it would cost one more pass over every byte).

:class:`McapWriter` keeps crash safety in mind: a chunk is closed and handed to the kernel
(one ``write`` system call, no user-space buffer) at the latest ``flush_period`` after its
first message, so a process killed with SIGKILL loses at most that span of messages; what the
kernel holds survives the process. (Power loss is another matter: only :meth:`McapWriter.close`
calls ``fsync``.) A file whose writer died has no summary and no footer: :func:`salvage` reads
it record by record, keeps every complete record (and the complete messages of a chunk cut
short) and says where and why it stopped; :mod:`.recover` rewrites such a file.

:class:`McapFile` reads a complete file through its summary: the topics, the counts, messages
in log-time order (:meth:`McapFile.messages`) and, for analysis, every message of a channel as
one byte array (:meth:`McapFile.channel_records`), cut out of the chunks with the message
indexes, without a Python call per message.
"""

from __future__ import annotations

import os
import struct
import time
import zlib
from array import array
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, NamedTuple

import numpy as np

from h4_control.errors import IncompleteMcapError, McapFormatError, RecordingError

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence

__all__ = [
    "MAGIC",
    "Channel",
    "ChannelRecords",
    "ChunkIndex",
    "IncompleteMcapError",
    "McapFile",
    "McapFormatError",
    "McapWriter",
    "Op",
    "Salvage",
    "Schema",
    "Statistics",
    "WriterStats",
    "salvage",
]

MAGIC = b'\x89MCAP0\r\n'
FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # the footer record
MAX_TIME = 2**64 - 1
_IOV_MAX = os.sysconf('SC_IOV_MAX') if hasattr(os, 'sysconf') else 16


class Op(IntEnum):
    """MCAP record opcodes."""

    HEADER = 0x01
    FOOTER = 0x02
    SCHEMA = 0x03
    CHANNEL = 0x04
    MESSAGE = 0x05
    CHUNK = 0x06
    MESSAGE_INDEX = 0x07
    CHUNK_INDEX = 0x08
    ATTACHMENT = 0x09
    ATTACHMENT_INDEX = 0x0A
    STATISTICS = 0x0B
    METADATA = 0x0C
    METADATA_INDEX = 0x0D
    SUMMARY_OFFSET = 0x0E
    DATA_END = 0x0F


class Schema(NamedTuple):
    """A message type: ``name`` ``pkg/msg/Name``, ``encoding`` ``ros2msg``, definition text."""

    id: int
    name: str
    encoding: str
    data: bytes


class Channel(NamedTuple):
    """A topic: its schema, message encoding (``cdr``) and string metadata."""

    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


class ChunkIndex(NamedTuple):
    """Where a chunk is and what it holds (log times in ns since the epoch)."""

    message_start_time: int
    message_end_time: int
    chunk_start_offset: int  # byte offset of the chunk record in the file
    chunk_length: int  # bytes of the whole chunk record
    message_index_offsets: dict[int, int]  # channel id -> offset of its MessageIndex record
    message_index_length: int  # bytes of the message index records after the chunk
    compression: str
    compressed_size: int
    uncompressed_size: int


class Statistics(NamedTuple):
    """The summary's counts and time range (ns since the epoch)."""

    message_count: int
    schema_count: int
    channel_count: int
    attachment_count: int
    metadata_count: int
    chunk_count: int
    message_start_time: int
    message_end_time: int
    channel_message_counts: dict[int, int]


class WriterStats(NamedTuple):
    """What a :class:`McapWriter` has written so far."""

    messages: int
    chunks: int
    bytes_written: int  # handed to the kernel
    message_start_time: int  # ns, 0 when no message
    message_end_time: int  # ns


class ChannelRecords(NamedTuple):
    """Every message of one channel, in file order (see :meth:`McapFile.channel_records`)."""

    log_time: np.ndarray  # (N,) uint64, ns since the epoch
    data: np.ndarray | list[bytes]  # (N, L) uint8 when every message has L bytes, else bytes
    sequence: np.ndarray | None = None  # (N,) uint32, the records' MCAP sequence numbers


# --- encoding ------------------------------------------------------------------------------
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_OP_LEN = struct.Struct('<BQ')
_MESSAGE_HEADER = struct.Struct('<BQHIQQ')  # opcode, length, channel, sequence, log, publish
_MESSAGE_FIXED = 2 + 4 + 8 + 8
_MESSAGE_RECORD_OVERHEAD = 1 + 8 + _MESSAGE_FIXED
_INDEX_ENTRY = struct.Struct('<QQ')
_CHUNK_HEADER = struct.Struct('<QQQI')  # start, end, uncompressed size, crc
_CHUNK_INDEX_ENTRY = struct.Struct('<HQ')
_STATISTICS_HEAD = struct.Struct('<QHIIIIQQ')


def _string(text: str) -> bytes:
    raw = text.encode()
    return _U32.pack(len(raw)) + raw


def _blob32(raw: bytes) -> bytes:
    return _U32.pack(len(raw)) + raw


def _string_map(mapping: Mapping[str, str]) -> bytes:
    body = b''.join(_string(k) + _string(v) for k, v in mapping.items())
    return _U32.pack(len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return _OP_LEN.pack(op, len(body)) + body


def _schema_record(schema: Schema) -> bytes:
    body = (
        _U16.pack(schema.id)
        + _string(schema.name)
        + _string(schema.encoding)
        + _blob32(schema.data)
    )
    return _record(Op.SCHEMA, body)


def _channel_record(channel: Channel) -> bytes:
    body = (
        _U16.pack(channel.id)
        + _U16.pack(channel.schema_id)
        + _string(channel.topic)
        + _string(channel.message_encoding)
        + _string_map(channel.metadata)
    )
    return _record(Op.CHANNEL, body)


def _metadata_record(name: str, mapping: Mapping[str, str]) -> bytes:
    return _record(Op.METADATA, _string(name) + _string_map(mapping))


# --- writer --------------------------------------------------------------------------------
class McapWriter:
    """Writes an indexed MCAP file incrementally, one chunk at a time.

    Not thread-safe: one thread writes (the bag's writer thread). Messages are buffered in
    the open chunk; the chunk is written (with its message indexes, sorted by log time) when
    it holds ``chunk_size`` bytes, when :meth:`flush` is called, or, through
    :meth:`flush_if_due`, ``flush_period`` after its first message.

    Args:
        path: the file to create (never overwritten).
        library: the writer's name for the MCAP header.
        chunk_size: bytes of messages after which a chunk is closed at once.
        flush_period: longest time a message waits in the open chunk (s); the crash-safety
            bound. 0 or less: chunks close on size and on :meth:`flush` only.
        metadata: name -> key/value strings, written as MCAP metadata records right after the
            header (a killed recording keeps them: they are on disk before any message).

    Raises:
        RecordingError: the file exists or cannot be created.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        library: str = 'h4_control',
        chunk_size: int = 1 << 20,
        flush_period: float = 0.025,
        metadata: Mapping[str, Mapping[str, str]] | None = None,
    ) -> None:
        self.path = Path(path)
        try:
            self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        except OSError as err:
            msg = f'cannot create {self.path}: {err.strerror or err}'
            raise RecordingError(msg) from None
        self.chunk_size = int(chunk_size)
        self.flush_period = float(flush_period)
        self._pos = 0
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunk_indexes: list[ChunkIndex] = []
        self._metadata_indexes: list[tuple[int, int, str]] = []
        self._counts: dict[int, int] = {}
        self._sequence: dict[int, int] = {}
        self._start = MAX_TIME
        self._end = 0
        self._messages = 0
        self._pending_records: list[bytes] = []  # top-level records before the next chunk
        # The open chunk: channel id -> (data, log times, publish times), in arrival order.
        self._chunk: dict[int, tuple[list[bytes], array[int], array[int], array[int]]] = {}
        self._chunk_bytes = 0
        self._chunk_opened = 0.0  # time.monotonic() of the open chunk's first message
        self._closed = False
        self._emit([MAGIC, _record(Op.HEADER, _string('ros2') + _string(library))])
        for name, mapping in (metadata or {}).items():
            self.add_metadata(name, mapping)
        self._write_pending()

    # --- declarations ------------------------------------------------------------------------
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Declare a message type; return its schema id (1, 2, ...)."""
        schema = Schema(len(self._schemas) + 1, name, encoding, data)
        self._schemas[schema.id] = schema
        self._pending_records.append(_schema_record(schema))
        return schema.id

    def add_channel(
        self,
        schema_id: int,
        topic: str,
        message_encoding: str = 'cdr',
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        """Declare a topic; return its channel id (1, 2, ...).

        Raises:
            RecordingError: ``schema_id`` was not declared.
        """
        if schema_id not in self._schemas:
            msg = f'channel {topic}: unknown schema id {schema_id}'
            raise RecordingError(msg)
        channel = Channel(
            len(self._channels) + 1, schema_id, topic, message_encoding, dict(metadata or {})
        )
        self._channels[channel.id] = channel
        self._counts[channel.id] = 0
        self._sequence[channel.id] = 0
        self._pending_records.append(_channel_record(channel))
        return channel.id

    def add_metadata(self, name: str, mapping: Mapping[str, str]) -> None:
        """Add a metadata record (written with the next chunk, indexed in the summary)."""
        self._pending_records.append(_metadata_record(name, mapping))
        self._metadata_indexes.append((-1, len(self._pending_records) - 1, name))

    # --- messages ------------------------------------------------------------------------------
    def write(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None:
        """Add one message (CDR bytes) to the open chunk.

        Args:
            channel_id: a channel of :meth:`add_channel`.
            log_time: receive time (ns since the epoch).
            data: the serialized message.
            publish_time: send time (ns since the epoch); default ``log_time``.
        """
        self.write_many(
            channel_id, [data], [log_time], None if publish_time is None else [publish_time]
        )

    # The MCAP ``sequence`` of a message is the writer's count for its channel (1, 2, ...)
    # unless given: the recorder gives the publisher's own (DDS publication sequence number).

    def write_many(
        self,
        channel_id: int,
        datas: list[bytes],
        log_times: list[int],
        publish_times: list[int] | None = None,
        sequences: list[int] | None = None,
    ) -> None:
        """Add messages of one channel, in the order received, to the open chunk.

        Args:
            channel_id: a channel of :meth:`add_channel`.
            datas: the serialized messages.
            log_times: their receive times (ns since the epoch).
            publish_times: their send times (ns since the epoch); default ``log_times``.
            sequences: their MCAP sequence numbers (stored modulo 2**32); default the
                channel's running count (1, 2, ...).
        """
        if not datas:
            return
        if not self._chunk_bytes:
            self._chunk_opened = time.monotonic()
        pending = self._chunk.get(channel_id)
        if pending is None:
            if channel_id not in self._channels:
                msg = f'unknown channel id {channel_id}'
                raise RecordingError(msg)
            pending = self._chunk[channel_id] = ([], array('Q'), array('Q'), array('I'))
        pending[0].extend(datas)
        pending[1].extend(log_times)
        pending[2].extend(log_times if publish_times is None else publish_times)
        if sequences is None:
            seq0 = self._sequence[channel_id]
            self._sequence[channel_id] = seq0 + len(datas)
            pending[3].extend((seq0 + k + 1) & 0xFFFFFFFF for k in range(len(datas)))
        else:
            pending[3].extend(n & 0xFFFFFFFF for n in sequences)
        self._chunk_bytes += _MESSAGE_RECORD_OVERHEAD * len(datas) + sum(map(len, datas))
        if self._chunk_bytes >= self.chunk_size:
            self.flush()

    def time_to_flush(self, now: float | None = None) -> float | None:
        """Seconds until the open chunk is due (0 when overdue); None when none is open."""
        if not self._chunk_bytes or self.flush_period <= 0.0:
            return None
        now = time.monotonic() if now is None else now
        return max(self._chunk_opened + self.flush_period - now, 0.0)

    def flush_if_due(self, now: float | None = None) -> bool:
        """Write the open chunk if it is ``flush_period`` old; return whether it was written."""
        due = self.time_to_flush(now)
        if due is None or due > 0.0:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Write the pending records and the open chunk (with its message indexes) to disk.

        Inside the chunk the messages are grouped by channel (ascending id), each channel's
        in the order received; the message indexes list them by log time.
        """
        if not self._chunk_bytes:
            self._write_pending()
            return
        chunk, self._chunk = self._chunk, {}
        self._chunk_bytes = 0
        parts: list[bytes | memoryview] = []  # the chunk's records, channel by channel
        index: dict[int, bytes] = {}
        offset = 0
        start, end, count = MAX_TIME, 0, 0
        records: bytes | memoryview
        for cid in sorted(chunk):
            datas, logs, pubs, seqs = chunk[cid]
            n = len(datas)
            if n <= _SMALL_BATCH:  # a few messages (the slow topics): plain packing is cheaper
                records, pairs_raw = _few_message_records(cid, datas, logs, pubs, seqs, offset)
                lo, hi = min(logs), max(logs)
            else:
                log = np.frombuffer(logs, dtype=np.uint64)
                pub = np.frombuffer(pubs, dtype=np.uint64)
                seq = np.frombuffer(seqs, dtype=np.uint32)
                records, offsets = _message_records(cid, datas, log, pub, seq, offset)
                order = np.argsort(log, kind='stable')
                pairs = np.empty((n, 2), dtype='<u8')
                pairs[:, 0] = log[order]
                pairs[:, 1] = offsets[order]
                pairs_raw = pairs.tobytes()
                lo, hi = int(log.min()), int(log.max())
            parts.append(records)
            offset += len(records)
            index[cid] = pairs_raw
            self._counts[cid] += n
            count += n
            start = min(start, lo)
            end = max(end, hi)
        size = sum(len(part) for part in parts)
        crc = 0
        for part in parts:
            crc = zlib.crc32(part, crc)
        chunk_head = (
            _OP_LEN.pack(Op.CHUNK, _CHUNK_HEADER.size + 4 + 8 + size)
            + _CHUNK_HEADER.pack(start, end, size, crc)
            + _string('')
            + _U64.pack(size)
        )
        chunk_length = len(chunk_head) + size
        pending = self._take_pending()
        chunk_start = self._pos + sum(len(r) for r in pending)
        index_records: list[bytes] = []
        index_offsets: dict[int, int] = {}
        position = chunk_start + chunk_length
        for cid, pairs_raw in index.items():
            record = _record(
                Op.MESSAGE_INDEX, _U16.pack(cid) + _U32.pack(len(pairs_raw)) + pairs_raw
            )
            index_offsets[cid] = position
            position += len(record)
            index_records.append(record)
        self._chunk_indexes.append(
            ChunkIndex(
                start,
                end,
                chunk_start,
                chunk_length,
                index_offsets,
                position - chunk_start - chunk_length,
                '',
                size,
                size,
            )
        )
        self._messages += count
        self._start = min(self._start, start)
        self._end = max(self._end, end)
        self._emit([*pending, chunk_head, *parts, *index_records])

    def stats(self) -> WriterStats:
        """Messages, chunks and bytes written so far (the open chunk not included)."""
        return WriterStats(
            self._messages,
            len(self._chunk_indexes),
            self._pos,
            self._start if self._messages else 0,
            self._end,
        )

    def channel_counts(self) -> dict[int, int]:
        """Messages written so far per channel id (the open chunk not included)."""
        return dict(self._counts)

    # --- closing -------------------------------------------------------------------------------
    def close(self, metadata: Mapping[str, Mapping[str, str]] | None = None) -> WriterStats:
        """Write the open chunk, ``metadata`` records, the summary and the footer; fsync.

        Args:
            metadata: name -> key/value strings, written as metadata records before the end
                of the data section (rosbag2 stores its ``serialized_metadata`` this way).
        """
        if self._closed:
            return self.stats()
        for name, mapping in (metadata or {}).items():
            self.add_metadata(name, mapping)
        self.flush()
        self._write_pending()
        self._emit([_record(Op.DATA_END, _U32.pack(0))])  # 0: no data-section CRC

        summary_start = self._pos
        groups: list[tuple[int, list[bytes]]] = [
            (Op.SCHEMA, [_schema_record(s) for s in self._schemas.values()]),
            (Op.CHANNEL, [_channel_record(c) for c in self._channels.values()]),
            (Op.CHUNK_INDEX, [_chunk_index_record(c) for c in self._chunk_indexes]),
            (
                Op.METADATA_INDEX,
                [
                    _record(Op.METADATA_INDEX, _U64.pack(off) + _U64.pack(length) + _string(name))
                    for off, length, name in self._metadata_indexes
                ],
            ),
            (Op.STATISTICS, [self._statistics_record()]),
        ]
        summary: list[bytes] = []
        offsets: list[bytes] = []
        position = summary_start
        for op, records in groups:
            if not records:
                continue
            length = sum(len(r) for r in records)
            offsets.append(
                _record(Op.SUMMARY_OFFSET, bytes([op]) + _U64.pack(position) + _U64.pack(length))
            )
            summary.extend(records)
            position += length
        summary_offset_start = position
        summary.extend(offsets)
        head = b''.join(summary)
        footer_head = (
            _OP_LEN.pack(Op.FOOTER, 20) + _U64.pack(summary_start) + _U64.pack(summary_offset_start)
        )
        crc = zlib.crc32(footer_head, zlib.crc32(head))
        self._emit([head, footer_head, _U32.pack(crc), MAGIC])
        os.fsync(self._fd)
        os.close(self._fd)
        self._closed = True
        return self.stats()

    def abort(self) -> None:
        """Close the file as it is (no summary, no footer): what :func:`salvage` reads."""
        if not self._closed:
            os.close(self._fd)
            self._closed = True

    # --- internals -----------------------------------------------------------------------------
    def _statistics_record(self) -> bytes:
        counts = b''.join(_CHUNK_INDEX_ENTRY.pack(cid, n) for cid, n in self._counts.items())
        head = _STATISTICS_HEAD.pack(
            self._messages,
            len(self._schemas),
            len(self._channels),
            0,
            len(self._metadata_indexes),
            len(self._chunk_indexes),
            self._start if self._messages else 0,
            self._end,
        )
        return _record(Op.STATISTICS, head + _U32.pack(len(counts)) + counts)

    def _take_pending(self) -> list[bytes]:
        pending, self._pending_records = self._pending_records, []
        position = self._pos
        for k, record in enumerate(pending):
            for j, (off, idx, name) in enumerate(self._metadata_indexes):
                if off == -1 and idx == k:
                    self._metadata_indexes[j] = (position, len(record), name)
            position += len(record)
        return pending

    def _write_pending(self) -> None:
        if self._pending_records:
            self._emit(self._take_pending())

    def _emit(self, parts: Sequence[bytes | memoryview]) -> None:
        """Hand ``parts`` to the kernel in one system call (``writev``), no copy in between."""
        total = sum(len(p) for p in parts)
        written = os.writev(self._fd, parts) if len(parts) <= _IOV_MAX else 0
        if written < total:  # a short write (or too many parts): write the rest in one piece
            rest = memoryview(b''.join(parts))[written:]
            while rest:
                rest = rest[os.write(self._fd, rest) :]
        self._pos += total


_HEADER_DTYPE = np.dtype(
    [
        ('op', 'u1'),
        ('length', '<u8'),
        ('channel', '<u2'),
        ('sequence', '<u4'),
        ('log_time', '<u8'),
        ('publish_time', '<u8'),
    ]
)
assert _HEADER_DTYPE.itemsize == _MESSAGE_RECORD_OVERHEAD


_SMALL_BATCH = 16  # messages of one channel in a chunk below which records are packed one by one


def _few_message_records(
    cid: int,
    datas: list[bytes],
    logs: array[int],
    pubs: array[int],
    seqs: array[int],
    base: int,
) -> tuple[bytes, bytes]:
    """Message records of one channel packed one by one, and their index entries (bytes)."""
    pack = _MESSAGE_HEADER.pack
    parts: list[bytes] = []
    entries: list[tuple[int, int]] = []
    offset = base
    for data, lt, pt, sq in zip(datas, logs, pubs, seqs, strict=True):
        parts.append(pack(Op.MESSAGE, _MESSAGE_FIXED + len(data), cid, sq, lt, pt))
        parts.append(data)
        entries.append((lt, offset))
        offset += _MESSAGE_RECORD_OVERHEAD + len(data)
    entries.sort(key=lambda e: e[0])
    return b''.join(parts), b''.join(_INDEX_ENTRY.pack(lt, off) for lt, off in entries)


def _message_records(
    cid: int,
    datas: list[bytes],
    log: np.ndarray,
    pub: np.ndarray,
    seq: np.ndarray,
    base: int,
) -> tuple[bytes | memoryview, np.ndarray]:
    """Message records of one channel, in the order given, and their offsets (from ``base``).

    When every message has the same size (the fixed-size h4 messages) the records are one
    (n, 31 + size) array filled by two block copies; otherwise they are packed one by one.
    """
    n = len(datas)
    sizes = np.fromiter(map(len, datas), dtype=np.int64, count=n)
    if bool(np.all(sizes == sizes[0])):
        size = int(sizes[0])
        header = np.empty(n, dtype=_HEADER_DTYPE)
        header['op'] = Op.MESSAGE
        header['length'] = _MESSAGE_FIXED + size
        header['channel'] = cid
        header['sequence'] = seq
        header['log_time'] = log
        header['publish_time'] = pub
        width = _MESSAGE_RECORD_OVERHEAD + size
        out = np.empty((n, width), dtype=np.uint8)
        out[:, :_MESSAGE_RECORD_OVERHEAD] = header.view(np.uint8).reshape(n, -1)
        if size:
            out[:, _MESSAGE_RECORD_OVERHEAD:] = np.frombuffer(
                b''.join(datas), dtype=np.uint8
            ).reshape(n, size)
        offsets = base + np.arange(n, dtype=np.int64) * width
        return out.data.cast('B'), offsets
    pack = _MESSAGE_HEADER.pack
    parts: list[bytes] = []
    for data, lt, pt, sq in zip(datas, log.tolist(), pub.tolist(), seq.tolist(), strict=True):
        parts.append(pack(Op.MESSAGE, _MESSAGE_FIXED + len(data), cid, sq, lt, pt))
        parts.append(data)
    offsets = base + np.concatenate(([0], np.cumsum(sizes + _MESSAGE_RECORD_OVERHEAD)[:-1]))
    return b''.join(parts), offsets.astype(np.int64)


def _chunk_index_record(c: ChunkIndex) -> bytes:
    offsets = b''.join(
        _CHUNK_INDEX_ENTRY.pack(cid, off) for cid, off in sorted(c.message_index_offsets.items())
    )
    body = (
        struct.pack(
            '<QQQQ', c.message_start_time, c.message_end_time, c.chunk_start_offset, c.chunk_length
        )
        + _U32.pack(len(offsets))
        + offsets
        + _U64.pack(c.message_index_length)
        + _string(c.compression)
        + _U64.pack(c.compressed_size)
        + _U64.pack(c.uncompressed_size)
    )
    return _record(Op.CHUNK_INDEX, body)


# --- decoding ------------------------------------------------------------------------------
class _Cursor:
    """Reads the fields of one record body; raises McapFormatError past its end."""

    __slots__ = ('buf', 'end', 'pos', 'where')

    def __init__(self, buf: bytes | memoryview, pos: int, end: int, where: str) -> None:
        self.buf, self.pos, self.end, self.where = buf, pos, end, where

    def take(self, n: int) -> bytes:
        if self.pos + n > self.end:
            msg = f'{self.where}: record truncated'
            raise McapFormatError(msg)
        raw = bytes(self.buf[self.pos : self.pos + n])
        self.pos += n
        return raw

    def u16(self) -> int:
        value: int = _U16.unpack(self.take(2))[0]
        return value

    def u32(self) -> int:
        value: int = _U32.unpack(self.take(4))[0]
        return value

    def u64(self) -> int:
        value: int = _U64.unpack(self.take(8))[0]
        return value

    def string(self) -> str:
        try:
            return self.take(self.u32()).decode()
        except UnicodeDecodeError:
            msg = f'{self.where}: string is not UTF-8'
            raise McapFormatError(msg) from None

    def blob32(self) -> bytes:
        return self.take(self.u32())

    def string_map(self) -> dict[str, str]:
        end = self.pos + self.u32()
        out: dict[str, str] = {}
        while self.pos < end:
            key = self.string()
            out[key] = self.string()
        return out


def _parse_schema(c: _Cursor) -> Schema:
    return Schema(c.u16(), c.string(), c.string(), c.blob32())


def _parse_channel(c: _Cursor) -> Channel:
    return Channel(c.u16(), c.u16(), c.string(), c.string(), c.string_map())


_CHUNK_INDEX_HEAD = struct.Struct('<QQQQI')


def _parse_chunk_index(c: _Cursor) -> ChunkIndex:
    buf, pos = c.buf, c.pos
    if pos + _CHUNK_INDEX_HEAD.size > c.end:
        msg = f'{c.where}: record truncated'
        raise McapFormatError(msg)
    start, end, offset, length, nbytes = _CHUNK_INDEX_HEAD.unpack_from(buf, pos)
    c.pos = pos + _CHUNK_INDEX_HEAD.size + nbytes
    if c.pos > c.end:
        msg = f'{c.where}: record truncated'
        raise McapFormatError(msg)
    offsets = (
        dict(_CHUNK_INDEX_ENTRY.iter_unpack(buf[pos + _CHUNK_INDEX_HEAD.size : c.pos]))
        if nbytes
        else {}
    )
    return ChunkIndex(start, end, offset, length, offsets, c.u64(), c.string(), c.u64(), c.u64())


def _parse_statistics(c: _Cursor) -> Statistics:
    head = _STATISTICS_HEAD.unpack(c.take(_STATISTICS_HEAD.size))
    raw = c.take(c.u32())
    counts = dict(_CHUNK_INDEX_ENTRY.iter_unpack(raw)) if raw else {}
    return Statistics._make((*head, counts))


def _decompressor(compression: str, where: str) -> Callable[[bytes, int], bytes]:
    if compression == '':
        return lambda data, _size: data
    if compression == 'zstd':
        try:
            from compression import zstd  # type: ignore[import-not-found]  # Python >= 3.14
        except ImportError:
            from backports import zstd
        return lambda data, _size: zstd.decompress(data)
    if compression == 'lz4':
        from lz4.frame import decompress  # type: ignore[import-untyped]  # lz4 ships no types

        return lambda data, _size: decompress(data)
    msg = f'{where}: unsupported chunk compression {compression!r}'
    raise McapFormatError(msg)


def _chunk_body(
    record: bytes | memoryview, start: int, end: int, where: str, check_crc: bool = True
) -> bytes:
    """Decompress and check the records of a chunk record body ``record[start:end]``."""
    c = _Cursor(record, start, end, where)
    _msg_start, _msg_end, size, crc = _CHUNK_HEADER.unpack(c.take(_CHUNK_HEADER.size))
    compression = c.string()
    data = c.take(c.u64())
    body = _decompressor(compression, where)(data, size)
    if len(body) != size:
        msg = f'{where}: chunk holds {len(body)} bytes, its header says {size}'
        raise McapFormatError(msg)
    if check_crc and crc and zlib.crc32(body) != crc:
        msg = f'{where}: chunk CRC mismatch (the chunk is corrupt)'
        raise McapFormatError(msg)
    return body


# --- reader --------------------------------------------------------------------------------
class McapFile:
    """A complete MCAP file, read through its summary section.

    Args:
        path: the ``.mcap`` file.

    Raises:
        McapFormatError: not an MCAP file, or a corrupt summary.
        IncompleteMcapError: the file stops before its footer (recoverable).
    """

    def __init__(self, path: Path | str) -> None:
        self.path = Path(path)
        try:
            self._f: BinaryIO = self.path.open('rb')
        except OSError as err:
            msg = f'cannot open {self.path}: {err.strerror or err}'
            raise McapFormatError(msg) from None
        try:
            self._read_summary()
        except BaseException:
            self._f.close()
            raise

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._f.close()

    def _read_summary(self) -> None:
        f = self._f
        size = os.fstat(f.fileno()).st_size
        self.size = size
        head = f.read(8)
        if size == 0:
            msg = f'{self.path} is empty (0 bytes)'
            raise IncompleteMcapError(msg)
        if head != MAGIC[: len(head)] or len(head) < 8:
            if head == MAGIC[: len(head)]:
                msg = f'{self.path} ends after {size} bytes, inside the MCAP magic'
                raise IncompleteMcapError(msg)
            msg = f'{self.path} is not an MCAP file (its first bytes are {head[:8]!r})'
            raise McapFormatError(msg)
        header = _read_record(f, 8, size, self.path)
        if header is None or header[0] != Op.HEADER:
            msg = f'{self.path} ends before its header record is complete'
            raise IncompleteMcapError(msg)
        c = _Cursor(header[1], 0, len(header[1]), f'{self.path} header')
        self.profile, self.library = c.string(), c.string()
        self.data_start = 8 + 9 + len(header[1])

        tail_size = FOOTER_SIZE + len(MAGIC)
        if size < self.data_start + tail_size:
            msg = _incomplete_text(self.path, size)
            raise IncompleteMcapError(msg)
        f.seek(size - tail_size)
        tail = f.read(tail_size)
        if tail[-8:] != MAGIC or tail[0] != Op.FOOTER or _U64.unpack(tail[1:9])[0] != 20:
            msg = _incomplete_text(self.path, size)
            raise IncompleteMcapError(msg)
        summary_start, _summary_offset_start = struct.unpack('<QQ', tail[9:25])
        (summary_crc,) = _U32.unpack(tail[25:29])
        footer_start = size - tail_size
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self.chunk_indexes: list[ChunkIndex] = []
        self.metadata_indexes: list[tuple[int, int, str]] = []
        self.statistics: Statistics | None = None
        self._unindexed: list[tuple[int, int, int, bytes]] = []  # messages outside chunks
        self.data_end = footer_start
        if summary_start == 0:  # no summary: scan the data section
            self._scan_data_section()
            return
        if not self.data_start <= summary_start <= footer_start:
            msg = f'{self.path}: the footer points at byte {summary_start}, outside the file'
            raise McapFormatError(msg)
        f.seek(summary_start)
        summary = f.read(footer_start - summary_start)
        if summary_crc and zlib.crc32(tail[:25], zlib.crc32(summary)) != summary_crc:
            msg = f'{self.path}: summary CRC mismatch (the summary is corrupt)'
            raise McapFormatError(msg)
        self.data_end = summary_start
        pos = 0
        while pos < len(summary):
            if pos + 9 > len(summary):
                msg = f'{self.path}: summary record truncated at byte {summary_start + pos}'
                raise McapFormatError(msg)
            op, length = _OP_LEN.unpack_from(summary, pos)
            c = _Cursor(
                summary, pos + 9, pos + 9 + length, f'{self.path} byte {summary_start + pos}'
            )
            if op == Op.SCHEMA:
                s = _parse_schema(c)
                self.schemas[s.id] = s
            elif op == Op.CHANNEL:
                ch = _parse_channel(c)
                self.channels[ch.id] = ch
            elif op == Op.CHUNK_INDEX:
                self.chunk_indexes.append(_parse_chunk_index(c))
            elif op == Op.STATISTICS:
                self.statistics = _parse_statistics(c)
            elif op == Op.METADATA_INDEX:
                self.metadata_indexes.append((c.u64(), c.u64(), c.string()))
            pos += 9 + length
        if self.statistics is None or not self.chunk_indexes:
            self._scan_data_section()  # no counts, or messages outside chunks: read them
        self.chunk_indexes.sort(key=lambda ci: (ci.message_start_time, ci.chunk_start_offset))

    def _scan_data_section(self) -> None:
        """Read schemas, channels, counts and messages from the data section itself."""
        found = salvage(self.path, end=self.data_end)
        if found.error is not None:
            msg = f'{self.path}: {found.error}'
            raise McapFormatError(msg)
        for s in found.schemas:
            self.schemas.setdefault(s.id, s)
        for ch in found.channels:
            self.channels.setdefault(ch.id, ch)
        counts: dict[int, int] = {}
        start, end = MAX_TIME, 0
        for cid, log_time, _pt, _data in found.messages:
            counts[cid] = counts.get(cid, 0) + 1
            start, end = min(start, log_time), max(end, log_time)
        total = sum(counts.values())
        if self.statistics is None or not self.chunk_indexes:
            self.statistics = Statistics(
                total,
                len(self.schemas),
                len(self.channels),
                0,
                len(found.metadata),
                found.chunks,
                start if total else 0,
                end,
                counts,
            )
        self._unindexed = [] if self.chunk_indexes else found.messages

    # --- content -------------------------------------------------------------------------------
    @property
    def message_count(self) -> int:
        """Messages in the file."""
        return self.statistics.message_count if self.statistics else 0

    def counts(self) -> dict[int, int]:
        """Messages per channel id."""
        if self.statistics is None:
            return {}
        return dict(self.statistics.channel_message_counts)

    def metadata(self, name: str) -> dict[str, str] | None:
        """The first metadata record called ``name``, or None."""
        for offset, length, found in self.metadata_indexes:
            if found == name:
                self._f.seek(offset)
                raw = self._f.read(length)
                c = _Cursor(raw, 9, len(raw), f'{self.path} metadata {name}')
                c.string()
                return c.string_map()
        return None

    def _chunk(self, ci: ChunkIndex) -> bytes:
        self._f.seek(ci.chunk_start_offset)
        raw = self._f.read(ci.chunk_length)
        where = f'{self.path} chunk at byte {ci.chunk_start_offset}'
        if len(raw) != ci.chunk_length or raw[0] != Op.CHUNK:
            msg = f'{where}: not where the chunk index says'
            raise McapFormatError(msg)
        return _chunk_body(raw, 9, len(raw), where)

    def messages(
        self,
        channel_ids: Iterable[int] | None = None,
        start: int | None = None,
    ) -> Iterator[tuple[int, int, int, bytes]]:
        """Yield ``(channel id, log time, publish time, data)`` in log-time order.

        Args:
            channel_ids: only these channels (default all).
            start: only messages logged at or after this time (ns since the epoch).
        """
        for batch in self.message_batches(channel_ids, start):
            yield from batch

    def message_batches(
        self,
        channel_ids: Iterable[int] | None = None,
        start: int | None = None,
    ) -> Iterator[list[tuple[int, int, int, bytes]]]:
        """Yield the messages of :meth:`messages` in lists, about a chunk at a time.

        Chunks are read one at a time, in the order of their first log time: the messages
        read so far that are older than the next chunk's first one are sorted and yielded,
        so chunks that overlap in time are merged correctly and memory holds about one chunk.
        """
        wanted = set(self.channels) if channel_ids is None else set(channel_ids)
        low = 0 if start is None else start
        if not self.chunk_indexes:
            items = [m for m in self._unindexed if m[0] in wanted and m[1] >= low]
            items.sort(key=_message_time)
            if items:
                yield items
            return
        chunks = [
            ci
            for ci in self.chunk_indexes
            if ci.message_end_time >= low
            and (not ci.message_index_offsets or any(c in ci.message_index_offsets for c in wanted))
        ]
        pending: list[tuple[int, int, int, bytes]] = []
        for k, ci in enumerate(chunks):
            pending.extend(self._chunk_messages(ci, wanted, low))
            pending.sort(key=_message_time)  # runs already sorted: timsort merges them
            horizon = chunks[k + 1].message_start_time if k + 1 < len(chunks) else MAX_TIME + 1
            cut = len(pending)
            while cut and pending[cut - 1][1] >= horizon:
                cut -= 1
            if cut:
                yield pending[:cut]
                del pending[:cut]

    def _chunk_messages(
        self,
        ci: ChunkIndex,
        wanted: set[int],
        low: int,
    ) -> list[tuple[int, int, int, bytes]]:
        """The wanted messages of one chunk, sorted by log time."""
        body = self._chunk(ci)
        indexes = self._message_indexes(ci) if ci.message_index_offsets else {}
        if not indexes:
            out = [m for m in _iter_messages(body) if m[0] in wanted and m[1] >= low]
            out.sort(key=_message_time)
            return out
        cids, logs, offsets = [], [], []
        for cid, (log_time, offs) in indexes.items():
            if cid in wanted:
                cids.append(np.full(offs.size, cid, dtype=np.int64))
                logs.append(log_time)
                offsets.append(offs)
        if not cids:
            return []
        cid_a, log_a, off_a = np.concatenate(cids), np.concatenate(logs), np.concatenate(offsets)
        keep = log_a >= low
        cid_a, log_a, off_a = cid_a[keep], log_a[keep], off_a[keep]
        order = np.argsort(log_a, kind='stable')
        cid_a, log_a, off_a = cid_a[order], log_a[order], off_a[order]
        u8 = np.frombuffer(body, dtype=np.uint8)
        if off_a.size and int(off_a.max()) + _MESSAGE_RECORD_OVERHEAD > u8.size:
            msg = f'{self.path}: a message index points outside its chunk'
            raise McapFormatError(msg)
        windows = np.lib.stride_tricks.sliding_window_view(u8, 8)
        length = windows[off_a + 1].copy().view('<u8').ravel()
        publish = windows[off_a + 23].copy().view('<u8').ravel()
        start = off_a + _MESSAGE_RECORD_OVERHEAD
        stop = off_a + 9 + length.astype(np.int64)
        if stop.size and int(stop.max()) > u8.size:
            msg = f'{self.path}: a message runs past the end of its chunk'
            raise McapFormatError(msg)
        return [
            (c, lt, pt, body[a:b])
            for c, lt, pt, a, b in zip(
                cid_a.tolist(),
                log_a.tolist(),
                publish.tolist(),
                start.tolist(),
                stop.tolist(),
                strict=True,
            )
        ]

    def channel_records(self, channel_ids: Iterable[int]) -> dict[int, ChannelRecords]:
        """Every message of the given channels, cut out of the chunks in bulk.

        The file is read once; each chunk's CRC is checked and its message indexes give the
        offsets of its messages, which are gathered, for each channel, from all chunks at
        once (a chunk without message indexes is scanned record by record). Messages come in
        file order (chunk by chunk, each chunk's in log-time order).

        Returns:
            channel id -> its :class:`ChannelRecords` (empty arrays for a channel with none).
        """
        wanted = list(channel_ids)
        times: dict[int, list[np.ndarray]] = {c: [] for c in wanted}
        offsets: dict[int, list[np.ndarray]] = {c: [] for c in wanted}
        scanned: dict[int, list[tuple[int, bytes]]] = {c: [] for c in wanted}
        for cid, log_time, _pt, data in self._unindexed:
            if cid in scanned:
                scanned[cid].append((log_time, data))
        self._f.seek(0)
        data = self._f.read()
        extra: list[bytes] = []  # decompressed chunks, addressed after the file's bytes
        extra_base = len(data)
        for ci in self.chunk_indexes:
            if ci.message_index_offsets and not any(c in ci.message_index_offsets for c in wanted):
                continue
            where = f'{self.path} chunk at byte {ci.chunk_start_offset}'
            end = ci.chunk_start_offset + ci.chunk_length
            if end > len(data) or data[ci.chunk_start_offset] != Op.CHUNK:
                msg = f'{where}: not where the chunk index says'
                raise McapFormatError(msg)
            if ci.compression == '':
                base = ci.chunk_start_offset + 9 + _CHUNK_HEADER.size + 4 + 8
                (crc,) = _U32.unpack_from(data, ci.chunk_start_offset + 9 + 24)
                body: bytes | memoryview = memoryview(data)[base : base + ci.uncompressed_size]
                if crc and zlib.crc32(body) != crc:
                    msg = f'{where}: chunk CRC mismatch (the chunk is corrupt)'
                    raise McapFormatError(msg)
            else:
                body = _chunk_body(data, ci.chunk_start_offset + 9, end, where)
                base = extra_base
                extra.append(body)
                extra_base += len(body)
            if not ci.message_index_offsets:
                for c, lt, _pt, d in _iter_messages(bytes(body)):
                    if c in scanned:
                        scanned[c].append((lt, d))
                continue
            for cid in wanted:
                at = ci.message_index_offsets.get(cid)
                if at is None:
                    continue
                if at + 15 > len(data) or data[at] != Op.MESSAGE_INDEX:
                    msg = f'{where}: its message index for channel {cid} is not at byte {at}'
                    raise McapFormatError(msg)
                (nbytes,) = _U32.unpack_from(data, at + 11)
                pairs = np.frombuffer(data, dtype='<u8', count=nbytes // 8, offset=at + 15)
                times[cid].append(pairs[0::2])
                offsets[cid].append(pairs[1::2] + np.uint64(base))
        buffer = np.frombuffer(data + b''.join(extra) if extra else data, dtype=np.uint8)
        out = {}
        for cid in wanted:
            if scanned[cid]:
                found = _records_from_offsets(buffer, times[cid], offsets[cid])
                rows = (
                    found.data if isinstance(found.data, list) else [bytes(r) for r in found.data]
                )
                log = np.concatenate(
                    [found.log_time, np.array([t for t, _ in scanned[cid]], dtype=np.uint64)]
                )
                out[cid] = ChannelRecords(log, rows + [d for _, d in scanned[cid]])
            else:
                out[cid] = _records_from_offsets(buffer, times[cid], offsets[cid])
        return out

    def _message_indexes(self, ci: ChunkIndex) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        self._f.seek(ci.chunk_start_offset + ci.chunk_length)
        return _parse_message_indexes(self._f.read(ci.message_index_length))


def _parse_message_indexes(
    raw: bytes | memoryview,
) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Map channel id to (log times, offsets): the message index records in ``raw``."""
    out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    pos = 0
    while pos + 15 <= len(raw):
        op, length = _OP_LEN.unpack_from(raw, pos)
        if op == Op.MESSAGE_INDEX:
            (cid,) = _U16.unpack_from(raw, pos + 9)
            (nbytes,) = _U32.unpack_from(raw, pos + 11)
            pairs = np.frombuffer(raw, dtype='<u8', count=nbytes // 8, offset=pos + 15).reshape(
                -1, 2
            )
            out[cid] = (pairs[:, 0].astype(np.uint64), pairs[:, 1].astype(np.int64))
        pos += 9 + length
    return out


def _records_from_offsets(
    buffer: np.ndarray,
    times: list[np.ndarray],
    offsets: list[np.ndarray],
) -> ChannelRecords:
    """The messages whose records start at ``offsets`` of ``buffer``, gathered at once."""
    if not times:
        return ChannelRecords(
            np.zeros(0, dtype=np.uint64),
            np.zeros((0, 0), dtype=np.uint8),
            np.zeros(0, dtype=np.uint32),
        )
    log = np.concatenate(times)
    at = np.concatenate(offsets).astype(np.int64)
    data = _cut(buffer, at, buffer)  # checks the offsets
    windows = np.lib.stride_tricks.sliding_window_view(buffer, 4)
    sequence = windows[at + 11].copy().view('<u4').ravel()  # after opcode, length, channel
    return ChannelRecords(log, data, sequence)


def _message_time(message: tuple[int, int, int, bytes]) -> int:
    return message[1]


def _incomplete_text(path: Path, size: int) -> str:
    return (
        f'{path} ends at byte {size} without the MCAP footer: the recording did not '
        'finish (recorder killed, disk full) or the file was cut short'
    )


def _cut(
    u8: np.ndarray, offsets: np.ndarray, body: bytes | memoryview | np.ndarray
) -> np.ndarray | list[bytes]:
    """The data of the message records at ``offsets`` of a chunk body: (N, L) or a list."""
    if offsets.size == 0:
        return np.zeros((0, 0), dtype=np.uint8)
    if int(offsets.max()) + _MESSAGE_RECORD_OVERHEAD > u8.size or int(offsets.min()) < 0:
        msg = 'a message index points outside its chunk'
        raise McapFormatError(msg)
    windows = np.lib.stride_tricks.sliding_window_view
    lengths = windows(u8, 8)[offsets + 1].copy().view('<u8').ravel()
    if np.any(u8[offsets] != Op.MESSAGE):
        msg = 'a message index points at a record that is not a message'
        raise McapFormatError(msg)
    sizes = lengths.astype(np.int64) - _MESSAGE_FIXED
    if sizes.size and np.all(sizes == sizes[0]):
        size = int(sizes[0])
        if int(offsets.max()) + _MESSAGE_RECORD_OVERHEAD + size > u8.size:
            msg = 'a message runs past the end of its chunk'
            raise McapFormatError(msg)
        if size == 0:
            return np.zeros((offsets.size, 0), dtype=np.uint8)
        width = _MESSAGE_RECORD_OVERHEAD + size
        first = int(offsets[0])
        if np.array_equal(offsets, first + width * np.arange(offsets.size)):
            # Back to back (as McapWriter writes them): one block, no gather.
            block = u8[first : first + width * offsets.size].reshape(offsets.size, width)
            data: np.ndarray = block[:, _MESSAGE_RECORD_OVERHEAD:]
            return data
        gathered: np.ndarray = windows(u8, size)[offsets + _MESSAGE_RECORD_OVERHEAD]
        return gathered
    raw = body if isinstance(body, bytes | memoryview) else body.data
    return [
        bytes(raw[o + _MESSAGE_RECORD_OVERHEAD : o + _MESSAGE_RECORD_OVERHEAD + s])
        for o, s in zip(offsets.tolist(), sizes.tolist(), strict=True)
    ]


def _iter_messages(body: bytes) -> Iterator[tuple[int, int, int, bytes]]:
    """Yield ``(channel, log time, publish time, data)`` of the message records of ``body``."""
    pos, end = 0, len(body)
    unpack = _OP_LEN.unpack_from
    header = struct.Struct('<HIQQ').unpack_from
    while pos + 9 <= end:
        op, length = unpack(body, pos)
        if pos + 9 + length > end:
            msg = f'a record of the chunk at byte {pos} runs past its end'
            raise McapFormatError(msg)
        if op == Op.MESSAGE:
            cid, _seq, log_time, publish_time = header(body, pos + 9)
            yield cid, log_time, publish_time, body[pos + 31 : pos + 9 + length]
        pos += 9 + length


def _read_record(f: BinaryIO, pos: int, size: int, path: Path) -> tuple[int, bytes] | None:
    """The record at ``pos``: ``(opcode, body)``, or None when the file ends inside it."""
    if pos + 9 > size:
        return None
    f.seek(pos)
    op, length = _OP_LEN.unpack(f.read(9))
    if pos + 9 + length > size:
        return None
    return op, f.read(length)


# --- salvage -------------------------------------------------------------------------------
# Records that end the data section or belong to the summary: the scan stops at them.
_SUMMARY_OPS = frozenset(
    {
        Op.DATA_END,
        Op.FOOTER,
        Op.CHUNK_INDEX,
        Op.ATTACHMENT_INDEX,
        Op.STATISTICS,
        Op.METADATA_INDEX,
        Op.SUMMARY_OFFSET,
    }
)


class Salvage(NamedTuple):
    """What :func:`salvage` found in a file, complete or not."""

    library: str  # the writer named in the header ('' if none)
    schemas: list[Schema]
    channels: list[Channel]
    metadata: list[tuple[str, dict[str, str]]]
    messages: list[tuple[int, int, int, bytes]]  # channel, log time, publish time, data
    sequences: list[int]  # the MCAP sequence of each message, in the order of ``messages``
    chunks: int  # complete chunks read
    partial_messages: int  # messages kept from a chunk cut short
    valid_end: int  # bytes up to the end of the last complete record kept
    size: int  # bytes in the file
    complete: bool  # the file ends with its footer and magic
    error: str | None  # why the scan stopped before the end of the data, None if it did not

    @property
    def discarded(self) -> int:
        """Bytes after the last record kept (a cut record, or the summary of a complete file)."""
        return self.size - self.valid_end


def salvage(path: Path | str, end: int | None = None) -> Salvage:
    """Read every complete record of an MCAP file from its start, as far as it goes.

    The scan stops at the data section's end (``DataEnd``, or the footer), at a record cut
    short by the end of the file, or at the first record that makes no sense (a bad length,
    a chunk whose CRC is wrong). From an uncompressed chunk cut short, the complete message
    records before the cut are kept (their CRC cannot be checked: the chunk's CRC covers the
    bytes that are missing).

    Args:
        path: the ``.mcap`` file.
        end: stop at this byte offset (default: the end of the file).

    Raises:
        McapFormatError: the file does not start with the MCAP magic and header (nothing of
            it can be read).
    """
    path = Path(path)
    with path.open('rb') as f:
        data = f.read() if end is None else f.read(end)
    size = path.stat().st_size
    if len(data) < 8 or data[:8] != MAGIC:
        what = (
            'is empty (0 bytes)'
            if size == 0
            else (
                f'is not an MCAP file (first bytes {data[:8]!r})'
                if data[: len(MAGIC)] != MAGIC[: len(data[:8])]
                else f'ends after {size} bytes, inside the MCAP magic'
            )
        )
        msg = f'{path} {what}: there is nothing to recover'
        raise McapFormatError(msg)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    metadata: list[tuple[str, dict[str, str]]] = []
    messages: list[tuple[int, int, int, bytes]] = []
    sequences: list[int] = []
    library = ''
    chunks = 0
    partial = 0
    pos = 8
    valid_end = 8
    error: str | None = None
    complete = (
        size >= 8 + FOOTER_SIZE + len(MAGIC)
        and end is None
        and data[-8:] == MAGIC
        and data[-8 - FOOTER_SIZE] == Op.FOOTER
    )
    limit = len(data)

    def inner(body: bytes | memoryview, base: int, cut: bool) -> tuple[int, int]:
        """Parse the records of a chunk body; return the messages kept and bytes used."""
        kept = 0
        p = 0
        while p + 9 <= len(body):
            op, length = _OP_LEN.unpack_from(body, p)
            if p + 9 + length > len(body):
                if not cut:
                    raise McapFormatError(f'record at byte {base + p} runs past its chunk')
                break
            c = _Cursor(body, p + 9, p + 9 + length, f'{path} byte {base + p}')
            if op == Op.MESSAGE:
                cid, seq, log_time, publish_time = struct.unpack_from('<HIQQ', body, p + 9)
                messages.append((cid, log_time, publish_time, bytes(body[p + 31 : p + 9 + length])))
                sequences.append(seq)
                kept += 1
            elif op == Op.SCHEMA:
                s = _parse_schema(c)
                schemas[s.id] = s
            elif op == Op.CHANNEL:
                ch = _parse_channel(c)
                channels[ch.id] = ch
            p += 9 + length
        return kept, p

    view = memoryview(data)
    while pos < limit:
        if pos + 9 > limit:
            error = f'the file ends at byte {size} inside a record header (byte {pos})'
            break
        op, length = _OP_LEN.unpack_from(view, pos)
        body_end = pos + 9 + length
        where = f'{path} byte {pos}'
        if op == 0 or op > Op.DATA_END:
            error = f'byte {pos} holds no MCAP record (opcode {op:#04x})'
            break
        if op in _SUMMARY_OPS:
            if op == Op.DATA_END and body_end <= limit:
                valid_end = body_end
            break  # the data section ends here (the summary is rebuilt, never copied)
        if body_end > limit:
            if op == Op.CHUNK:
                kept, used_end = _salvage_cut_chunk(view, pos, limit, inner)
                partial += kept
                valid_end = max(valid_end, used_end)
                error = (
                    f'the file ends at byte {size} inside the chunk at byte {pos} '
                    f'({length + 9} bytes, {limit - pos} there); {kept} complete '
                    'message(s) kept from it'
                )
            else:
                error = (
                    f'the file ends at byte {size} inside a record at byte {pos} '
                    f'(opcode {op:#04x}, {length + 9} bytes, {limit - pos} there)'
                )
            break
        try:
            c = _Cursor(view, pos + 9, body_end, where)
            if op == Op.HEADER:
                c.string()
                library = c.string()
            elif op == Op.SCHEMA:
                s = _parse_schema(c)
                schemas[s.id] = s
            elif op == Op.CHANNEL:
                ch = _parse_channel(c)
                channels[ch.id] = ch
            elif op == Op.METADATA:
                name = c.string()
                metadata.append((name, c.string_map()))
            elif op == Op.MESSAGE:
                cid, seq, log_time, publish_time = struct.unpack_from('<HIQQ', view, pos + 9)
                messages.append((cid, log_time, publish_time, bytes(view[pos + 31 : body_end])))
                sequences.append(seq)
            elif op == Op.CHUNK:
                body = _chunk_body(view, pos + 9, body_end, where)
                inner(body, pos, cut=False)
                chunks += 1
        except McapFormatError as err:
            error = str(err).removeprefix(f'{where}: ')
            error = f'the record at byte {pos} is corrupt ({error})'
            break
        pos = body_end
        valid_end = pos
    return Salvage(
        library,
        sorted(schemas.values()),
        sorted(channels.values()),
        metadata,
        messages,
        sequences,
        chunks,
        partial,
        valid_end,
        size,
        complete and error is None,
        error,
    )


def _salvage_cut_chunk(
    view: memoryview,
    pos: int,
    limit: int,
    inner: Callable[[memoryview, int, bool], tuple[int, int]],
) -> tuple[int, int]:
    """Keep the complete records of an uncompressed chunk that the end of the file cuts.

    Returns:
        The messages kept and the file offset just after the last complete record kept.
    """
    head = pos + 9 + _CHUNK_HEADER.size
    if head + 4 > limit:
        return 0, pos
    (clen,) = _U32.unpack_from(view, head)
    compression = bytes(view[head + 4 : head + 4 + clen])
    records = head + 4 + clen + 8
    if compression != b'' or records > limit:
        return 0, pos
    kept, used = inner(view[records:limit], records, True)
    return kept, (records + used) if kept else pos
