"""A movie of a recorded run: the robot in three views beside its tracking error.

:func:`write_movie` draws the run from ``/h4/state`` alone (q, x, q_desired, x_desired of
each sample), so any bag the recorder wrote can be played back: the top (x-y), front (x-z)
and side (y-z) views of the robot (:func:`h4_kinematics.skeleton.skeleton`), with the
desired pose as a faint ghost, the workspace cube and the desired path so far, beside the
position and theta tracking errors with a cursor at the frame's time. At real speed
(``slow = 1``) the movie lasts as long as the run; ``slow = 10`` plays it ten times slower.

Frames are drawn with matplotlib's Agg canvas (the still parts once, the moving ones blitted
over them) and piped to ``ffmpeg`` (H.264 MP4); where ``ffmpeg`` is missing, a GIF is
written with Pillow instead.
"""

from __future__ import annotations

import math
import shutil
import subprocess
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from h4_control.errors import AnalysisError
from h4_kinematics.skeleton import segments, skeleton

if TYPE_CHECKING:
    from collections.abc import Callable

    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    from h4_control.analysis.bag_series import StateSeries
    from h4_kinematics import H4Geometry

__all__ = ["FPS", "GIF_FPS", "MovieResult", "frame_times", "movie_path", "write_movie"]

FPS = 30  # frames per second of the MP4
GIF_FPS = 25  # of a GIF (its delays are whole hundredths of a second)
SIZE = (1280, 720)  # pixels
DPI = 100
VIEWS = (('top', 0, 1, 'x', 'y'), ('front', 0, 2, 'x', 'z'), ('side', 1, 2, 'y', 'z'))
_LINKS = {  # group of h4_kinematics.skeleton.segments -> colour, line width (points)
    'base': ('#73737f', 2.0),
    'arms': ('#2659d9', 4.0),
    'rods': ('#8c8c99', 1.2),
    'bar': ('#f28c1a', 3.5),
    'lateral': ('#f28c1a', 2.5),
    'tool': ('#d91a1a', 2.0),
}


class MovieResult(NamedTuple):
    """What :func:`write_movie` wrote."""

    path: Path
    frames: int
    fps: int
    duration: float  # s, of the movie (frames / fps)
    run_duration: float  # s, of the run drawn


def movie_path(out: Path, slow: float, ffmpeg: bool = True) -> Path:
    """The movie's file in ``out``: ``movie.mp4``, or ``movie-slow10.mp4`` at ``slow = 10``.

    >>> movie_path(Path('a'), 1.0).name, movie_path(Path('a'), 10.0, ffmpeg=False).name
    ('movie.mp4', 'movie-slow10.gif')
    """
    tag = '' if slow == 1.0 else f'-slow{slow:g}'
    return out / f'movie{tag}.{"mp4" if ffmpeg else "gif"}'


def frame_times(t0: float, t1: float, fps: int, slow: float) -> np.ndarray:
    """Run times (s) of the frames of a movie of the run from t0 to t1 (s), ``slow`` x slower.

    >>> frame_times(0.0, 1.0, 30, 1.0).size, frame_times(0.0, 1.0, 30, 10.0).size
    (30, 300)
    """
    n = max(round((t1 - t0) * slow * fps), 1)
    result: np.ndarray = t0 + np.arange(n) / (fps * slow)
    return result


def _check(state: StateSeries) -> None:
    if state.t.size < 2:
        msg = f'/h4/state holds {state.t.size} sample(s): a movie needs at least two'
        raise AnalysisError(msg)


