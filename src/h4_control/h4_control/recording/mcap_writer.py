"""Writing MCAP files through the ``mcap`` library, crash-safe and in constant memory.

:class:`McapWriter` wraps :class:`mcap.writer.Writer` (uncompressed chunks, chunk and summary
CRCs, the full summary) with what a recorder needs besides: the file is created exclusively
(a bag is never overwritten); a chunk is closed and handed to the kernel (``Writer.flush``)
at the latest ``flush_period`` after its first message, so a process killed with SIGKILL
loses at most that span; :meth:`McapWriter.close` ``fsync`` s the file. The summary's chunk
indexes (one per chunk: 40 a second at the 25 ms deadline) are kept in an anonymous file
beside the bag instead of in memory, so a long recording's memory stays flat. The counts and
times of :meth:`McapWriter.stats` are the library's own statistics, as of the last flush.

A full disk: the chunk indexes' file is allocated ``reserve`` bytes ahead (grown with the
summary the file will need). A write the disk refuses frees them and is done again; that, or
a refused growth, makes the writer :attr:`McapWriter.full`, and its owner closes the file at
once: every message written until then is in a complete, indexed file.
"""

from __future__ import annotations

import errno
import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace
from typing import TYPE_CHECKING, Any, BinaryIO, NamedTuple

from mcap.data_stream import RecordBuilder
from mcap.writer import CompressionType, Writer

from h4_control.errors import RecordingError

if TYPE_CHECKING:
    from collections.abc import Mapping

    from mcap.records import ChunkIndex

__all__ = ["McapWriter", "WriterStats"]


class WriterStats(NamedTuple):
    """What a :class:`McapWriter` has handed to the kernel so far."""

    messages: int
    chunks: int
    bytes_written: int
    message_start_time: int  # ns, 0 when no message
    message_end_time: int  # ns


class _Disk:
    """The stream the library writes to, and its list of chunk indexes, kept on disk.

    The stream makes unbuffered ``write`` calls on the new file. The chunk indexes go
    serialized into an anonymous file beside it, allocated ``reserve`` bytes ahead: a write
    refused for lack of space, to either file, frees them (once) and is done again.
    """

    def __init__(self, path: Path, reserve: int) -> None:
        self.file = path.open('xb', buffering=0)
        self._spool = tempfile.TemporaryFile(dir=path.parent, buffering=0)  # noqa: SIM115
        # full: the reserve was used, or could not grow: close now
        self.reserve, self.full = reserve, False
        self.position = self.chunks = 0
        self.grow_reserve()

    def write(self, data: bytes | memoryview, to: BinaryIO | None = None) -> None:
        view = memoryview(data)
        while view:
            try:
                view = view[(to or self.file).write(view) :]
            except OSError as err:
                if err.errno != errno.ENOSPC or not self.reserve:
                    raise
                self._spool.truncate(self._spool.tell())  # the reserve: allocated, never written
                self.reserve, self.full = 0, True
        self.position += 0 if to else len(data)

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        """Nothing is buffered here: every ``write`` is a system call."""

    def grow_reserve(self) -> None:
        """Allocate ``reserve`` bytes, and as many as the chunk indexes hold, past their end.

        A disk too full to grow it is full: the owner closes the file now, on the reserve
        allocated so far (a write refused from then on frees it).
        """
        if self.reserve and not self.full:
            at = self._spool.tell()  # the summary will need about as many bytes as they hold
            try:
                os.posix_fallocate(self._spool.fileno(), at, self.reserve + at)
            except OSError as err:
                if err.errno != errno.ENOSPC:
                    raise
                self.full = True

    def append(self, index: ChunkIndex) -> None:
        """Keep a chunk index (``Writer`` appends each chunk's to its list of them)."""
        builder: Any = RecordBuilder()
        index.write(builder)
        self.write(builder.end(), self._spool)
        self.chunks += 1

    def __iter__(self) -> Iterator[SimpleNamespace]:
        """What ``Writer.finish`` writes for the chunk indexes: one item, all of them."""
        raw = os.pread(self._spool.fileno(), self._spool.tell(), 0)
        yield SimpleNamespace(write=lambda builder: builder.write(raw))

    def close(self) -> None:
        self._spool.close()
        self.file.close()


