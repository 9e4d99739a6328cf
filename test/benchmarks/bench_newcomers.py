"""Benchmark of the 1 kHz loops at a graph's start and while newcomers join. Asserts nothing.

A newcomer is what a user adds to a running graph: a tool that starts (``h4 state``, ``ros2
topic echo``, a recorder: a new DDS participant) or a node that opens a new client or
subscription (a new endpoint of an old participant). Either is matched by every participant of
the domain, the drive's and the controller's included, while their loops run.

Each round starts drive and controller on the realtime clock with the shipped ``config/*.yaml``
and enables them as soon as the services answer (what every graph test does), then:

1. **start**: from the loops' start to 7 s after it (the mailbox's and the planning process's
   start-up fall in it): both loops' overruns since their start, the controller's faults;
2. **rest**: ``--rest`` seconds holding;
3. **newcomers**: ``--newcomers`` times, one every ``--every`` seconds, a process that
   subscribes to ``/h4/drive/encoders`` and calls ``/h4/get_state`` (and ends), and a new
   client and a new subscription in this process.

Figures of each phase: both loops' overruns (deadlines missed), the controller's longest cycle
and latest wake-up, faults, compute p99 and the rt threads' CPU; the medians over the rounds.
``--profile PATH`` runs every process on another Fast DDS profile (default: the shipped
``config/fastdds.xml``). Usage (inside the environment)::

    python test/benchmarks/bench_newcomers.py [--rounds 3] [--rest 10] [--newcomers 10]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import tempfile
import textwrap
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'graph'))

from bench_graph import Bench, CpuMeter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from report_figures import Figures

from h4_bringup.processes import allocate_domain, ros_environment
from h4_control.realtime.rt_loop import thread_os_name
from h4_interfaces.msg import EncoderCounts
from h4_interfaces.srv import GetState
from harness import Graph

FIGURES = Figures(
    'bench_newcomers', 'bench_newcomers (the loops at a start and while newcomers join)'
)
START_S = 7.0
"""The start phase: from the loops' start to this many seconds after it."""
NEWCOMER = textwrap.dedent('''
    import sys, time, rclpy
    from h4_interfaces.msg import EncoderCounts
    from h4_interfaces.srv import GetState
    rclpy.init()
    node = rclpy.create_node('h4_newcomer_' + sys.argv[1])
    got = []
    node.create_subscription(EncoderCounts, '/h4/drive/encoders', got.append, 1000)
    client = node.create_client(GetState, '/h4/get_state')
    client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(GetState.Request())
    until = time.monotonic() + 10.0
    while (len(got) < 100 or not future.done()) and time.monotonic() < until:
        rclpy.spin_once(node, timeout_sec=0.05)
    print(len(got), future.done())
''')


def phase_figures(bench: Bench, mark: tuple[int, int], meter: CpuMeter) -> dict[str, float]:
    """:meth:`LoopWatch.summary` (overruns, compute p99), the controller's longest cycle and
    latest wake-up, the rt threads' CPU."""
    out = bench.watch.summary(mark)
    c = bench.watch.stats[mark[0] + 1 :]
    out['c_longest'] = max((s.compute_max for s in c), default=math.nan)
    out['c_latest'] = max((s.lateness_max for s in c), default=math.nan)
    shares = meter.shares()
    for side in ('drive', 'controller'):
        out[f'{side}_cpu'] = shares.get(f'{side} {thread_os_name(side)}', math.nan)
    return out


def start_figures(bench: Bench, started: float, failed: str) -> dict[str, Any]:
    """Overruns since the loops' start, 7 s after it; the faults of the start."""
    bench.pause(max(START_S - (time.monotonic() - started), 0.5))
    c, d = bench.watch.stats, bench.watch.drive
    now = bench.state()
    faults = [failed] if failed else list(now.faults)
    bench.recover()
    return {
        'c_overruns': float(c[-1].overruns) if c else math.nan,
        'd_overruns': d[-1]['overruns'] if d else math.nan,
        'c_longest': max((s.compute_max for s in c), default=math.nan),
        'c_latest': max((s.lateness_max for s in c), default=math.nan),
        'faults': len(faults),
        'fault_texts': faults[:2],
    }


