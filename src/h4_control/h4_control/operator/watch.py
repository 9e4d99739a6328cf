"""``h4 watch``: a state line refreshed a few times a second until Ctrl-C (or ``--count``).

:func:`watch` queries the controller's state through the operator node and writes one
:func:`~h4_control.operator.formatting.format_watch_line` per refresh, in place on a
terminal; a controller that goes away is reported on the line, and the watch goes on.
More: ``doc/operator.md`` (The command language).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

from h4_control.errors import OperatorError
from h4_control.operator.formatting import format_watch_line

if TYPE_CHECKING:
    import argparse
    from collections.abc import Callable

    from h4_control.ros.nodes.operator import Operator

__all__ = ["watch"]


def watch(
    operator: Operator,
    args: argparse.Namespace,
    write: Callable[[str], object],
    refresh: bool,
) -> None:
    """Query the state ``args.rate`` times a second and write one line each (until Ctrl-C).

    Args:
        operator: the node.
        args: parsed ``watch`` arguments (``rate``, ``si``, ``count``).
        write: where text goes (``sys.stdout.write``).
        refresh: rewrite one line in place (a terminal) instead of one line per refresh.

    Raises:
        OperatorError: the controller was not there at the first query.
    """
    period = 1.0 / args.rate
    line = format_watch_line(operator.state(), si=args.si)  # fails fast when it is absent
    shown = 0
    next_at = time.monotonic()
    while True:
        write(f'\r{line}\x1b[K' if refresh else f'{line}\n')
        shown += 1
        if args.count and shown >= args.count:
            break
        next_at += period
        time.sleep(max(0.0, next_at - time.monotonic()))
        try:
            line = format_watch_line(operator.state(), si=args.si)
        except OperatorError as err:  # the controller went away: say so, keep watching
            line = f'-- {err}'
    if refresh:
        write('\n')
