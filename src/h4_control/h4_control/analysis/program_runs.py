"""A program's run cut into cycles and legs: times, tracking and peaks (numpy, no rclpy).

:func:`find_program_runs` cuts each MOVING interval of ``/h4/state`` with two or more legs
(stretches of the desired path between two rests) into legs and cycles (the program's
repeats: from one pick to the next by the gripper's vacuum, or by the repeat of the rest
poses). How rests and cycles are found: ``doc/analysis.md`` (Program runs).
"""

from __future__ import annotations

import itertools
import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.analysis.moves import (
    MODE_STOPPING,
    G,
    cycle_time,
    measured_cycles,
    moving_intervals,
)

if TYPE_CHECKING:
    from h4_control.analysis.bag_series import StateSeries
    from h4_control.analysis.moves import Kinematics

__all__ = [
    "REST_SPEED",
    "CycleMetrics",
    "LegMetrics",
    "ProgramRunMetrics",
    "cycles_table",
    "find_program_runs",
    "legs_table",
    "rest_runs",
    "run_dict",
]

REST_SPEED = 0.05
"""Desired nacelle speed below which the path is at rest (m/s)."""
REST_RATE = 0.5
"""Desired theta rate below which theta is at rest (rad/s)."""
MIN_REST = 3
"""Steps (sample to sample) a rest's slow run lasts at least: a stop without a dwell is
slower than ``REST_SPEED`` for about four steps at 1 kHz (the standard cycle's)."""
REST_TOLERANCE = 1e-6
"""Distance from a rest's pose within which a sample is at that rest (m; rad for theta)."""
REPEAT_TOLERANCE = 1e-3
"""Two rests closer than this are the same point of the program (m; 10x rad for theta)."""
PICK_WINDOW = 0.1
"""Longest time from a vacuum-on edge to the rest it belongs to (s)."""


class LegMetrics(NamedTuple):
    """One leg: the desired path from a rest to the next one."""

    index: int  # type: ignore[assignment]  # 1-based, in the run (shadows tuple.index)
    cycle: int  # 1-based cycle it belongs to (0: before the first pick)
    t_start: float  # s, departure from the rest it starts at
    t_end: float  # s, arrival at the rest it ends at
    start: tuple[float, float, float, float]  # desired pose at departure (m, m, m, rad)
    end: tuple[float, float, float, float]  # desired pose at arrival
    max_position_error: float  # m, largest |x - x_desired| (x, y, z) along it
    peak_speed_desired: float  # m/s
    peak_speed_measured: float  # m/s
    peak_acceleration_desired: float  # m/s^2
    peak_acceleration_measured: float  # m/s^2
    stopped: bool  # the leg was cut short by a stop (STOPPING samples in it)

    @property
    def duration(self) -> float:
        """Departure to arrival (s)."""
        return self.t_end - self.t_start


class CycleMetrics(NamedTuple):
    """One repeat of the program."""

    index: int  # type: ignore[assignment]  # 1-based (shadows tuple.index)
    t_start: float  # s, arrival at its first rest
    t_end: float  # s, arrival at its last rest
    legs: tuple[int, ...]  # 1-based indexes of its legs
    max_position_error: float  # m, over its legs and rests
    peak_speed_desired: float  # m/s
    peak_speed_measured: float  # m/s
    complete: bool  # ends where it started and was not stopped

    @property
    def cycle_time(self) -> float:
        """Its duration (s)."""
        return self.t_end - self.t_start


class ProgramRunMetrics(NamedTuple):
    """A program's run: its legs and cycles."""

    index: int  # type: ignore[assignment]  # 1-based among the bag's program runs
    i0: int  # first sample of its MOVING interval
    i1: int  # one past its last sample
    t_start: float  # s
    t_end: float  # s
    legs: tuple[LegMetrics, ...]
    cycles: tuple[CycleMetrics, ...]
    cycles_by: str  # 'vacuum' (pick events) or 'rests' (the repeat of the rest poses)
    stopped: bool  # it ended by a stop (cancelled)
    max_position_error: float  # m, over the whole run

    @property
    def complete_cycles(self) -> tuple[CycleMetrics, ...]:
        """The cycles run in full."""
        return tuple(c for c in self.cycles if c.complete)

    def cycle_time_stats(self) -> dict[str, float] | None:
        """Mean, min and max cycle time of the complete cycles (s); None without any."""
        times = np.array([c.cycle_time for c in self.complete_cycles])
        if times.size == 0:
            return None
        return {
            'count': float(times.size),
            'mean': float(times.mean()),
            'min': float(times.min()),
            'max': float(times.max()),
        }


