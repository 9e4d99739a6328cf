"""Playing a bag back, without ROS: which messages, when, with what QoS, and how well on time.

The ``player`` node (``h4 play``) publishes; this module decides. :class:`PlayOptions` holds
what ``ros2 bag play`` offers (rate, loop, topics, start offset, delay, ``/clock``) and
:func:`check_options` refuses what makes no sense for a given bag. :func:`bag_messages`
(:func:`bag_batches`, in lists) yields a bag's messages in log-time order (every storage file,
chunks read as needed).
:class:`Timeline` maps bag time to the wall clock: a message logged at ``t`` is due at
``wall_0 + (t - bag_0) / rate``, ``bag_0`` being the bag's start plus the start offset.
:class:`TimingStats` keeps the publishing error (publish time minus due time), whose p99 the
player prints at the end. :func:`playback_qos` chooses each publisher's QoS from the ones the
bag's publishers offered.
"""

from __future__ import annotations

import heapq
import math
import random
from array import array
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.errors import PlaybackError
from h4_control.recording.mcap_reader import McapFile

if TYPE_CHECKING:
    from collections.abc import Iterator, Sequence

    from rosbags.interfaces import Qos

    from h4_control.recording.bagdir import BagDirectory

__all__ = [
    "LATE_NS",
    "MIN_DEPTH",
    "PlayOptions",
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
