"""``h4 analyze BAG [--out DIR] [--move N]``: Figures 14-16 and a summary of a recorded run.

Reads the bag, prints a table of its moves beside the paper's typical move, and writes the
figures, ``summary.json`` and ``summary.md`` into ``DIR`` (default ``BAG/analysis``).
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
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``h4 analyze`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # argparse: -h (0) or bad usage (2)
        return int(exc.code or 0)

    from h4_control.analysis.bag import read_bag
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
    for seq in summary(analysis)['sequences'].values():
        print(f'{seq["topic"]}: {loss_text(seq)}')
    print(f'figures and summary written to {files.directory}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
