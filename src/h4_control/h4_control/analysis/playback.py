"""Playing a bag back, without ROS: which messages, when, with what QoS, and how well on time.

The ``player`` node (``h4 play``) publishes; this module decides. :class:`PlayOptions` holds
what ``ros2 bag play`` offers (rate, loop, topics, start offset, delay, ``/clock``) and
:func:`check_options` refuses what makes no sense for a given bag. :func:`bag_batches`
(:func:`bag_messages`, one by one) yields a bag's messages in log-time order.
:class:`Timeline` maps bag time to the wall clock: a message logged at ``t`` is due at
``wall_0 + (t - bag_0) / rate``, ``bag_0`` being the bag's start plus the start offset.
:class:`Playback` publishes on that timeline from the player's thread (its reader thread
reads ahead) and keeps the error, publish minus due time, in :class:`TimingStats`.
:func:`playback_qos` chooses each publisher's QoS from the ones the bag's publishers offered.
The player: ``doc/recording.md`` (The player node).
"""

from __future__ import annotations

import heapq
import math
import queue
import random
import threading
import time
from array import array
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.errors import PlaybackError
from h4_control.recording.mcap_reader import McapFile

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator, Mapping, Sequence

    from rosbags.interfaces import Qos

    from h4_control.recording.bagdir import BagDirectory

__all__ = [
    "LATE_NS",
    "MIN_DEPTH",
    "PlayOptions",
    "Playback",
    "PublisherQos",
    "Timeline",
    "TimingStats",
    "TimingSummary",
    "bag_batches",
    "bag_messages",
    "check_options",
    "playback_qos",
]

MIN_DEPTH = 1000  # keep-last depth of every player publisher at least (messages)
LATE_NS = 1_000_000  # ns: a message published more than this after its time is counted late
_SLEEP_SLICE = 0.05  # s, longest sleep between two checks of the stop flag
_READ_AHEAD_BATCHES = 200  # lists (about a chunk each) read ahead of the publishing thread
_PREFILL_BATCHES = 20  # lists read before the clock starts (or the whole bag, if fewer)
_PREFILL_TIMEOUT = 2.0  # s
_Batch = list[tuple[str, int, bytes]]  # (topic, log time ns, CDR bytes), in log-time order


class PlayOptions(NamedTuple):
    """How to play a bag (SI units)."""

    rate: float = 1.0  # playback speed factor (2 = twice as fast)
    loop: bool = False  # start again at the end, until stopped
    topics: tuple[str, ...] = ()  # only these topics (default every one)
    start_offset: float = 0.0  # s into the bag where playback starts
    delay: float = 0.0  # s to wait before playing (each loop)
    clock: float = 0.0  # Hz at which /clock is published from the bag time; 0 = not at all
    wait_for_subscribers: bool = False  # start once every topic has a subscriber


def check_options(options: PlayOptions, bag: BagDirectory) -> tuple[str, ...]:
    """Check ``options`` against the bag; return the topics to play, in the bag's order.

    Raises:
        PlaybackError: a rate, offset, delay or clock rate that is not a finite positive (or
            for the offset, non-negative and inside the bag) number, or a topic the bag lacks.
    """
    if not (math.isfinite(options.rate) and options.rate > 0.0):
        msg = f'rate {options.rate}: must be a positive factor (1 = as recorded)'
        raise PlaybackError(msg)
    duration = bag.info.duration * 1e-9
    if not (math.isfinite(options.start_offset) and options.start_offset >= 0.0):
        msg = f'start offset {options.start_offset} s: must be >= 0 s'
        raise PlaybackError(msg)
    if bag.info.message_count and options.start_offset > duration:
        msg = (
            f'start offset {options.start_offset:g} s is past the end of the bag '
            f'({duration:.3f} s long)'
        )
        raise PlaybackError(msg)
    if not (math.isfinite(options.delay) and options.delay >= 0.0):
        msg = f'delay {options.delay} s: must be >= 0 s'
        raise PlaybackError(msg)
    if not (math.isfinite(options.clock) and options.clock >= 0.0):
        msg = f'clock rate {options.clock} Hz: must be > 0 Hz (or absent: no /clock)'
        raise PlaybackError(msg)
    names = [t.name for t in bag.info.topics]
    if options.topics:
        unknown = [t for t in options.topics if t not in names]
        if unknown:
            msg = (
                f'topic(s) {", ".join(unknown)} not in {bag.path} (it has: '
                f'{", ".join(names) or "no topics"})'
            )
            raise PlaybackError(msg)
        return tuple(t for t in names if t in options.topics)
    return tuple(names)