def _pose(row: np.ndarray) -> tuple[float, float, float, float]:
    return (float(row[0]), float(row[1]), float(row[2]), float(row[3]))


def rest_runs(
    tc: np.ndarray,
    x_desired: np.ndarray,
    *,
    rest_speed: float = REST_SPEED,
    rest_rate: float = REST_RATE,
    min_rest: int = MIN_REST,
    tolerance: float = REST_TOLERANCE,
) -> list[tuple[int, int]]:
    """The rests of a desired path: ``(arrival, departure)`` sample indexes, in order.

    A rest is a run of at least ``min_rest`` steps (sample to sample) slower than
    ``rest_speed`` and ``rest_rate``; its slowest sample (the larger of its two steps'
    speeds) gives its pose, and its arrival and departure are the first and last samples
    of the run within ``tolerance`` of that pose.

    Args:
        tc: (N,) sample times (s), not decreasing (the samples of one time, when the
            trajectory waited, are one pose).
        x_desired: (N, 4) desired poses (m, m, m, rad).
        rest_speed: at rest below this nacelle speed (m/s).
        rest_rate: and below this theta rate (rad/s).
        min_rest: steps a slow run lasts at least to be a rest (fewer at either end).
        tolerance: a sample of the run within this of the run's slowest pose is at rest.

    >>> t = np.arange(9) * 1e-3
    >>> x = np.zeros((9, 4))
    >>> x[:, 0] = [0, 0, 0, 1e-3, 2e-3, 3e-3, 3e-3, 3e-3, 3e-3]
    >>> rest_runs(t, x)
    [(0, 2), (5, 8)]
    """
    n = tc.size
    if n < 2:
        return [(0, n - 1)] if n else []
    dt = np.diff(tc)
    dt = np.where(dt > 0.0, dt, np.inf)  # a step of no time is one of no motion
    step = np.linalg.norm(np.diff(x_desired[:, :3], axis=0), axis=1) / dt
    rate = np.abs(np.diff(x_desired[:, 3])) / dt
    slow = (step < rest_speed) & (rate < rest_rate)  # (N - 1,) steps
    edges = np.flatnonzero(np.diff(np.concatenate(([0], slow.astype(np.int8), [0]))))
    rests = []
    for a, b in zip(edges[::2], edges[1::2], strict=True):  # slow steps a .. b - 1
        if b - a < min_rest and a > 0 and b < n - 1:
            continue
        sl = slice(int(a), int(b) + 1)  # the samples they join
        k = int(a) + int(np.argmin(_sample_speed(step, int(a), int(b) + 1)))
        near = np.abs(x_desired[sl] - x_desired[k]).max(axis=1) <= tolerance
        idx = np.flatnonzero(near) + int(a)
        rests.append((int(idx[0]), int(idx[-1])))
    return rests


def _sample_speed(step: np.ndarray, a: int, b: int) -> np.ndarray:
    """Speed of samples ``a .. b - 1``: the larger of their two steps' (m/s)."""
    padded = np.concatenate(([0.0], step, [0.0]))
    return np.maximum(padded[a:b], padded[a + 1 : b + 1])


def _edges_on(t: np.ndarray, on: np.ndarray) -> np.ndarray:
    """Times of the off -> on edges of a boolean series (an on first sample counts)."""
    v = np.asarray(on, dtype=bool)
    if v.size == 0:
        return np.zeros(0)
    rising = np.flatnonzero(v & ~np.concatenate(([False], v[:-1])))
    return np.asarray(t, dtype=np.float64)[rising]


def _period(poses: np.ndarray, usable: int) -> int:
    """The smallest period of the rest poses (the first ``usable`` of them compared)."""
    scale = np.array([1.0, 1.0, 1.0, 0.1])
    for p in range(1, max(usable - 1, 1)):
        d = np.abs(poses[p:usable] - poses[: usable - p]) * scale
        if d.size and d.max() <= REPEAT_TOLERANCE:
            return p
    return max(usable - 1, 1)


