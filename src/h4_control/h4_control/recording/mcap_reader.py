"""Reading complete MCAP files through the ``mcap`` library, and a channel at once for analysis.

:class:`McapFile` opens a file with :func:`mcap.reader.make_reader` (chunk CRCs checked) and
reads its summary: schemas, channels, statistics, metadata; :meth:`McapFile.messages` yields
messages in log-time order through the library, which also reads the files of other writers
(compressed chunks, no chunks at all). :meth:`McapFile.channel_records` is the numpy helper of
the analysis: every message of a channel cut out of the uncompressed chunks with the message
indexes, as one ``(N, L)`` byte array when they all have ``L`` bytes, without a Python call
per message (other files go through :meth:`McapFile.messages`).
"""

from __future__ import annotations

import os
import struct
import zlib
from itertools import islice
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO, NamedTuple

import numpy as np
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import FOOTER_SIZE, SeekingReader, make_reader
from mcap.records import Channel, Schema, Statistics
from mcap.writer import MCAP0_MAGIC as MAGIC

from h4_control.errors import IncompleteMcapError, McapFormatError

if TYPE_CHECKING:
    from collections.abc import Iterable, Iterator

__all__ = ["FOOTER_SIZE", "MAGIC", "Channel", "ChannelRecords", "McapFile", "Schema"]

_MESSAGE_HEAD = 1 + 8 + 2 + 4 + 8 + 8  # opcode, length, channel, sequence, log, publish
TAIL_SIZE = FOOTER_SIZE + len(MAGIC)  # the footer record and the closing magic
CHUNK_HEAD = 1 + 8 + 8 + 8 + 8 + 4  # opcode, length, start, end, size, crc; then compression
Message = tuple[int, int, int, bytes]  # channel id, log time, publish time, data


class ChannelRecords(NamedTuple):
    """Every message of one channel, in file order (see :meth:`McapFile.channel_records`)."""

    log_time: np.ndarray  # (N,) uint64, ns since the epoch
    data: np.ndarray | list[bytes]  # (N, L) uint8 when every message has L bytes, else bytes
    # (a list always from a file of compressed chunks or none: see McapFile.channel_records)
    sequence: np.ndarray | None = None  # (N,) uint32, the records' MCAP sequence numbers