class _Views:
    """The figure: three views of the robot and the tracking error, with the moving artists."""

    def __init__(self, geometry: H4Geometry, state: StateSeries, title: str) -> None:
        self.geometry = geometry
        self.state = state
        fig = Figure(figsize=(SIZE[0] / DPI, SIZE[1] / DPI), dpi=DPI)
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.canvas = FigureCanvasAgg(fig)
        self.fig = fig
        grid = fig.add_gridspec(
            2, 3, height_ratios=(3, 2), left=0.05, right=0.94, top=0.9, bottom=0.08,
            wspace=0.25, hspace=0.3,
        )  # fmt: skip
        fig.text(0.02, 0.965, title, ha='left', va='center', fontsize=11)
        self.bounds = _bounds(geometry, state)
        self.animated: list[Artist] = []
        self.robot: list[dict[str, LineCollection]] = []
        self.ghost: list[LineCollection] = []
        self.path: list[Line2D] = []
        q0 = state.q[0]
        x0 = state.x[0]
        s0 = segments(skeleton(geometry, q0, x0))
        for k, (name, i, j, a, b) in enumerate(VIEWS):
            ax = fig.add_subplot(grid[0, k])
            self._static_view(ax, name, i, j, a, b)
            ghost = LineCollection(
                list(self._flat(s0, i, j)),
                colors='#22aa88',
                linewidths=3.0,
                alpha=0.3,
                animated=True,
            )
            ax.add_collection(ghost)
            self.ghost.append(ghost)
            groups = {}
            for g, (colour, width) in _LINKS.items():
                lc = LineCollection(
                    list(s0[g][:, :, [i, j]]), colors=colour, linewidths=width, animated=True
                )
                ax.add_collection(lc)
                groups[g] = lc
            self.robot.append(groups)
            (path,) = ax.plot([], [], color='#cc33cc', lw=1.2, animated=True)
            self.path.append(path)
            self.animated += [ghost, *groups.values(), path]
        self.err_ax = fig.add_subplot(grid[1, :])
        self._static_errors(self.err_ax)
        self.cursor = self.err_ax.axvline(state.t[0], color='k', lw=1.0, animated=True)
        self.clock = fig.text(
            0.98, 0.965, '', ha='right', va='center', fontsize=10, family='monospace',
            animated=True,
        )  # fmt: skip
        self.animated += [self.cursor, self.clock]
        self.canvas.draw()  # type: ignore[no-untyped-call]
        self.background = self.canvas.copy_from_bbox(fig.bbox)  # type: ignore[no-untyped-call]

    @staticmethod
    def _flat(groups: dict[str, np.ndarray], i: int, j: int) -> np.ndarray:
        return np.concatenate([v[:, :, [i, j]] for v in groups.values()])

    def _static_view(self, ax: Axes, name: str, i: int, j: int, a: str, b: str) -> None:
        g = self.geometry
        c, h = np.asarray(g.center), g.cube_half_size
        ax.add_patch(_rectangle(c[i] - h, c[j] - h, 2 * h, 2 * h))
        lo, hi = self.bounds
        span = max(hi[i] - lo[i], hi[j] - lo[j])
        mid_i, mid_j = (lo[i] + hi[i]) / 2, (lo[j] + hi[j]) / 2
        ax.set_xlim(mid_i - span / 2, mid_i + span / 2)
        ax.set_ylim(mid_j - span / 2, mid_j + span / 2)
        ax.set_aspect('equal')
        ax.set_title(f'{name} ({a}-{b})', fontsize=10)
        ax.set_xlabel(f'{a} (m)', fontsize=8)
        ax.set_ylabel(f'{b} (m)', fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(True, lw=0.3, alpha=0.5)

    def _static_errors(self, ax: Axes) -> None:
        s = self.state
        e = s.x - s.x_desired
        pos = np.linalg.norm(e[:, :3], axis=1) * 1e3
        ax.plot(s.t, pos, color='#2659d9', lw=1.0)
        ax.set_xlabel('time (s)', fontsize=8)
        ax.set_ylabel('position error (mm)', fontsize=8, color='#2659d9')
        ax.tick_params(labelsize=7)
        ax.set_xlim(s.t[0], s.t[-1])
        ax.grid(True, lw=0.3, alpha=0.5)
        twin = ax.twinx()
        twin.plot(s.t, np.degrees(e[:, 3]), color='#d91a1a', lw=1.0)
        twin.set_ylabel('theta error (deg)', fontsize=8, color='#d91a1a')
        twin.tick_params(labelsize=7)

    def frame(self, k: int, t: float, slow: float) -> bytes:
        """The RGBA pixels of the frame of sample ``k``, at run time ``t`` (s)."""
        s = self.state
        robot = segments(skeleton(self.geometry, s.q[k], s.x[k]))
        ghost = segments(skeleton(self.geometry, s.q_desired[k], s.x_desired[k]))
        start = _move_start(s.mode, k)
        trail = s.x_desired[start : k + 1 : 5]
        for v, (_, i, j, _, _) in enumerate(VIEWS):
            for g, lc in self.robot[v].items():
                lc.set_segments(list(robot[g][:, :, [i, j]]))
            self.ghost[v].set_segments(list(self._flat(ghost, i, j)))
            self.path[v].set_data(trail[:, i], trail[:, j])
        self.cursor.set_xdata([t, t])
        speed = 'real speed' if slow == 1.0 else f'{slow:g}x slower'
        self.clock.set_text(f't = {t - s.t[0]:7.3f} s  ({speed})')
        self.canvas.restore_region(self.background)  # type: ignore[no-untyped-call]
        for artist in self.animated:
            if artist.axes is not None:
                artist.axes.draw_artist(artist)
            else:
                self.fig.draw_artist(artist)
        return bytes(self.canvas.buffer_rgba())  # type: ignore[no-untyped-call]


def _bounds(geometry: H4Geometry, state: StateSeries) -> tuple[np.ndarray, np.ndarray]:
    """Corners (m) of a box holding the robot at 50 samples of the run and the cube."""
    pts = [np.asarray(geometry.center) + geometry.cube_half_size * np.array([s, s, s])
           for s in (-1.0, 1.0)]  # fmt: skip
    for k in np.linspace(0, state.t.size - 1, 50).astype(int):
        for q, x in ((state.q[k], state.x[k]), (state.q_desired[k], state.x_desired[k])):
            if np.all(np.isfinite(q)) and np.all(np.isfinite(x)):
                pts.extend(v.reshape(-1, 3) for v in segments(skeleton(geometry, q, x)).values())
    allpts = np.concatenate([np.reshape(p, (-1, 3)) for p in pts])
    return allpts.min(axis=0) - 0.04, allpts.max(axis=0) + 0.04


def _rectangle(x: float, y: float, w: float, h: float) -> Rectangle:
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), w, h, fill=False, edgecolor='#4db34d', lw=1.0, ls='--')