def _cycle_bounds(
    t: np.ndarray,
    rests: list[tuple[int, int]],
    x_desired: np.ndarray,
    vacuum: tuple[np.ndarray, np.ndarray] | None,
    stopped: bool,
) -> tuple[list[int], str]:
    """Rest indexes bounding the cycles, and how they were found."""
    last = len(rests) - 1
    if vacuum is not None:
        picks: list[int] = []
        for te in _edges_on(*vacuum):
            if te < t[rests[0][0]] - PICK_WINDOW or te > t[rests[-1][1]] + PICK_WINDOW:
                continue
            gaps = [
                max(float(t[a]) - te, te - float(t[b]), 0.0) for a, b in rests
            ]  # distance to each rest's span
            k = int(np.argmin(gaps))
            if gaps[k] <= PICK_WINDOW and (not picks or k > picks[-1]):
                picks.append(k)
        if picks:
            if picks[-1] < last:
                picks.append(last)
            return picks, 'vacuum'
    poses = np.array([x_desired[a] for a, _ in rests])
    usable = len(rests) - 1 if stopped else len(rests)
    p = _period(poses, usable)
    bounds = list(range(0, last + 1, p))
    if bounds[-1] != last:
        bounds.append(last)
    return bounds, 'rests'


def find_program_runs(
    state: StateSeries,
    kinematics: Kinematics,
    vacuum: tuple[np.ndarray, np.ndarray] | None = None,
    *,
    rest_speed: float = REST_SPEED,
    min_rest: int = MIN_REST,
) -> list[ProgramRunMetrics]:
    """The program runs of ``state``, each cut into legs and cycles.

    Args:
        state: the ControllerState series.
        kinematics: its :func:`~.moves.nacelle_kinematics` (the peaks).
        vacuum: ``(t, on)``: the gripper's vacuum per sample (``EncoderCounts.vacuum``, or
            ``DriveCommand.vacuum``), on the same time origin; None = the cycles from the
            repeat of the rest poses.
        rest_speed: desired speed below which the path is at rest (m/s).
        min_rest: samples a rest lasts at least.

    Returns:
        One :class:`ProgramRunMetrics` per MOVING interval of two legs or more, in order.
    """
    t = np.asarray(state.t, dtype=np.float64)
    if t.size < 2:
        return []
    tc = cycle_time(state)
    xd = np.asarray(state.x_desired, dtype=np.float64)
    err = np.where(measured_cycles(state), np.linalg.norm(state.x[:, :3] - xd[:, :3], axis=1), 0.0)
    all_rests = rest_runs(tc, xd, rest_speed=rest_speed, min_rest=min_rest)
    runs: list[ProgramRunMetrics] = []
    for i0, i1 in moving_intervals(state.mode):
        # The run ends at its final rest: the first sample after the interval when there
        # is one (the table's last row is taken as the mode leaves MOVING).
        last = min(i1, t.size - 1)
        rests = [(max(a, i0), min(b, last)) for a, b in all_rests if b >= i0 and a <= last]
        if not rests or rests[0][0] > i0:
            rests.insert(0, (i0, i0))
        if rests[-1][1] < last:
            rests.append((last, last))
        if len(rests) < 3:
            continue
        stopping = np.asarray(state.mode) == MODE_STOPPING
        stopped = bool(stopping[i0 : last + 1].any())
        bounds, how = _cycle_bounds(t, rests, xd, vacuum, stopped)
        cycle_of = np.zeros(len(rests) - 1, dtype=np.int64)
        for c, (ra, rb) in enumerate(itertools.pairwise(bounds), start=1):
            cycle_of[ra:rb] = c
        legs = []
        for j, ((_, dep), (arr, _)) in enumerate(itertools.pairwise(rests), start=1):
            sl = slice(dep, arr + 1)
            legs.append(
                LegMetrics(
                    index=j,
                    cycle=int(cycle_of[j - 1]),
                    t_start=float(t[dep]),
                    t_end=float(t[arr]),
                    start=_pose(xd[dep]),
                    end=_pose(xd[arr]),
                    max_position_error=float(err[sl].max()),
                    peak_speed_desired=float(kinematics.speed_desired[sl].max()),
                    peak_speed_measured=float(kinematics.speed_measured[sl].max()),
                    peak_acceleration_desired=float(kinematics.acceleration_desired[sl].max()),
                    peak_acceleration_measured=float(kinematics.acceleration_measured[sl].max()),
                    stopped=bool(stopping[sl].any()),
                )
            )
        cycles = []
        for c, (ra, rb) in enumerate(itertools.pairwise(bounds), start=1):
            a, b = rests[ra][0], rests[rb][0]
            mine = tuple(leg for leg in legs if leg.cycle == c)
            closed = np.abs(xd[a] - xd[b]) * np.array([1.0, 1.0, 1.0, 0.1])
            cycles.append(
                CycleMetrics(
                    index=c,
                    t_start=float(t[a]),
                    t_end=float(t[b]),
                    legs=tuple(leg.index for leg in mine),
                    max_position_error=float(err[a : b + 1].max()),
                    peak_speed_desired=max(leg.peak_speed_desired for leg in mine),
                    peak_speed_measured=max(leg.peak_speed_measured for leg in mine),
                    complete=bool(
                        closed.max() <= REPEAT_TOLERANCE and not any(leg.stopped for leg in mine)
                    ),
                )
            )
        runs.append(
            ProgramRunMetrics(
                index=len(runs) + 1,
                i0=i0,
                i1=i1,
                t_start=float(t[i0]),
                t_end=float(t[last]),
                legs=tuple(legs),
                cycles=tuple(cycles),
                cycles_by=how,
                stopped=stopped,
                max_position_error=float(err[i0 : last + 1].max()),
            )
        )
    return runs


