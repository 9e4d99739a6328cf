"""The ``h4`` command line: one operator command per call, and bag analysis.

    h4 enable                       switch on (clears a fault)
    h4 typical                      the paper's typical move (start point, then 150 ms move)
    h4 move 25 75 -500 20           Cartesian move (mm, deg) in the fastest feasible time
    h4 joints 10 10 0 0 --duration 0.5
    h4 stop | h4 disable | h4 wait | h4 state [--si]
    h4 analyze bags/<run> [--out DIR]   Figures 14-16 and a summary of a recorded run

Positions are in mm and angles in degrees unless ``--si`` (m and rad). Each command starts a
short-lived ``/h4/operator`` node on the current ROS_DOMAIN_ID (LOCALHOST discovery unless
ROS_AUTOMATIC_DISCOVERY_RANGE says otherwise), sends its order through the controller's
services and prints the response. Exit status: 0 done, 1 refused or unreachable, 2 bad usage.
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

from h4_control.operator_commands import CommandError, build_parser

if TYPE_CHECKING:
    from collections.abc import Sequence


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``h4`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == 'analyze':
        from h4_control.analysis.cli import main as analyze  # no ROS needed

        return analyze(argv[1:])
    parser = build_parser()
    parser.epilog = 'h4 analyze BAG [--out DIR]: analyse a recorded run (see h4 analyze -h)'
    args = parser.parse_args(argv)

    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    import rclpy

    from h4_control.nodes.operator import Operator, OperatorError, execute

    rclpy.init(args=['h4'])
    operator = Operator()
    try:
        print(execute(operator, args))
        return 0
    except (CommandError, OperatorError) as err:
        print(f'h4: {err}', file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130
    finally:
        operator.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