def _move_start(mode: np.ndarray, k: int) -> int:
    """Index of the first sample of the move running (or last run) at sample k."""
    moving = (mode[: k + 1] == 2) | (mode[: k + 1] == 5)
    idx = np.flatnonzero(moving)
    if idx.size == 0:
        return k
    last = idx[-1]
    gaps = np.flatnonzero(~moving[: last + 1])
    return int(gaps[-1] + 1) if gaps.size else 0


def write_movie(
    state: StateSeries,
    geometry: H4Geometry,
    out: Path,
    *,
    slow: float = 1.0,
    title: str = '',
    progress: Callable[[int, int], None] | None = None,
    ffmpeg: str | None = None,
) -> MovieResult:
    """Write the movie of a run into the directory ``out`` (see :func:`movie_path`).

    Args:
        state: the run's ``/h4/state`` series.
        geometry: the robot design.
        out: output directory (created if missing).
        slow: slow-motion factor (>= 1; 1 = real speed).
        title: the figure's title.
        progress: called with (frames done, frames in all) after each frame.
        ffmpeg: the ffmpeg executable; None: the one on PATH, or a GIF when there is none.

    Returns:
        The file, its frame count, rate and duration.

    Raises:
        AnalysisError: fewer than two samples, a bad slow factor, or ffmpeg failed.
    """
    if not (math.isfinite(slow) and slow >= 1.0):
        msg = f'slow-motion factor must be 1 or more, got {slow}'
        raise AnalysisError(msg)
    _check(state)
    exe = ffmpeg if ffmpeg is not None else shutil.which('ffmpeg')
    fps = FPS if exe else GIF_FPS
    out.mkdir(parents=True, exist_ok=True)
    path = movie_path(out, slow, ffmpeg=bool(exe))
    times = frame_times(float(state.t[0]), float(state.t[-1]), fps, slow)
    index = np.clip(np.searchsorted(state.t, times, side='right') - 1, 0, state.t.size - 1)
    views = _Views(geometry, state, title)
    width, height = (int(v) for v in views.canvas.get_width_height())
    total = int(times.size)
    if exe:
        _pipe_to_ffmpeg(exe, path, views, times, index, slow, fps, (width, height), progress)
    else:
        _write_gif(path, views, times, index, slow, fps, (width, height), progress)
    return MovieResult(path, total, fps, total / fps, float(state.t[-1] - state.t[0]))


def _pipe_to_ffmpeg(
    exe: str,
    path: Path,
    views: _Views,
    times: np.ndarray,
    index: np.ndarray,
    slow: float,
    fps: int,
    size: tuple[int, int],
    progress: Callable[[int, int], None] | None,
) -> None:
    argv = [
        exe, '-y', '-loglevel', 'error', '-f', 'rawvideo', '-pix_fmt', 'rgba',
        '-s', f'{size[0]}x{size[1]}', '-r', str(fps), '-i', '-',
        '-c:v', 'libx264', '-preset', 'veryfast', '-pix_fmt', 'yuv420p',
        '-movflags', '+faststart', '-r', str(fps), str(path),
    ]  # fmt: skip
    proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stderr=subprocess.PIPE)
    assert proc.stdin is not None
    try:
        for n, (k, t) in enumerate(zip(index, times, strict=True)):
            proc.stdin.write(views.frame(int(k), float(t), slow))
            if progress is not None:
                progress(n + 1, times.size)
        proc.stdin.close()
    except BrokenPipeError:
        pass
    err = proc.stderr.read().decode(errors='replace') if proc.stderr else ''
    if proc.wait() != 0:
        msg = f'ffmpeg failed writing {path} (status {proc.returncode}): {err.strip()[-500:]}'
        raise AnalysisError(msg)


def _write_gif(
    path: Path,
    views: _Views,
    times: np.ndarray,
    index: np.ndarray,
    slow: float,
    fps: int,
    size: tuple[int, int],
    progress: Callable[[int, int], None] | None,
) -> None:
    from PIL import Image

    frames = []
    for n, (k, t) in enumerate(zip(index, times, strict=True)):
        image = Image.frombuffer('RGBA', size, views.frame(int(k), float(t), slow))
        frames.append(image.convert('RGB').resize((size[0] // 2, size[1] // 2)).quantize(64))
        if progress is not None:
            progress(n + 1, times.size)
    frames[0].save(
        path, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0
    )


def progress_bar(stream: object, width: int = 30) -> Callable[[int, int], None]:
    """A progress callback that draws ``[#####.....]  50%  150/300 frames`` on ``stream``."""

    def show(done: int, total: int) -> None:
        filled = round(width * done / total)
        line = f'\rrendering [{"#" * filled}{"." * (width - filled)}] {100 * done // total:3d}%'
        line += f'  {done}/{total} frames'
        print(line, end='\n' if done == total else '', file=stream, flush=True)  # type: ignore[call-overload]

    return show
