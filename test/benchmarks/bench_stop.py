"""Benchmark of the stop on the live graph: reaction, stopping time and distance. Asserts nothing.

Drive and controller on the realtime clock with the shipped ``config/*.yaml``. Each trial
starts a Cartesian move, sends ``/h4/stop`` at a random point of it and reads every
``/h4/state``:

- **reaction**: from the request's send time (this process, system clock) to the stamp of
  the first ``MODE_STOPPING`` state (the controller's cycle stamp, system clock), and to the
  reply;
- **at rest**: cycles from the first STOPPING state to HOLDING, beside the predicted time
  of the reply;
- **on the line**: the largest distance of ``x_desired`` from the move's line while stopping;
- **stopping data** (ISO 10218-1): stopping time and nacelle distance of stops at 33, 66 and
  100 % of the fastest typical move's peak speed, live and offline.

``--trials`` stops at rest, then as many with ``--hogs`` CPU-bound processes beside the
graph (ended by PID). Usage (inside the environment)::

    python test/benchmarks/bench_stop.py [--trials 10] [--hogs 4] [--json PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from rclpy.serialization import deserialize_message
from std_srvs.srv import Trigger

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'graph'))

from bench_graph import Bench
from report_figures import Figures

from h4_bringup.processes import allocate_domain
from h4_control import simulation as sim
from h4_control.plant.drive_model import DriveConfig
from h4_interfaces.msg import ControllerState
from harness import Graph

if TYPE_CHECKING:
    from collections.abc import Callable

START = [0.0, 0.0, -0.30, 0.0]
END = [0.025, 0.075, -0.50, math.radians(20.0)]  # the paper's typical move
LONG = [0.1, 0.1, -0.5, 0.4]  # a 1 s move for the reaction trials
STOPPING = ControllerState.MODE_STOPPING
HOLDING = ControllerState.MODE_HOLDING
HOG = 'while True: pass'


def line_offset(x: np.ndarray, a: list[float], b: list[float]) -> np.ndarray:
    """Distance (m) of each pose's point from the line a-b."""
    p, q = np.asarray(a[:3]), np.asarray(b[:3])
    u = (q - p) / np.linalg.norm(q - p)
    d = x[:, :3] - p
    return np.linalg.norm(d - np.outer(d @ u, u), axis=1)


def one_stop(
    bench: Bench,
    raw: list[bytes],
    target: list[float],
    duration: float,
    at: float | Callable[[list[bytes]], bool],
) -> dict[str, Any]:
    """Move START -> target in ``duration`` (0 = fastest), stop ``at`` s in; the figures.

    ``at`` may instead be a test of the states received so far: the stop is sent once it
    holds.
    """
    g = bench.graph
    bench.move(START)
    bench.settle()
    raw.clear()
    reply = bench.move(target, duration)
    if not reply.accepted:
        return {'error': reply.message}
    g.spin_until(lambda: bench.state().state.mode == ControllerState.MODE_MOVING, 10.0, 'the move')
    if callable(at):
        g.spin_until(lambda: at(raw), 10.0, 'the point of the stop')
    else:
        bench.pause(at)
    sent = time.time_ns()
    stopped = g.call(Trigger, '/h4/stop', Trigger.Request())
    replied = time.time_ns()
    final = bench.settle(10.0)
    g.spin_until(  # every state up to the one the settle saw has arrived here
        lambda: (
            bool(raw) and deserialize_message(raw[-1], ControllerState).cycle >= final.state.cycle
        ),
        10.0,
        'the states of the stop',
    )
    states = [deserialize_message(m, ControllerState) for m in raw]
    modes = np.array([s.mode for s in states])
    hit = np.flatnonzero(modes == STOPPING)
    out: dict[str, Any] = {
        'reply': stopped.message,
        'reply_ms': (replied - sent) * 1e-6,
        'final': int(final.state.mode),
        'faults': list(final.faults),
    }
    if not hit.size:
        out['error'] = f'no STOPPING state ({stopped.message})'
        return out
    first = int(hit[0])
    rest = first + int(np.argmax(modes[first:] != STOPPING))
    s0 = states[first]
    out['reaction_ms'] = (s0.stamp.sec * 1_000_000_000 + s0.stamp.nanosec - sent) * 1e-6
    out['stop_ms'] = float(states[rest].cycle - s0.cycle)
    predicted = stopped.message.partition('at rest in ')[2].split(' s')[0]
    out['predicted_ms'] = float(predicted) * 1e3 if predicted else math.nan
    x_desired = np.array([s.x_desired for s in states[first - 1 : rest + 1]])
    out['line_mm'] = float(np.max(line_offset(x_desired, START, target))) * 1e3
    out['distance_mm'] = float(
        np.sum(np.linalg.norm(np.diff(x_desired[:, :3], axis=0), axis=1)) * 1e3
    )
    prior = np.array([s.x_desired for s in states[max(first - 3, 0) : first]])
    out['speed'] = (
        float(np.linalg.norm(prior[-1, :3] - prior[-2, :3]) / 1e-3) if len(prior) >= 2 else 0.0
    )
    out['rest_mode'] = int(modes[rest])
    return out


