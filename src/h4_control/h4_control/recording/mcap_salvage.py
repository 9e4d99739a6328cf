"""Salvaging an MCAP file cut short (a killed recorder, a full disk).

:func:`salvage` reads the file with :class:`mcap.stream_reader.StreamReader`, which yields
every complete record in order, and stops where a record is cut, corrupt or the data section
ends. The one thing the library leaves out is kept here: the complete message records at the
start of an uncompressed chunk that the end of the file cuts (their CRC cannot be checked:
the chunk's covers the bytes that are missing); the library's ``breakup_chunk`` reads them.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import NamedTuple

from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from h4_control.errors import McapFormatError
from h4_control.recording.mcap_reader import CHUNK_HEAD, check_start

__all__ = ["Salvage", "salvage"]


class Salvage(NamedTuple):
    """What :func:`salvage` found in a file, complete or not."""

    schemas: list[Schema]
    channels: list[Channel]
    metadata: list[tuple[str, dict[str, str]]]
    messages: list[tuple[int, int, int, bytes]]  # channel, log time, publish time, data
    sequences: list[int]  # the MCAP sequence of each message, in the order of ``messages``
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
    records: list[object] = []
    partial, error, valid_end = 0, None, 8
    with path.open('rb') as f:
        try:
            complete = check_start(path, f, size) is not None
        except McapFormatError as err:
            raise McapFormatError(f'{err}: there is nothing to recover') from None
        try:
            for record in StreamReader(f, emit_chunks=True, record_size_limit=size).records:
                records += breakup_chunk(record, True) if isinstance(record, Chunk) else [record]
                valid_end = f.tell()
                if isinstance(record, DataEnd | Footer):
                    break
        except (EndOfFile, McapError, ValueError, struct.error) as err:
            f.seek(valid_end)
            rest = f.read()
            cut = len(rest) < 9 or 9 + struct.unpack_from('<Q', rest, 1)[0] > len(rest)
            if rest and cut and rest[0] == Opcode.CHUNK:
                kept, used = _cut_chunk(rest)
                partial = sum(isinstance(r, Message) for r in kept)
                records += kept
                valid_end += used
                error = (
                    f'the file ends at byte {size} inside the chunk at byte '
                    f'{valid_end - used}; {partial} complete message(s) kept from it'
                )
            elif rest and cut:
                error = f'the file ends at byte {size} inside a record at byte {valid_end}'
            elif rest:
                error = f'the record at byte {valid_end} is corrupt ({err or type(err).__name__})'
    messages = [r for r in records if isinstance(r, Message)]
    return Salvage(
        sorted({r.id: r for r in records if isinstance(r, Schema)}.values(), key=lambda s: s.id),
        sorted({r.id: r for r in records if isinstance(r, Channel)}.values(), key=lambda c: c.id),
        [(r.name, dict(r.metadata)) for r in records if isinstance(r, Metadata)],
        [(m.channel_id, m.log_time, m.publish_time, m.data) for m in messages],
        [m.sequence for m in messages],
        partial,
        valid_end,
        size,
        complete and error is None,
        error,
    )


def _cut_chunk(raw: bytes) -> tuple[list[object], int]:
    """The complete records at the start of an uncompressed chunk cut short.

    Returns:
        The records (read by the library) and the bytes of ``raw`` up to the end of the last
        one (0: no message in them).
    """
    compression = struct.unpack_from('<I', raw, CHUNK_HEAD)[0] if len(raw) >= CHUNK_HEAD + 4 else 1
    if compression:
        return [], 0  # compressed, or cut inside its header: nothing can be read
    start = end = CHUNK_HEAD + 4 + 8
    while end + 9 <= len(raw) and end + 9 + struct.unpack_from('<Q', raw, end + 1)[0] <= len(raw):
        end += 9 + struct.unpack_from('<Q', raw, end + 1)[0]
    chunk = Chunk('', raw[start:end], 0, 0, 0, end - start)  # compression, data, ..., size
    records: list[object] = list(breakup_chunk(chunk))
    return records, end if any(isinstance(r, Message) for r in records) else 0
