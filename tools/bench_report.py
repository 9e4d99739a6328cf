"""Run every benchmark and write BENCHMARKS.md: each figure beside its goal, the machine, the date.

``make bench`` runs this. Each ``test/benchmarks/bench_*.py`` is started in turn (one at a
time, so that no benchmark disturbs another) with ``--json PATH``; its printed output goes to
the terminal as it comes, and the figures it writes are collected. Ratios (the loops'
overruns against a bare loop, a burst's lateness against rest) are measured by each benchmark
within its own run, never against another run.

The report states the machine (CPU model, cores, kernel, the load average before and after
each benchmark) and the date, and marks each figure with a goal as met or missed. A
benchmark that fails is listed with its exit status and the end of its output.

Profiles: ``full`` (each benchmark's own defaults; the figures of record) and ``quick``
(shorter phases, about 15 minutes in all, for a first look). ``--update`` rewrites only the
sections of the benchmarks run (``--only``) in the existing report, the rest left as it is.

Usage (inside the environment, e.g. ``tools/with_env``)::

    python tools/bench_report.py [--profile full|quick] [--only kinematics,graph] [--update]
        [--out FILE]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import subprocess
import sys
import tempfile
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
BENCHMARKS = ROOT / 'test' / 'benchmarks'
QUICK: dict[str, list[str]] = {
    'bench_bags': [
        '--seconds',
        '20',
        '--bag-seconds',
        '20',
        '--capacity-seconds',
        '2',
        '--kills',
        '2',
    ],
    'bench_controller_core': ['--runs', '2', '--repeat', '5', '--planning-seconds', '1'],
    'bench_drive_node': ['--seconds', '10'],
    'bench_graph': ['--seconds', '20', '--moves', '5', '--burst', '40'],
    'bench_panel': ['--seconds', '10', '--rounds', '1'],
    'bench_rt_loop': ['--seconds', '5'],
}
"""Arguments of the ``quick`` profile, by benchmark (the others run with their defaults)."""
SECOND_RUNS: dict[str, list[str]] = {'bench_graph': ['--markers']}
"""Benchmarks run a second time with these arguments (a mode of their own), after the first."""
TIMEOUT = 3600.0
"""Longest a single benchmark may run (s)."""


def cpu_model() -> str:
    """The CPU model name from ``/proc/cpuinfo`` (the platform's name when absent)."""
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def load_average() -> str:
    """The 1, 5 and 15 minute load averages."""
    return ' / '.join(f'{v:.2f}' for v in os.getloadavg())


def git_revision() -> str:
    """The checkout's commit, with ``+changes`` when the tree differs from it."""
    try:
        rev = subprocess.run(
            ['git', 'rev-parse', '--short', 'HEAD'],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ['git', 'status', '--porcelain', '--untracked-files=no'],
            cwd=ROOT,
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'
    return rev + (' +changes' if dirty else '')


def run_benchmark(path: Path, args: list[str]) -> dict[str, Any]:
    """Run one benchmark with ``--json``; its figures, status, wall time, load and output."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'figures.json'
        started = f'{datetime.now(UTC):%Y-%m-%d %H:%M} UTC'
        load_before = load_average()
        t0 = time.monotonic()
        argv = [sys.executable, str(path), *args, '--json', str(out)]
        print(f'== {path.name} {" ".join(args)}', flush=True)
        lines: list[str] = []
        try:
            with subprocess.Popen(
                argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
            ) as proc:
                assert proc.stdout is not None
                for line in proc.stdout:
                    print(line, end='', flush=True)
                    lines.append(line)
                status = proc.wait(timeout=TIMEOUT)
        except subprocess.TimeoutExpired:
            proc.kill()
            status = -9
        written = json.loads(out.read_text()) if out.is_file() else {}
    return {
        'name': path.stem,
        'script': path.name,
        'args': args,
        'status': status,
        'started': started,
        'seconds': time.monotonic() - t0,
        'load_before': load_before,
        'load_after': load_average(),
        'figures': written.get('figures', []),
        'title': written.get('title', ''),
        'markdown': written.get('markdown', []),
        'tail': ''.join(lines[-15:]),
    }


def _number(value: float | None) -> str:
    if value is None:
        return '-'
    v = abs(value)
    if v == 0 or 0.01 <= v < 1e6:
        return f'{value:,.3g}' if v < 100 else f'{value:,.0f}'
    return f'{value:.3g}'


MARK = '<!-- {} -->'
"""The comment under a benchmark's heading that names its section (for ``--update``)."""


def section(r: dict[str, Any]) -> list[str]:
    """The lines of one benchmark's section: heading, command, its markdown, its figures."""
    command = ' '.join(['python', f'test/benchmarks/{r["script"]}', *r['args']])
    lines = [
        f'## {r["title"] or r["name"]}',
        MARK.format(r['name']),
        '',
        f'`{command}`: exit {r["status"]},'
        f' {r["seconds"]:.0f} s, {r["started"]}; load average before {r["load_before"]},'
        f' after {r["load_after"]}.',
    ]
    if r['status'] != 0:
        lines += ['', 'It failed; the end of its output:', '', '```', r['tail'].rstrip(), '```']
    if r['markdown']:
        lines += ['', *r['markdown']]
    if r['figures']:
        lines += ['', '| figure | value | goal | |', '|---|---|---|---|']
        for f in r['figures']:
            value = f'{_number(f["value"])} {f["unit"]}'.strip()
            goal = f'{f["op"]} {_number(f["goal"])} {f["unit"]}' if f['goal'] is not None else ''
            mark = {True: 'met', False: '**missed**', None: ''}[f['met']]
            note = f' ({f["note"]})' if f['note'] and f['value'] is not None else ''
            if f['value'] is None and f['note']:
                value = f['note']
            lines.append(f'| {f["name"]}{note} | {value} | {goal.strip()} | {mark} |')
    return lines


def update(text: str, results: list[dict[str, Any]]) -> str:
    """``text`` (a report) with the sections of ``results`` replaced, or added at its end.

    A section runs from its heading to the next heading of the same level; it is found by
    its mark (:data:`MARK`), or by a heading that is its benchmark's name or title.
    """
    parts = re.split(r'(?m)^(?=## )', text)
    for r in results:
        new = '\n'.join(section(r)) + '\n\n'
        headings = {f'## {r["name"]}', f'## {r["title"]}'} - {'## '}
        found = [
            i
            for i, part in enumerate(parts)
            if MARK.format(r['name']) in part or part.split('\n', 1)[0].strip() in headings
        ]
        if found:
            parts[found[0]] = new
        else:
            parts[-1] = parts[-1].rstrip('\n') + '\n\n'
            parts.append(new)
    return ''.join(parts).rstrip('\n') + '\n'


def render(results: list[dict[str, Any]], profile: str, started: str) -> str:
    """The text of BENCHMARKS.md."""
    with_goal = [f for r in results for f in r['figures'] if f['goal'] is not None]
    met = [f for f in with_goal if f['met'] is True]
    missed = [(r['name'], f) for r in results for f in r['figures'] if f['met'] is False]
    failed = [r for r in results if r['status'] != 0]
    lines = [
        '# h4 benchmarks',
        '',
        f'Generated by `make bench` (`tools/bench_report.py --profile {profile}`) on {started};',
        f'commit {git_revision()}. Every figure comes from this one run; a ratio is measured',
        'within one benchmark (for example the loops against a bare loop started in the same',
        'benchmark). Timings vary with the machine and with whatever else runs on it: compare',
        'figures taken on the same machine, and look at the load average beside each benchmark.',
        '',
        '## Machine',
        '',
        f'- CPU: {cpu_model()}, {os.cpu_count()} cores',
        f'- kernel: {platform.system()} {platform.release()}',
        f'- Python {platform.python_version()}',
        f'- load average (1 / 5 / 15 min) at the start: {results[0]["load_before"]}'
        if results
        else '- no benchmark ran',
        '',
        '## Summary',
        '',
        f'{len(met)} of {len(with_goal)} figures with a goal meet it;'
        f' {len(failed)} of {len(results)} benchmarks failed.',
    ]
    if missed:
        lines += ['', 'Missed:', '']
        lines += [
            f'- {name}: {f["name"]} = {_number(f["value"])} {f["unit"]} (goal {f["op"]} '
            f'{_number(f["goal"])})'
            for name, f in missed
        ]
    for r in results:
        lines += ['', *section(r)]
    return '\n'.join(lines) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Run the benchmarks and write the report; 1 if a benchmark failed."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--profile', choices=('full', 'quick'), default='full')
    parser.add_argument(
        '--only', default='', help='comma-separated benchmarks to run (e.g. kinematics,graph)'
    )
    parser.add_argument('--out', type=Path, default=ROOT / 'BENCHMARKS.md', help='report file')
    parser.add_argument(
        '--update', action='store_true', help='rewrite only these sections of the report'
    )
    args = parser.parse_args(argv)
    wanted = {f'bench_{n.strip()}' for n in args.only.split(',') if n.strip()}
    paths = [p for p in sorted(BENCHMARKS.glob('bench_*.py')) if not wanted or p.stem in wanted]
    unknown = wanted - {p.stem for p in paths}
    if unknown:
        parser.error(f'no such benchmark: {", ".join(sorted(unknown))}')
    started = f'{datetime.now(UTC):%Y-%m-%d %H:%M} UTC'
    results = []
    for path in paths:
        extra = QUICK.get(path.stem, []) if args.profile == 'quick' else []
        results.append(run_benchmark(path, extra))
        if path.stem in SECOND_RUNS:
            second = run_benchmark(path, [*SECOND_RUNS[path.stem], *extra])
            second['name'] = f'{path.stem} {" ".join(SECOND_RUNS[path.stem])}'
            results.append(second)
    if args.update and args.out.is_file():
        args.out.write_text(update(args.out.read_text(), results))
    else:
        args.out.write_text(render(results, args.profile, started))
    print(f'\nwrote {args.out}')
    return 1 if any(r['status'] != 0 for r in results) else 0


if __name__ == '__main__':
    sys.exit(main())
