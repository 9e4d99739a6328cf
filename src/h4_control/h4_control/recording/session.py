"""The recorder's subscriptions and its bag, shared by its take thread and its services.

:class:`Session` is the ``recorder`` node's state without the node: the subscriptions (taken
raw), the topics known, and the bag being recorded (:class:`OpenBag`, a
:class:`~h4_control.recording.writer.BagSink` with what the takes learn: DDS sequence gaps of
single-publisher topics, full reader queues, the time between takes).
:meth:`Session.take_loop` is the body of the take thread; :meth:`Session.start` and
:meth:`Session.stop` open and close a bag. :data:`PARAMETERS` and :func:`check_parameters`
are the node's parameters. The node: ``doc/recording.md`` (The recorder node).
"""

from __future__ import annotations

import math
import threading
import time
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, NamedTuple, Protocol

from h4_control.errors import RecordingError
from h4_control.recording.writer import (
    DEFAULT_FLUSH_PERIOD,
    DEFAULT_TOPICS,
    PUBLISHER_SEQUENCE_KEY,
    BagSink,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping
    from pathlib import Path

    from rosbags.interfaces import Qos

    from h4_control.recording.writer import TopicSelection

__all__ = [
    'LATE_TAKE',
    'PARAMETERS',
    'PROGRESS_PERIOD',
    'QOS_DEPTH',
    'RT_PRIORITY',
    'TAKE_PERIOD',
    'Log',
    'OpenBag',
    'Session',
    'TopicRecord',
    'check_parameters',
]

TAKE_PERIOD = 0.01  # s, how often the subscriptions are emptied
QOS_DEPTH = 2000  # messages a subscription holds between takes (2 s of a 1 kHz topic)
LATE_TAKE = 0.02  # s between two takes (twice the period) counted as a late take
PROGRESS_PERIOD = 10.0  # s, how often a progress line is logged
RT_PRIORITY = 20  # SCHED_FIFO of the take thread: below the loops (drive 60, controller 50)

PARAMETERS: tuple[tuple[str, Any, str], ...] = (  # the node's: name, default, description
    (
        'output',
        '',
        "the first bag directory to create; '' = bags/<UTC start time> (relative to "
        'the working directory); never overwritten',
    ),
    (
        'topics',
        list(DEFAULT_TOPICS),
        'topic names or shell patterns (/h4/* = all under /h4); relative names are under /h4',
    ),
    ('max_duration', 0.0, 'stop recording after this long (s); 0 = until stopped'),
    ('niceness', 10, "CPU priority (nice, 0..19) of the recorder's threads when rt_priority is 0"),
    (
        'rt_priority',
        RT_PRIORITY,
        'SCHED_FIFO priority of the take thread and of the middleware threads (the '
        'loops run above it); every other thread of the recorder runs at SCHED_FIFO 1 '
        '(0 = none: the default policy at the niceness)',
    ),
    (
        'flush_period',
        DEFAULT_FLUSH_PERIOD,
        'longest time a received message waits in memory before it is written (s): '
        'what a SIGKILL can lose; 0 = full chunks only',
    ),
    ('idle', False, 'start without a bag: record when ~/start is called'),
    ('bags_dir', 'bags', 'where ~/start NAME creates the bag NAME'),
)


class Log(Protocol):
    """Where the session logs (an rclpy logger)."""

    def info(self, message: str, /) -> object:
        """Log ``message`` at INFO."""

    def warning(self, message: str, /) -> object:
        """Log ``message`` at WARN."""

    def error(self, message: str, /) -> object:
        """Log ``message`` at ERROR."""


class TopicRecord(NamedTuple):
    """What a bag records of a topic besides its messages."""

    msgtype: str  # pkg/msg/Name
    msgdef: str  # the message definition (ros2msg)
    type_hash: str  # RIHS01_...
    qos: tuple[Qos, ...]  # what each publisher of the topic offered
    single_publisher: bool  # one publisher: its DDS sequence numbers are followed


def check_parameters(p: Mapping[str, Any]) -> None:
    """Refuse values of :data:`PARAMETERS` out of range (``flush_period``, ``max_duration`` in s).

    Raises:
        RecordingError: the parameter and its range.
    """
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


class OpenBag:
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

    def add_topic(self, topic: str, t: TopicRecord) -> None:
        """Record ``topic`` from now on (its sequence numbers followed if it has one publisher)."""
        self.sink.add_topic(topic, t.msgtype, t.msgdef, t.type_hash, t.qos)
        if t.single_publisher:
            self.dds_last[topic] = -1
            self.dds_gaps[topic] = 0

    def put(
        self,
        topic: str,
        datas: list[bytes],
        received: list[int],
        sent: list[int],
        numbers: list[int],
    ) -> None:
        """Hand one take of ``topic`` to the sink (times in ns); count gaps and a full queue."""
        self.sink.put_many(topic, datas, received, sent, numbers)
        if topic in self.dds_last:
            self.count_gaps(topic, numbers)
        if len(datas) >= QOS_DEPTH:  # the reader queue was full: older samples dropped
            self.queue_full[topic] = self.queue_full.get(topic, 0) + 1

    def count_gaps(self, topic: str, numbers: list[int]) -> None:
        """Follow a single publisher's DDS sequence numbers; count the ones never received."""
        last = self.dds_last[topic]
        gaps = 0
        for n in numbers:
            if last >= 0 and n > last + 1:
                gaps += n - last - 1
            elif last >= 0 and n <= last:  # a new publisher, or numbers not kept: stop
                del self.dds_last[topic], self.dds_gaps[topic]
                return
            last = n
        self.dds_last[topic] = last
        self.dds_gaps[topic] += gaps

    def close(self, reason: str, priorities: str, log: Log) -> str:
        """Close the sink with the takes' record in ``custom_data``; log the counts, say them."""
        gaps = ' '.join(f'{t}={n}' for t, n in sorted(self.dds_gaps.items()))
        extra = {
            'longest_take_gap': f'{self.longest_take_gap * 1e3:.1f} ms',
            'late_takes': f'{self.late_takes} over {LATE_TAKE * 1e3:.0f} ms after the one before',
            'longest_take_gap_parts': 'woken {:.1f} ms late, {:.1f} ms for the lock, take '
            '{:.1f} ms'.format(*(1e3 * x for x in self.longest_parts)),
            'message_sequence': 'DDS publication sequence number (mod 2**32)',
            PUBLISHER_SEQUENCE_KEY: ' '.join(sorted(self.dds_gaps)),
        }
        if priorities:
            extra['priorities'] = priorities
        if gaps:
            extra['dds_sequence_gaps'] = gaps
        if self.queue_full:
            extra['reader_queue_full'] = ' '.join(
                f'{t}={n}' for t, n in sorted(self.queue_full.items())
            )
        report = self.sink.close(custom_data=extra)
        width = max((len(t.topic) for t in report.topics), default=0)
        for t in report.topics:
            gap = (
                f', {self.dds_gaps[t.topic]} never received (DDS sequence gaps)'
                if self.dds_gaps.get(t.topic)
                else ''
            )
            log.info(
                f'{t.topic:<{width}}  {t.received:>8} received  {t.written:>8} written'
                f'  ({t.msgtype}){gap}'
            )
        summary = (
            f'bag {report.path}/ closed{reason}: {report.received} messages received, '
            f'{report.written} written, {len(report.topics)} topics; longest time '
            f'between two takes {self.longest_take_gap * 1e3:.0f} ms'
        )
        if self.queue_full:
            log.warning(
                f'a reader queue ({QOS_DEPTH} messages) was full at '
                f'{sum(self.queue_full.values())} take(s): the recorder was starved '
                'of CPU and older messages were dropped'
            )
        if report.complete:
            log.info(summary)
            return summary
        summary += f'; {report.error}' if report.error else '; messages lost'
        log.error(summary)
        return summary


class Session:
    """The subscriptions, the topics and the bag of a recorder; the take thread's loop.

    Args:
        selection: the topics recorded (its entries go into each bag's ``custom_data``).
        flush_period: longest time a received message waits before it is written (s).
        recorded_by: the recorder's full node name, for ``custom_data``.
        log: where bags are reported (an rclpy logger that outlives the context).
    """

    def __init__(
        self, selection: TopicSelection, flush_period: float, recorded_by: str, log: Log
    ) -> None:
        self.selection = selection
        self._flush_period = flush_period
        self._recorded_by = recorded_by
        self._log = log
        self.subscriptions: dict[str, Any] = {}  # rclpy subscriptions, taken raw
        self.topics: dict[str, TopicRecord] = {}
        self.bag: OpenBag | None = None
        self.last_closed = 'no bag recorded yet'
        self.closed = False
        self.priorities = ''  # the threads' scheduling, for custom_data ('' = not raised)
        self.lock = threading.Lock()  # the subscriptions and the bag
        self._last_progress = time.monotonic()

    def start(self, path: Path) -> str:
        """Open a new bag at ``path`` and record every known topic into it; say so.

        Raises:
            RecordingError: a bag is being recorded, or this one cannot be created.
        """
        if self.bag is not None:
            msg = (
                f'already recording to {self.bag.sink.path}/: stop it first '
                '(h4 record stop), then start the next bag'
            )
            raise RecordingError(msg)
        sink = BagSink(
            path,
            flush_period=self._flush_period,
            custom_data={
                'recorded_by': self._recorded_by,
                'topics': ' '.join(self.selection.entries),
                'start_utc': datetime.now(UTC).isoformat(timespec='seconds'),
                'flush_period': f'{self._flush_period:g} s',
            },
        )
        bag = OpenBag(sink)
        for topic, t in self.topics.items():
            bag.add_topic(topic, t)
        with self.lock:
            self.take_all()  # what arrived before the start is not in the bag
            self.bag = bag
        return f'recording to {path}/ (MCAP): {", ".join(self.selection.entries)}'

    def stop(self, reason: str = '') -> str:
        """Close the bag being recorded (every message taken until now); say what it holds."""
        with self.lock:
            bag = self.bag
            if bag is None:
                return ''
            try:
                self.take_all()  # what arrived since the last take
            except Exception as err:  # the middleware may be gone already
                self._log.warning(f'last take failed: {err}')
            self.bag = None
        self.last_closed = bag.close(reason, self.priorities, self._log)
        return self.last_closed

    def add(self, topic: str, t: TopicRecord, subscription: Any) -> bool:
        """Take ``subscription`` from now on (into the bag, if one is open); False once closed."""
        with self.lock:
            if self.closed:
                return False
            self.topics[topic] = t
            if self.bag is not None:
                self.bag.add_topic(topic, t)
            self.subscriptions[topic] = subscription
        return True

    def status(self) -> tuple[bool, str]:
        """Whether a bag is being recorded, and what the ``~/status`` service says."""
        bag = self.bag
        if bag is None:
            return False, f'idle; {self.last_closed}'
        received, written, queued = bag.sink.counts()
        return True, (
            f'recording to {bag.sink.path}/ for {time.monotonic() - bag.started:.1f} s: '
            f'{len(self.subscriptions)} topics, {received} messages received, {written} '
            f'written, {queued} queued'
        )

    def progress(self) -> str | None:
        """The progress line, every PROGRESS_PERIOD while a bag is recorded; else None."""
        now = time.monotonic()
        bag = self.bag
        if now - self._last_progress < PROGRESS_PERIOD or bag is None:
            return None
        self._last_progress = now
        received, written, queued = bag.sink.counts()
        return (
            f'{len(self.subscriptions)} topics: {received} messages received, '
            f'{written} written, {queued} queued'
        )

    # --- taking ----------------------------------------------------------------------
    def take_loop(self, stop: threading.Event, failed: Callable[[Exception], None]) -> None:
        """Every TAKE_PERIOD, take what waits on every subscription, until ``stop`` or closed.

        A take that raises (the context shut down under it) ends the loop after ``failed``
        (called with the lock held).
        """
        last = 0.0
        deadline = time.monotonic()
        while not stop.is_set():
            deadline += TAKE_PERIOD
            wait = deadline - time.monotonic()
            if wait > 0.0:
                stop.wait(wait)
            else:
                deadline = time.monotonic()  # late: do not run the missed takes back to back
            woke = time.monotonic()
            with self.lock:
                if self.closed:
                    return
                now = time.monotonic()
                bag = self.bag
                try:
                    self.take_all()
                except Exception as err:  # the context shut down under the take
                    failed(err)
                    return
                if bag is not None and last:
                    gap = now - last
                    bag.late_takes += gap > LATE_TAKE
                    if gap > bag.longest_take_gap:  # where the time went: wake, lock, take
                        bag.longest_take_gap = gap
                        bag.longest_parts = (woke - deadline, now - woke, time.monotonic() - now)
                last = now

    def take_all(self) -> None:
        """Hand every message waiting on every subscription to the bag (caller holds the lock).

        Without a bag the messages are taken and dropped (they were sent before the start).
        """
        bag = self.bag
        now = time.time_ns
        for topic, sub in self.subscriptions.items():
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
                bag.put(topic, datas, received, sent, numbers)
