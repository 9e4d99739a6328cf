"""Writing a rosbag2 bag from a stream of serialized messages, off the caller's thread.

:class:`BagSink` is the core of the ``recorder`` node, free of ROS: the caller appends each
message (CDR bytes, receive and send times) to a queue, a writer thread writes the MCAP file,
and :meth:`BagSink.close` writes the summary and ``metadata.yaml`` and reports the counts per
topic. :class:`TopicSelection` decides which topics to record. Crash safety and the bag's
layout: ``doc/recording.md`` (The bag sink).
"""

from __future__ import annotations

import fnmatch
import queue
import threading
import time
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from h4_control.errors import BagExistsError, RecordingError
from h4_control.recording.mcap_writer import McapWriter
from h4_control.recording.metadata import (
    BagInfo,
    FileInfo,
    TopicInfo,
    qos_yaml,
    ros_distro,
    serialized_metadata,
    write_metadata,
)

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence

    from rosbags.interfaces import Qos

__all__ = [
    "CUSTOM_DATA_RECORD",
    "DEFAULT_FLUSH_PERIOD",
    "DEFAULT_TOPICS",
    "PUBLISHER_SEQUENCE_KEY",
    "BagSink",
    "SinkReport",
    "TopicCount",
    "TopicSelection",
]

# Every topic of the h4 namespace, plus the two ROS-wide ones the controller publishes.
DEFAULT_TOPICS = ('/h4/*', '/joint_states', '/diagnostics')
_GLOB_CHARS = frozenset('*?[')
DEFAULT_FLUSH_PERIOD = 0.025  # s, longest time a received message waits before it is on disk
CHUNK_SIZE = 1 << 20  # bytes of messages after which a chunk is written at once
CUSTOM_DATA_RECORD = 'h4_custom_data'  # MCAP metadata record holding the bag's custom_data
DISK_RESERVE = 2 << 20  # bytes kept free to close the bag on a full disk (summary, metadata)
# custom_data key: the topics (space-separated) whose MCAP message sequence numbers are their
# single publisher's own count (DDS publication sequence numbers), as the recorder stores them.
PUBLISHER_SEQUENCE_KEY = 'single_publisher_topics'


def writer_name() -> str:
    """The writing library, as ``custom_data`` names it (``h4_control <version>``)."""
    try:
        return f'h4_control {version("h4_control")}'
    except PackageNotFoundError:
        return 'h4_control (source tree)'


class TopicSelection:
    """Which topics to record: exact names and shell-style patterns (``/h4/*``).

    Entries that do not start with ``/`` are relative to ``namespace``. ``*`` matches across
    ``/`` (``/h4/*`` is every topic under ``/h4``). Hidden topics (a name part starting with
    ``_``) are recorded only when named exactly.

    >>> sel = TopicSelection(['/h4/*', '/joint_states'])
    >>> sel.matches('/h4/drive/encoders'), sel.matches('/joint_states'), sel.matches('/rosout')
    (True, True, False)
    >>> TopicSelection(['state']).matches('/h4/state')
    True
    """

    def __init__(self, entries: Iterable[str], namespace: str = '/h4') -> None:
        """Validate and normalise the entries.

        Raises:
            RecordingError: for an empty selection, an empty entry or one with whitespace.
        """
        names: list[str] = []
        for entry in entries:
            if not isinstance(entry, str) or not entry.strip() or any(c.isspace() for c in entry):
                msg = f'topics entry {entry!r} is not a topic name or pattern'
                raise RecordingError(msg)
            names.append(entry if entry.startswith('/') else f'{namespace.rstrip("/")}/{entry}')
        if not names:
            msg = 'topics is empty: name at least one topic or pattern (e.g. /h4/*)'
            raise RecordingError(msg)
        self.entries: tuple[str, ...] = tuple(names)
        self._exact = frozenset(n for n in names if not _GLOB_CHARS & set(n))
        self._patterns = tuple(n for n in names if _GLOB_CHARS & set(n))

    def matches(self, topic: str) -> bool:
        """Whether ``topic`` (an absolute name) is selected."""
        if topic in self._exact:
            return True
        if any(part.startswith('_') for part in topic.split('/')):
            return False
        return any(fnmatch.fnmatchcase(topic, p) for p in self._patterns)


