"""Writing MCAP files through the ``mcap`` library, crash-safe and in constant memory.

:class:`McapWriter` wraps :class:`mcap.writer.Writer` (uncompressed chunks, chunk and summary
CRCs, the full summary) with what a recorder needs besides: the file is created exclusively
(a bag is never overwritten); a chunk is closed and handed to the kernel (``Writer.flush``)
at the latest ``flush_period`` after its first message, so a process killed with SIGKILL
loses at most that span; :meth:`McapWriter.close` ``fsync`` s the file. The summary's chunk
indexes (one per chunk: 40 a second at the 25 ms deadline) are kept in an anonymous file
beside the bag instead of in memory, so a long recording's memory stays flat.

A full disk: the writer keeps ``reserve`` bytes allocated beside the file (a hidden
``.<file>.reserve``, grown with the summary it will need). The first write the disk refuses
frees them and is done again, the writer is then :attr:`McapWriter.full` and its owner
closes the file at once: every message written until then is in a complete, indexed file.
"""

from __future__ import annotations

import errno
import os
import tempfile
import time
from array import array
from collections.abc import Iterator
from pathlib import Path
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


RESERVE_PER_CHUNK = 256  # bytes of summary (chunk index) a chunk needs, rounded up


class _DiskFile:
    """The stream the library writes to: unbuffered ``write`` calls on a descriptor.

    A write refused for lack of space frees the reserve (if any is left) and is done again.
    """

    def __init__(self, fd: int, reserve: Path | None) -> None:
        self.fd = fd
        self.position = 0
        self.reserve = reserve
        self.full = False  # the reserve was used: close the file now

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view:
            try:
                view = view[os.write(self.fd, view) :]
            except OSError as err:
                if err.errno != errno.ENOSPC or not self.release():
                    raise
        self.position += len(data)
        return len(data)

    def release(self) -> bool:
        """Free the reserve; False when there is none left."""
        if self.reserve is None:
            return False
        self.reserve.unlink(missing_ok=True)
        self.reserve, self.full = None, True
        return True

    def tell(self) -> int:
        return self.position

    def flush(self) -> None:
        """Nothing is buffered here: every ``write`` is a system call."""


class _Serialized:
    """A summary record already serialized: what ``Writer.finish`` writes for it."""

    __slots__ = ('raw',)

    def __init__(self, raw: bytes) -> None:
        self.raw = raw

    def write(self, builder: RecordBuilder) -> None:
        builder.write(self.raw)


