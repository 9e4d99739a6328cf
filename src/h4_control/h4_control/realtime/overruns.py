"""When a loop's missed deadlines are worth a line in the log: one summary per window.

:class:`OverrunReport` stays silent at or below the machine's floor of misses (what a bare
loop misses on the same machine) and otherwise says how many deadlines were missed and how
late the worst cycle was; its owner calls :meth:`~OverrunReport.update` once per window.
See ``doc/realtime.md`` (Overruns).
"""

from __future__ import annotations

__all__ = ["OverrunReport"]


class OverrunReport:
    """The overrun summary of one loop, window after window.

    Args:
        name: the loop's name, for the text.
        period: the loop's period (s).
        floor: missed deadlines per second at or below which a window is not reported (1/s).
        start: time the first window starts (s, on the clock :meth:`update` is given).

    Raises:
        ValueError: on a non-positive period or a negative floor.

    >>> report = OverrunReport("controller", period=1e-3, floor=10.0, start=0.0)
    >>> report.update(10.0, 50, 3e-3, 2e-4) is None  # 5 /s: within the machine's floor
    True
    >>> print(report.update(20.0, 450, 0.0123, 4.5e-4))  # doctest: +NORMALIZE_WHITESPACE
    rt_loop 'controller': 400 deadlines missed in the last 10 s (4 % of them, 40 /s,
    above the floor of 10 /s); worst wake-up 12.300 ms late, longest cycle 0.450 ms;
    450 missed since start
    """

    def __init__(self, name: str, period: float, floor: float, start: float) -> None:
        if not period > 0.0:
            raise ValueError(f"period {period} s must be positive")
        if not floor >= 0.0:
            raise ValueError(f"overrun floor {floor} /s must be >= 0")
        self.name = name
        self.period = float(period)
        self.floor = float(floor)
        self._since = float(start)
        self._missed_before = 0

    def update(
        self, now: float, missed_total: int, worst_lateness: float, worst_compute: float
    ) -> str | None:
        """Close the window that ends at ``now``; return the line to log, or None.

        Args:
            now: end of the window (s).
            missed_total: deadlines the loop has missed since it started.
            worst_lateness: largest wake-up lateness within the window (s).
            worst_compute: longest callback within the window (s).

        Returns:
            The summary when the window's rate of missed deadlines is above the floor, else
            None. The next window starts at ``now`` either way.
        """
        seconds = now - self._since
        missed = missed_total - self._missed_before
        self._since = now
        self._missed_before = missed_total
        if seconds <= 0.0 or missed <= 0 or missed / seconds <= self.floor:
            return None
        share = 100.0 * missed / max(seconds / self.period, 1.0)
        return (
            f"rt_loop '{self.name}': {missed} deadlines missed in the last {seconds:.3g} s"
            f" ({share:.2g} % of them, {missed / seconds:.3g} /s, above the floor of"
            f" {self.floor:g} /s); worst wake-up {worst_lateness * 1e3:.3f} ms late, longest"
            f" cycle {worst_compute * 1e3:.3f} ms; {missed_total} missed since start"
        )
