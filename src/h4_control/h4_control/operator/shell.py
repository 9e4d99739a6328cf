"""The operator's commands carried out: one (:func:`execute`) or a shell of them (:func:`shell`).

:func:`execute` runs one parsed command of :mod:`h4_control.operator.commands` through the
operator node (:class:`h4_control.ros.nodes.operator.Operator`) and returns what to print;
``h4 <command>`` (:mod:`h4_control.operator.cli`) calls it once, the shell of
``ros2 run h4_control operator`` once a line. More: ``doc/operator.md`` (The operator node).
"""

from __future__ import annotations

import json
import shlex
import sys
from typing import TYPE_CHECKING, Any

from h4_control.errors import CommandError, OperatorError, UsageError
from h4_control.operator.commands import (
    Assignment,
    build_parser,
    check_usage,
    move_orders,
    parse_assignments,
    speed_fraction,
)
from h4_control.operator.formatting import (
    format_move,
    format_parameters,
    format_state,
    state_record,
)
from h4_control.operator.program_client import execute_program
from h4_control.operator.watch import watch
from h4_control.ros import names

if TYPE_CHECKING:
    import argparse
    from collections.abc import Callable

    from h4_control.ros.nodes.operator import Operator

__all__ = ["execute", "shell"]


def _write_stdout(text: str) -> None:
    sys.stdout.write(text)
    sys.stdout.flush()


def execute(
    operator: Operator,
    args: argparse.Namespace,
    write: Callable[[str], object] | None = None,
) -> str:
    """Carry out one parsed operator command; return what to print.

    ``watch`` writes its lines through ``write`` (default: standard output) as they come,
    and returns an empty string.
    """
    check_usage(args)
    if args.command in ('enable', 'disable'):
        return operator.enable(args.command == 'enable')
    if args.command == 'stop':
        return operator.stop()
    if args.command in ('pause', 'resume'):
        return operator.trigger(names.PAUSE if args.command == 'pause' else names.RESUME)
    if args.command == 'speed':
        value = speed_fraction(args.percent)
        return operator.set_controller_parameters([Assignment('speed_scaling', str(value))])
    if args.command == 'state':
        response = operator.state()
        if args.json:
            return json.dumps(state_record(response), indent=2)
        return format_state(response, si=args.si)
    if args.command == 'watch':
        watch(operator, args, write or _write_stdout, refresh=write is None and sys.stdout.isatty())
        return ''
    if args.command == 'wait':
        return format_state(operator.wait_until_settled(args.timeout))
    if args.command == 'gains':
        if args.gains_command == 'set':
            return operator.set_controller_parameters(parse_assignments(args.assignments))
        return format_parameters(operator.parameters())
    if args.command == 'mode':
        return operator.set_controller_parameters([Assignment('control_mode', args.mode)])
    if args.command == 'record':
        return operator.record(args.action, args.name or '')
    if args.command in ('cycle', 'program'):
        return execute_program(operator, args)
    if args.command == 'panel':
        msg = 'the panel is a process of its own: run `h4 panel` (or `ros2 run h4_control panel`)'
        raise UsageError(msg)
    out = []
    orders = move_orders(args)
    for k, order in enumerate(orders):
        if k:  # a sequence (typical): each move starts once the previous one has ended
            operator.wait_until_settled(30.0)
        out.append(format_move(operator.move(order)))
    return '\n'.join(out)


def shell(operator: Operator, stream: Any = sys.stdin) -> int:
    """Read commands from ``stream`` until EOF or ``quit``; return the exit status."""
    parser = build_parser(prog='', exit_on_error=False)
    interactive = stream.isatty()
    while True:
        if interactive:
            print('h4> ', end='', flush=True)
        line = stream.readline()
        if not line or line.strip() in ('quit', 'exit'):
            return 0
        if not line.strip() or line.lstrip().startswith('#'):
            continue
        if line.strip() in ('help', '?'):
            print(parser.format_help())
            continue
        try:
            text = execute(operator, parser.parse_args(shlex.split(line)))
            if text:
                print(text, flush=True)
        except (CommandError, OperatorError) as err:
            print(f'error: {err}', flush=True)
