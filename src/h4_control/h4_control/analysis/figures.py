"""The paper's Figures 14-16, redrawn from a recorded run, and a loop-timing figure.

:func:`motion_figure` (14), :func:`errors_figure` (15), :func:`speed_figure` (16) and
:func:`timing_figure` return figures built without pyplot; see ``doc/analysis.md``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from matplotlib.figure import Figure

from h4_control.analysis.moves import PAPER_RESULTS, G

if TYPE_CHECKING:
    from pathlib import Path

    from matplotlib.axes import Axes

    from h4_control.analysis.bag_series import LoopStatsSeries, StateSeries
    from h4_control.analysis.moves import Kinematics, MoveMetrics

__all__ = [
    "Window",
    "errors_figure",
    "focus_window",
    "motion_figure",
    "save_figure",
    "speed_figure",
    "timing_figure",
]

_COLOURS = ('tab:blue', 'tab:orange', 'tab:green', 'tab:red')
_DPI = 120


class Window(NamedTuple):
    """The time span a motion figure shows."""

    t_from: float  # s
    t_to: float  # s
    origin: float  # s, time shown as 0 (the move's start)
    move: MoveMetrics | None  # the move in focus


def focus_window(state: StateSeries, moves: list[MoveMetrics], move: int | None = None) -> Window:
    """Choose the window of the motion figures.

    Args:
        state: the ControllerState series.
        moves: the run's moves (:func:`~.moves.analyze_moves`).
        move: 1-based index of the move to show; default: the first of the paper's typical
            move, else the done move with the highest desired peak speed, else the first
            move (all ended in a FAULT or were CUT).

    Returns:
        The move's span, padded by half its duration (at least 50 ms) on each side; the
        whole run when there is no move.

    Raises:
        IndexError: ``move`` is not the index of a move.
    """
    if move is not None:
        if not 1 <= move <= len(moves):
            msg = f'move {move} does not exist: the run has {len(moves)} move(s)'
            raise IndexError(msg)
        chosen = moves[move - 1]
    elif not moves:
        return Window(float(state.t[0]), float(state.t[-1]), float(state.t[0]), None)
    else:
        typical = [m for m in moves if m.typical]
        done = [m for m in moves if m.peak_speed_desired is not None]
        if typical:
            chosen = typical[0]
        elif done:
            chosen = max(done, key=lambda m: m.peak_speed_desired or 0.0)
        else:
            chosen = moves[0]
    pad = max(0.05, 0.5 * chosen.duration)
    return Window(chosen.t_start - pad, chosen.t_end + pad, chosen.t_start, chosen)


def _select(state: StateSeries, window: Window) -> tuple[np.ndarray, np.ndarray]:
    mask = (state.t >= window.t_from) & (state.t <= window.t_to)
    return mask, (state.t[mask] - window.origin) * 1e3


def _finish(window: Window, *axes: Axes) -> None:
    """Shade the move, add the grid and put the legend right of each axis."""
    for ax in axes:
        _shade(ax, window)
        ax.grid(True, alpha=0.3)
        ax.legend(loc='center left', bbox_to_anchor=(1.0, 0.5), fontsize='small')


def _shade(ax: Axes, window: Window) -> None:
    if window.move is not None:
        ax.axvspan(0.0, window.move.duration * 1e3, color='0.92', zorder=0)


def _title(fig: Figure, text: str, window: Window) -> None:
    if window.move is not None:
        m = window.move
        text += f' - move {m.index}, {m.duration * 1e3:.0f} ms' + (
            ' (the paper\'s typical move)' if m.typical else ''
        )
        if not m.done:
            text += f'\n{m.outcome}: {m.reason}'
    fig.suptitle(text)


def motion_figure(state: StateSeries, window: Window) -> Figure:
    """Figure 14 analogue: joints q1..q4 (deg), nacelle x, y, z (mm) and theta (deg)."""
    mask, t = _select(state, window)
    fig = Figure(figsize=(11, 7.5), dpi=_DPI, layout='constrained')
    ax_q, ax_x, ax_th = fig.subplots(3, 1, sharex=True)
    for j in range(4):
        c = _COLOURS[j]
        ax_q.plot(t, np.degrees(state.q[mask, j]), color=c, label=f'q{j + 1}')
        ax_q.plot(t, np.degrees(state.q_desired[mask, j]), color=c, ls='--', lw=1)
    for j, name in enumerate('xyz'):
        c = _COLOURS[j]
        ax_x.plot(t, state.x[mask, j] * 1e3, color=c, label=name)
        ax_x.plot(t, state.x_desired[mask, j] * 1e3, color=c, ls='--', lw=1)
    ax_th.plot(t, np.degrees(state.x[mask, 3]), color=_COLOURS[3], label='theta (nacelle)')
    ax_th.plot(t, np.degrees(state.x_desired[mask, 3]), color=_COLOURS[3], ls='--', lw=1)
    ax_q.set_ylabel('joint position (deg)')
    ax_x.set_ylabel('nacelle position (mm)')
    ax_th.set_ylabel('nacelle angle theta (deg)')
    ax_th.set_xlabel('time from move start (ms)')
    _finish(window, ax_q, ax_x, ax_th)
    _title(fig, 'Joint and Cartesian motion (solid measured, dashed desired)', window)
    return fig


def errors_figure(state: StateSeries, window: Window) -> Figure:
    """Figure 15 analogue: position errors x, y, z and their norm (mm), theta error (deg)."""
    mask, t = _select(state, window)
    err = state.x[mask] - state.x_desired[mask]
    fig = Figure(figsize=(11, 6), dpi=_DPI, layout='constrained')
    ax_p, ax_th = fig.subplots(2, 1, sharex=True)
    for j, name in enumerate('xyz'):
        ax_p.plot(t, err[:, j] * 1e3, color=_COLOURS[j], lw=1, label=f'e{name}')
    ax_p.plot(t, np.linalg.norm(err[:, :3], axis=1) * 1e3, color='k', label='|e|')
    ax_p.axhline(PAPER_RESULTS.max_position_error * 1e3, color='0.4', ls=':', label='paper max')
    ax_th.plot(t, np.degrees(err[:, 3]), color=_COLOURS[3], label='e theta')
    ref = np.degrees(PAPER_RESULTS.max_theta_error)
    for sign in (1, -1):
        ax_th.axhline(sign * ref, color='0.4', ls=':', label='paper max' if sign > 0 else None)
    ax_p.set_ylabel('position error (mm)')
    ax_th.set_ylabel('theta error (deg)')
    ax_th.set_xlabel('time from move start (ms)')
    _finish(window, ax_p, ax_th)
    _title(fig, 'Tracking errors (measured - desired)', window)
    return fig


def speed_figure(state: StateSeries, kinematics: Kinematics, window: Window) -> Figure:
    """Figure 16 analogue: nacelle-point speed (m/s) and acceleration (g)."""
    mask, t = _select(state, window)
    fig = Figure(figsize=(11, 6), dpi=_DPI, layout='constrained')
    ax_v, ax_a = fig.subplots(2, 1, sharex=True)
    ax_v.plot(t, kinematics.speed_measured[mask], color=_COLOURS[0], label='measured')
    ax_v.plot(t, kinematics.speed_desired[mask], color=_COLOURS[0], ls='--', lw=1, label='desired')
    ax_v.axhline(PAPER_RESULTS.peak_speed, color='0.4', ls=':', label='paper peak')
    ax_a.plot(t, kinematics.acceleration_measured[mask] / G, color=_COLOURS[1], label='measured')
    ax_a.plot(
        t,
        kinematics.acceleration_desired[mask] / G,
        color=_COLOURS[1],
        ls='--',
        lw=1,
        label='desired',
    )
    ax_a.axhline(PAPER_RESULTS.peak_acceleration / G, color='0.4', ls=':', label='paper peak')
    ax_v.set_ylabel('speed (m/s)')
    ax_a.set_ylabel('acceleration (g)')
    ax_a.set_xlabel('time from move start (ms)')
    _finish(window, ax_v, ax_a)
    _title(fig, 'Nacelle speed and acceleration', window)
    return fig


def timing_figure(state: StateSeries, loop_stats: LoopStatsSeries | None = None) -> Figure:
    """Loop timing over the whole run: lateness and compute time per cycle (µs).

    Left: the time series (LoopStats' p99 and max per window overlaid when recorded);
    right: their histograms (log counts).
    """
    fig = Figure(figsize=(11, 6), dpi=_DPI, layout='constrained')
    axes = fig.subplots(2, 2, width_ratios=(3, 1))
    series = (
        ('lateness', state.lateness, 'lateness'),
        ('compute time', state.compute_time, 'compute'),
    )
    for row, (label, values, key) in enumerate(series):
        ax_t, ax_h = axes[row]
        us = values * 1e6
        ax_t.plot(state.t, us, color=_COLOURS[row], lw=0.5, label='per cycle')
        if loop_stats is not None and loop_stats.t.size:
            ax_t.plot(
                loop_stats.t,
                getattr(loop_stats, f'{key}_p99') * 1e6,
                'k.',
                ms=4,
                label='p99 (LoopStats)',
            )
            ax_t.plot(
                loop_stats.t,
                getattr(loop_stats, f'{key}_max') * 1e6,
                'kx',
                ms=4,
                label='max (LoopStats)',
            )
        ax_t.set_ylabel(f'{label} (µs)')
        ax_t.grid(True, alpha=0.3)
        ax_t.legend(loc='upper right', fontsize='small')
        if us.size:
            ax_h.hist(us, bins=60, color=_COLOURS[row], orientation='horizontal', log=True)
            p50, p99 = np.percentile(us, [50, 99])
            ax_h.set_title(f'p50 {p50:.0f}, p99 {p99:.0f}, max {us.max():.0f} µs', fontsize='small')
        ax_h.set_xlabel('cycles')
        ax_h.sharey(ax_t)
    axes[1][0].set_xlabel('time (s)')
    fig.suptitle(f'Control loop timing ({state.t.size} cycles recorded)')
    return fig


def save_figure(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as a PNG to ``path`` and return the path."""
    fig.savefig(path, format='png')
    return path
