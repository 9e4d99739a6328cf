"""Messages lost between the publishers and the bag, told apart from numbers never published.

:func:`message_loss` counts, per topic of a :class:`~.bag_series.BagData`, what its
publisher sent and what the bag lacks (:class:`TopicLoss`): the drive's sample numbers, the
DDS publication numbers a ``recorder`` bag keeps, or else the loop statistics. Why a gap in a
message's own number is not always a loss, and how each topic is counted:
``doc/analysis.md`` (Lost messages).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.analysis.bag_series import COMMAND_TOPIC, ENCODERS_TOPIC, STATE_TOPIC

if TYPE_CHECKING:
    from h4_control.analysis.bag_series import BagData, LoopStatsSeries

__all__ = ["METHODS", "TopicLoss", "message_loss"]

METHODS = {
    'seq': 'EncoderCounts.seq, one per drive cycle',
    'publisher': "the publisher's DDS sequence numbers",
    'loop_stats': 'LoopStats cycles and overruns (approximate)',
    'gaps': 'gaps only: the publisher\'s count is unknown',
}


class TopicLoss(NamedTuple):
    """What one publisher sent and what the bag holds, over a window of its messages."""

    topic: str
    received: int  # messages of the topic in the bag (whole bag)
    gaps: int  # numbers missing between the first and last recorded (lost + skipped)
    window: tuple[int, int] | None  # [first, last) message numbers checked
    published: int | None  # messages the publisher sent in the window (None: unknown)
    recorded: int | None  # distinct messages of the window in the bag
    skipped: int | None  # numbers the publisher never used in the window (overruns)
    duplicates: int  # messages recorded twice
    method: str = 'gaps'  # key of METHODS: how ``published`` was counted

    @property
    def lost(self) -> int | None:
        """Messages published in the window but absent from the bag (None: unknown)."""
        if self.published is None or self.recorded is None:
            return None
        return self.published - self.recorded


def _gaps(numbers: np.ndarray) -> tuple[np.ndarray, int, int]:
    u = np.unique(numbers.astype(np.int64))
    gaps = int(u[-1] - u[0] + 1 - u.size) if u.size else 0
    return u, gaps, int(numbers.size - u.size)


def _drive_loss(numbers: np.ndarray) -> TopicLoss:
    u, gaps, dup = _gaps(numbers)
    if not u.size:
        return TopicLoss(ENCODERS_TOPIC, 0, 0, None, None, None, None, 0)
    first, last = int(u[0]), int(u[-1]) + 1
    return TopicLoss(
        ENCODERS_TOPIC,
        int(numbers.size),
        gaps,
        (first, last),
        last - first,
        int(u.size),
        0,
        dup,
        'seq',
    )


def _publisher_loss(topic: str, numbers: np.ndarray, sequence: np.ndarray) -> TopicLoss | None:
    """Count with the publisher's own sequence numbers; None when they are not usable."""
    seq = sequence.astype(np.int64)
    order = np.argsort(seq, kind='stable')
    # One publisher numbers its messages in the order of their own numbers: anything else
    # (a restarted publisher, two publishers) makes the count meaningless.
    if np.any(np.diff(numbers.astype(np.int64)[order]) < 0):
        return None
    u_seq = np.unique(seq)
    u, gaps, _ = _gaps(numbers)
    published = int(u_seq[-1] - u_seq[0] + 1)
    return TopicLoss(
        topic,
        int(numbers.size),
        gaps,
        (int(u[0]), int(u[-1]) + 1),
        published,
        int(u_seq.size),
        int(u[-1] - u[0] + 1) - published,
        int(seq.size - u_seq.size),
        'publisher',
    )


def _loop_stats_loss(topic: str, numbers: np.ndarray, stats: LoopStatsSeries | None) -> TopicLoss:
    u, gaps, dup = _gaps(numbers)
    unknown = TopicLoss(topic, int(numbers.size), gaps, None, None, None, None, dup)
    if stats is None or stats.t.size < 2:
        return unknown
    order = np.argsort(stats.t, kind='stable')
    cycles = stats.cycles[order].astype(np.int64)
    overruns = stats.overruns[order].astype(np.int64)
    deadline = cycles + overruns  # index of the next cycle to run at each sample
    inside = np.flatnonzero((deadline >= u[0]) & (deadline <= u[-1] + 1))
    if inside.size < 2:
        return unknown
    a, b = int(inside[0]), int(inside[-1])
    lo, hi = int(deadline[a]), int(deadline[b])
    recorded = int(np.count_nonzero((u >= lo) & (u < hi)))
    return TopicLoss(
        topic,
        int(numbers.size),
        gaps,
        (lo, hi),
        int(cycles[b] - cycles[a]),
        recorded,
        int(overruns[b] - overruns[a]),
        dup,
        'loop_stats',
    )


def _controller_loss(topic: str, numbers: np.ndarray, data: BagData) -> TopicLoss:
    if not numbers.size:
        return TopicLoss(topic, 0, 0, None, None, None, None, 0)
    sequence = (data.publisher_sequence or {}).get(topic)
    if sequence is not None and sequence.size == numbers.size:
        found = _publisher_loss(topic, numbers, sequence)
        if found is not None:
            return found
    return _loop_stats_loss(topic, numbers, data.loop_stats)


def message_loss(data: BagData) -> tuple[TopicLoss, ...]:
    """Count the messages of the 1 kHz topics that were published but not recorded.

    Returns:
        One :class:`TopicLoss` for each of ``/h4/drive/encoders``, ``/h4/drive/command`` and
        ``/h4/state`` that the bag holds.
    """
    out = []
    if data.encoders is not None and data.encoders.seq.size:
        out.append(_drive_loss(data.encoders.seq))
    if data.commands is not None and data.commands.seq.size:
        out.append(_controller_loss(COMMAND_TOPIC, data.commands.seq, data))
    if data.state is not None and data.state.cycle.size:
        out.append(_controller_loss(STATE_TOPIC, data.state.cycle, data))
    return tuple(out)