class TopicCount(NamedTuple):
    """Messages of one topic: received from the graph and written to the bag."""

    topic: str
    msgtype: str
    received: int
    written: int


class SinkReport(NamedTuple):
    """The outcome of a recording, as :meth:`BagSink.close` returns it."""

    path: Path  # the bag directory
    topics: tuple[TopicCount, ...]
    error: str | None  # the first write error, None when every message was written
    bytes_written: int = 0  # size of the MCAP file
    chunks: int = 0  # chunks written

    @property
    def received(self) -> int:
        """Messages received, all topics."""
        return sum(t.received for t in self.topics)

    @property
    def written(self) -> int:
        """Messages written, all topics."""
        return sum(t.written for t in self.topics)

    @property
    def complete(self) -> bool:
        """Whether every message received was written and the bag closed without error."""
        return self.error is None and all(t.received == t.written for t in self.topics)


class _NewTopic(NamedTuple):
    topic: str
    msgtype: str
    msgdef: str
    type_hash: str
    qos: tuple[Qos, ...]


_STOP = object()


class BagSink:
    """A rosbag2 (MCAP) bag fed through a queue and written by a thread of its own.

    Thread-safe: :meth:`add_topic` and :meth:`put` may be called from any thread.

    Args:
        path: the bag directory to create (its parents are created too).
        custom_data: key/value strings stored in ``metadata.yaml`` (``custom_data``), with
            ``writer`` (the library) added.
        flush_period: longest time a message waits in memory before its chunk is written
            (s); 0 = chunks are written when full (``CHUNK_SIZE``) and at the end only.
        chunk_size: bytes of messages after which a chunk is written at once.

    Raises:
        BagExistsError: ``path`` exists already (a bag is never overwritten).
        RecordingError: the directory or the MCAP file cannot be created, or a bad argument.
    """

    def __init__(
        self,
        path: Path | str,
        *,
        custom_data: Mapping[str, str] | None = None,
        flush_period: float = DEFAULT_FLUSH_PERIOD,
        chunk_size: int = CHUNK_SIZE,
    ) -> None:
        self.path = Path(path)
        if not flush_period >= 0.0:
            msg = f'flush_period {flush_period} s: must be >= 0 s (0 = only when chunks fill)'
            raise RecordingError(msg)
        if self.path.exists():
            msg = (
                f'output {str(self.path)!r} exists already: a recording never overwrites a bag;'
                ' choose another output or remove it'
            )
            raise BagExistsError(msg)
        self.custom_data = {**(custom_data or {}), 'writer': writer_name()}
        self.file_name = f'{self.path.name}_0.mcap'
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            msg = f'output {str(self.path)!r} exists already: a recording never overwrites a bag'
            raise BagExistsError(msg) from None
        except OSError as err:
            msg = f'cannot create the bag {str(self.path)!r}: {err.strerror or err}'
            raise RecordingError(msg) from None
        self._writer = McapWriter(
            self.path / self.file_name,
            library=writer_name(),
            chunk_size=chunk_size,
            flush_period=flush_period,
            metadata={CUSTOM_DATA_RECORD: self.custom_data},
            reserve=DISK_RESERVE,
        )
        self._opened_ns = time.time_ns()
        self._queue: queue.SimpleQueue[object] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._types: dict[str, str] = {}
        self._received: dict[str, int] = {}
        self._topics: dict[str, _NewTopic] = {}
        self._channels: dict[str, int] = {}  # topic -> MCAP channel id (writer thread)
        self._closed = False
        self._error: str | None = None
        self._report: SinkReport | None = None
        self._extra: dict[str, str] = {}
        self._full = False  # closed early on a full disk
        self._thread = threading.Thread(target=self._run, name='h4-bag-writer', daemon=True)
        self._thread.start()

    # --- producer side (any thread) --------------------------------------------------------
    def add_topic(
        self,
        topic: str,
        msgtype: str,
        msgdef: str,
        type_hash: str,
        qos: Sequence[Qos] = (),
    ) -> None:
        """Declare a topic before its first message.

        Args:
            topic: absolute topic name.
            msgtype: ``pkg/msg/Name``.
            msgdef: ``ros2msg`` definition text (see :func:`~.typestore.message_definition`).
            type_hash: RIHS01 hash of the type.
            qos: the QoS profiles its publishers offer (stored in the metadata).

        Raises:
            RecordingError: the topic is already declared or the sink is closed.
        """
        with self._lock:
            if self._closed:
                msg = f'cannot add {topic}: the bag {self.path} is closed'
                raise RecordingError(msg)
            if topic in self._types:
                msg = f'topic {topic} is already recorded (as {self._types[topic]})'
                raise RecordingError(msg)
            self._types[topic] = msgtype
            self._received[topic] = 0
            item = _NewTopic(topic, msgtype, msgdef, type_hash, tuple(qos))
            self._topics[topic] = item
            self._queue.put(item)

    def put(self, topic: str, timestamp: int, data: bytes, publish_time: int | None = None) -> bool:
        """Queue one serialized message; never blocks on I/O.

        Args:
            topic: a topic declared with :meth:`add_topic`.
            timestamp: receive time (ns since the epoch), the bag's log time.
            data: the CDR-serialized message, as received.
            publish_time: send time (ns since the epoch), the MCAP publish time; default
                ``timestamp``.

        Returns:
            False when the sink is closed (the message is not counted), else True.
        """
        return self.put_many(
            topic, [data], [timestamp], None if publish_time is None else [publish_time]
        )

    def put_many(
        self,
        topic: str,
        datas: list[bytes],
        timestamps: list[int],
        publish_times: list[int] | None = None,
        sequences: list[int] | None = None,
    ) -> bool:
        """Queue messages of one topic, in the order received; never blocks on I/O.

        Args:
            topic: a topic declared with :meth:`add_topic`.
            datas: the CDR-serialized messages, as received.
            timestamps: their receive times (ns since the epoch), the bag's log times.
            publish_times: their send times (ns since the epoch); default ``timestamps``.
            sequences: the publisher's sequence numbers (DDS publication sequence numbers),
                stored as the MCAP message sequence; default the bag's own count.

        Returns:
            False when the sink is closed (the messages are not counted), else True.
        """
        with self._lock:
            if self._closed:
                return False
            self._received[topic] += len(datas)
            if not self._full:
                self._queue.put((topic, datas, timestamps, publish_times, sequences))
        return True

    def counts(self) -> tuple[int, int, int]:
        """Return ``(received, written, queued)`` message totals so far."""
        with self._lock:
            received = sum(self._received.values())
        return received, self._writer.stats().messages, self._queue.qsize()

    # --- closing -----------------------------------------------------------------------------
    def close(self, custom_data: Mapping[str, str] | None = None) -> SinkReport:
        """Stop accepting messages, write every queued one, close the bag; idempotent.

        Args:
            custom_data: more ``custom_data`` entries for ``metadata.yaml`` (e.g. counts the
                caller only knows at the end).

        Returns:
            The per-topic counts and the first error met, if any.
        """
        with self._lock:
            if not self._closed:
                self._closed = True
                self._extra = dict(custom_data or {})
                self._queue.put(_STOP)
        self._thread.join()
        if self._report is None:
            written = self._written_counts()
            topics = tuple(
                TopicCount(t, self._types[t], self._received[t], written.get(t, 0))
                for t in self._types
            )
            stats = self._writer.stats()
            self._report = SinkReport(
                self.path, topics, self._error, stats.bytes_written, stats.chunks
            )
        return self._report

    # --- writer thread -------------------------------------------------------------------
    def _written_counts(self) -> dict[str, int]:
        counts = self._writer.channel_counts()
        return {t: counts.get(cid, 0) for t, cid in self._channels.items()}

    def _run(self) -> None:
        writer = self._writer
        get = self._queue.get
        channels = self._channels
        schemas: dict[str, int] = {}
        while True:
            wait = writer.time_to_flush()
            try:
                item = get() if wait is None else get(timeout=wait)
            except queue.Empty:
                self._flush_if_due()
                continue
            if item is _STOP:
                break
            if writer.closed:
                continue  # closed on a full disk: the report counts what was not written
            if self._error is not None:
                continue  # keep draining; the report says what was lost
            try:
                if type(item) is tuple:
                    topic, datas, timestamps, publish_times, sequences = item
                    writer.write_many(channels[topic], datas, timestamps, publish_times, sequences)
                elif isinstance(item, _NewTopic):
                    sid = schemas.get(item.msgtype)
                    if sid is None:
                        sid = schemas[item.msgtype] = writer.add_schema(
                            item.msgtype, 'ros2msg', item.msgdef.encode()
                        )
                    channels[item.topic] = writer.add_channel(
                        sid,
                        item.topic,
                        'cdr',
                        {
                            'offered_qos_profiles': qos_yaml(item.qos),
                            'topic_type_hash': item.type_hash,
                        },
                    )
                writer.flush_if_due()
            except Exception as err:  # a bad definition, a disk error: report, do not die
                self._error = f'writing {self.path}: {type(err).__name__}: {err}'
            if writer.full and self._error is None:
                self._error = self._disk_full()
        self._finish()

    def _disk_full(self) -> str:
        """Close the bag at once on a full disk, with every message written until then."""
        self._full = True  # put_many counts what comes next, as received and not written
        self._finish()
        if self._error is not None:  # _finish could not close it whole: say so, and why
            return (
                f'the disk of {self.path} is full, and the bag could not be closed whole '
                f'({self._error}); `h4 bag recover {self.path}` rebuilds what was written'
            )
        return (
            f'the disk of {self.path} is full: the bag was closed with the '
            f'{self._writer.stats().messages} messages written until then'
        )

    def _flush_if_due(self) -> None:
        if self._error is not None:
            return
        try:
            self._writer.flush_if_due()
        except Exception as err:
            self._error = f'writing {self.path}: {type(err).__name__}: {err}'
        if self._writer.full and self._error is None:
            self._error = self._disk_full()

    @property
    def error(self) -> str | None:
        """The first write error (a full disk closes the bag), None while all is written."""
        return self._error

    def bag_info(self) -> BagInfo:
        """The ``metadata.yaml`` content of what is written so far."""
        stats = self._writer.stats()
        written = self._written_counts()
        if stats.messages:
            start, duration = (
                stats.message_start_time,
                stats.message_end_time - stats.message_start_time,
            )
        else:  # an empty bag starts and ends when it was opened (not at the epoch)
            start, duration = self._opened_ns, 0
        topics = tuple(
            TopicInfo(t.topic, t.msgtype, 'cdr', t.qos, t.type_hash, written.get(t.topic, 0))
            for t in self._topics.values()
            if t.topic in self._channels
        )
        return BagInfo(
            storage_identifier='mcap',
            relative_file_paths=(self.file_name,),
            starting_time=start,
            duration=duration,
            message_count=stats.messages,
            topics=topics,
            files=(FileInfo(self.file_name, start, duration, stats.messages),),
            custom_data={**self.custom_data, **self._extra},
            ros_distro=ros_distro(),
        )

    def _finish(self) -> None:
        writer = self._writer
        if writer.closed:
            return
        try:
            writer.flush()
            info = self.bag_info()
            writer.close(metadata={'rosbag2': serialized_metadata(info)})
            write_metadata(self.path, self.bag_info())
        except Exception as err:
            if self._error is None:
                self._error = f'closing {self.path}: {type(err).__name__}: {err}'
            writer.abort()
