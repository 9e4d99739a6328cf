"""The ``recorder`` node: records the h4 graph into a rosbag2 bag (MCAP storage).

``ros2 run h4_control recorder`` starts ``/h4/recorder``. Every 0.5 s it looks at the graph
and subscribes to each new topic that ``topics`` selects and that has a publisher. Messages
are taken raw (CDR bytes, not deserialised) and handed with their receive time (the
middleware's, ns) to a :class:`~h4_control.recording.writer.BagSink`, whose writer thread
does the disk I/O. On SIGINT or SIGTERM, or after ``max_duration``, it takes what is still
waiting in the subscriptions, writes every queued message, closes the bag and logs, per
topic, how many messages it received and wrote.

Taking: an rclpy executor dispatches one message per wake-up, at a cost far above that of a
take, and would fall behind a graph with several 1 kHz topics. The subscriptions are therefore
in a :class:`~h4_control.ros.nodes.polled.PolledGroup` (never in the executor's wait set) and a
100 Hz timer takes everything waiting on each of them and hands it to the sink as one batch
per topic; the DDS reader queues (``QOS_DEPTH``) hold what arrives in between. Each message
keeps its receive time (the bag's log time) and its send time (the MCAP publish time).

Crash safety: the sink writes a chunk at the latest ``flush_period`` (25 ms) after its first
message, so after a SIGKILL the bag lacks at most the messages of the last take period and
flush period (``h4 bag recover DIR`` then rebuilds its index and ``metadata.yaml``).

Transport check: each message's DDS publication sequence number (the publisher's count of
what it sent) is stored as its MCAP ``sequence``. For a topic with a single publisher the
recorder follows them and counts the messages that never reached it (``custom_data``
``dds_sequence_gaps``, and the closing log lines); ``custom_data``
``single_publisher_topics`` lists those topics, whose sequence numbers
:mod:`h4_control.analysis.loss` uses to tell lost messages from skipped cycles.

Parameters (read-only once started):
    output (string): bag directory to create; '' = ``bags/<UTC start, YYYYmmddTHHMMSSZ>``
        relative to the working directory. An existing directory is never overwritten.
    topics (string[]): topic names or shell patterns; relative names are under ``/h4``;
        default ``['/h4/*', '/joint_states', '/diagnostics']``.
    max_duration (double, s): stop recording after this long; 0 = until stopped.
    flush_period (double, s): longest time a received message stays in memory before its
        chunk is written to the file (default 0.025); 0 = write full chunks (1 MiB) only.

QoS: reliable (best effort if a publisher offers only that), transient-local when every
publisher is, keep-last ``QOS_DEPTH`` so that a burst of a 1 kHz topic is not dropped while
the executor is busy. The bag's ``metadata.yaml`` records each topic's offered QoS.
"""

from __future__ import annotations

import importlib
import math
import os
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy.logging
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from h4_control.errors import RecordingError, UnknownTypeError
from h4_control.recording.typestore import ensure_registered, h4_typestore, message_definition
from h4_control.recording.writer import (
    DEFAULT_FLUSH_PERIOD,
    DEFAULT_TOPICS,
    PUBLISHER_SEQUENCE_KEY,
    BagSink,
    TopicSelection,
)
from h4_control.ros import names
from h4_control.ros.nodes.polled import PolledGroup
from h4_control.ros.nodes.runner import run_node

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.topic_endpoint_info import TopicEndpointInfo

DISCOVERY_PERIOD = 0.5  # s, how often the graph is searched for new topics
TAKE_PERIOD = 0.01  # s, how often the subscriptions are emptied
PROGRESS_PERIOD = 10.0  # s, how often a progress line is logged
QOS_DEPTH = 2000  # messages a subscription holds between takes (2 s of a 1 kHz topic)