def _table(header: list[str], rows: list[list[str]], markdown: bool) -> str:
    if markdown:
        lines = ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
        return '\n'.join(lines + ['| ' + ' | '.join(r) + ' |' for r in rows])
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    fmt = '  '.join(f'{{:>{w}}}' for w in widths)
    return '\n'.join([fmt.format(*header)] + [fmt.format(*r) for r in rows])


def cycles_table(run: ProgramRunMetrics, *, markdown: bool = False) -> str:
    """The cycles of ``run`` as a text (or Markdown) table, with the cycle-time summary."""
    header = ['cycle', 'start (ms)', 'time (ms)', 'legs', 'pos err (mm)', 'speed d/m (m/s)', 'end']
    rows = [
        [
            str(c.index),
            f'{c.t_start * 1e3:.0f}',
            f'{c.cycle_time * 1e3:.1f}',
            f'{c.legs[0]}-{c.legs[-1]}' if c.legs else '',
            f'{c.max_position_error * 1e3:.2f}',
            f'{c.peak_speed_desired:.2f}/{c.peak_speed_measured:.2f}',
            'done' if c.complete else 'partial',
        ]
        for c in run.cycles
    ]
    text = _table(header, rows, markdown)
    stats = run.cycle_time_stats()
    if stats is None:
        return text + '\n\nno complete cycle'
    return (
        text
        + f'\n\ncycle time over {int(stats["count"])} complete cycle(s): mean '
        + f'{stats["mean"] * 1e3:.1f} ms, min {stats["min"] * 1e3:.1f} ms, '
        + f'max {stats["max"] * 1e3:.1f} ms (cycles found by {run.cycles_by})'
    )


def legs_table(run: ProgramRunMetrics, *, markdown: bool = False) -> str:
    """The legs of ``run`` as a text (or Markdown) table."""
    header = [
        'leg',
        'cycle',
        'start (ms)',
        'dur (ms)',
        'span (mm)',
        'pos err (mm)',
        'speed d/m (m/s)',
        'accel d/m (g)',
        'end',
    ]
    rows = [
        [
            str(leg.index),
            str(leg.cycle) if leg.cycle else '-',
            f'{leg.t_start * 1e3:.0f}',
            f'{leg.duration * 1e3:.0f}',
            f'{math.dist(leg.start[:3], leg.end[:3]) * 1e3:.1f}',
            f'{leg.max_position_error * 1e3:.2f}',
            f'{leg.peak_speed_desired:.2f}/{leg.peak_speed_measured:.2f}',
            f'{leg.peak_acceleration_desired / G:.1f}/{leg.peak_acceleration_measured / G:.1f}',
            'stopped' if leg.stopped else 'rest',
        ]
        for leg in run.legs
    ]
    return _table(header, rows, markdown)


def run_dict(run: ProgramRunMetrics) -> dict[str, object]:
    """``run`` as JSON-ready data (SI units)."""
    return {
        'index': run.index,
        't_start': run.t_start,
        't_end': run.t_end,
        'cycles_by': run.cycles_by,
        'stopped': run.stopped,
        'max_position_error': run.max_position_error,
        'cycle_time': run.cycle_time_stats(),
        'cycles': [{**c._asdict(), 'cycle_time': c.cycle_time} for c in run.cycles],
        'legs': [{**leg._asdict(), 'duration': leg.duration} for leg in run.legs],
    }