class PublisherQos(NamedTuple):
    """The QoS a player publisher uses for one topic."""

    reliable: bool
    transient_local: bool
    depth: int  # keep-last


def playback_qos(offered: Sequence[Qos]) -> PublisherQos:
    """The QoS to replay a topic with, from the profiles its publishers offered.

    Reliable unless a publisher was best effort, transient-local only if every publisher
    was (as rosbag2 adapts them); keep-last with the largest depth offered, at least
    ``MIN_DEPTH`` so that a subscriber a second behind at 1 kHz loses nothing.

    >>> playback_qos([])
    PublisherQos(reliable=True, transient_local=False, depth=1000)
    """
    from rosbags.interfaces import QosDurability, QosReliability

    reliable = all(q.reliability != QosReliability.BEST_EFFORT for q in offered)
    latched = bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)
    depth = max([MIN_DEPTH, *(int(q.depth) for q in offered)])
    return PublisherQos(reliable, latched, depth)


def bag_batches(
    bag: BagDirectory,
    topics: Sequence[str],
    start_ns: int = 0,
    size: int = 1000,
) -> Iterator[list[tuple[str, int, bytes]]]:
    """Yield lists of ``(topic, log time (ns), CDR bytes)`` of ``topics``, in log-time order.

    Args:
        bag: an opened MCAP bag.
        topics: the topics to read.
        start_ns: only messages logged at or after this time (ns since the epoch).
        size: messages per list when several files are merged (one file: a chunk's worth).
    """
    wanted = set(topics)
    files = [McapFile(f) for f in bag.files]
    try:
        ids = [
            {cid: ch.topic for cid, ch in m.channels.items() if ch.topic in wanted} for m in files
        ]
        if len(files) == 1:
            names = ids[0]
            for batch in files[0].message_batches(names, start_ns):
                yield [(names[cid], log, data) for cid, log, _pub, data in batch]
            return
        streams = [
            ((log, names[cid], data) for cid, log, _pub, data in m.messages(names, start_ns))
            for m, names in zip(files, ids, strict=True)
        ]
        out: list[tuple[str, int, bytes]] = []
        for log, topic, data in heapq.merge(*streams, key=lambda m: m[0]):
            out.append((topic, log, data))
            if len(out) >= size:
                yield out
                out = []
        if out:
            yield out
    finally:
        for mcap in files:
            mcap.close()


def bag_messages(
    bag: BagDirectory,
    topics: Sequence[str],
    start_ns: int = 0,
) -> Iterator[tuple[str, int, bytes]]:
    """Yield ``(topic, log time (ns), CDR bytes)`` of ``topics`` in log-time order.

    Args:
        bag: an opened MCAP bag.
        topics: the topics to read.
        start_ns: only messages logged at or after this time (ns since the epoch).
    """
    for batch in bag_batches(bag, topics, start_ns):
        yield from batch