class McapWriter:
    """An indexed MCAP file written incrementally by one thread (not thread-safe).

    Args:
        path: the file to create (never overwritten).
        library: the writer's name for the MCAP header.
        chunk_size: bytes of messages after which a chunk is closed at once.
        flush_period: longest time a message waits in the open chunk (s); 0 or less: chunks
            close on size and on :meth:`flush` only.
        metadata: name -> key/value strings, written as metadata records right after the
            header (a killed recording keeps them).
        reserve: bytes kept allocated for closing the file on a full disk (0 = none).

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
        reserve: int = 0,
    ) -> None:
        self.path = Path(path)
        try:
            self._file = _Disk(self.path, reserve)
        except OSError as err:
            msg = f'cannot create {self.path}: {err.strerror or err}'
            raise RecordingError(msg) from None
        self._mcap: Any = Writer(  # the library is untyped: Any
            self._file,  # type: ignore[arg-type]
            chunk_size=chunk_size,
            compression=CompressionType.NONE,
            enable_crcs=True,
        )
        # The summary's chunk indexes, kept on disk: the list Writer.finish iterates (mcap 1.6).
        vars(self._mcap)['_Writer__chunk_indices'] = self._file
        self._statistics = vars(self._mcap)['_Writer__statistics']  # the summary's, kept live
        self.flush_period = float(flush_period)
        self._opened: float | None = None  # time.monotonic() of the open chunk's first message
        self._flushed = WriterStats(0, 0, 0, 0, 0)
        self._counts: dict[int, int] = {}  # channel id -> messages handed to the kernel
        self._channels = vars(self._mcap)['_Writer__channels']
        self.closed = False  # the file is closed (close or abort)
        self._mcap.start('ros2', library)
        for name, mapping in (metadata or {}).items():
            self._mcap.add_metadata(name, dict(mapping))

    @property
    def full(self) -> bool:
        """The disk refused a write and the reserve was used: close the file now."""
        return self._file.full

    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Declare a message type; return its schema id (1, 2, ...)."""
        return int(self._mcap.register_schema(name, encoding, data))

    def add_channel(
        self,
        schema_id: int,
        topic: str,
        message_encoding: str = 'cdr',
        metadata: Mapping[str, str] | None = None,
    ) -> int:
        """Declare a topic; return its channel id (1, 2, ...)."""
        return int(
            self._mcap.register_channel(topic, message_encoding, schema_id, dict(metadata or {}))
        )

    def write(
        self, channel_id: int, log_time: int, data: bytes, publish_time: int | None = None
    ) -> None:
        """Add one message (see :meth:`write_many`)."""
        self.write_many(
            channel_id, [data], [log_time], [log_time if publish_time is None else publish_time]
        )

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
            publish_times: their send times; default ``log_times``.
            sequences: their MCAP sequence numbers (stored modulo 2**32); default the
                channel's running count (1, 2, ...).
        """
        if channel_id not in self._channels:
            msg = f'unknown channel id {channel_id}'
            raise RecordingError(msg)
        first = self._statistics.channel_message_counts.get(channel_id, 0) + 1
        sequences = sequences or list(range(first, first + len(datas)))
        self._opened = self._opened or time.monotonic()  # the open chunk's first message
        for data, log, pub, seq in zip(
            datas, log_times, publish_times or log_times, sequences, strict=True
        ):
            self._mcap.add_message(channel_id, log, data, pub, seq & 0xFFFFFFFF)

    def time_to_flush(self, now: float | None = None) -> float | None:
        """Seconds until the open chunk is due (0 when overdue); None when none is open."""
        if self._opened is None or self.flush_period <= 0.0:
            return None
        now = time.monotonic() if now is None else now
        return max(self._opened + self.flush_period - now, 0.0)

    def flush_if_due(self, now: float | None = None) -> bool:
        """Write the open chunk if it is ``flush_period`` old; return whether it was written."""
        due = self.time_to_flush(now) == 0.0
        if due:
            self.flush()
        return due

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the kernel."""
        self._mcap.flush()
        self._file.grow_reserve()
        s = self._statistics
        self._flushed = WriterStats(
            s.message_count, self._file.chunks, 0, s.message_start_time, s.message_end_time
        )
        self._counts = dict(s.channel_message_counts)
        self._opened = None

    def stats(self) -> WriterStats:
        """Messages, chunks and bytes handed to the kernel so far (not the open chunk)."""
        return self._flushed._replace(bytes_written=self._file.position)

    def channel_counts(self) -> dict[int, int]:
        """Messages handed to the kernel so far per channel id."""
        return {cid: self._counts.get(cid, 0) for cid in self._channels}

    def close(self, metadata: Mapping[str, Mapping[str, str]] | None = None) -> WriterStats:
        """Write the open chunk, ``metadata`` records, the summary and the footer; fsync."""
        if not self.closed:
            self.flush()
            for name, mapping in (metadata or {}).items():
                self._mcap.add_metadata(name, dict(mapping))
            self._mcap.finish()
            os.fsync(self._file.file.fileno())
            self.abort()
        return self.stats()

    def abort(self) -> None:
        """Close the file as it is (without a summary unless :meth:`close` wrote it)."""
        self.closed = True
        self._file.close()