def offline_stopping(fractions: tuple[float, ...]) -> list[dict[str, float]]:
    """Stops of the typical move (offline) where its desired speed is each fraction of its peak."""
    robot = sim.load_robot(sim.CONFIG)
    center = tuple(float(v) for v in robot.kin.geometry.center_pose)
    drive = DriveConfig(initial_pose=center)
    base = [sim.enable(0.002), sim.move(0.010, START, duration=0.2)]
    free = sim.simulate(
        [*base, sim.move(0.26, END, duration=0.15)], 0.5, robot=robot, drive_config=drive
    )
    speed = np.linalg.norm(np.diff(free.x_desired[:, :3], axis=0), axis=1) / 1e-3
    k0 = 260
    peak_k = k0 + int(np.argmax(speed[k0:]))
    rows = []
    for fraction in fractions:
        # The first cycle of the move at which the desired speed reaches the fraction.
        k = k0 + int(np.argmax(speed[k0 : peak_k + 1] >= fraction * speed[peak_k] - 1e-12))
        run = sim.simulate(
            [*base, sim.move(0.26, END, duration=0.15), sim.stop((k + 1) * 1e-3)],
            0.6,
            robot=robot,
            drive_config=drive,
        )
        modes = run.mode
        first = int(np.argmax(modes == STOPPING))
        rest = first + int(np.argmax(modes[first:] != STOPPING))
        xd = run.x_desired[first - 1 : rest + 1, :3]
        rows.append(
            {
                'fraction': fraction,
                'speed': float(speed[first - 1]),
                'time_ms': float(rest - first),
                'distance_mm': float(np.sum(np.linalg.norm(np.diff(xd, axis=0), axis=1)) * 1e3),
                'max_error_mm': float(
                    np.max(
                        np.linalg.norm(
                            run.x[first:rest, :3] - run.x_desired[first:rest, :3], axis=1
                        )
                    )
                    * 1e3
                ),
            }
        )
    return rows


def live_stopping(bench: Bench, raw: list[bytes], fractions: tuple[float, ...]) -> list[dict]:
    """The same stops on the live graph: the stop sent at the offline cycle of each speed."""
    rows = []
    peak = 1.875 * float(np.linalg.norm(np.subtract(END[:3], START[:3]))) / 0.15  # m/s

    def reached(fraction: float) -> Callable[[list[bytes]], bool]:
        def test(raw: list[bytes]) -> bool:
            if len(raw) < 2:
                return False
            a, b = (deserialize_message(m, ControllerState) for m in raw[-2:])
            speed = np.linalg.norm(np.subtract(b.x_desired[:3], a.x_desired[:3])) / 1e-3
            return b.mode == ControllerState.MODE_MOVING and speed >= fraction * peak * 0.99

        return test

    for fraction in fractions:
        out = one_stop(bench, raw, END, 0.15, reached(fraction))
        out['fraction'] = fraction
        rows.append(out)
    return rows


def summary(rows: list[dict[str, Any]], key: str) -> str:
    values = np.array([r[key] for r in rows if key in r and math.isfinite(r[key])])
    if not values.size:
        return 'none'
    return f'median {np.median(values):.2f}, worst {values.max():.2f}, n {values.size}'


def trials(bench: Bench, raw: list[bytes], n: int, rng: np.random.Generator) -> list[dict]:
    return [one_stop(bench, raw, LONG, 1.0, float(rng.uniform(0.2, 0.7))) for _ in range(n)]


