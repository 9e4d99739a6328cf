"""The drive's own clock, rebuilt from the stamps of its encoder samples.

The realtime drive advances its simulated robot by one period in each cycle it runs
(:func:`h4_control.ros.nodes.drive.max_step_ns`): when its own thread stalls (the process
stopped), the robot pauses with it. Its watchdog counts on that clock,
from each command's arrival, which the drive dates when it takes the command (after
publishing the sample of that cycle): ``arrival = T_j - (s_j - received)``, with ``s_j`` the
stamp and ``T_j`` the drive time of the sample published just before the take. A command
that arrived during a stall is so dated in the drive's past, and one that arrived between a
sample and the take just after it.

These helpers let a test check the drive's reaction on the clock the simulated robot lives
by, exactly, and report the wall-clock time beside it (which also holds the simulator's
stalls).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from h4_control.ros.nodes.drive import max_step_ns


def ns(stamp: Any) -> int:
    """A builtin_interfaces/Time as ns."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def since_arrival_ns(samples: Sequence[Any], received_ns: int, period_ns: int) -> np.ndarray:
    """Drive time (ns) from a command's arrival to each sample, on the drive's clock.

    Args:
        samples: consecutive EncoderCounts samples (seq increasing by one, nothing lost),
            including the one published just before the command was taken.
        received_ns: the command's arrival (its ``command_received``, ns, system clock).
        period_ns: the drive's period (ns); each sample is ``max_step_ns(period_ns)`` after
            the one before it on the drive's clock.

    Returns:
        One value per sample; NaN before the take (samples published before it).

    Raises:
        ValueError: samples are missing, or no sample reports the command.
    """
    seqs = np.array([s.seq for s in samples])
    if len(seqs) < 2 or np.any(np.diff(seqs) != 1):
        raise ValueError('the samples are not consecutive')
    reports = [i for i, s in enumerate(samples) if ns(s.command_received) == received_ns]
    if not reports or reports[0] == 0:
        raise ValueError('no sample after the one before the take reports the command')
    taken_after = reports[0] - 1  # the sample published in the cycle that took it
    stamps = np.array([ns(s.stamp) for s in samples], dtype=np.int64)
    steps = np.full(len(stamps) - 1, max_step_ns(period_ns), dtype=np.int64)
    drive_t = np.concatenate(([0], np.cumsum(steps))).astype(float)  # drive time of each
    arrival = drive_t[taken_after] - (stamps[taken_after] - received_ns)
    elapsed = drive_t - arrival
    elapsed[:taken_after] = np.nan
    return elapsed


def first_past(elapsed: np.ndarray, limit_ns: int) -> int:
    """Index of the first sample more than ``limit_ns`` of drive time after the arrival."""
    past = np.flatnonzero(np.nan_to_num(elapsed, nan=-1.0) > limit_ns)
    if not len(past):
        raise ValueError(f'no sample is {limit_ns} ns past the arrival')
    return int(past[0])
