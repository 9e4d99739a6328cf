"""Writing a rosbag2 bag from a stream of serialized messages, off the caller's thread.

:class:`BagSink` is the core of the ``recorder`` node, free of ROS: the node hands it each
message as received (CDR bytes, untouched) with its receive time, and a writer thread feeds
them to rosbags' rosbag2 writer with the MCAP storage plugin. The caller only appends to a
queue, so a subscription callback never waits on the disk; :meth:`BagSink.close` drains the
queue, writes the MCAP summary and ``metadata.yaml``, and reports, per topic, how many
messages were received and how many were written.

The bag is a rosbag2 directory: ``metadata.yaml`` (format version 9) and ``<name>_0.mcap``
(the name ``ros2 bag record`` gives its first file), each topic's message definition embedded
as a ``ros2msg`` schema. :class:`TopicSelection` decides which topics of the graph to record.
"""

from __future__ import annotations

import fnmatch
import queue
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter

from h4_control.analysis.errors import BagExistsError, RecordingError

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping, Sequence

    from rosbags.interfaces import Connection, Qos
    from rosbags.rosbag2.enums import CompressionMode

__all__ = [
    "DEFAULT_TOPICS",
    "BagSink",
    "SinkReport",
    "TopicCount",
    "TopicSelection",
]

# Every topic of the h4 namespace, plus the two ROS-wide ones the controller publishes.
DEFAULT_TOPICS = ('/h4/*', '/joint_states', '/diagnostics')
_GLOB_CHARS = frozenset('*?[')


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


class _McapWriter0(McapWriter):
    """rosbags' MCAP storage, with the file named ``<bag>_0.mcap`` as rosbag2 names it."""

    def __init__(self, path: Path, compression: CompressionMode) -> None:
        super().__init__(path, compression)
        self.bio.close()  # the MCAP magic and header are written: move them to the new name
        target = path / f'{path.name}_0.mcap'
        self.path = self.path.rename(target)
        self.bio = target.open('r+b')
        self.bio.seek(0, 2)


class _Rosbag2Writer(Writer):
    """rosbags' rosbag2 writer using :class:`_McapWriter0` for MCAP."""

    STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _McapWriter0}  # noqa: RUF012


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
        custom_data: key/value strings stored in ``metadata.yaml`` (``custom_data``).

    Raises:
        BagExistsError: ``path`` exists already (a bag is never overwritten).
        RecordingError: the directory or the MCAP file cannot be created.
    """

    def __init__(self, path: Path | str, *, custom_data: Mapping[str, str] | None = None) -> None:
        self.path = Path(path)
        if self.path.exists():
            msg = (
                f'output {str(self.path)!r} exists already: a recording never overwrites a bag;'
                ' choose another output or remove it'
            )
            raise BagExistsError(msg)
        self._writer = _Rosbag2Writer(
            self.path, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP
        )
        for key, value in (custom_data or {}).items():
            self._writer.set_custom_data(key, value)
        try:
            self._writer.open()
        except WriterError as err:
            raise BagExistsError(str(err)) from None
        except OSError as err:
            msg = f'cannot create the bag {str(self.path)!r}: {err.strerror or err}'
            raise RecordingError(msg) from None
        self._opened_ns = time.time_ns()
        self._queue: queue.SimpleQueue[object] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._types: dict[str, str] = {}
        self._received: dict[str, int] = {}
        self._written: dict[str, int] = {}
        self._closed = False
        self._error: str | None = None
        self._report: SinkReport | None = None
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
            self._written[topic] = 0
            self._queue.put(_NewTopic(topic, msgtype, msgdef, type_hash, tuple(qos)))

    def put(self, topic: str, timestamp: int, data: bytes | memoryview) -> bool:
        """Queue one serialized message; never blocks on I/O.

        Args:
            topic: a topic declared with :meth:`add_topic`.
            timestamp: receive time (ns since the epoch), the bag's log time.
            data: the CDR-serialized message, as received.

        Returns:
            False when the sink is closed (the message is not counted), else True.
        """
        with self._lock:
            if self._closed:
                return False
            self._received[topic] += 1
            self._queue.put((topic, timestamp, data))
        return True

    def counts(self) -> tuple[int, int, int]:
        """Return ``(received, written, queued)`` message totals so far."""
        with self._lock:
            received = sum(self._received.values())
        written = sum(self._written.values())
        return received, written, self._queue.qsize()

    # --- closing -----------------------------------------------------------------------------
    def close(self) -> SinkReport:
        """Stop accepting messages, write every queued one, close the bag; idempotent.

        Returns:
            The per-topic counts and the first error met, if any.
        """
        with self._lock:
            if not self._closed:
                self._closed = True
                self._queue.put(_STOP)
        self._thread.join()
        if self._report is None:
            topics = tuple(
                TopicCount(t, self._types[t], self._received[t], self._written[t])
                for t in self._types
            )
            self._report = SinkReport(self.path, topics, self._error)
        return self._report

    # --- writer thread -------------------------------------------------------------------
    def _run(self) -> None:
        connections: dict[str, Connection] = {}
        writer = self._writer
        while True:
            item = self._queue.get()
            if item is _STOP:
                break
            if self._error is not None:
                continue  # keep draining; the report says what was lost
            try:
                if isinstance(item, _NewTopic):
                    connections[item.topic] = writer.add_connection(
                        item.topic,
                        item.msgtype,
                        msgdef=item.msgdef,
                        rihs01=item.type_hash,
                        offered_qos_profiles=list(item.qos),
                    )
                else:
                    topic, timestamp, data = item  # type: ignore[misc]
                    writer.write(connections[topic], timestamp, data)
                    self._written[topic] += 1
            except Exception as err:  # a full disk, a bad definition: report, do not die
                self._error = f'writing {self.path}: {type(err).__name__}: {err}'
        self._finish()

    def _finish(self) -> None:
        writer = self._writer
        if not any(self._written.values()):
            # An empty bag starts and ends when it was opened (not at the epoch's far end).
            writer.min_timestamp = writer.max_timestamp = self._opened_ns
            if writer.storage is not None:
                writer.storage.message_start_time = self._opened_ns  # type: ignore[attr-defined]
                writer.storage.message_end_time = self._opened_ns  # type: ignore[attr-defined]
        try:
            writer.close()
        except Exception as err:
            if self._error is None:
                self._error = f'closing {self.path}: {type(err).__name__}: {err}'