class Timeline:
    """Bag time (ns since the epoch) against the wall clock (ns, any monotonic origin).

    >>> tl = Timeline(wall_0=1_000, bag_0=5_000_000, rate=2.0)
    >>> tl.due(5_000_400), tl.bag_time(1_200)
    (1200, 5000400)
    """

    def __init__(self, wall_0: int, bag_0: int, rate: float) -> None:
        self.wall_0, self.bag_0, self.rate = int(wall_0), int(bag_0), float(rate)

    def due(self, bag_ns: int) -> int:
        """The wall time (ns) at which the message logged at ``bag_ns`` is published."""
        return self.wall_0 + round((bag_ns - self.bag_0) / self.rate)

    def bag_time(self, wall_ns: int) -> int:
        """The bag time (ns) that the wall time ``wall_ns`` stands for (never before bag_0)."""
        return self.bag_0 + max(round((wall_ns - self.wall_0) * self.rate), 0)


class TimingSummary(NamedTuple):
    """Publishing error over the messages played (s): publish time minus due time."""

    count: int  # type: ignore[assignment]  # messages played (shadows tuple.count)
    p50: float
    p99: float
    max: float
    late: int = 0  # messages published more than LATE (1 ms) after they were due


class TimingStats:
    """Collects the publishing error of every message; exact up to ``capacity`` messages.

    Beyond ``capacity`` a uniform sample of that size is kept (reservoir sampling), so a
    long ``--loop`` does not grow without bound; the maximum is always exact.
    """

    def __init__(self, capacity: int = 1 << 22, seed: int = 0) -> None:
        self._errors = array('q')  # ns
        self._capacity = capacity
        self._rng = random.Random(seed)
        self.count = 0
        self.max_ns = 0
        self.late = 0

    def add(self, error_ns: int) -> None:
        """Record one message published ``error_ns`` after it was due."""
        self.count += 1
        self.max_ns = max(self.max_ns, error_ns)
        if error_ns > LATE_NS:
            self.late += 1
        if len(self._errors) < self._capacity:
            self._errors.append(error_ns)
        else:
            k = self._rng.randrange(self.count)
            if k < self._capacity:
                self._errors[k] = error_ns

    def summary(self) -> TimingSummary:
        """p50, p99 and max of the error (s); zeros when nothing was published."""
        if not self._errors:
            return TimingSummary(0, 0.0, 0.0, 0.0)
        p50, p99 = np.percentile(np.frombuffer(self._errors, dtype=np.int64), [50, 99]) * 1e-9
        return TimingSummary(self.count, float(p50), float(p99), self.max_ns * 1e-9, self.late)


def _duration_text(seconds: float) -> str:
    if seconds >= 1e-3:
        return f'{seconds * 1e3:.2f} ms'
    return f'{seconds * 1e6:.0f} µs'