def default_output(now: datetime | None = None) -> Path:
    """Return ``bags/<UTC time, YYYYmmddTHHMMSSZ>`` (relative to the working directory)."""
    now = now or datetime.now(UTC)
    return Path('bags') / now.strftime('%Y%m%dT%H%M%SZ')


def _qos_time(duration: Any) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def offered_qos(info: TopicEndpointInfo) -> Qos:
    """Convert a publisher's QoS profile (as the graph reports it) to rosbags' record."""
    p = info.qos_profile
    return Qos(
        history=QosHistory(int(p.history)),
        depth=int(p.depth),
        reliability=QosReliability(int(p.reliability)),
        durability=QosDurability(int(p.durability)),
        deadline=_qos_time(p.deadline),
        lifespan=_qos_time(p.lifespan),
        liveliness=QosLiveliness(int(p.liveliness)),
        liveliness_lease_duration=_qos_time(p.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(p.avoid_ros_namespace_conventions),
    )


def subscription_qos(publishers: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """The QoS that matches every publisher: reliable unless one is best effort."""
    best_effort = any(
        p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers
    )
    latched = bool(publishers) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QOS_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class Recorder(Node):
    """Subscribes to the selected topics as they appear and writes them to a bag."""

    def __init__(self) -> None:
        super().__init__(names.RECORDER_NODE, namespace=names.NAMESPACE)
        output = self.declare_parameter(
            'output',
            '',
            ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING,
                read_only=True,
                description="bag directory to create; '' = bags/<UTC start time> "
                '(relative to the working directory); never overwritten',
            ),
        ).value
        topics = self.declare_parameter(
            'topics',
            list(DEFAULT_TOPICS),
            ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING_ARRAY,
                read_only=True,
                description='topic names or shell patterns (/h4/* = all under /h4); '
                'relative names are under /h4',
            ),
        ).value
        max_duration = self.declare_parameter(
            'max_duration',
            0.0,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE,
                read_only=True,
                description='stop recording after this long (s); 0 = until stopped',
            ),
        ).value
        niceness = self.declare_parameter(
            'niceness',
            10,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_INTEGER,
                read_only=True,
                description='CPU priority (nice, 0..19) of the recorder\'s own threads, '
                'which take and write: on two CPUs they yield to the drive and '
                'controller processes. The middleware\'s receive threads, started '
                'before, keep the default (a starved reader loses samples)',
            ),
        ).value
        flush_period = self.declare_parameter(
            'flush_period',
            DEFAULT_FLUSH_PERIOD,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE,
                read_only=True,
                description='longest time a received message waits in memory before it is '
                'written (s): what a SIGKILL can lose; 0 = full chunks only',
            ),
        ).value
        if not math.isfinite(flush_period) or flush_period < 0.0:
            msg = f'flush_period {flush_period} s: must be >= 0 s (0 = full chunks only)'
            raise RecordingError(msg)
        if not math.isfinite(max_duration) or max_duration < 0.0:
            msg = f'max_duration {max_duration} s: must be >= 0 s (0 = until stopped)'
            raise RecordingError(msg)
        if not 0 <= niceness <= 19:
            msg = f'niceness {niceness}: must be in 0..19'
            raise RecordingError(msg)
        os.nice(niceness)  # Linux: this thread and those it starts later, not the DDS ones
        self._selection = TopicSelection(topics, namespace=f'/{names.NAMESPACE}')
        path = Path(output) if output else default_output()

        self._typestore = h4_typestore()
        self._sink = BagSink(
            path,
            flush_period=flush_period,
            custom_data={
                'recorded_by': self.get_fully_qualified_name(),
                'topics': ' '.join(self._selection.entries),
                'start_utc': datetime.now(UTC).isoformat(timespec='seconds'),
                'flush_period': f'{flush_period:g} s',
            },
        )
        self._recorded: dict[str, Any] = {}
        # DDS publication sequence numbers of single-publisher topics: last seen, gaps.
        self._dds_last: dict[str, int] = {}
        self._dds_gaps: dict[str, int] = {}
        self._ignored: set[str] = set()
        self._closed = False
        self._take_lock = threading.Lock()
        self._polled = PolledGroup()
        self._take_group = MutuallyExclusiveCallbackGroup()
        self._graph_group = MutuallyExclusiveCallbackGroup()
        self._last_progress = time.monotonic()
        self._last_take = 0.0
        self._longest_take_gap = 0.0  # s, the longest time between two takes (starvation)
        self._queue_full: dict[str, int] = {}  # takes that found a topic's queue full

        self.get_logger().info(
            f'recording to {path}/ (MCAP): {", ".join(self._selection.entries)}'
            + (f', for {max_duration:g} s' if max_duration > 0 else ', until stopped')
        )
        self._discover_timer = self.create_timer(
            DISCOVERY_PERIOD, self._discover_cb, callback_group=self._graph_group
        )
        self._take_timer = self.create_timer(
            TAKE_PERIOD, self._take_cb, callback_group=self._take_group
        )
        if max_duration > 0.0:
            self._stop_timer = self.create_timer(
                max_duration, self._max_duration_cb, callback_group=self._graph_group
            )

    # --- discovery -------------------------------------------------------------------
    def _discover_cb(self) -> None:
        if self._closed:
            return
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._ignored:
                continue
            if not self._selection.matches(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # known only through subscribers: wait for a publisher (its QoS)
            self._subscribe(topic, types, publishers)
        self._progress()

    def _subscribe(
        self, topic: str, types: Sequence[str], publishers: Sequence[TopicEndpointInfo]
    ) -> None:
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(
                f'{topic} has several types ({", ".join(types)}): recording {msgtype} only'
            )
        try:
            ensure_registered(self._typestore, msgtype)
            msgdef, type_hash = message_definition(self._typestore, msgtype)
            msg_class = self._msg_class(msgtype)
        except (UnknownTypeError, ImportError, AttributeError, ValueError) as err:
            self._ignored.add(topic)
            self.get_logger().error(f'not recording {topic}: {err}')
            return
        same_type = [p for p in publishers if p.topic_type == msgtype] or list(publishers)
        try:
            self._sink.add_topic(
                topic, msgtype, msgdef, type_hash, [offered_qos(p) for p in same_type]
            )
        except RecordingError:  # closed meanwhile: shutting down
            return
        qos = subscription_qos(same_type)
        if len(publishers) == 1:
            self._dds_last[topic] = -1
            self._dds_gaps[topic] = 0
        self._recorded[topic] = self.create_subscription(
            msg_class, topic, _never_called, qos, raw=True, callback_group=self._polled
        )
        self.get_logger().info(
            f'recording {topic} ({msgtype}, {qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()})'
        )

    # --- taking ----------------------------------------------------------------------
    def _take_cb(self) -> None:
        with self._take_lock:
            if not self._closed:
                now = time.monotonic()
                if self._last_take:
                    self._longest_take_gap = max(self._longest_take_gap, now - self._last_take)
                self._last_take = now
                self._take_all()

    def _take_all(self) -> None:
        """Queue every message waiting on every subscription (caller holds the lock)."""
        sink = self._sink
        now = time.time_ns
        for topic, sub in list(self._recorded.items()):
            datas: list[bytes] = []
            received: list[int] = []
            sent: list[int] = []
            numbers: list[int] = []
            with sub.handle:
                take = sub.handle.take_message
                msg_type = sub.msg_type
                while (taken := take(msg_type, True)) is not None:
                    data, info = taken
                    datas.append(data)
                    received.append(info['received_timestamp'] or now())
                    sent.append(info['source_timestamp'] or received[-1])
                    numbers.append(info['publication_sequence_number'] or 0)
            if datas:
                sink.put_many(topic, datas, received, sent, numbers)
                if topic in self._dds_last:
                    self._count_gaps(topic, numbers)
                if len(datas) >= QOS_DEPTH:  # the reader queue was full: older samples dropped
                    self._queue_full[topic] = self._queue_full.get(topic, 0) + 1

    def _count_gaps(self, topic: str, numbers: list[int]) -> None:
        """Follow a single publisher's DDS sequence numbers; count the ones never received."""
        last = self._dds_last[topic]
        gaps = 0
        for n in numbers:
            if last >= 0 and n > last + 1:
                gaps += n - last - 1
            elif last >= 0 and n <= last:  # a new publisher, or numbers not kept: stop
                del self._dds_last[topic], self._dds_gaps[topic]
                return
            last = n
        self._dds_last[topic] = last
        self._dds_gaps[topic] += gaps

    @staticmethod
    def _msg_class(msgtype: str) -> type:
        """The Python class of ``pkg/msg/Name`` (its type support), imported on first use."""
        package, kind, name = msgtype.split('/')
        cls: type = getattr(importlib.import_module(f'{package}.{kind}'), name)
        return cls

    # --- progress and stopping -------------------------------------------------------
    def _progress(self) -> None:
        now = time.monotonic()
        if now - self._last_progress < PROGRESS_PERIOD:
            return
        self._last_progress = now
        received, written, queued = self._sink.counts()
        self.get_logger().info(
            f'{len(self._recorded)} topics: {received} messages received, '
            f'{written} written, {queued} queued'
        )

    def _max_duration_cb(self) -> None:
        self.get_logger().info('max_duration reached: stopping')
        self._stop_timer.cancel()
        self.context.try_shutdown()

    def close(self) -> None:
        """Stop recording: write every queued message, close the bag, log the counts."""
        with self._take_lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._take_all()  # what arrived since the last take
            except Exception as err:  # the middleware may be gone already
                rclpy.logging.get_logger(f'{self.get_logger().name}.bag').warning(
                    f'last take failed: {err}'
                )
        gaps = ' '.join(f'{t}={n}' for t, n in sorted(self._dds_gaps.items()))
        extra = {
            'longest_take_gap': f'{self._longest_take_gap * 1e3:.1f} ms',
            'message_sequence': 'DDS publication sequence number (mod 2**32)',
            PUBLISHER_SEQUENCE_KEY: ' '.join(sorted(self._dds_gaps)),
        }
        if gaps:
            extra['dds_sequence_gaps'] = gaps
        if self._queue_full:
            extra['reader_queue_full'] = ' '.join(
                f'{t}={n}' for t, n in sorted(self._queue_full.items())
            )
        report = self._sink.close(custom_data=extra)
        # The context is shut down by now: log to the console only (rosout is gone).
        log = rclpy.logging.get_logger(f'{self.get_logger().name}.bag')
        width = max((len(t.topic) for t in report.topics), default=0)
        for t in report.topics:
            gap = (
                f', {self._dds_gaps[t.topic]} never received (DDS sequence gaps)'
                if self._dds_gaps.get(t.topic)
                else ''
            )
            log.info(
                f'{t.topic:<{width}}  {t.received:>8} received  {t.written:>8} written'
                f'  ({t.msgtype}){gap}'
            )
        summary = (
            f'bag {report.path}/ closed: {report.received} messages received, '
            f'{report.written} written, {len(report.topics)} topics; longest time '
            f'between two takes {self._longest_take_gap * 1e3:.0f} ms'
        )
        if self._queue_full:
            log.warning(
                f'a reader queue ({QOS_DEPTH} messages) was full at '
                f'{sum(self._queue_full.values())} take(s): the recorder was starved '
                'of CPU and older messages were dropped'
            )
        if report.complete:
            log.info(summary)
        else:
            log.error(summary + (f'; {report.error}' if report.error else '; messages lost'))


def _never_called(_msg: object) -> None:
    """Callback of the polled subscriptions (no executor runs it)."""


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control recorder``."""
    return run_node(Recorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