def add_figures(figures: Figures, label: str, rows: list[dict[str, Any]]) -> None:
    """The goals of the stop (issue of record: median <= 3 ms, worst <= 10 ms, no failure)."""
    reaction = np.array([r['reaction_ms'] for r in rows if 'reaction_ms' in r])
    failed = sum('error' in r or r.get('rest_mode') != HOLDING for r in rows)
    late = sum(r.get('stop_ms', 0.0) > r.get('predicted_ms', math.inf) + 2.0 for r in rows)
    median = float(np.median(reaction)) if reaction.size else math.nan
    worst = float(reaction.max()) if reaction.size else math.nan
    figures.add(f'stop {label}: request to first STOPPING state, median', median, 'ms', 3.0)
    figures.add(f'stop {label}: request to first STOPPING state, worst', worst, 'ms', 10.0)
    figures.add(f'stop {label}: stops failed or not at rest', failed, '', 0.0)
    figures.add(f'stop {label}: at rest later than predicted + 2 ms', late, '', 0.0)


def print_trials(title: str, rows: list[dict[str, Any]], load: tuple[float, ...]) -> None:
    bad = [r for r in rows if 'error' in r or r.get('rest_mode') != HOLDING]
    late = [r for r in rows if r.get('stop_ms', 0.0) > r.get('predicted_ms', math.inf) + 2.0]
    print(f'\n== {title} (load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f})')
    print(f'  request -> first STOPPING state (ms): {summary(rows, "reaction_ms")}')
    print(f'  request -> reply (ms):                {summary(rows, "reply_ms")}')
    print(f'  first STOPPING -> HOLDING (ms):       {summary(rows, "stop_ms")}')
    print(f'  predicted (ms):                       {summary(rows, "predicted_ms")}')
    print(f'  x_desired off the line (mm):          {summary(rows, "line_mm")}')
    print(f'  stops failed or not HOLDING: {len(bad)}; later than predicted + 2 ms: {len(late)}')
    for r in bad:
        print(f'    {r.get("error") or r.get("reply")} faults {r.get("faults")}')


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--trials', type=int, default=10)
    parser.add_argument('--hogs', type=int, default=4)
    parser.add_argument('--json', type=Path, help='the figures, for tools/bench_report.py')
    parser.add_argument('--raw', type=Path, help='every trial, as JSON')
    args = parser.parse_args()
    rng = np.random.default_rng(7)
    fractions = (0.33, 0.66, 1.0)
    results: dict[str, Any] = {'offline': offline_stopping(fractions)}
    lease = allocate_domain()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    graph = Graph(lease.domain_id, Path(tempfile.mkdtemp(prefix='bench_stop-')))
    hogs: list[subprocess.Popen[bytes]] = []
    try:
        raw = graph.collect(ControllerState, '/h4/state', qos=20000, raw=True)
        bench = Bench(graph)
        bench.start()
        results['rest'] = trials(bench, raw, args.trials, rng)
        print_trials('stops at rest', results['rest'], os.getloadavg())
        results['live'] = live_stopping(bench, raw, fractions)
        hogs = [subprocess.Popen([sys.executable, '-c', HOG]) for _ in range(args.hogs)]
        bench.pause(3.0)
        results['hogs'] = trials(bench, raw, args.trials, rng)
        print_trials(
            f'stops with {args.hogs} CPU-bound processes beside', results['hogs'], os.getloadavg()
        )
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
        graph.stop_all()
        graph.close()
        lease.release()
    print(
        '\n== stopping data (ISO 10218-1), the typical move stopped at a fraction of its peak speed'
    )
    print('  speed %   offline: speed (m/s) time (ms) distance (mm)   live: speed time distance')
    for off, live in zip(results['offline'], results['live'], strict=True):
        print(
            f'  {off["fraction"] * 100:5.0f}   {off["speed"]:6.2f} {off["time_ms"]:6.0f} '
            f'{off["distance_mm"]:8.2f}   {live.get("speed", math.nan):6.2f} '
            f'{live.get("stop_ms", math.nan):6.0f} {live.get("distance_mm", math.nan):8.2f}'
        )
    figures = Figures('bench_stop')
    add_figures(figures, 'at rest', results['rest'])
    add_figures(figures, f'with {args.hogs} CPU-bound processes', results['hogs'])
    for off, live in zip(results['offline'], results['live'], strict=True):
        pct = f'{off["fraction"] * 100:.0f} %'
        figures.add(f'stopping time from {pct} of peak speed, offline', off['time_ms'], 'ms')
        figures.add(f'stopping distance from {pct}, offline', off['distance_mm'], 'mm')
        figures.add(f'stopping time from {pct}, live', live.get('stop_ms', math.nan), 'ms')
        figures.add(f'stopping distance from {pct}, live', live.get('distance_mm', math.nan), 'mm')
    figures.write(args.json)
    if args.raw:
        args.raw.write_text(json.dumps(results, indent=2, default=str))


if __name__ == '__main__':
    main()
