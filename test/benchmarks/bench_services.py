"""Benchmark: does service traffic disturb the control loop? Prints figures, asserts nothing.

Drive and controller on the realtime clock with the shipped ``config/*.yaml``. Phases of
``--seconds`` alternate, ``--rounds`` times, side by side in one run:

- **rest**: the robot holds still, no service call;
- **burst**: ``--burst`` Move requests sent back to back (every other one refused as too fast,
  the rest short moves, refused as busy while one runs) while ``/h4/get_state`` is called at
  20 Hz.

For each phase: the controller loop's wake-up lateness (p50, p99, max, from every
``/h4/state``'s ``lateness``), the number of states missing (skipped cycles), and the ratio
of the burst's p99 to the rest's (goal: <= 1.5). Usage (inside the environment)::

    python test/benchmarks/bench_services.py [--seconds 10] [--rounds 2] [--burst 60]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rclpy.serialization import deserialize_message

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'graph'))

from bench_graph import Bench
from report_figures import Figures

from h4_bringup.processes import allocate_domain
from h4_interfaces.msg import ControllerState
from h4_interfaces.srv import GetState, Move
from harness import Graph

START = [0.0, 0.0, -0.4, 0.0]


def lateness(raw: list[bytes]) -> tuple[np.ndarray, int]:
    """The states' lateness (s) and the cycles missing between the first and the last."""
    states = [deserialize_message(m, ControllerState) for m in raw]
    cycles = np.array([s.cycle for s in states])
    late = np.array([s.lateness for s in states])
    missing = int(cycles[-1] - cycles[0] + 1 - len(cycles)) if len(cycles) else 0
    return late, missing


def rest(bench: Bench, raw: list[bytes], seconds: float) -> tuple[np.ndarray, int]:
    raw.clear()
    bench.pause(seconds)
    return lateness(raw)


def burst(
    bench: Bench, raw: list[bytes], seconds: float, count: int, rng: np.random.Generator
) -> tuple[np.ndarray, int, int]:
    """``count`` Move requests and get_state at 20 Hz, for at least ``seconds``."""
    g = bench.graph
    queries = [0]

    def query() -> None:
        g.client(GetState, '/h4/get_state').call_async(GetState.Request())
        queries[0] += 1

    timer = g.node.create_timer(0.05, query)
    raw.clear()
    end = time.monotonic() + seconds
    try:
        for k in range(count):
            if k % 2 == 0:
                target, duration = [0.1, 0.1, -0.5, 0.3], 0.01  # too fast: refused
            else:
                offset = rng.uniform(-0.02, 0.02, 2)
                target, duration = [float(offset[0]), float(offset[1]), -0.4, 0.0], 0.0
            g.call(Move, '/h4/move', Move.Request(target=target, duration=duration))
        bench.pause(max(0.0, end - time.monotonic()))
    finally:
        g.node.destroy_timer(timer)
    late, missing = lateness(raw)
    return late, missing, queries[0]


def row(name: str, late: np.ndarray, missing: int, note: str = '') -> float:
    p50, p99 = np.percentile(late, [50, 99]) if late.size else (math.nan, math.nan)
    print(
        f'  {name:6s} states {late.size:6d}  missing {missing:5d}  lateness p50 {p50 * 1e6:7.1f}'
        f'  p99 {p99 * 1e6:7.1f}  max {late.max() * 1e6 if late.size else math.nan:8.1f} us'
        f'  {note}'
    )
    return float(p99)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--burst', type=int, default=60)
    parser.add_argument('--json', type=Path, help='the figures, for tools/bench_report.py')
    args = parser.parse_args()
    rng = np.random.default_rng(3)
    lease = allocate_domain()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    graph = Graph(lease.domain_id, Path(tempfile.mkdtemp(prefix='bench_services-')))
    ratios = []
    try:
        raw = graph.collect(ControllerState, '/h4/state', qos=20000, raw=True)
        bench = Bench(graph)
        bench.start()
        bench.move(START)
        bench.settle()
        bench.pause(2.0)
        load = os.getloadavg()
        print(f'controller loop lateness, rest vs service burst (load average {load[0]:.2f})')
        for k in range(args.rounds):
            p_rest = row('rest', *rest(bench, raw, args.seconds))
            late, missing, queries = burst(bench, raw, args.seconds, args.burst, rng)
            p_burst = row(
                'burst', late, missing, f'{args.burst} Move requests, {queries} get_state'
            )
            bench.settle()
            ratios.append(p_burst / p_rest)
            print(f'  round {k + 1}: burst p99 / rest p99 = {ratios[-1]:.2f}')
    finally:
        graph.stop_all()
        graph.close()
        lease.release()
    print(f'ratio (goal <= 1.5): {", ".join(f"{r:.2f}" for r in ratios)}')
    figures = Figures('bench_services')
    for k, ratio in enumerate(ratios):
        figures.add(f'lateness p99, service burst / rest, round {k + 1}', ratio, '', 1.5)
    figures.write(args.json)


if __name__ == '__main__':
    main()
