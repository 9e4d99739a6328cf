"""``h4 analyze BAG [--out DIR] [--move N] [--movie [--slow N]]``: Figures 14-16 and a summary.

Reads the bag, prints a table of its moves beside the paper's typical move (and, for each
program run, its cycles and legs, :mod:`h4_control.analysis.program_runs`), and writes the
figures, ``summary.json`` and ``summary.md`` into ``DIR`` (default ``BAG/analysis``). With
``--movie``, also a movie of the run (the robot in three views beside its tracking error,
:mod:`h4_control.analysis.movie`), drawn from ``/h4/state`` alone, at real speed or
``--slow N`` times slower.
Exit status: 0 done, 1 the bag cannot be analysed (the reason on stderr), 2 bad usage.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from h4_control.errors import AnalysisError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.analysis.bag_series import BagData

__all__ = ["build_parser", "main"]

PROG = 'h4 analyze'


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``h4 analyze``."""
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Reproduce the paper\'s Figures 14-16 from a bag recorded by '
        '`ros2 run h4_control recorder`, and summarise its moves.',
    )
    parser.add_argument('bag', type=Path, help='bag directory (with metadata.yaml)')
    parser.add_argument(
        '--out', type=Path, default=None, help='output directory (default: BAG/analysis)'
    )
    parser.add_argument(
        '--move',
        type=int,
        default=None,
        metavar='N',
        help='1-based move shown in the figures (default: the paper\'s '
        'typical move if recorded, else the fastest)',
    )
    parser.add_argument(
        '--movie',
        action='store_true',
        help='also write a movie of the run into DIR: movie.mp4 (a GIF without ffmpeg)',
    )
    parser.add_argument(
        '--slow',
        type=float,
        default=1.0,
        metavar='N',
        help='with --movie: play the run N times slower (default 1, real speed)',
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``h4 analyze`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # argparse: -h (0) or bad usage (2)
        return int(exc.code or 0)
    if not (args.slow >= 1.0 and args.slow < float('inf')):
        print(f'{PROG}: error: --slow must be 1 or more, got {args.slow:g}', file=sys.stderr)
        return 2

    from h4_control.analysis.bag_series import read_bag
    from h4_control.analysis.program_runs import cycles_table, legs_table
    from h4_control.analysis.report import (
        analyze,
        loss_text,
        moves_table,
        summary,
        write_report,
    )

    out = args.out if args.out is not None else args.bag / 'analysis'
    try:
        data = read_bag(args.bag)
        analysis = analyze(data, args.move)
    except (AnalysisError, IndexError) as err:
        print(f'{PROG}: error: {err}', file=sys.stderr)
        return 1
    try:
        files = write_report(analysis, out)
    except OSError as err:
        print(f'{PROG}: error: cannot write the report to {out}: {err}', file=sys.stderr)
        return 1

    print(f'{data.path}: {data.duration:.2f} s, {len(analysis.moves)} move(s)')
    if analysis.moves:
        print(moves_table(analysis.moves))
    else:
        print('no move recorded (the controller never was in MODE_MOVING)')
    for run in analysis.programs:
        print(f'program run {run.index}: {run.t_start:.3f} s to {run.t_end:.3f} s')
        print(cycles_table(run))
        print(legs_table(run))
    for seq in summary(analysis)['sequences'].values():
        print(f'{seq["topic"]}: {loss_text(seq)}')
    print(f'figures and summary written to {files.directory}')
    if args.movie:
        return _movie(data, out, args.slow)
    return 0


def _movie(data: BagData, out: Path, slow: float) -> int:
    """Write the movie of the run in ``data`` into ``out``; return the exit status."""
    from h4_control.analysis.bag_series import STATE_TOPIC
    from h4_control.analysis.movie import progress_bar, write_movie
    from h4_control.model.robot_params import default_robot_file
    from h4_kinematics import H4Geometry

    state = data.state
    if state is None or state.t.size < 2:
        present = ', '.join(sorted(data.topics)) or 'no topics'
        msg = (
            f'no movie: bag {data.path} has no {STATE_TOPIC} messages (it holds {present});'
            f' the movie is drawn from {STATE_TOPIC} (ControllerState: q, x, x_desired)'
        )
        print(f'{PROG}: error: {msg}', file=sys.stderr)
        return 1
    geometry = H4Geometry.from_yaml(default_robot_file())
    title = f'{data.path.name}: {state.t[-1] - state.t[0]:.2f} s'
    try:
        movie = write_movie(
            state, geometry, out, slow=slow, title=title, progress=progress_bar(sys.stderr)
        )
    except (AnalysisError, OSError) as err:
        print(f'{PROG}: error: no movie: {err}', file=sys.stderr)
        return 1
    print(
        f'movie written to {movie.path}: {movie.frames} frames at {movie.fps} fps,'
        f' {movie.duration:.2f} s for {movie.run_duration:.2f} s of the run'
    )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
