"""Simulated time for the lockstep clock: pacing to a real-time factor, and measuring it.

:class:`Pacer` holds the drive's steps back so that the simulated clock runs at ``factor``
simulated seconds per wall second; :class:`RateMeter` measures the factor reached. See
``doc/realtime.md`` (The lockstep clock).
"""

from __future__ import annotations

import time

__all__ = ["Pacer", "RateMeter"]


class Pacer:
    """Hold a simulated clock to ``factor`` simulated seconds per wall second.

    Args:
        factor: real-time factor (> 0; 1.0 = real time).
        slack: how far behind schedule (wall s) the clock may fall before the schedule is
            moved to now (the simulation then goes on at the factor from there, instead of
            running as fast as it can to catch up).

    >>> pacer = Pacer(1000.0)
    >>> t0 = time.monotonic(); pacer.wait(0.0); pacer.wait(0.1)
    >>> 0.0001 <= time.monotonic() - t0 < 0.05
    True
    """

    def __init__(self, factor: float, slack: float = 0.002) -> None:
        if not factor > 0.0:
            raise ValueError(f"real-time factor {factor!r} must be > 0")
        self.factor = float(factor)
        self.slack = float(slack)
        self._origin: float | None = None  # wall time (monotonic, s) of simulated time 0

    def wait(self, sim_time: float) -> None:
        """Sleep until simulated time ``sim_time`` (s) is due on the wall clock."""
        now = time.monotonic()
        if self._origin is None:
            self._origin = now - sim_time / self.factor
        target = self._origin + sim_time / self.factor
        if now < target:
            time.sleep(target - now)
        elif now - target > self.slack:  # behind schedule: carry on from here
            self._origin = now - sim_time / self.factor


class RateMeter:
    """Simulated seconds per wall second between successive :meth:`update` calls.

    >>> meter = RateMeter()
    >>> meter.update(0.0, wall=10.0), meter.update(0.5, wall=11.0)
    (nan, 0.5)
    """

    def __init__(self) -> None:
        self._last: tuple[float, float] | None = None

    def update(self, sim_time: float, wall: float | None = None) -> float:
        """The factor since the previous call (NaN on the first); ``sim_time`` and ``wall`` in s."""
        wall = time.monotonic() if wall is None else wall
        last, self._last = self._last, (sim_time, wall)
        if last is None or wall <= last[1]:
            return float("nan")
        return (sim_time - last[0]) / (wall - last[1])
