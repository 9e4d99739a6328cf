"""Where a running program is, from the loop's snapshots: its run, its waypoint, its times.

:class:`ProgramProgress` follows a program's path position through the loop's snapshots (the
``/h4/run_program`` action's feedback) and times its runs (the action's result). See
``doc/nodes.md`` (The controller's mailbox process).
"""

from __future__ import annotations

import itertools
import math

import numpy as np

__all__ = ["ProgramProgress"]


class ProgramProgress:
    """Where a running program is, from the loop's snapshots: run, waypoint, times.

    Args:
        waypoint_rows: (runs, waypoints) rows of the table at which each waypoint is passed.
        rows: rows of the whole table.
        period: the control period (s).
    """

    def __init__(self, waypoint_rows: np.ndarray, rows: int, period: float) -> None:
        self._rows = np.asarray(waypoint_rows, dtype=np.float64)
        self._n = max(rows - 1, 1)
        self._period = period
        self._starts = [0.0]  # loop cycles at which each run starts, interpolated
        self._last: tuple[float, float] | None = None  # (cycle, path position)

    def update(self, cycle: int, position: float) -> tuple[int, int, float]:
        """Take a snapshot's cycle and path position; return (run, waypoint, progress)."""
        runs, count = self._rows.shape
        if self._last is None:
            self._starts = [float(cycle) - position]
        else:
            c0, s0 = self._last
            while len(self._starts) < runs:
                start = self._rows[len(self._starts), 0] if count else math.inf
                if not s0 < start <= position:
                    break
                share = (start - s0) / (position - s0)
                self._starts.append(c0 + share * (cycle - c0))
        self._last = (float(cycle), position)
        run = max(len(self._starts) - 1, 0)
        ahead = np.flatnonzero(self._rows[run] > position)
        waypoint = int(ahead[0]) if ahead.size else count - 1
        return run, waypoint, min(position / self._n, 1.0)

    def cycle_times(self, end_cycle: int) -> list[float]:
        """The duration of each run seen complete (s), the last one ending at ``end_cycle``."""
        edges = [*self._starts, float(end_cycle)]
        return [(b - a) * self._period for a, b in itertools.pairwise(edges)]

    def summary(self, end_cycle: int, done: bool) -> tuple[int, float, float, float]:
        """The runs complete, and their mean, shortest and longest cycle time (s; 0.0: none).

        ``done``: the program ended in HOLDING (its last run complete), else it was stopped
        in its last run. The first run starts from where the robot was, the others from the
        program's end: the cycle time is theirs (the first one's alone when it ran once).
        """
        times = self.cycle_times(end_cycle)
        complete = len(times) if done else max(len(times) - 1, 0)
        timed = times[1:complete] if complete > 1 else times[:complete]
        mean = float(np.mean(timed)) if timed else 0.0
        shortest = float(np.min(timed)) if timed else 0.0
        longest = float(np.max(timed)) if timed else 0.0
        return complete, mean, shortest, longest