def check_start(path: Path, f: BinaryIO, size: int) -> bytes | None:
    """Check the magic at the start of ``f``; return its footer and end magic, if it has them.

    ``f`` is read with ``pread``: its position does not move.

    Raises:
        IncompleteMcapError: the file is empty or stops inside the magic.
        McapFormatError: the file does not start with the MCAP magic.
    """
    head = os.pread(f.fileno(), len(MAGIC), 0)
    if head != MAGIC:
        if head == MAGIC[: len(head)]:
            what = f'ends after {size} bytes, in the MCAP magic' if size else 'is empty (0 bytes)'
            msg = f'{path} {what}'
            raise IncompleteMcapError(msg)
        msg = f'{path} is not an MCAP file (its first bytes are {head!r})'
        raise McapFormatError(msg)
    tail = os.pread(f.fileno(), TAIL_SIZE, max(size - TAIL_SIZE, 0))
    whole = size >= len(MAGIC) + TAIL_SIZE and tail[-8:] == MAGIC and tail[0] == Opcode.FOOTER
    return tail if whole else None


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
        tail = check_start(self.path, self._f, size)
        if tail is None:
            msg = f'{self.path} ends at byte {size} without the MCAP footer (killed or cut short)'
            raise IncompleteMcapError(msg)
        self._reader: SeekingReader = make_reader(self._f, validate_crcs=True)  # type: ignore[assignment]
        try:
            summary = self._reader.get_summary()
        except (McapError, ValueError, struct.error) as err:
            msg = f'{self.path}: a corrupt summary ({err})'
            raise McapFormatError(msg) from None
        if summary is None or summary.statistics is None:
            msg = f'{self.path} has no statistics in its summary: `h4 bag recover` adds them'
            raise McapFormatError(msg)
        _op, _len, start, _offsets, crc = struct.unpack('<BQQQI', tail[:FOOTER_SIZE])
        if crc and zlib.crc32(os.pread(self._f.fileno(), size - start - 12, start)) != crc:
            msg = f'{self.path}: summary CRC mismatch (the summary is corrupt)'
            raise McapFormatError(msg)
        self.data_end = start
        self.schemas: dict[int, Schema] = summary.schemas
        self.channels: dict[int, Channel] = summary.channels
        self.chunk_indexes = summary.chunk_indexes
        self.statistics: Statistics = summary.statistics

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
        return int(self.statistics.message_count)

    def counts(self) -> dict[int, int]:
        """Messages per channel id."""
        return dict(self.statistics.channel_message_counts)

    def metadata(self, name: str) -> dict[str, str] | None:
        """The first metadata record called ``name``, or None."""
        return next(
            (dict(r.metadata) for r in self._reader.iter_metadata() if r.name == name), None
        )

    def messages(
        self, channel_ids: Iterable[int] | None = None, start: int | None = None
    ) -> Iterator[Message]:
        """Yield ``(channel id, log time, publish time, data)`` in log-time order.

        Args:
            channel_ids: only these channels (default all).
            start: only messages logged at or after this time (ns since the epoch).
        """
        wanted = self.channels if channel_ids is None else set(channel_ids)
        topics = [ch.topic for c, ch in self.channels.items() if c in wanted]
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
        messages = self.messages(channel_ids, start)
        return iter(lambda: list(islice(messages, size)), [])

    def channel_records(self, channel_ids: Iterable[int]) -> dict[int, ChannelRecords]:
        """Every message of the given channels, cut out of the chunks in bulk.

        Each chunk's CRC is checked; its message indexes give the offsets of its messages,
        gathered for each channel from all chunks at once. Messages come in file order
        (chunk by chunk, each chunk's in log-time order). A file with compressed chunks or
        none goes through :meth:`messages` (log-time order) and gives its data as lists.
        """
        wanted = list(channel_ids)
        if not self.chunk_indexes or any(ci.compression for ci in self.chunk_indexes):
            got = list(self.messages(wanted))
            logs = {c: np.array([m[1] for m in got if m[0] == c], np.uint64) for c in wanted}
            return {c: ChannelRecords(logs[c], [m[3] for m in got if m[0] == c]) for c in wanted}
        self._f.seek(0)
        data = self._f.read()
        times: dict[int, list[np.ndarray]] = {c: [] for c in wanted}
        offsets: dict[int, list[np.ndarray]] = {c: [] for c in wanted}
        for ci in self.chunk_indexes:
            if not any(c in ci.message_index_offsets for c in wanted):
                continue
            at = ci.chunk_start_offset
            (crc,) = struct.unpack_from('<I', data, at + CHUNK_HEAD - 4)
            base = at + CHUNK_HEAD + 4 + 8
            body = memoryview(data)[base : base + ci.uncompressed_size]
            if data[at] != Opcode.CHUNK or (crc and zlib.crc32(body) != crc):
                msg = f'{self.path} chunk at byte {at}: chunk CRC mismatch (the chunk is corrupt)'
                raise McapFormatError(msg)
            for cid in wanted:
                index = ci.message_index_offsets.get(cid)
                if index is not None:
                    (nbytes,) = struct.unpack_from('<I', data, index + 11)
                    pairs = np.frombuffer(data, '<u8', count=nbytes // 8, offset=index + 15)
                    times[cid].append(pairs[0::2])
                    offsets[cid].append(pairs[1::2].astype(np.int64) + base)
        return {c: _cut(self.path, data, times[c], offsets[c]) for c in wanted}


def _cut(
    path: Path, data: bytes, times: list[np.ndarray], offsets: list[np.ndarray]
) -> ChannelRecords:
    """The message records at ``offsets`` of the file: (N, L) bytes, or a list of them."""
    if not times:
        empty = np.zeros(0, dtype=np.uint64)
        return ChannelRecords(empty, np.zeros((0, 0), np.uint8), np.zeros(0, np.uint32))
    u8, log, at = np.frombuffer(data, np.uint8), np.concatenate(times), np.concatenate(offsets)
    msg = f'{path}: a message index points at no whole message record'
    if int(at.max()) + _MESSAGE_HEAD > u8.size or np.any(u8[at] != Opcode.MESSAGE):
        raise McapFormatError(msg)
    windows = np.lib.stride_tricks.sliding_window_view
    sizes = windows(u8, 8)[at + 1].copy().view('<u8').ravel().astype(np.int64) - (_MESSAGE_HEAD - 9)
    if int((at + _MESSAGE_HEAD + sizes).max()) > u8.size:
        raise McapFormatError(msg)
    sequence = windows(u8, 4)[at + 11].copy().view('<u4').ravel()
    if np.all(sizes == sizes[0]):
        return ChannelRecords(log, windows(u8, int(sizes[0]))[at + _MESSAGE_HEAD], sequence)
    first = (at + _MESSAGE_HEAD).tolist()
    datas = [data[a : a + s] for a, s in zip(first, sizes.tolist(), strict=True)]
    return ChannelRecords(log, datas, sequence)
