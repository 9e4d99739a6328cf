"""The demo (``make demo``): the paper's typical move, live, recorded to MCAP and analysed.

For each control mode (``feedforward``, then ``paper``) it starts the graph as processes on a
ROS domain of its own (drive, controller, recorder), enables the controller, moves to the
paper's start point [0, 0, -300 mm, 0], runs the typical move to [25, 75, -500 mm, 20 deg] in
150 ms, lets it settle, stops the graph and analyses the bag (Figures 14-16). It prints the
moves table of each run beside the paper's numbers and says where the bags, figures and logs
are. Usage: ``python tools/demo.py [--out DIR] [--modes feedforward,paper]``.

Exit status: 0 when every move ran to its end; 2 when one ended in FAULT or was cut (it is
recorded, analysed and named on stderr all the same); 1 when the graph did not answer.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Sequence
from pathlib import Path

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

import rclpy

from h4_bringup.launcher import Launcher, graph_specs
from h4_bringup.processes import allocate_domain
from h4_control.analysis.bag_series import read_bag
from h4_control.analysis.moves import DONE, MoveMetrics
from h4_control.analysis.report import analyze, moves_table, write_report
from h4_control.errors import OperatorError
from h4_control.operator.commands import (
    SPACE_CARTESIAN,
    TYPICAL_DURATION,
    TYPICAL_END,
    TYPICAL_START,
    MoveOrder,
)
from h4_control.operator.formatting import format_move
from h4_control.ros.nodes.operator import Operator

# Every topic of the graph (the recorder's default selection: /h4/*, /joint_states and
# /diagnostics), the two 1 kHz drive topics included; the demo waits until the recorder has
# subscribed to each of these before it moves.
DEMO_TOPICS: tuple[str, ...] = ()
GRAPH_TOPICS = (
    '/h4/state',
    '/h4/drive/command',
    '/h4/drive/encoders',
    '/h4/loop_stats',
    '/joint_states',
    '/h4/nacelle_pose',
    '/diagnostics',
)


def wait_for_recorder(operator: Operator, timeout: float) -> None:
    """Wait until the recorder subscribes to every topic of GRAPH_TOPICS."""
    deadline = time.monotonic() + timeout
    while True:
        missing = [
            t
            for t in GRAPH_TOPICS
            if not any(
                s.node_name == 'recorder' for s in operator.get_subscriptions_info_by_topic(t)
            )
        ]
        if not missing:
            return
        if time.monotonic() > deadline:
            raise OperatorError(f'the recorder never subscribed to {", ".join(missing)}')
        time.sleep(0.05)


def unfinished_moves(mode: str, moves: Sequence[MoveMetrics]) -> list[str]:
    """A sentence for each move of ``moves`` that did not run to its end (FAULT or CUT)."""
    return [
        f'{mode}: move {k} ended {m.outcome}: {m.reason}'
        for k, m in enumerate(moves, start=1)
        if m.outcome != DONE
    ]


def run_mode(mode: str, domain_id: int, out: Path, clock: str = 'realtime') -> Path:
    """Run the typical move in one control mode on ``clock``; return the bag directory."""
    bag = out / f'typical-{mode}'
    launcher = Launcher(domain_id, out / 'logs' / mode, echo=None)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain_id)
    operator = None
    try:
        for spec in graph_specs(mode, record=str(bag), topics=DEMO_TOPICS, clock=clock):
            launcher.start(spec)
        operator = Operator(timeout=30.0, context=context)
        wait_for_recorder(operator, 30.0)  # every topic recorded from the first move on
        operator.wait_for_samples(30.0)
        print(f'[{mode}] {operator.enable(True)}')
        operator.timeout = 5.0
        for order in (
            MoveOrder(TYPICAL_START, SPACE_CARTESIAN, 0.0),
            MoveOrder(TYPICAL_END, SPACE_CARTESIAN, TYPICAL_DURATION),
        ):
            operator.wait_until_settled(10.0)
            time.sleep(0.2)  # at rest before the next move
            print(f'[{mode}] {format_move(operator.move(order))}')
        operator.wait_until_settled(10.0)
        time.sleep(0.3)
        print(f'[{mode}] {operator.enable(False)}')
    finally:
        if operator is not None:
            operator.destroy_node()
        rclpy.try_shutdown(context=context)
        problems = launcher.stop()
        for line in problems:
            print(f'[{mode}] {line}', file=sys.stderr)
    return bag


def main(argv: list[str] | None = None) -> int:
    """Run the demo; return the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    parser.add_argument('--out', type=Path, default=Path('bags') / f'demo-{stamp}')
    parser.add_argument('--modes', default='feedforward,paper')
    parser.add_argument(
        '--clock',
        choices=('realtime', 'lockstep'),
        default='realtime',
        help='realtime: the drive follows the wall clock (shows whether the loop'
        ' keeps its deadlines); lockstep: the drive owns time and steps'
        ' with the controller (shows the control law alone, repeatably)',
    )
    args = parser.parse_args(argv)
    lease = allocate_domain()
    print(f'demo: ROS_DOMAIN_ID={lease.domain_id}, clock {args.clock}, output in {args.out}')
    unfinished = []  # the moves that did not end as planned, as sentences
    try:
        for mode in args.modes.split(','):
            try:
                bag = run_mode(mode, lease.domain_id, args.out, args.clock)
            except OperatorError as err:
                print(
                    f'demo: {mode}: {err} (node logs: {args.out / "logs" / mode})', file=sys.stderr
                )
                return 1
            analysis = analyze(read_bag(bag))
            files = write_report(analysis, bag / 'analysis')
            print(f'\n== {mode} mode, {args.clock} clock: {bag}')
            print(moves_table(analysis.moves))
            print(f'figures and summary: {files.directory}\n')
            unfinished += unfinished_moves(mode, analysis.moves)
    finally:
        lease.release()
    for line in unfinished:  # recorded and analysed, but the move did not run to its end
        print(f'demo: {line}', file=sys.stderr)
    return 2 if unfinished else 0


if __name__ == '__main__':
    raise SystemExit(main())
