"""The ``recorder`` node: records the h4 graph into rosbag2 bags (MCAP storage).

``ros2 run h4_control recorder`` starts ``/h4/recorder`` (:class:`Recorder`): it subscribes
to each topic that ``topics`` selects, takes the messages raw in a SCHED_FIFO thread of its
own and hands them to a :class:`~h4_control.recording.writer.BagSink`; the services
``~/start``, ``~/stop`` and ``~/status`` open and close one bag at a time. Taking, crash
safety, the transport check, the parameters and the QoS:
``doc/recording.md`` (The recorder node).
"""

from __future__ import annotations

import importlib
import math
import os
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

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
from std_srvs.srv import Trigger

from h4_control.errors import RecordingError, UnknownTypeError
from h4_control.realtime.os_setup import set_fifo_priority, set_thread_os_name
from h4_control.realtime.process_threads import raise_threads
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
from h4_interfaces.srv import StartRecording

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.topic_endpoint_info import TopicEndpointInfo

DISCOVERY_PERIOD = 0.5  # s, how often the graph is searched for new topics
TAKE_PERIOD = 0.01  # s, how often the subscriptions are emptied
PROGRESS_PERIOD = 10.0  # s, how often a progress line is logged
QOS_DEPTH = 2000  # messages a subscription holds between takes (2 s of a 1 kHz topic)
LATE_TAKE = 0.02  # s between two takes (twice the period) counted as a late take
RT_PRIORITY = 20  # SCHED_FIFO of the take thread: below the loops (drive 60, controller 50)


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


class _Bag:
    """One bag being recorded: its sink and what the takes learn about its topics."""

    def __init__(self, sink: BagSink) -> None:
        self.sink = sink
        self.started = time.monotonic()
        # DDS publication sequence numbers of single-publisher topics: last seen, gaps.
        self.dds_last: dict[str, int] = {}
        self.dds_gaps: dict[str, int] = {}
        self.queue_full: dict[str, int] = {}  # takes that found a topic's queue full
        self.longest_take_gap = 0.0  # s, the longest time between two takes (starvation)
        self.late_takes = 0  # takes more than LATE_TAKE after the one before
        self.longest_parts = (0.0, 0.0, 0.0)  # s: woken late, waited for the lock, took


class _Topic(NamedTuple):
    msgtype: str
    msgdef: str
    type_hash: str
    qos: tuple[Qos, ...]
    single_publisher: bool