def one_round(domain_id: int, rest: float, newcomers: int, every: float) -> dict[str, Any]:
    """One graph: figures of its start, at rest and while newcomers join."""
    graph = Graph(domain_id, Path(tempfile.mkdtemp(prefix='h4-bench-')))
    bench = Bench(graph)
    env = ros_environment(domain_id)
    out: dict[str, Any] = {}
    try:
        started, failed = time.monotonic(), ''
        try:
            pids = bench.start('feedforward')
        except RuntimeError as err:  # the enable refused: a fault at the start
            failed = str(err)
            pids = {p.name.split('-')[0]: p.pid for p in graph.processes[-2:]}
        out['start'] = start_figures(bench, started, failed)
        mark, meter = bench.watch.mark(), CpuMeter(pids)
        bench.pause(rest)
        out['rest'] = phase_figures(bench, mark, meter)
        bench.recover()
        mark, meter, faults0 = bench.watch.mark(), CpuMeter(pids), len(bench.faults)
        answered = 0
        qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
        for k in range(newcomers):
            t0 = time.monotonic()
            tool = subprocess.Popen(
                [sys.executable, '-c', NEWCOMER, str(k)], env=env, stdout=subprocess.PIPE, text=True
            )
            graph.node.create_subscription(EncoderCounts, '/h4/drive/encoders', _ignore, qos)
            graph.node.create_client(GetState, f'/h4/get_state_{k}')  # a new endpoint pair
            bench.pause(max(every - (time.monotonic() - t0), 0.5))
            stdout, _ = tool.communicate(timeout=30.0)
            answered += stdout.split()[-1:] == ['True']
            bench.recover()
        bench.pause(2.0)
        bench.recover()
        out['newcomers'] = phase_figures(bench, mark, meter)
        out['newcomers']['faults'] = len(bench.faults) - faults0
        out['newcomers']['answered'] = answered
        out['fault_texts'] = bench.faults[faults0:][:3]
    finally:
        graph.stop_all()
        graph.close()
    return out


def _ignore(_msg: object) -> None:
    """A subscription's callback that keeps nothing."""


ROWS = (
    ('d_overruns', 'drive overruns', 1.0, ''),
    ('c_overruns', 'controller overruns', 1.0, ''),
    ('c_longest', 'controller longest cycle', 1e3, 'ms'),
    ('c_latest', 'controller latest wake-up', 1e3, 'ms'),
    ('d_comp', 'drive compute p99', 1e6, 'us'),
    ('c_comp', 'controller compute p99', 1e6, 'us'),
    ('drive_cpu', 'drive rt thread CPU', 100.0, '%'),
    ('controller_cpu', 'controller rt thread CPU', 100.0, '%'),
)


def _cell(
    runs: list[dict[str, Any]], phase: str, key: str, label: str, scale: float, unit: str
) -> str:
    """The median and the worst of a figure over the rounds (also kept for the report)."""
    values = [r[phase][key] * scale for r in runs if key in r[phase]]
    if not values:
        return ''
    median, worst = float(np.median(values)), float(max(values))
    FIGURES.add(f'{phase}: {label}, median', median, unit, note=f'worst {worst:.1f}')
    return f'{median:10.1f}{worst:10.1f}'


def main() -> None:
    """Run the rounds one after the other and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rounds', type=int, default=3, help='graphs started, one after another')
    parser.add_argument('--rest', type=float, default=10.0, help='rest phase (s)')
    parser.add_argument('--newcomers', type=int, default=10, help='newcomers a round')
    parser.add_argument('--every', type=float, default=2.0, help='s between newcomers')
    parser.add_argument('--profile', type=Path, help='a Fast DDS profile for every process')
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args()
    if args.rounds < 1 or args.newcomers < 1:
        parser.error('--rounds and --newcomers: at least 1')
    if args.profile is not None:
        if not args.profile.is_file():
            parser.error(f'--profile {args.profile}: no such file')
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(args.profile.resolve())
    lease = allocate_domain()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    print(
        f'h4 start-up and newcomers benchmark, {datetime.now(UTC):%Y-%m-%d %H:%M} UTC,'
        f' {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; {args.rounds} round(s);'
        f' {args.newcomers} newcomers a round, one every {args.every:g} s'
        + (f'; profile {args.profile}' if args.profile else '')
    )
    runs: list[dict[str, Any]] = []
    try:
        for k in range(args.rounds):
            r = one_round(lease.domain_id, args.rest, args.newcomers, args.every)
            runs.append(r)
            s, n = r['start'], r['newcomers']
            print(
                f'  round {k + 1}: start overruns drive {s["d_overruns"]:.0f}, controller'
                f' {s["c_overruns"]:.0f}, faults {s["fault_texts"]}; newcomers overruns drive'
                f' {n["d_overruns"]:.0f}, controller {n["c_overruns"]:.0f}, faults'
                f' {r["fault_texts"]}, {n["answered"]} of {args.newcomers} answered'
            )
    finally:
        lease.release()
    print(f'\n  {"":34s}{"median":>10s}{"worst":>10s}   (over the rounds)')
    for phase in ('start', 'rest', 'newcomers'):
        print(f'  {phase}')
        for key, label, scale, unit in ROWS:
            cell = _cell(runs, phase, key, label, scale, unit)
            if cell:
                print(f'    {label + (f" ({unit})" if unit else ""):32s}{cell}')
        if 'faults' in runs[0][phase]:
            total = sum(r[phase]['faults'] for r in runs)
            print(f'    {"faults (all rounds)":32s}{total:10d}')
            FIGURES.add(f'{phase}: faults, all rounds', total, '', 0.0)
    FIGURES.write(args.json)


if __name__ == '__main__':
    main()
