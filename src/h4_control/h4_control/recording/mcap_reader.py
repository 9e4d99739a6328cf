"""Reading complete MCAP files through the ``mcap`` library, and a channel at once for analysis.

:class:`McapFile` opens a file with :func:`mcap.reader.make_reader` (chunk CRCs checked) and
reads its summary: schemas, channels, statistics, metadata; :meth:`McapFile.messages` yields
messages in log-time order. :meth:`McapFile.channel_records` is the numpy helper of the
analysis: every message of a channel cut out of the uncompressed chunks with the message
indexes, as one ``(N, L)`` byte array when they all have ``L`` bytes, without a Python call
per message (a compressed or unindexed file goes through the library's reader instead).
"""

from __future__ import annotations

import struct
import zlib
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, NamedTuple

import numpy as np
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader, make_reader
from mcap.records import Channel, Schema, Statistics
from mcap.writer import MCAP0_MAGIC

from h4_control.errors import IncompleteMcapError, McapFormatError

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator

__all__ = ["MAGIC", "Channel", "ChannelRecords", "McapFile", "Schema", "Statistics"]

MAGIC = MCAP0_MAGIC
FOOTER_SIZE = 1 + 8 + 8 + 8 + 4  # the footer record
_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log, publish
_CHUNK_HEAD = 1 + 8 + 8 + 8 + 8 + 4  # opcode, length, start, end, size, crc; then compression
Message = tuple[int, int, int, bytes]  # channel id, log time, publish time, data


class ChannelRecords(NamedTuple):
    """Every message of one channel, in file order (see :meth:`McapFile.channel_records`)."""

    log_time: np.ndarray  # (N,) uint64, ns since the epoch
    data: np.ndarray | list[bytes]  # (N, L) uint8 when every message has L bytes, else bytes
    sequence: np.ndarray | None = None  # (N,) uint32, the records' MCAP sequence numbers


def incomplete_text(path: Path, size: int) -> str:
    """What is said of a file that stops before its footer."""
    return (
        f'{path} ends at byte {size} without the MCAP footer: the recording did not '
        'finish (recorder killed, disk full) or the file was cut short'
    )