def bag_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a new bag under the bags directory, or None when it can.

    >>> bag_name_problem('run1') is None, bag_name_problem('a/b'), bag_name_problem('..')
    (True, "bag name 'a/b': a name, not a path (no '/')", "bag name '..': not '.' or '..'")
    """
    if '/' in name or '\\' in name:
        return f"bag name {name!r}: a name, not a path (no '/')"
    if name in ('.', '..') or '..' in name:
        return f"bag name {name!r}: not '.' or '..'"
    if name.startswith(('.', '-')) or any(not c.isprintable() or c.isspace() for c in name):
        return f'bag name {name!r}: letters, digits and _-+=,@ (not starting with . or -)'
    return None


class Recorder(Node):
    """Subscribes to the selected topics as they appear and writes them to bags."""

    def __init__(self) -> None:
        super().__init__(names.RECORDER_NODE, namespace=names.NAMESPACE)
        p = self._declare_parameters()
        self._selection = TopicSelection(p['topics'], namespace=f'/{names.NAMESPACE}')
        self._flush_period = float(p['flush_period'])
        self._rt_priority = int(p['rt_priority'])
        self._bags_dir = Path(p['bags_dir'])
        if self._rt_priority == 0:
            os.nice(p['niceness'])  # this thread and those it starts later, not the DDS ones
        self._typestore = h4_typestore()
        self._recorded: dict[str, Any] = {}
        self._topics: dict[str, _Topic] = {}
        self._ignored: set[str] = set()
        self._bag: _Bag | None = None
        self._last_closed = 'no bag recorded yet'
        self._closed = False
        self._take_lock = threading.Lock()  # the subscriptions and the bag
        self._control_lock = threading.Lock()  # start/stop, one at a time
        self._polled = PolledGroup()
        self._graph_group = MutuallyExclusiveCallbackGroup()
        self._service_group = MutuallyExclusiveCallbackGroup()
        self._last_progress = time.monotonic()
        self._priorities = ''
        if not p['idle']:
            output = Path(p['output']) if p['output'] else default_output()
            self._start(output)
        else:
            self.get_logger().info(
                f'idle: {names.absolute(names.RECORDER_NODE)}/start NAME records to '
                f'{self._bags_dir}/NAME/'
            )
        self.create_service(
            StartRecording, '~/start', self._start_cb, callback_group=self._service_group
        )
        self.create_service(Trigger, '~/stop', self._stop_cb, callback_group=self._service_group)
        self.create_service(
            Trigger, '~/status', self._status_cb, callback_group=self._service_group
        )
        self._discover_timer = self.create_timer(
            DISCOVERY_PERIOD, self._discover_cb, callback_group=self._graph_group
        )
        self._stop_taking = threading.Event()
        self._taker = threading.Thread(target=self._take_loop, name='h4-rec-take', daemon=True)
        self._taker.start()
        if p['max_duration'] > 0.0:
            self._stop_timer = self.create_timer(
                p['max_duration'], self._max_duration_cb, callback_group=self._graph_group
            )

    def _declare_parameters(self) -> dict[str, Any]:
        def declare(name: str, default: Any, kind: int, text: str) -> Any:
            descriptor = ParameterDescriptor(type=kind, read_only=True, description=text)
            return self.declare_parameter(name, default, descriptor).value

        string, double, integer = (
            ParameterType.PARAMETER_STRING,
            ParameterType.PARAMETER_DOUBLE,
            ParameterType.PARAMETER_INTEGER,
        )
        p = {
            'output': declare(
                'output',
                '',
                string,
                "the first bag directory to create; '' = bags/<UTC start time> (relative to "
                'the working directory); never overwritten',
            ),
            'topics': declare(
                'topics',
                list(DEFAULT_TOPICS),
                ParameterType.PARAMETER_STRING_ARRAY,
                'topic names or shell patterns (/h4/* = all under /h4); relative names are '
                'under /h4',
            ),
            'max_duration': declare(
                'max_duration', 0.0, double, 'stop recording after this long (s); 0 = until stopped'
            ),
            'niceness': declare(
                'niceness',
                10,
                integer,
                "CPU priority (nice, 0..19) of the recorder's threads when rt_priority is 0",
            ),
            'rt_priority': declare(
                'rt_priority',
                RT_PRIORITY,
                integer,
                'SCHED_FIFO priority of the take thread and of the middleware threads (the '
                'loops run above it); every other thread of the recorder runs at SCHED_FIFO 1 '
                '(0 = none: the default policy at the niceness)',
            ),
            'flush_period': declare(
                'flush_period',
                DEFAULT_FLUSH_PERIOD,
                double,
                'longest time a received message waits in memory before it is written (s): '
                'what a SIGKILL can lose; 0 = full chunks only',
            ),
            'idle': declare(
                'idle',
                False,
                ParameterType.PARAMETER_BOOL,
                'start without a bag: record when ~/start is called',
            ),
            'bags_dir': declare(
                'bags_dir', 'bags', string, 'where ~/start NAME creates the bag NAME'
            ),
        }
        if not math.isfinite(p['flush_period']) or p['flush_period'] < 0.0:
            msg = f'flush_period {p["flush_period"]} s: must be >= 0 s (0 = full chunks only)'
            raise RecordingError(msg)
        if not math.isfinite(p['max_duration']) or p['max_duration'] < 0.0:
            msg = f'max_duration {p["max_duration"]} s: must be >= 0 s (0 = until stopped)'
            raise RecordingError(msg)
        if not 0 <= p['niceness'] <= 19:
            msg = f'niceness {p["niceness"]}: must be in 0..19'
            raise RecordingError(msg)
        if not 0 <= p['rt_priority'] <= 98:
            msg = f'rt_priority {p["rt_priority"]}: must be in 0..98 (0 = none)'
            raise RecordingError(msg)
        return p

    # --- bags ------------------------------------------------------------------------
    def _start(self, path: Path) -> str:
        """Open a new bag at ``path`` and record every known topic into it; say so.

        Raises:
            RecordingError: a bag is being recorded, or this one cannot be created.
        """
        if self._bag is not None:
            msg = (
                f'already recording to {self._bag.sink.path}/: stop it first '
                '(h4 record stop), then start the next bag'
            )
            raise RecordingError(msg)
        sink = BagSink(
            path,
            flush_period=self._flush_period,
            custom_data={
                'recorded_by': self.get_fully_qualified_name(),
                'topics': ' '.join(self._selection.entries),
                'start_utc': datetime.now(UTC).isoformat(timespec='seconds'),
                'flush_period': f'{self._flush_period:g} s',
            },
        )
        bag = _Bag(sink)
        for topic, t in self._topics.items():
            self._add_to(bag, topic, t)
        with self._take_lock:
            self._take_all()  # what arrived before the start is not in the bag
            self._bag = bag
        text = f'recording to {path}/ (MCAP): {", ".join(self._selection.entries)}'
        self.get_logger().info(text)
        return text

    @staticmethod
    def _add_to(bag: _Bag, topic: str, t: _Topic) -> None:
        bag.sink.add_topic(topic, t.msgtype, t.msgdef, t.type_hash, t.qos)
        if t.single_publisher:
            bag.dds_last[topic] = -1
            bag.dds_gaps[topic] = 0

    def _stop(self, reason: str = '') -> str:
        """Close the bag being recorded (every message taken until now); say what it holds."""
        with self._take_lock:
            bag = self._bag
            if bag is None:
                return ''
            try:
                self._take_all()  # what arrived since the last take
            except Exception as err:  # the middleware may be gone already
                self._log().warning(f'last take failed: {err}')
            self._bag = None
        self._last_closed = self._close_bag(bag, reason)
        return self._last_closed

    def _close_bag(self, bag: _Bag, reason: str) -> str:
        gaps = ' '.join(f'{t}={n}' for t, n in sorted(bag.dds_gaps.items()))
        extra = {
            'longest_take_gap': f'{bag.longest_take_gap * 1e3:.1f} ms',
            'late_takes': f'{bag.late_takes} over {LATE_TAKE * 1e3:.0f} ms after the one before',
            'longest_take_gap_parts': 'woken {:.1f} ms late, {:.1f} ms for the lock, take '
            '{:.1f} ms'.format(*(1e3 * x for x in bag.longest_parts)),
            'message_sequence': 'DDS publication sequence number (mod 2**32)',
            PUBLISHER_SEQUENCE_KEY: ' '.join(sorted(bag.dds_gaps)),
        }
        if self._priorities:
            extra['priorities'] = self._priorities
        if gaps:
            extra['dds_sequence_gaps'] = gaps
        if bag.queue_full:
            extra['reader_queue_full'] = ' '.join(
                f'{t}={n}' for t, n in sorted(bag.queue_full.items())
            )
        report = bag.sink.close(custom_data=extra)
        log = self._log()
        width = max((len(t.topic) for t in report.topics), default=0)
        for t in report.topics:
            gap = (
                f', {bag.dds_gaps[t.topic]} never received (DDS sequence gaps)'
                if bag.dds_gaps.get(t.topic)
                else ''
            )
            log.info(
                f'{t.topic:<{width}}  {t.received:>8} received  {t.written:>8} written'
                f'  ({t.msgtype}){gap}'
            )
        summary = (
            f'bag {report.path}/ closed{reason}: {report.received} messages received, '
            f'{report.written} written, {len(report.topics)} topics; longest time '
            f'between two takes {bag.longest_take_gap * 1e3:.0f} ms'
        )
        if bag.queue_full:
            log.warning(
                f'a reader queue ({QOS_DEPTH} messages) was full at '
                f'{sum(bag.queue_full.values())} take(s): the recorder was starved '
                'of CPU and older messages were dropped'
            )
        if report.complete:
            log.info(summary)
            return summary
        summary += f'; {report.error}' if report.error else '; messages lost'
        log.error(summary)
        return summary

    def _log(self) -> Any:
        # Once the context is shut down, rosout is gone: log to the console only.
        return rclpy.logging.get_logger(f'{self.get_logger().name}.bag')

    # --- services ----------------------------------------------------------------------
    def _start_cb(
        self, request: StartRecording.Request, response: StartRecording.Response
    ) -> StartRecording.Response:
        name = request.name.strip() or default_output().name
        problem = bag_name_problem(name)
        if problem is not None:
            response.success, response.message = False, problem
            return response
        path = self._bags_dir / name
        with self._control_lock:
            try:
                response.message = self._start(path)
                response.success, response.path = True, str(path)
            except RecordingError as err:
                response.success, response.message = False, str(err)
        return response

    def _stop_cb(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._control_lock:
            if self._bag is None:
                response.success = False
                response.message = f'not recording (nothing to stop); {self._last_closed}'
                return response
            response.message = self._stop(' on request')
            response.success = True
        return response

    def _status_cb(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        bag = self._bag
        response.success = bag is not None
        if bag is None:
            response.message = f'idle; {self._last_closed}'
            return response
        received, written, queued = bag.sink.counts()
        response.message = (
            f'recording to {bag.sink.path}/ for {time.monotonic() - bag.started:.1f} s: '
            f'{len(self._recorded)} topics, {received} messages received, {written} '
            f'written, {queued} queued'
        )
        return response

    # --- discovery -------------------------------------------------------------------
    def _discover_cb(self) -> None:
        if self._closed:
            return
        self._raise_threads()
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._ignored:
                continue
            if not self._selection.matches(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # known only through subscribers: wait for a publisher (its QoS)
            self._subscribe(topic, types, publishers)
        bag = self._bag
        if bag is not None and bag.sink.error is not None:  # a full disk closed it
            with self._control_lock:
                if self._bag is bag:
                    self._stop(': the disk is full')
        self._progress()

    def _raise_threads(self) -> None:
        """Every thread under SCHED_FIFO: the middleware's at rt_priority, the others at 1."""
        if self._rt_priority <= 0:
            return
        step = raise_threads(self._rt_priority, 1)
        if not step.granted:
            self.get_logger().warning(f'real-time priority refused: {step.text}', once=True)
        elif not self._priorities:  # the first call raises them; threads started later inherit
            self._priorities = f'take thread SCHED_FIFO {self._rt_priority}; {step.text}'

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
        t = _Topic(
            msgtype,
            msgdef,
            type_hash,
            tuple(offered_qos(p) for p in same_type),
            len(publishers) == 1,
        )
        qos = subscription_qos(same_type)
        # Created outside the lock (it takes tens of ms): the takes go on meanwhile.
        sub = self.create_subscription(
            msg_class, topic, _never_called, qos, raw=True, callback_group=self._polled
        )
        with self._take_lock:
            if self._closed:
                return
            self._topics[topic] = t
            if self._bag is not None:
                self._add_to(self._bag, topic, t)
            self._recorded[topic] = sub
        self.get_logger().info(
            f'recording {topic} ({msgtype}, {qos.reliability.name.lower()}, '
            f'{qos.durability.name.lower()})'
        )

    # --- taking ----------------------------------------------------------------------
    def _take_loop(self) -> None:
        """The take thread: every TAKE_PERIOD, take what waits on every subscription."""
        if self._rt_priority > 0:
            why = set_fifo_priority(self._rt_priority)
            if why is not None:
                self.get_logger().warning(f'take thread: {why}')
        set_thread_os_name('h4-rec-take')
        last = 0.0
        deadline = time.monotonic()
        while not self._stop_taking.is_set():
            deadline += TAKE_PERIOD
            wait = deadline - time.monotonic()
            if wait > 0.0:
                self._stop_taking.wait(wait)
            else:
                deadline = time.monotonic()  # late: do not run the missed takes back to back
            woke = time.monotonic()
            with self._take_lock:
                if self._closed:
                    return
                now = time.monotonic()
                bag = self._bag
                try:
                    self._take_all()
                except Exception as err:  # the context shut down under the take
                    if not self._closed and rclpy.ok():
                        self._log().error(f'take failed: {err}')
                    return
                if bag is not None and last:
                    gap = now - last
                    bag.late_takes += gap > LATE_TAKE
                    if gap > bag.longest_take_gap:  # where the time went: wake, lock, take
                        bag.longest_take_gap = gap
                        bag.longest_parts = (woke - deadline, now - woke, time.monotonic() - now)
                last = now

    def _take_all(self) -> None:
        """Hand every message waiting on every subscription to the bag (caller holds the lock).

        Without a bag the messages are taken and dropped (they were sent before the start).
        """
        bag = self._bag
        now = time.time_ns
        for topic, sub in self._recorded.items():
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
            if datas and bag is not None:
                bag.sink.put_many(topic, datas, received, sent, numbers)
                if topic in bag.dds_last:
                    self._count_gaps(bag, topic, numbers)
                if len(datas) >= QOS_DEPTH:  # the reader queue was full: older samples dropped
                    bag.queue_full[topic] = bag.queue_full.get(topic, 0) + 1

    @staticmethod
    def _count_gaps(bag: _Bag, topic: str, numbers: list[int]) -> None:
        """Follow a single publisher's DDS sequence numbers; count the ones never received."""
        last = bag.dds_last[topic]
        gaps = 0
        for n in numbers:
            if last >= 0 and n > last + 1:
                gaps += n - last - 1
            elif last >= 0 and n <= last:  # a new publisher, or numbers not kept: stop
                del bag.dds_last[topic], bag.dds_gaps[topic]
                return
            last = n
        bag.dds_last[topic] = last
        bag.dds_gaps[topic] += gaps

    @staticmethod
    def _msg_class(msgtype: str) -> type:
        """The Python class of ``pkg/msg/Name`` (its type support), imported on first use."""
        package, kind, name = msgtype.split('/')
        cls: type = getattr(importlib.import_module(f'{package}.{kind}'), name)
        return cls

    # --- progress and stopping -------------------------------------------------------
    def _progress(self) -> None:
        now = time.monotonic()
        bag = self._bag
        if now - self._last_progress < PROGRESS_PERIOD or bag is None:
            return
        self._last_progress = now
        received, written, queued = bag.sink.counts()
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
        self._stop_taking.set()
        if self._taker.is_alive() and self._taker is not threading.current_thread():
            self._taker.join(5.0)
        with self._control_lock:
            if self._closed:
                return
            self._stop()
            self._closed = True


def _never_called(_msg: object) -> None:
    """Callback of the polled subscriptions (no executor runs it)."""


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control recorder``."""
    return run_node(Recorder, args)


if __name__ == '__main__':
    raise SystemExit(main())