class _ChunkIndexSpool:
    """The writer's list of chunk indexes, serialized into an anonymous file as they come."""

    def __init__(self, directory: Path, disk: _DiskFile) -> None:
        self._file: BinaryIO = tempfile.TemporaryFile(dir=directory, buffering=0)  # noqa: SIM115
        self._disk = disk
        self._sizes = array('I')  # 4 bytes per chunk (the record sizes vary with channels)

    def append(self, index: ChunkIndex) -> None:
        builder: Any = RecordBuilder()
        index.write(builder)
        raw = builder.end()
        try:
            self._file.write(raw)
        except OSError as err:
            if err.errno != errno.ENOSPC or not self._disk.release():
                raise
            self._file.write(raw)
        self._sizes.append(len(raw))

    def __len__(self) -> int:
        return len(self._sizes)

    def __iter__(self) -> Iterator[_Serialized]:
        self._file.seek(0)
        for size in self._sizes:
            yield _Serialized(self._file.read(size))

    def close(self) -> None:
        self._file.close()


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
        self._reserve = reserve
        spare = self.path.with_name(f'.{self.path.name}.reserve') if reserve > 0 else None
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            self._file = _DiskFile(fd, spare)
            self._spool = _ChunkIndexSpool(self.path.parent, self._file)
            if spare is not None:
                self._grow_reserve()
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
        vars(self._mcap)['_Writer__chunk_indices'] = self._spool
        self.flush_period = float(flush_period)
        self._opened = 0.0  # time.monotonic() of the open chunk's first message
        self._open: dict[int, int] = {}  # channel id -> messages in the open chunk
        self._counts: dict[int, int] = {}  # channel id -> messages handed to the kernel
        self._sequence: dict[int, int] = {}
        self._start, self._end = 2**64 - 1, 0
        self._open_times = (2**64 - 1, 0)
        self._closed = False
        self._mcap.start('ros2', library)
        for name, mapping in (metadata or {}).items():
            self._mcap.add_metadata(name, dict(mapping))

    @property
    def closed(self) -> bool:
        """The file is closed (:meth:`close` or :meth:`abort`)."""
        return self._closed

    @property
    def full(self) -> bool:
        """The disk refused a write and the reserve was used: close the file now."""
        return self._file.full

    def _grow_reserve(self) -> None:
        spare = self._file.reserve
        if spare is not None:
            with spare.open('ab') as f:
                os.posix_fallocate(
                    f.fileno(), 0, self._reserve + RESERVE_PER_CHUNK * len(self._spool)
                )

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
        cid = int(
            self._mcap.register_channel(topic, message_encoding, schema_id, dict(metadata or {}))
        )
        self._counts[cid] = 0
        self._sequence[cid] = 0
        return cid

    def add_metadata(self, name: str, mapping: Mapping[str, str]) -> None:
        """Write a metadata record (indexed in the summary)."""
        self._mcap.add_metadata(name, dict(mapping))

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
        if not datas:
            return
        if channel_id not in self._counts:
            msg = f'unknown channel id {channel_id}'
            raise RecordingError(msg)
        if sequences is None:
            first = self._sequence[channel_id] + 1
            sequences = list(range(first, first + len(datas)))
            self._sequence[channel_id] += len(datas)
        if not self._open:
            self._opened = time.monotonic()
        add = self._mcap.add_message
        for data, log, pub, seq in zip(
            datas, log_times, publish_times or log_times, sequences, strict=True
        ):
            add(channel_id, log, data, pub, seq & 0xFFFFFFFF)
        self._open[channel_id] = self._open.get(channel_id, 0) + len(datas)
        lo, hi = self._open_times
        self._open_times = (min(lo, min(log_times)), max(hi, max(log_times)))

    def time_to_flush(self, now: float | None = None) -> float | None:
        """Seconds until the open chunk is due (0 when overdue); None when none is open."""
        if not self._open or self.flush_period <= 0.0:
            return None
        now = time.monotonic() if now is None else now
        return max(self._opened + self.flush_period - now, 0.0)

    def flush_if_due(self, now: float | None = None) -> bool:
        """Write the open chunk if it is ``flush_period`` old; return whether it was written."""
        due = self.time_to_flush(now)
        if due is None or due > 0.0:
            return False
        self.flush()
        return True

    def flush(self) -> None:
        """Close the open chunk and hand everything written so far to the kernel."""
        self._mcap.flush()
        if len(self._spool) % 1024 == 1023:
            self._grow_reserve()
        for cid, n in self._open.items():
            self._counts[cid] += n
        if self._open:
            self._start = min(self._start, self._open_times[0])
            self._end = max(self._end, self._open_times[1])
        self._open.clear()
        self._open_times = (2**64 - 1, 0)

    def stats(self) -> WriterStats:
        """Messages, chunks and bytes handed to the kernel so far (not the open chunk)."""
        messages = sum(self._counts.values())
        return WriterStats(
            messages,
            len(self._spool),
            self._file.tell(),
            self._start if messages else 0,
            self._end,
        )

    def channel_counts(self) -> dict[int, int]:
        """Messages handed to the kernel so far per channel id."""
        return dict(self._counts)

    def close(self, metadata: Mapping[str, Mapping[str, str]] | None = None) -> WriterStats:
        """Write the open chunk, ``metadata`` records, the summary and the footer; fsync."""
        if self._closed:
            return self.stats()
        self.flush()
        for name, mapping in (metadata or {}).items():
            self._mcap.add_metadata(name, dict(mapping))
        self._mcap.finish()
        os.fsync(self._file.fd)
        self.abort()
        return self.stats()

    def abort(self) -> None:
        """Close the file as it is (without a summary unless :meth:`close` wrote it)."""
        if not self._closed:
            self._closed = True
            self._spool.close()
            os.close(self._file.fd)
            if self._file.reserve is not None:
                self._file.reserve.unlink(missing_ok=True)
