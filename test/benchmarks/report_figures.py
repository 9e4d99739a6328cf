"""Machine-readable figures of a benchmark, for ``tools/bench_report.py``.

Each benchmark prints its figures for a reader and, given ``--json PATH``, also writes them
to ``PATH`` as one JSON object::

    {"bench": "bench_kinematics", "figures": [
        {"name": "single inverse", "value": 8.1, "unit": "us", "goal": 20.0, "op": "<=",
         "met": true, "note": ""}, ...]}

``goal`` is None for a figure without a goal (shown for context); ``op`` says which side of
the goal is good (``<=`` or ``>=``); ``met`` is None without a goal, or when the value is not
a finite number (a phase that did not run). A benchmark may also give its section a
``title`` and ``markdown`` lines (a table of its own), which the report prints before the
figures.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Any

__all__ = ['Figures', 'json_option']


class Figures:
    """The figures of one benchmark run, in the order they were measured.

    Args:
        bench: the benchmark's name.
        title: the heading of its section in the report ('' = the name).
    """

    def __init__(self, bench: str, title: str = '') -> None:
        self.bench = bench
        self.title = title
        self.rows: list[dict[str, Any]] = []
        self.markdown: list[str] = []
        """Lines of markdown the report prints in the section, before the figures."""

    def add(
        self,
        name: str,
        value: float,
        unit: str,
        goal: float | None = None,
        op: str = '<=',
        note: str = '',
    ) -> None:
        """Record one figure (``value`` in ``unit``) with its goal, if it has one."""
        if op not in ('<=', '>='):
            msg = f'op must be "<=" or ">=", got {op!r}'
            raise ValueError(msg)
        v = float(value)
        met = None
        if goal is not None and math.isfinite(v):
            met = v <= goal if op == '<=' else v >= goal
        self.rows.append(
            {
                'name': name,
                'value': v if math.isfinite(v) else None,
                'unit': unit,
                'goal': goal,
                'op': op,
                'met': met,
                'note': note,
            }
        )

    def write(self, path: str | Path | None) -> None:
        """Write the figures as JSON to ``path`` (nothing when ``path`` is None)."""
        if path is None:
            return
        out: dict[str, Any] = {'bench': self.bench, 'figures': self.rows}
        if self.title:
            out['title'] = self.title
        if self.markdown:
            out['markdown'] = self.markdown
        Path(path).write_text(json.dumps(out, indent=1))


def json_option(argv: list[str] | None = None) -> tuple[str | None, list[str]]:
    """Take ``--json PATH`` out of ``argv`` (default ``sys.argv[1:]``): (PATH or None, rest).

    For the benchmarks that read their arguments by position.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if '--json' in args:
        i = args.index('--json')
        if i + 1 >= len(args):
            msg = '--json needs a path'
            raise SystemExit(msg)
        path = args[i + 1]
        del args[i : i + 2]
        return path, args
    return None, args
