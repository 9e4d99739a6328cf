"""Salvaging an MCAP file cut short (a killed recorder, a full disk).

:func:`salvage` reads the file with :class:`mcap.stream_reader.StreamReader`, which yields
every complete record in order, and stops where a record is cut, corrupt or the data section
ends. The one thing the library leaves out is kept here: the complete message records at the
start of an uncompressed chunk that the end of the file cuts (their CRC cannot be checked:
the chunk's covers the bytes that are missing).
"""

from __future__ import annotations

import io
import struct
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import (
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    Schema,
)
from mcap.stream_reader import StreamReader, breakup_chunk

from h4_control.errors import McapFormatError
from h4_control.recording.mcap_reader import FOOTER_SIZE, MAGIC

__all__ = ["Salvage", "salvage"]

_RECORD = struct.Struct('<BQ')
_READERS: dict[int, Callable[[ReadDataStream], object]] = {
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
}
_CHUNK_HEAD = 9 + 8 + 8 + 8 + 4  # opcode, length, start, end, size, crc; then compression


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


def salvage(path: Path | str) -> Salvage:
    """Read every complete record of an MCAP file from its start, as far as it goes.

    Raises:
        McapFormatError: the file does not start with the MCAP magic (nothing can be read).
    """
    path = Path(path)
    size = path.stat().st_size
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    metadata: list[tuple[str, dict[str, str]]] = []
    messages: list[tuple[int, int, int, bytes]] = []
    sequences: list[int] = []
    library, chunks, partial, error, complete = '', 0, 0, None, False

    def keep(record: object) -> None:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            messages.append((record.channel_id, record.log_time, record.publish_time, record.data))
            sequences.append(record.sequence)

    with path.open('rb') as f:
        head = f.read(8)
        if head != MAGIC:
            what = (
                'is empty (0 bytes)'
                if size == 0
                else f'ends after {size} bytes, inside the MCAP magic'
                if head == MAGIC[: len(head)]
                else f'is not an MCAP file (first bytes {head!r})'
            )
            msg = f'{path} {what}: there is nothing to recover'
            raise McapFormatError(msg)
        f.seek(max(size - 8 - FOOTER_SIZE, 0))
        tail = f.read()
        complete = tail[-8:] == MAGIC and tail[0] == Opcode.FOOTER and size > 16 + FOOTER_SIZE
        valid_end = 8
        f.seek(0)
        try:
            for record in StreamReader(f, emit_chunks=True, record_size_limit=size).records:
                if isinstance(record, Header):
                    library = record.library
                elif isinstance(record, Metadata):
                    metadata.append((record.name, dict(record.metadata)))
                elif isinstance(record, Chunk):
                    for inner in breakup_chunk(record, validate_crc=True):
                        keep(inner)
                    chunks += 1
                elif isinstance(record, DataEnd | Footer):
                    valid_end = f.tell()
                    break
                elif not isinstance(record, Schema | Channel | Message | MessageIndex):
                    break  # a summary record: the data section ended without DataEnd
                else:
                    keep(record)
                valid_end = f.tell()
        except (EndOfFile, McapError, ValueError, struct.error) as err:
            f.seek(valid_end)
            rest = f.read()
            cut = len(rest) < 9 or 9 + _RECORD.unpack_from(rest)[1] > len(rest)
            if not rest:
                pass  # the file ends between two records: nothing is cut
            elif cut and len(rest) >= 9 and rest[0] == Opcode.CHUNK:
                partial, used = _cut_chunk(rest, keep)
                valid_end += used
                error = (
                    f'the file ends at byte {size} inside the chunk at byte '
                    f'{valid_end - used}; {partial} complete message(s) kept from it'
                )
            elif cut:
                error = f'the file ends at byte {size} inside a record at byte {valid_end}'
            else:
                error = f'the record at byte {valid_end} is corrupt ({err or type(err).__name__})'
    return Salvage(
        library,
        sorted(schemas.values(), key=lambda s: s.id),
        sorted(channels.values(), key=lambda c: c.id),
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


def _cut_chunk(raw: bytes, keep: Callable[[object], None]) -> tuple[int, int]:
    """Keep the complete message records of an uncompressed chunk cut short.

    Returns:
        The messages kept and the bytes of ``raw`` up to the end of the last one (0: none).
    """
    if len(raw) < _CHUNK_HEAD + 4:
        return 0, 0
    (clen,) = struct.unpack_from('<I', raw, _CHUNK_HEAD)
    pos = _CHUNK_HEAD + 4 + clen + 8
    if clen or pos > len(raw):
        return 0, 0  # compressed, or cut inside its header: nothing can be read
    kept = 0
    while pos + 9 <= len(raw):
        op, length = _RECORD.unpack_from(raw, pos)
        if pos + 9 + length > len(raw):
            break
        body = ReadDataStream(io.BytesIO(raw[pos + 9 : pos + 9 + length]))
        if op == Opcode.MESSAGE:
            keep(Message.read(body, length))
            kept += 1
        elif op in _READERS:
            keep(_READERS[op](body))
        pos += 9 + length
    return kept, pos if kept else 0
