"""``h4 bag info DIR`` and ``h4 bag recover DIR``: look into a bag, repair an unfinished one.

    h4 bag info bags/run1            # like ros2 bag info: files, size, duration, topics
    h4 bag recover bags/run1         # after a crash: rebuild the index and metadata.yaml

Exit status: 0 done, 1 the bag cannot be read or recovered (the reason on stderr), 2 bad
usage. Neither needs ROS.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from h4_control.errors import AnalysisError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.recording.recover import RecoverReport

__all__ = ["build_parser", "main", "recover_text"]

PROG = 'h4 bag'


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of ``h4 bag``."""
    parser = argparse.ArgumentParser(
        prog=PROG, description='Inspect and repair rosbag2 (MCAP) bags.'
    )
    verbs = parser.add_subparsers(dest='verb', required=True, metavar='{info,recover}')
    info = verbs.add_parser(
        'info',
        help='print a bag\'s metadata, like `ros2 bag info`',
        description='Print the files, size, storage, distribution, '
        'duration (s), start and end times, message count and '
        'topics (type, count, mean rate in Hz, serialization '
        'format) of a bag.',
    )
    info.add_argument('bag', type=Path, help='bag directory (with metadata.yaml)')
    recover = verbs.add_parser(
        'recover',
        help='rebuild an unfinished bag (no metadata.yaml, file cut short)',
        description='Keep every complete record of each MCAP file of the bag, write it again '
        'with its index and summary, and write metadata.yaml. The original of a '
        'rewritten file is kept as <name>.mcap.orig. A whole bag is left alone.',
    )
    recover.add_argument('bag', type=Path, help='bag directory')
    recover.add_argument(
        '--no-backup', action='store_true', help='do not keep the originals of rewritten files'
    )
    recover.add_argument(
        '--force', action='store_true', help='rewrite every file and metadata.yaml, even if whole'
    )
    return parser


def recover_text(report: RecoverReport) -> str:
    """What ``h4 bag recover`` prints about its work."""
    lines = []
    for f in report.files:
        if not f.rewritten:
            lines.append(f'{f.name}: whole ({f.messages} messages), left as it is')
            continue
        text = (
            f'{f.name}: {f.problem}; kept {f.messages} messages'
            + (
                f' ({f.partial_messages} of them from a chunk cut short)'
                if f.partial_messages
                else ''
            )
            + f' ({f.kept_bytes} bytes), discarded {f.discarded_bytes} bytes at its end'
        )
        if f.backup:
            text += f'; the original is now {f.backup}'
        lines.append(text)
    info = report.info
    if report.metadata_written:
        lines.append(
            f'{report.path / "metadata.yaml"} written: {info.message_count} messages, '
            f'{len(info.topics)} topics, {info.duration * 1e-9:.3f} s'
        )
    else:
        lines.append(
            f'{report.path}: nothing to recover (every file is whole and metadata.yaml '
            'is readable; --force rewrites them anyway)'
        )
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``h4 bag`` with ``argv`` (default ``sys.argv[1:]``); return the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    except SystemExit as exc:  # argparse: -h (0) or bad usage (2)
        return int(exc.code or 0)
    try:
        if args.verb == 'info':
            from h4_control.analysis.bag_info import format_info
            from h4_control.recording.bagdir import open_bag

            print(format_info(open_bag(args.bag)))
        else:
            from h4_control.recording.recover import recover_bag

            print(recover_text(recover_bag(args.bag, backup=not args.no_backup, force=args.force)))
    except (AnalysisError, OSError) as err:
        print(f'{PROG} {args.verb}: error: {err}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
