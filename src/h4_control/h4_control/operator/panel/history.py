"""The rolling history the panel plots: tracking errors and nacelle speed, in time bins.

The controller publishes its state every millisecond; a page redrawn 20 times a second needs
far fewer points, but must not miss the peak error of a 150 ms move. So samples are gathered
in bins (5 ms by default): each bin keeps the largest position and theta errors seen in it,
and the nacelle speed over the bin, from the last positions of it and of the bin before::

    e_x = |x[0:3] - x_desired[0:3]|  (m)      e_theta = |theta - theta_desired|  (rad)
    v = |x_k[0:3] - x_(k-1)[0:3]| / (t_k - t_(k-1))  (m/s)

A row is ``(seq, t, e_x, e_theta, v)``; ``seq`` counts rows from the start, so each reader
asks for the rows after the last one it has (:meth:`TrackingHistory.since`).
"""

from __future__ import annotations

import itertools
import math
import threading
from collections import deque
from typing import NamedTuple

import numpy as np


class Row(NamedTuple):
    """One closed bin of the plot."""

    seq: int  # row counter since the start
    t: float  # s, time of the bin's last sample (the controller's stamps)
    position_error: float  # m, largest |x - x_desired| (x, y, z) in the bin
    theta_error: float  # rad, largest |theta - theta_desired| in the bin
    speed: float  # m/s, nacelle point, over the bin (NaN for the first bin after a gap)


class TrackingHistory:
    """Bins of tracking error and speed over the last ``window`` seconds (thread-safe).

    Args:
        bin_width: s per row.
        window: s of rows kept.
        gap: s without samples after which the speed restarts (no speed across a gap).

    >>> h = TrackingHistory(bin_width=0.01, window=1.0)
    >>> for k in range(30):  # 1 m/s along x, 1 mm behind the setpoint
    ...     t = k * 0.001
    ...     h.add(t, (t, 0.0, -0.3, 0.0), (t + 0.001, 0.0, -0.3, 0.0))
    >>> cursor, rows = h.since(0)
    >>> [(r.seq, round(r.position_error, 6), round(r.speed, 3)) for r in rows]
    [(1, 0.001, nan), (2, 0.001, 1.0)]
    """

    def __init__(self, bin_width: float = 0.005, window: float = 10.0, gap: float = 0.5) -> None:
        if not (bin_width > 0.0 and window >= bin_width):
            msg = f'bin width {bin_width} s and window {window} s: need 0 < bin <= window'
            raise ValueError(msg)
        self.bin_width = bin_width
        self.window = window
        self.gap = gap
        self._rows: deque[Row] = deque(maxlen=max(1, math.ceil(window / bin_width)))
        self._lock = threading.Lock()
        self._seq = 0
        self._bin_end: float | None = None  # s, end of the open bin
        self._open: list[float] | None = None  # [t, e_x, e_theta, x, y, z] of the open bin
        self._last: tuple[float, float, float, float] | None = None  # t, x, y, z: last bin

    def add(self, t: float, x: tuple[float, ...], x_desired: tuple[float, ...]) -> None:
        """Add one sample: time (s), pose and setpoint (m, m, m, rad); non-finite ones skip."""
        values = (*x[:4], *x_desired[:4])
        if not all(math.isfinite(v) for v in values) or not math.isfinite(t):
            return
        e_x = math.dist(x[:3], x_desired[:3])
        e_theta = abs(x[3] - x_desired[3])
        with self._lock:
            if self._open is not None and self._bin_end is not None and t >= self._bin_end:
                self._close()
            if self._open is None:
                self._bin_end = (math.floor(t / self.bin_width) + 1) * self.bin_width
                self._open = [t, e_x, e_theta, x[0], x[1], x[2]]
                return
            o = self._open
            o[0] = max(o[0], t)
            o[1] = max(o[1], e_x)
            o[2] = max(o[2], e_theta)
            o[3], o[4], o[5] = x[0], x[1], x[2]

    def add_many(self, t: np.ndarray, x: np.ndarray, x_desired: np.ndarray) -> None:
        """Add samples in time order: the same rows as :meth:`add` one by one, in bulk.

        Args:
            t: sample times (s), shape (n,).
            x: poses (m, m, m, rad), shape (n, 4).
            x_desired: setpoints, shape (n, 4).
        """
        ok = np.isfinite(t) & np.isfinite(x).all(axis=1) & np.isfinite(x_desired).all(axis=1)
        if not ok.all():
            t, x, x_desired = t[ok], x[ok], x_desired[ok]
        if not len(t):
            return
        e_x = np.sqrt(((x[:, :3] - x_desired[:, :3]) ** 2).sum(axis=1))
        e_theta = np.abs(x[:, 3] - x_desired[:, 3])
        with self._lock:
            start = 0
            if self._open is not None:  # the first samples may still belong to the open bin
                assert self._bin_end is not None
                start = int(np.searchsorted(t, self._bin_end, side='left'))
                if start:
                    self._merge(
                        t[start - 1], e_x[:start].max(), e_theta[:start].max(), x[start - 1]
                    )
                if start == len(t):
                    return
                self._close()
            # The rest, grouped by bin (add() opens a bin at floor(t / width) + 1 widths):
            # one reduction per array, then one step per bin.
            rest = t[start:]
            index = np.floor(rest / self.bin_width)
            firsts = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])
            lasts = np.r_[firsts[1:], len(rest)] - 1
            peak_x = np.maximum.reduceat(e_x[start:], firsts)
            peak_theta = np.maximum.reduceat(e_theta[start:], firsts)
            for k, (first, last) in enumerate(zip(firsts.tolist(), lasts.tolist(), strict=True)):
                if k:
                    self._close()
                self._bin_end = (float(index[first]) + 1.0) * self.bin_width
                self._open = [
                    float(rest[last]),
                    float(peak_x[k]),
                    float(peak_theta[k]),
                    *x[start + last, :3].tolist(),
                ]

    def _merge(self, t: float, e_x: float, e_theta: float, x: np.ndarray) -> None:
        """Fold samples into the open bin: its last time and pose, its largest errors."""
        o = self._open
        assert o is not None
        o[0] = max(o[0], float(t))
        o[1] = max(o[1], float(e_x))
        o[2] = max(o[2], float(e_theta))
        o[3], o[4], o[5] = x[:3].tolist()

    def flush(self, now: float) -> None:
        """Close the open bin if ``now`` (s, the samples' clock) is past its end."""
        with self._lock:
            if self._open is not None and self._bin_end is not None and now >= self._bin_end:
                self._close()

    def _close(self) -> None:
        assert self._open is not None
        t, e_x, e_theta, px, py, pz = self._open
        speed = math.nan
        last = self._last
        if last is not None and 0.0 < t - last[0] <= self.gap:
            speed = math.dist((px, py, pz), last[1:]) / (t - last[0])
        self._seq += 1
        self._rows.append(Row(self._seq, t, e_x, e_theta, speed))
        self._last = (t, px, py, pz)
        self._open = None

    def since(self, cursor: int) -> tuple[int, list[Row]]:
        """The rows after row ``cursor`` still in the window, and the new cursor."""
        with self._lock:
            if cursor >= self._seq or not self._rows:
                return self._seq, []
            start = max(0, cursor - self._rows[0].seq + 1)  # seqs are consecutive
            return self._seq, list(itertools.islice(self._rows, start, None))

    def clear(self) -> None:
        """Forget every row (a new controller: its clock starts elsewhere)."""
        with self._lock:
            self._rows.clear()
            self._open = None
            self._last = None
            self._bin_end = None
