"""The path of a program's run, x-y and x-z, coloured by the measured speed (no pyplot)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from h4_control.analysis.bag_series import StateSeries
    from h4_control.analysis.moves import Kinematics
    from h4_control.analysis.program_runs import ProgramRunMetrics

__all__ = ["path_figure"]

_DPI = 120


def _coloured_path(
    ax: Axes, a: np.ndarray, b: np.ndarray, c: np.ndarray, norm: Normalize
) -> LineCollection:
    """Draw the path (a, b) on ``ax``, each segment coloured by ``c`` (its mean)."""
    points = np.stack([a, b], axis=1)[:, None, :]
    segments = np.concatenate([points[:-1], points[1:]], axis=1)
    lines = LineCollection(list(segments), cmap='viridis', norm=norm, linewidths=1.5)
    lines.set_array(0.5 * (c[:-1] + c[1:]))
    ax.add_collection(lines)
    return lines


def path_figure(state: StateSeries, kinematics: Kinematics, run: ProgramRunMetrics) -> Figure:
    """Figure of ``run``'s measured path (mm) in x-y and x-z, coloured by its speed (m/s).

    The rests (pick and place points) are marked; the desired path is drawn thin, grey.
    """
    sl = slice(run.i0, min(run.i1 + 1, state.t.size))
    x = state.x[sl, :3] * 1e3
    xd = state.x_desired[sl, :3] * 1e3
    speed = np.asarray(kinematics.speed_measured[sl], dtype=np.float64)
    norm = Normalize(vmin=0.0, vmax=max(float(speed.max()), 1e-3))
    fig = Figure(figsize=(11, 5), dpi=_DPI, layout='constrained')
    axes = fig.subplots(1, 2)
    rests = np.array([leg.start[:3] for leg in run.legs] + [run.legs[-1].end[:3]]) * 1e3
    lines = None
    for ax, j, name in ((axes[0], 1, 'y'), (axes[1], 2, 'z')):
        ax.plot(xd[:, 0], xd[:, j], color='0.6', linewidth=0.6, label='desired')
        lines = _coloured_path(ax, x[:, 0], x[:, j], speed, norm)
        ax.plot(rests[:, 0], rests[:, j], 'o', color='tab:red', markersize=4, label='rests')
        ax.set_xlabel('x (mm)')
        ax.set_ylabel(f'{name} (mm)')
        ax.set_aspect('equal', adjustable='datalim')
        ax.autoscale_view()
        ax.grid(True, alpha=0.3)
    axes[0].set_title('x-y')
    axes[1].set_title('x-z')
    axes[0].legend(loc='best', fontsize='small')
    assert lines is not None
    fig.colorbar(lines, ax=list(axes), label='measured speed (m/s)', shrink=0.8)
    stats = run.cycle_time_stats()
    cycles = (
        f'{int(stats["count"])} cycle(s), mean {stats["mean"] * 1e3:.1f} ms'
        if stats
        else 'no complete cycle'
    )
    fig.suptitle(
        f'Program run {run.index}: {len(run.legs)} legs, {cycles}, '
        f'largest tracking error {run.max_position_error * 1e3:.2f} mm'
    )
    return fig