class Playback:
    """Publishes a bag's messages on time, on the calling thread; a thread of its own reads.

    Args:
        bag: the opened bag.
        options: how to play it (checked with :func:`check_options`).
        publish: per topic played, the function that publishes one message's CDR bytes.
        stop: set to stop playing (looked at every ``_SLEEP_SLICE``, 50 ms, at the latest).
    """

    def __init__(
        self,
        bag: BagDirectory,
        options: PlayOptions,
        publish: Mapping[str, Callable[[bytes], object]],
        stop: threading.Event,
    ) -> None:
        self._bag = bag
        self._options = options
        self._publish = publish
        self._stop = stop
        self.bag_0 = bag.info.starting_time + round(options.start_offset * 1e9)  # ns
        self.stats = TimingStats()
        self.played = 0  # messages published
        self.started = 0.0  # s (monotonic) when the first message was due; 0 = not yet
        self.ended = 0.0  # s (monotonic) when the last loop ended; 0 = not yet
        self.finished = False  # played to the end (not stopped)
        self.error: str | None = None
        self.timeline: Timeline | None = None

    def play(self) -> bool:
        """Play the bag (again and again with ``loop``); False when stopped or on an error."""
        while not self._stop.is_set():
            if not self._play_once(self.bag_0):
                return False
            if not self._options.loop:
                break
        self.finished = True
        self.ended = time.monotonic()
        return True

    def clock_ns(self) -> int:
        """The bag time (ns) for ``/clock`` now: bag_0 until playing, never past the end."""
        timeline = self.timeline
        if timeline is None:
            return self.bag_0
        return min(timeline.bag_time(time.monotonic_ns()), self._bag.info.end_time)

    def report(self, prog: str, topics: int) -> str:
        """What was played, in how long, and the timing error (publish minus due time)."""
        t = self.stats.summary()
        ended = self.ended or time.monotonic()
        elapsed = ended - self.started if self.started else 0.0
        how = 'played' if self.finished else 'stopped after'
        return (
            f'{prog}: {how} {self.played} messages of {topics} topics '
            f'in {elapsed:.2f} s (rate {self._options.rate:g}); timing error (publish minus '
            f'due): p50 {_duration_text(t.p50)}, p99 {_duration_text(t.p99)}, max '
            f'{_duration_text(t.max)}; {100.0 * t.late / max(t.count, 1):.2f} % more than '
            '1 ms late'
        )

    def _sleep_until(self, wall_ns: int) -> bool:
        """Sleep until ``wall_ns`` (monotonic); False if asked to stop meanwhile."""
        while True:
            wait = wall_ns - time.monotonic_ns()
            if wait <= 0:
                return not self._stop.is_set()
            if self._stop.wait(min(wait * 1e-9, _SLEEP_SLICE)):
                return False

    def _read_ahead(self, bag_0: int, out: queue.Queue[_Batch | None]) -> None:
        """Read the bag into ``out``, in lists, ahead of the publishing thread (then None)."""
        try:
            for batch in bag_batches(self._bag, list(self._publish), bag_0):
                while not self._stop.is_set():
                    try:
                        out.put(batch, timeout=_SLEEP_SLICE)
                        break
                    except queue.Full:
                        continue
                if self._stop.is_set():
                    return
        except Exception as err:
            self.error = f'reading {self._bag.path}: {type(err).__name__}: {err}'
        finally:
            while not self._stop.is_set():
                try:
                    out.put(None, timeout=_SLEEP_SLICE)
                    break
                except queue.Full:
                    continue

    def _next(self, ahead: queue.Queue[_Batch | None]) -> _Batch | None:
        """The next list of messages read ahead; None at the end of the bag or when stopping."""
        while not self._stop.is_set():
            try:
                return ahead.get(timeout=_SLEEP_SLICE)
            except queue.Empty:
                continue
        return None

    def _play_once(self, bag_0: int) -> bool:
        """Play the bag once: read ahead, wait for the first messages, then publish on time."""
        publish = self._publish
        stats = self.stats
        clock = time.monotonic_ns
        ahead: queue.Queue[_Batch | None] = queue.Queue(_READ_AHEAD_BATCHES)
        reader = threading.Thread(
            target=self._read_ahead, args=(bag_0, ahead), name='h4-player-read', daemon=True
        )
        reader.start()
        try:
            batch = self._next(ahead)  # the clock starts once something is ready
            filled = time.monotonic() + _PREFILL_TIMEOUT
            while (
                ahead.qsize() < _PREFILL_BATCHES
                and reader.is_alive()
                and time.monotonic() < filled
                and not self._stop.is_set()
            ):
                time.sleep(0.005)
            start = clock() + round(self._options.delay * 1e9)
            timeline = self.timeline = Timeline(start, bag_0, self._options.rate)
            if batch is None or not self._sleep_until(start):
                return self.error is None and not self._stop.is_set()
            if not self.started:
                self.started = time.monotonic()
            wall_0, rate = timeline.wall_0, timeline.rate
            while batch is not None:
                for topic, log_ns, data in batch:
                    due = wall_0 + round((log_ns - bag_0) / rate)  # Timeline.due, inlined
                    if due > clock() and not self._sleep_until(due):
                        return False
                    now = clock()
                    publish[topic](data)
                    stats.add(now - due)
                    self.played += 1
                batch = self._next(ahead)
            return self.error is None and not self._stop.is_set()
        finally:
            if reader.is_alive() and not self._stop.is_set():
                reader.join()