class McapFile:
    """A complete MCAP file, read through its summary section.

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
            self._open()
        except BaseException:
            self._f.close()
            raise

    def _open(self) -> None:
        self.size = size = self.path.stat().st_size
        head = self._f.read(8)
        if size == 0:
            msg = f'{self.path} is empty (0 bytes)'
            raise IncompleteMcapError(msg)
        if head != MAGIC:
            if head == MAGIC[: len(head)]:
                raise IncompleteMcapError(incomplete_text(self.path, size))
            msg = f'{self.path} is not an MCAP file (its first bytes are {head!r})'
            raise McapFormatError(msg)
        self._f.seek(size - 8 - FOOTER_SIZE if size >= 8 + FOOTER_SIZE else 0)
        tail = self._f.read(8 + FOOTER_SIZE)
        if size < 16 + FOOTER_SIZE or tail[-8:] != MAGIC or tail[0] != Opcode.FOOTER:
            raise IncompleteMcapError(incomplete_text(self.path, size))
        self._f.seek(0)
        self._reader: SeekingReader = make_reader(self._f, validate_crcs=True)  # type: ignore[assignment]
        try:
            self.library = self._reader.get_header().library
            summary = self._reader.get_summary()
        except (McapError, ValueError, struct.error) as err:
            msg = f'{self.path}: a corrupt summary ({err})'
            raise McapFormatError(msg) from None
        (summary_crc,) = struct.unpack('<I', tail[-12:-8])
        if summary is not None and summary_crc:
            (start,) = struct.unpack('<Q', tail[9:17])
            self._f.seek(start)
            body = self._f.read(size - 8 - FOOTER_SIZE - start)
            if zlib.crc32(tail[:25], zlib.crc32(body)) != summary_crc:
                msg = f'{self.path}: summary CRC mismatch (the summary is corrupt)'
                raise McapFormatError(msg)
        self.data_end = struct.unpack('<Q', tail[9:17])[0] or size - 8 - FOOTER_SIZE
        self.schemas: dict[int, Schema] = dict(summary.schemas) if summary else {}
        self.channels: dict[int, Channel] = dict(summary.channels) if summary else {}
        self.chunk_indexes = list(summary.chunk_indexes) if summary else []
        self.metadata_indexes = list(summary.metadata_indexes) if summary else []
        self.statistics: Statistics | None = summary.statistics if summary else None
        self._unindexed: list[Message] = []
        if self.statistics is None or not self.chunk_indexes:  # read the data section itself
            counts: dict[int, int] = {}
            for schema, channel, m in self._reader.iter_messages(log_time_order=True):
                self.channels.setdefault(channel.id, channel)
                if schema is not None:
                    self.schemas.setdefault(schema.id, schema)
                counts[channel.id] = counts.get(channel.id, 0) + 1
                self._unindexed.append((m.channel_id, m.log_time, m.publish_time, m.data))
            times = [m[1] for m in self._unindexed] or [0]
            self.statistics = Statistics(
                message_count=len(self._unindexed),
                schema_count=len(self.schemas),
                channel_count=len(self.channels),
                attachment_count=0,
                metadata_count=len(self.metadata_indexes),
                chunk_count=len(self.chunk_indexes),
                message_start_time=min(times),
                message_end_time=max(times),
                channel_message_counts=counts,
            )
            self.chunk_indexes = []

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the file."""
        self._f.close()

    @property
    def message_count(self) -> int:
        """Messages in the file."""
        return self.statistics.message_count if self.statistics else 0

    def counts(self) -> dict[int, int]:
        """Messages per channel id."""
        return dict(self.statistics.channel_message_counts) if self.statistics else {}

    def metadata(self, name: str) -> dict[str, str] | None:
        """The first metadata record called ``name``, or None."""
        for record in self._reader.iter_metadata():
            if record.name == name:
                return dict(record.metadata)
        return None

    def messages(
        self, channel_ids: Iterable[int] | None = None, start: int | None = None
    ) -> Iterator[Message]:
        """Yield ``(channel id, log time, publish time, data)`` in log-time order.

        Args:
            channel_ids: only these channels (default all).
            start: only messages logged at or after this time (ns since the epoch).
        """
        wanted = set(self.channels) if channel_ids is None else set(channel_ids)
        if not self.chunk_indexes:
            yield from (m for m in self._unindexed if m[0] in wanted and m[1] >= (start or 0))
            return
        topics = [self.channels[c].topic for c in wanted if c in self.channels]
        try:
            for _schema, _channel, m in self._reader.iter_messages(topics, starting_at=start):
                yield m.channel_id, m.log_time, m.publish_time, m.data
        except ValueError as err:  # the library's CRC check
            msg = f'{self.path}: chunk CRC mismatch (the chunk is corrupt): {err}'
            raise McapFormatError(msg) from None

    def message_batches(
        self, channel_ids: Iterable[int] | None = None, start: int | None = None, size: int = 4096
    ) -> Iterator[list[Message]]:
        """The messages of :meth:`messages` in lists of ``size``."""
        batch: list[Message] = []
        for m in self.messages(channel_ids, start):
            batch.append(m)
            if len(batch) >= size:
                yield batch
                batch = []
        if batch:
            yield batch

    def channel_records(self, channel_ids: Iterable[int]) -> dict[int, ChannelRecords]:
        """Every message of the given channels, cut out of the chunks in bulk.

        Each chunk's CRC is checked; its message indexes give the offsets of its messages,
        gathered for each channel from all chunks at once. Messages come in file order
        (chunk by chunk, each chunk's in log-time order).
        """
        wanted = list(channel_ids)
        if not self.chunk_indexes or any(ci.compression for ci in self.chunk_indexes):
            rows: dict[int, list[tuple[int, bytes]]] = {c: [] for c in wanted}
            for cid, log, _pub, data in self.messages(wanted):
                rows[cid].append((log, data))
            return {c: _from_rows(r) for c, r in rows.items()}
        self._f.seek(0)
        data = self._f.read()
        u8 = np.frombuffer(data, dtype=np.uint8)
        times: dict[int, list[np.ndarray]] = {c: [] for c in wanted}
        offsets: dict[int, list[np.ndarray]] = {c: [] for c in wanted}
        for ci in self.chunk_indexes:
            if not any(c in ci.message_index_offsets for c in wanted):
                continue
            at = ci.chunk_start_offset
            (crc,) = struct.unpack_from('<I', data, at + _CHUNK_HEAD - 4)
            base = at + _CHUNK_HEAD + 4 + 8
            body = memoryview(data)[base : base + ci.uncompressed_size]
            if data[at] != Opcode.CHUNK or (crc and zlib.crc32(body) != crc):
                msg = f'{self.path} chunk at byte {at}: chunk CRC mismatch (the chunk is corrupt)'
                raise McapFormatError(msg)
            for cid in wanted:
                index = ci.message_index_offsets.get(cid)
                if index is None:
                    continue
                (nbytes,) = struct.unpack_from('<I', data, index + 11)
                pairs = np.frombuffer(data, dtype='<u8', count=nbytes // 8, offset=index + 15)
                times[cid].append(pairs[0::2])
                offsets[cid].append(pairs[1::2].astype(np.int64) + base)
        return {c: _cut(self.path, u8, times[c], offsets[c]) for c in wanted}


def _from_rows(rows: list[tuple[int, bytes]]) -> ChannelRecords:
    log = np.array([t for t, _ in rows], dtype=np.uint64)
    datas = [d for _, d in rows]
    if datas and all(len(d) == len(datas[0]) for d in datas):
        return ChannelRecords(log, np.frombuffer(b''.join(datas), np.uint8).reshape(len(datas), -1))
    return ChannelRecords(log, datas if datas else np.zeros((0, 0), dtype=np.uint8))


def _cut(
    path: Path, u8: np.ndarray, times: list[np.ndarray], offsets: list[np.ndarray]
) -> ChannelRecords:
    """The message records at ``offsets`` of the file: (N, L) bytes, or a list of them."""
    if not times:
        empty = np.zeros(0, dtype=np.uint64)
        return ChannelRecords(empty, np.zeros((0, 0), np.uint8), np.zeros(0, np.uint32))
    log, at = np.concatenate(times), np.concatenate(offsets)
    if int(at.max()) + _MESSAGE_HEAD > u8.size or np.any(u8[at] != Opcode.MESSAGE):
        msg = f'{path}: a message index points at no message record'
        raise McapFormatError(msg)
    windows = np.lib.stride_tricks.sliding_window_view
    sizes = windows(u8, 8)[at + 1].copy().view('<u8').ravel().astype(np.int64) - (_MESSAGE_HEAD - 9)
    sequence = windows(u8, 4)[at + 11].copy().view('<u4').ravel()
    if int((at + _MESSAGE_HEAD + sizes).max()) > u8.size:
        msg = f'{path}: a message runs past the end of the file'
        raise McapFormatError(msg)
    if np.all(sizes == sizes[0]):
        size = int(sizes[0])
        rows = windows(u8, size)[at + _MESSAGE_HEAD] if size else np.zeros((at.size, 0), np.uint8)
        return ChannelRecords(log, rows, sequence)
    raw = u8.data
    datas = [
        bytes(raw[a + _MESSAGE_HEAD : a + _MESSAGE_HEAD + s])
        for a, s in zip(at.tolist(), sizes.tolist(), strict=True)
    ]
    return ChannelRecords(log, datas, sequence)
