"""Messages lost between the publishers and the bag, counted from the messages' own numbers.

A gap in a sequence number is not always a loss: the controller numbers its messages by
deadline (``ControllerState.cycle`` and ``DriveCommand.seq`` are the index of the cycle's
deadline), and a loop that overruns skips deadlines, so those numbers jump where nothing was
ever published. What each publisher sent is therefore counted its own way:

- ``/h4/drive/encoders``: ``EncoderCounts.seq`` is the drive's count of cycles run (the loop's
  callback counter; skipped deadlines do not advance it), one sample per cycle. Between the
  first and the last sample recorded the drive published ``last - first + 1`` samples; every
  number missing is a message lost.
- ``/h4/state`` and ``/h4/drive/command``: one of each per cycle run. ``LoopStats`` (1 Hz)
  gives, at its stamp, ``cycles`` (callbacks run) and ``overruns`` (deadlines skipped); the
  next cycle to run then has deadline index ``D = cycles + overruns``. Between two LoopStats
  samples a and b the controller published exactly ``cycles_b - cycles_a`` messages, with
  numbers in ``[D_a, D_b)``, and skipped ``overruns_b - overruns_a`` numbers. The messages
  recorded with numbers in that range, against that count, give the loss; the window is from
  the first to the last LoopStats sample inside the span recorded (``window``). Without two
  LoopStats samples in the span only the gaps can be given (``published`` is None).

``LoopStats`` reads ``cycles`` and ``overruns`` one after the other, not atomically: if an
overrun is counted exactly between the two reads, ``D`` is off by the deadlines it skipped
and the window's count with it; a negative loss (``lost < 0``) says so.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.analysis.bag import COMMAND_TOPIC, ENCODERS_TOPIC, STATE_TOPIC

if TYPE_CHECKING:
    from h4_control.analysis.bag import BagData, LoopStatsSeries

__all__ = ["TopicLoss", "message_loss"]


class TopicLoss(NamedTuple):
    """What one publisher sent and what the bag holds, over a window of its numbers."""

    topic: str
    received: int  # messages of the topic in the bag (whole bag)
    gaps: int  # numbers missing between the first and last recorded (loss + skipped)
    window: tuple[int, int] | None  # [first, last) numbers checked against the publisher
    published: int | None  # messages the publisher sent in the window (None: unknown)
    recorded: int | None  # distinct numbers recorded in the window
    skipped: int | None  # numbers the publisher never used in the window (overruns)
    duplicates: int  # messages recorded twice (same number)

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
    return TopicLoss(ENCODERS_TOPIC, int(numbers.size), gaps, (first, last), last - first,
                     int(u.size), 0, dup)


def _controller_loss(topic: str, numbers: np.ndarray,
                     stats: LoopStatsSeries | None) -> TopicLoss:
    u, gaps, dup = _gaps(numbers)
    if not u.size:
        return TopicLoss(topic, 0, 0, None, None, None, None, 0)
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
    return TopicLoss(topic, int(numbers.size), gaps, (lo, hi), int(cycles[b] - cycles[a]),
                     recorded, int(overruns[b] - overruns[a]), dup)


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
        out.append(_controller_loss(COMMAND_TOPIC, data.commands.seq, data.loop_stats))
    if data.state is not None and data.state.cycle.size:
        out.append(_controller_loss(STATE_TOPIC, data.state.cycle, data.loop_stats))
    return tuple(out)
