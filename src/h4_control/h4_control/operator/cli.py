"""The ``h4`` command line: one operator command per call, and bag analysis.

:func:`main` runs one command (``h4 enable``, ``h4 move 25 75 -500 20``, ``h4 analyze BAG``,
...) through a short-lived ``/h4/operator`` node and prints the answer; positions in mm and
angles in degrees unless ``--si``. Exit status: 0 done, 1 refused or unreachable, 2 bad
usage. The commands: ``doc/operator.md`` (The ``h4`` command line).
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

from h4_control.errors import CommandError, OperatorError, UsageError
from h4_control.operator.commands import build_parser, check_usage

if TYPE_CHECKING:
    from collections.abc import Sequence

DISCOVERY_TIMEOUT = 2.5  # s a command waits for a service while no h4 node is in sight
DISCOVERY_TIMEOUT_VARIABLE = 'H4_DISCOVERY_TIMEOUT'  # overrides it (s), for a busy machine
RESPONSE_TIMEOUT = 5.0  # s a command waits for a response


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``h4`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == 'analyze':
        from h4_control.analysis.analyze_command import main as analyze  # no ROS needed

        return analyze(argv[1:])
    if argv and argv[0] == 'bag':
        from h4_control.analysis.bag_command import main as bag  # info, recover: no ROS needed

        return bag(argv[1:])
    if argv and argv[0] == 'play':
        from h4_control.ros.nodes.player import main as play

        return play(argv[1:])
    parser = build_parser()
    parser.epilog = 'h4 analyze BAG [--out DIR]: analyse a recorded run (see h4 analyze -h)'
    args = parser.parse_args(argv)
    try:
        check_usage(args)
    except UsageError as err:
        parser.print_usage(sys.stderr)
        print(f'h4: error: {err}', file=sys.stderr)
        return 2

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if args.command == 'panel':
        from h4_control.ros.nodes.panel import main as panel

        return panel(
            [
                'h4-panel',
                '--ros-args',
                '-p',
                f'port:={args.port}',
                '-p',
                f"address:='{args.address}'",
            ]
        )
    import rclpy
    from rclpy.executors import ExternalShutdownException

    from h4_control.operator.shell import execute
    from h4_control.ros.nodes.operator import Operator

    rclpy.init(args=['h4'])
    try:
        discovery = float(os.environ.get(DISCOVERY_TIMEOUT_VARIABLE, DISCOVERY_TIMEOUT))
    except ValueError:
        print(
            f'h4: error: {DISCOVERY_TIMEOUT_VARIABLE} must be a number of seconds', file=sys.stderr
        )
        return 2
    operator = Operator(timeout=RESPONSE_TIMEOUT, discovery_timeout=discovery)
    try:
        text = execute(operator, args)
        if text:
            print(text)
        return 0
    except UsageError as err:
        parser.print_usage(sys.stderr)
        print(f'h4: error: {err}', file=sys.stderr)
        return 2
    except (CommandError, OperatorError) as err:
        print(f'h4: {err}', file=sys.stderr)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0 if args.command == 'watch' else 130
    except Exception:
        if rclpy.ok():
            raise
        # A Ctrl-C shuts the ROS context down at once (rclpy's signal handler), so a call in
        # progress fails on the invalid context before Python raises KeyboardInterrupt.
        return 0 if args.command == 'watch' else 130
    finally:
        operator.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
