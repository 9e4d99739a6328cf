"""A loop's timing statistics: the window summary and the cost of each part of a cycle.

:class:`LoopStats` (from :func:`summarize`) is what :meth:`RtLoop.stats
<h4_control.realtime.rt_loop.RtLoop.stats>` returns; :class:`CycleSplit` times the named
parts of a cycle for the nodes' diagnostics. See ``doc/realtime.md``.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np

__all__ = ["CycleSplit", "LoopStats", "summarize"]


class LoopStats(NamedTuple):
    """Summary of a periodic loop over its last window (all times in s).

    Attributes:
        cycles: callbacks run since start.
        overruns: deadlines skipped since start.
        period: target period (s).
        lateness_p50: median wake-up time minus deadline over the window (s).
        lateness_p99: 99th percentile of the lateness (s).
        lateness_max: largest lateness in the window (s).
        compute_p50: median callback duration over the window (s).
        compute_p99: 99th percentile of the callback duration (s).
        compute_max: largest callback duration in the window (s).
        samples: number of cycles in the window.
    """

    cycles: int
    overruns: int
    period: float
    lateness_p50: float
    lateness_p99: float
    lateness_max: float
    compute_p50: float
    compute_p99: float
    compute_max: float
    samples: int


def summarize(
    lateness: np.ndarray, compute: np.ndarray, *, cycles: int, overruns: int, period: float
) -> LoopStats:
    """Summarise lateness and compute-time samples into a :class:`LoopStats`.

    Args:
        lateness: wake-up time minus deadline per cycle (s).
        compute: callback duration per cycle (s).
        cycles: callbacks run.
        overruns: deadlines skipped.
        period: target period (s).

    Returns:
        The summary; percentiles are 0.0 when there are no samples.

    >>> s = summarize(np.array([0.0, 1e-5]), np.array([2e-5, 2e-5]), cycles=2, overruns=0,
    ...               period=1e-3)
    >>> (s.samples, s.lateness_max, s.compute_p50)
    (2, 1e-05, 2e-05)
    """
    n = int(min(len(lateness), len(compute)))
    if n == 0:
        return LoopStats(cycles, overruns, period, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
    lat = np.percentile(lateness[:n], [50.0, 99.0])
    com = np.percentile(compute[:n], [50.0, 99.0])
    return LoopStats(
        cycles=cycles,
        overruns=overruns,
        period=period,
        lateness_p50=float(lat[0]),
        lateness_p99=float(lat[1]),
        lateness_max=float(np.max(lateness[:n])),
        compute_p50=float(com[0]),
        compute_p99=float(com[1]),
        compute_max=float(np.max(compute[:n])),
        samples=n,
    )


class CycleSplit:
    """Where a cycle's time goes: the time of each named part, summed over a window.

    The loop thread calls :meth:`begin` at the start of a cycle and :meth:`lap` at the end of
    each part; another thread calls :meth:`take` (once a second, say) for the mean cost of
    each part per cycle since the previous :meth:`take`.

    >>> split = CycleSplit(("take", "step"))
    >>> split.begin(); split.lap(0); split.lap(1); split.end_cycle()
    >>> sorted(split.take()) == ["step", "take"]
    True
    """

    def __init__(self, parts: tuple[str, ...]) -> None:
        self.parts = parts
        self._sums = [0] * len(parts)
        self._longest = [0] * len(parts)
        self._cycles = 0
        self._t = 0

    def begin(self) -> None:
        """Start timing a cycle (loop thread)."""
        self._t = time.perf_counter_ns()

    def lap(self, part: int) -> None:
        """End part number ``part`` of this cycle (loop thread)."""
        now = time.perf_counter_ns()
        spent = now - self._t
        self._sums[part] += spent
        if spent > self._longest[part]:
            self._longest[part] = spent
        self._t = now

    def end_cycle(self) -> None:
        """Count the cycle (loop thread)."""
        self._cycles += 1

    def take(self) -> dict[str, float]:
        """Mean time of each part per cycle since the last call (s); starts a new window.

        A lap that races the swap lands in one window or the other; nothing blocks.
        """
        return self.take_with_longest()[0]

    def take_with_longest(self) -> tuple[dict[str, float], dict[str, float]]:
        """:meth:`take`, and the longest time of each part in one cycle of the window (s).

        The longest says where a stalled cycle spent its time (a publish that waited for the
        middleware, a take, the step), which the means hide.
        """
        sums, self._sums = self._sums, [0] * len(self.parts)
        longest, self._longest = self._longest, [0] * len(self.parts)
        cycles, self._cycles = self._cycles, 0
        means = {
            name: total / max(cycles, 1) * 1e-9
            for name, total in zip(self.parts, sums, strict=True)
        }
        return means, {name: t * 1e-9 for name, t in zip(self.parts, longest, strict=True)}

    def text(self) -> str:
        """The window's mean and longest time of each part (µs), for a diagnostics value.

        ``"take 2.1 (longest 30.2), step 12.3 (longest 80.0)"``; starts a new window.
        """
        means, longest = self.take_with_longest()
        return ", ".join(
            f"{name} {t * 1e6:.1f} (longest {longest[name] * 1e6:.1f})" for name, t in means.items()
        )
