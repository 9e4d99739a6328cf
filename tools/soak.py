"""Soak run of the live graph: random feasible moves for a long time, with the recorder on.

``make soak`` (not part of ``make test``) runs, on a ROS domain of its own:

1. **floor**: two bare real-time loops alone (graph stopped), on the drive's and the
   controller's deadlines, for ``--floor-seconds``: the overruns this machine gives any loop
   (the functions of ``test/benchmarks/bench_graph.py``);
2. **soak**: drive, controller (shipped ``config/*.yaml``, realtime clock) and recorder, and
   random feasible Cartesian moves (the fastest within the limits) back to back for
   ``--minutes``; once a minute a progress line (moves, faults, overruns, RSS, load);
3. **the end**: the recorder stopped with SIGINT, ``h4 bag info`` on its bag and the bag read
   back by the analysis: every message number checked for loss, and the tracking error of
   every move.

It prints: the overruns of each loop against the floor (per minute, and the ratio; goal at
most twice the floor), the faults (goal 0), the largest tracking error over every move, the
memory growth of each process (RSS from ``/proc/PID/status``, after a warm-up minute to the
end), and the bag's integrity (received = written for every topic, nothing lost, ``h4 bag
info`` succeeds). ``--json PATH`` writes the same figures for ``tools/bench_report.py``.
The exit status is 0 when every goal is met, 1 otherwise.

Usage (inside the environment, e.g. ``tools/with_env``)::

    python tools/soak.py [--minutes 30] [--floor-seconds 60] [--seed 1] [--keep-bag DIR]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / 'test' / 'benchmarks'), str(ROOT / 'test' / 'graph')]

from bench_graph import Bench, bare_loops, rt_config  # noqa: E402
from machine import STALL_S, StallWatch  # noqa: E402

from h4_bringup.processes import allocate_domain, executable, ros_environment  # noqa: E402
from h4_control.analysis.bag_series import read_bag  # noqa: E402
from h4_control.analysis.loss import message_loss  # noqa: E402
from h4_interfaces.msg import ControllerState  # noqa: E402
from harness import Graph, GraphError  # noqa: E402

if TYPE_CHECKING:
    from h4_bringup.processes import NodeProcess

CENTER = np.array([0.0, 0.0, -0.4, 0.0])
"""Centre of the random targets (m, m, m, rad)."""
SPAN = np.array([0.1, 0.1, 0.1, math.radians(30.0)])
"""Half range of the random targets around :data:`CENTER` (m, m, m, rad)."""
FLOOR_RATIO_GOAL = 2.0
"""Overruns of each loop at most this many times the bare loop's (same deadlines)."""
WATCHDOG_S = float(rt_config('drive')['watchdog_timeout'])
"""The drive's watchdog (s), as shipped: the length of stall the graph's limits allow."""
WARM_UP = 60.0
"""Memory growth is measured from this long after the start of the moves (s)."""
SHOWN_FAULTS = 20
"""Faults printed as they happen; the report counts all of them by kind."""
GRAPH_TOPICS = ('/h4/state', '/h4/drive/command', '/h4/drive/encoders', '/h4/loop_stats')


def rss_bytes(pid: int) -> int:
    """Resident set size of process ``pid`` (bytes), 0 once it has exited."""
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def load_average() -> str:
    """The 1, 5 and 15 minute load averages, as ``uptime`` prints them."""
    return ', '.join(f'{v:.2f}' for v in os.getloadavg())


def machine_stalls(watch: StallWatch, since_ns: int) -> dict[str, Any]:
    """The stalls of the machine's own CPUs since ``since_ns`` (CLOCK_MONOTONIC ns).

    How many reached :data:`STALL_S` and :data:`WATCHDOG_S`, and the longest (s);
    ``available`` is False where the watch could not run (no SCHED_FIFO).
    """
    stalls = watch.stalls(since_ns) if watch.available else []
    return {
        'available': watch.available,
        'at_least_stall_s': sum(s.seconds >= STALL_S for s in stalls),
        'at_least_watchdog': sum(s.seconds >= WATCHDOG_S for s in stalls),
        'longest': max((s.seconds for s in stalls), default=0.0),
    }


def start_recorder(graph: Graph, bag: Path) -> NodeProcess:
    """A recorder writing ``bag``, waited for until it records the 1 kHz topics."""
    rec = graph.start('h4_control', 'recorder', parameters={'output': str(bag)})
    graph.spin_until(
        lambda: all(f'recording {t} ' in rec.log() for t in GRAPH_TOPICS),
        60.0,
        'the recorder subscribing to the graph topics',
    )
    return rec


def stop_recorder(rec: NodeProcess) -> dict[str, Any]:
    """SIGINT the recorder; its exit status and per-topic received / written counts."""
    rec.stopped = True
    rec.signal(signal.SIGINT)
    status = rec.wait(120.0)
    log = rec.log()
    counts = {
        m[1]: (int(m[2]), int(m[3]))
        for m in re.finditer(r'(/\S+)\s+(\d+) received\s+(\d+) written', log)
    }
    return {
        'status': status,
        'counts': counts,
        'traceback': 'Traceback' in log,
    }


def move_errors(
    mode: np.ndarray, x: np.ndarray, x_desired: np.ndarray
) -> tuple[list[tuple[float, float]], int]:
    """Per move that ended in HOLDING: its max position (m) and theta (rad) errors; moves cut.

    A move is a run of MOVING samples; it is cut when the sample after it is not HOLDING
    (a fault, a disable, or the end of the bag). Cut moves are counted, not measured.
    """
    moving = (mode == ControllerState.MODE_MOVING).astype(np.int8)
    edges = np.diff(np.concatenate([[0], moving, [0]]))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    completed: list[tuple[float, float]] = []
    cut = 0
    for a, b in zip(starts, ends, strict=True):
        if b >= mode.size or mode[b] != ControllerState.MODE_HOLDING:
            cut += 1
            continue
        e = x[a:b] - x_desired[a:b]
        completed.append(
            (float(np.max(np.linalg.norm(e[:, :3], axis=1))), float(np.max(np.abs(e[:, 3]))))
        )
    return completed, cut


def bag_figures(bag: Path, env: dict[str, str]) -> dict[str, Any]:
    """``h4 bag info`` on ``bag``, then the analysis' reading: loss and tracking errors."""
    info = subprocess.run(
        [executable('h4_control', 'h4'), 'bag', 'info', str(bag)],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    out: dict[str, Any] = {'info_status': info.returncode, 'info': info.stdout + info.stderr}
    data = read_bag(bag)
    out['duration'] = data.duration
    out['messages'] = {topic: count for topic, (_, count) in data.topics.items()}
    out['lost'] = {loss.topic: loss.lost for loss in message_loss(data)}  # None: unknown
    state = data.state
    out.update(
        max_position_error=math.nan, max_theta_error=math.nan, median_position_error=math.nan
    )
    out.update(moves_in_bag=0, moves_cut=0, faults_in_bag=0)
    if state is not None:
        completed, cut = move_errors(state.mode, state.x, state.x_desired)
        out['moves_in_bag'] = len(completed)
        out['moves_cut'] = cut
        if completed:
            errors = np.array(completed)
            out['max_position_error'] = float(errors[:, 0].max())
            out['median_position_error'] = float(np.median(errors[:, 0]))
            out['max_theta_error'] = float(errors[:, 1].max())
        fault = (state.mode == ControllerState.MODE_FAULT).astype(np.int8)
        out['faults_in_bag'] = int(np.count_nonzero(np.diff(fault) == 1))
    return out


def soak(args: argparse.Namespace) -> dict[str, Any]:
    """Run the floor and the soak; return every figure (see the module docstring)."""
    rng = np.random.default_rng(args.seed)
    lease = allocate_domain()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    env = ros_environment(lease.domain_id)
    work = Path(tempfile.mkdtemp(prefix='h4-soak-'))
    bag = (Path(args.keep_bag) if args.keep_bag else work / 'bag').resolve()
    fig: dict[str, Any] = {
        'date': f'{datetime.now(UTC):%Y-%m-%d %H:%M} UTC',
        'machine': f'{platform.node()}, {os.cpu_count()} CPUs, {platform.machine()}',
        'minutes': args.minutes,
        'load_start': load_average(),
    }
    try:
        print(f'[floor] bare loops alone, graph stopped, {args.floor_seconds:g} s', flush=True)
        floor = bare_loops(args.floor_seconds, env)
        fig['floor'] = {
            side: {'overruns': f['overruns'], 'per_minute': f['overruns'] * 60 / args.floor_seconds}
            for side, f in floor.items()
        }
        for side, f in fig['floor'].items():
            print(f'  {side:10s} overruns {f["overruns"]:5d} ({f["per_minute"]:.1f} / min)')

        graph = Graph(lease.domain_id, work)
        watch = graph.watch_machine()  # the machine's own stalls, beside the graph's faults
        watched_from = time.monotonic_ns()
        bench = Bench(graph)
        try:
            pids = bench.start('feedforward')
            rec = start_recorder(graph, bag)
            pids['recorder'] = rec.pid
            pids['soak'] = os.getpid()
            print(
                f'[soak] {args.minutes:g} min of random moves, recorder on ({bag}), pids '
                + ', '.join(f'{k} {v}' for k, v in pids.items()),
                flush=True,
            )
            fig.update(run_moves(bench, pids, args.minutes * 60.0, rng))
            fig['machine'] = machine_stalls(watch, watched_from)
            fig['final_faults'] = list(bench.state().faults)
            fig['recorder'] = stop_recorder(rec)
        finally:
            graph.stop_all()
            graph.close()
        print('[bag] reading it back', flush=True)
        fig['bag'] = bag_figures(bag, env)
        fig['bag']['path'] = str(bag)
        fig['bag']['size'] = sum(p.stat().st_size for p in bag.iterdir() if p.is_file())
    finally:
        lease.release()
        if not args.keep_bag:
            shutil.rmtree(work, ignore_errors=True)
    return fig


def run_moves(
    bench: Bench, pids: dict[str, int], seconds: float, rng: np.random.Generator
) -> dict[str, Any]:
    """Random feasible moves for ``seconds``; progress once a minute; the run's figures."""
    t0 = time.monotonic()
    mark = bench.watch.mark()
    rss_first = {k: rss_bytes(p) for k, p in pids.items()}
    rss_warm: dict[str, int] | None = None
    rss_peak = dict(rss_first)
    accepted = refused = stalls = 0
    next_report = t0 + 60.0
    loads = []
    end = t0 + seconds
    while time.monotonic() < end:
        target = (CENTER + rng.uniform(-1.0, 1.0, 4) * SPAN).tolist()
        try:
            reply = bench.move(target)
            faults = len(bench.faults)
            if reply.accepted:
                accepted += 1
                bench.settle()  # re-enables after a fault, which it counts
            else:
                refused += 1
                if reply.message.startswith('faulted'):  # a fault while holding
                    bench.faults.extend(bench.state().faults)
                    bench.enable()
            for fault in bench.faults[faults:][: max(0, SHOWN_FAULTS - faults)]:
                print(f'  {(time.monotonic() - t0) / 60:5.1f} min: FAULT {fault}', flush=True)
        except GraphError as err:
            if 'gave up waiting' in str(err):  # a process died: the soak is over
                raise
            stalls += 1  # a service answer that did not come in time
            print(f'  (no answer in time: {err})', flush=True)
        except RuntimeError as err:  # the enable after a fault was refused: try again
            stalls += 1
            print(f'  ({err})', flush=True)
            bench.pause(1.0)
        now = time.monotonic()
        if rss_warm is None and now - t0 >= WARM_UP:
            rss_warm = {k: rss_bytes(p) for k, p in pids.items()}
        if now >= next_report:
            next_report += 60.0
            rss = {k: rss_bytes(p) for k, p in pids.items()}
            for k, v in rss.items():
                rss_peak[k] = max(rss_peak[k], v)
            loads.append(os.getloadavg()[0])
            s = bench.watch.summary(mark)
            print(
                f'  {(now - t0) / 60:5.1f} min: {accepted} moves, {len(bench.faults)} faults, '
                f'overruns drive {s["d_overruns"]:.0f} controller {s["c_overruns"]:.0f}; RSS MB '
                + ', '.join(f'{k} {v / 2**20:.1f}' for k, v in rss.items())
                + f'; load {load_average()}',
                flush=True,
            )
    bench.pause(2.0)  # the last LoopStats and diagnostics windows
    wall = time.monotonic() - t0
    rss_end = {k: rss_bytes(p) for k, p in pids.items()}
    base = rss_warm or rss_first
    loops = bench.watch.summary(mark)
    return {
        'seconds': wall,
        'moves': accepted,
        'refused': refused,
        'stalls': stalls,
        'faults': list(bench.faults),
        'loops': {k: float(v) for k, v in loops.items()},
        'rss_start': rss_first,
        'rss_warm': base,
        'rss_end': rss_end,
        'rss_peak': {k: max(v, rss_end[k]) for k, v in rss_peak.items()},
        'load_max_1min': max(loads) if loads else os.getloadavg()[0],
        'load_end': load_average(),
    }


def report(fig: dict[str, Any]) -> bool:
    """Print the soak's table; return whether every goal is met."""
    ok = True
    minutes = fig['seconds'] / 60.0
    print(
        f'\nh4 soak, {fig["date"]}, {fig["machine"]}: {minutes:.1f} min, {fig["moves"]} moves '
        f'({fig["refused"]} refused, {fig["stalls"]} service answers late); load average at the '
        f'start {fig["load_start"]}, highest 1-min {fig["load_max_1min"]:.2f}, '
        f'end {fig["load_end"]}'
    )
    print('\n| figure | value | goal |\n|---|---|---|')
    for side, key in (('drive', 'd'), ('controller', 'c')):
        over = fig['loops'][f'{key}_overruns']
        rate = over / minutes if minutes > 0 else math.nan
        floor = fig['floor'][side]['per_minute']
        ratio = rate / floor if floor > 0 else (0.0 if rate == 0 else math.inf)
        ok &= ratio <= FLOOR_RATIO_GOAL
        print(
            f'| {side} overruns | {over:.0f} ({rate:.1f} / min; bare loop {floor:.1f} / min,'
            f' {ratio:.2f}x) | <= {FLOOR_RATIO_GOAL:g}x the bare loop |'
        )
        print(
            f'| {side} lateness p99 | median {fig["loops"][f"{key}_late"] * 1e6:.0f} us, worst '
            f'1-s window {fig["loops"][f"{key}_late_max"] * 1e6:.0f} us | - |'
        )
    faults = fig['faults'] + [f for f in fig['final_faults'] if f not in fig['faults']]
    ok &= not faults
    kinds = Counter(re.sub(r'[\d.]+', 'N', f) for f in faults)
    print(
        f'| faults | {len(faults)}'
        + ''.join(f'; {n} x {kind}' for kind, n in kinds.most_common(4))
        + ' | 0 |'
    )
    m = fig.get('machine', {})
    if m.get('available'):
        print(
            f'| machine stalls (a bare loop per CPU above the graph) | {m["at_least_stall_s"]}'
            f' of {STALL_S * 1e3:g} ms or more, {m["at_least_watchdog"]} of'
            f' {WATCHDOG_S * 1e3:g} ms or more (the'
            f' graph\'s limits); longest {m["longest"] * 1e3:.1f} ms | - |'
        )
    b = fig['bag']
    print(
        f'| max tracking error | {b["max_position_error"] * 1e3:.3f} mm (median of the moves '
        f'{b["median_position_error"] * 1e3:.3f} mm), {math.degrees(b["max_theta_error"]):.3f} '
        f'deg over the {b["moves_in_bag"]} moves that ended in HOLDING ({b["moves_cut"]} cut '
        f'by a fault, not measured) | - |'
    )
    for k in fig['rss_end']:
        grow = fig['rss_end'][k] - fig['rss_warm'][k]
        per_hour = grow / max(fig['seconds'] - WARM_UP, 1.0) * 3600
        print(
            f'| RSS {k} | {fig["rss_warm"][k] / 2**20:.1f} -> {fig["rss_end"][k] / 2**20:.1f} MB '
            f'({grow / 2**20:+.1f} MB, {per_hour / 2**20:+.1f} MB/h; peak '
            f'{fig["rss_peak"][k] / 2**20:.1f}) | - |'
        )
    rec = fig['recorder']
    complete = (
        rec['status'] == 0
        and not rec['traceback']
        and bool(rec['counts'])
        and all(r == w for r, w in rec['counts'].values())
    )
    lost = {t: n for t, n in b['lost'].items() if n != 0}
    ok &= complete and not lost and b['info_status'] == 0
    print(
        f'| bag | {b["size"] / 2**20:.0f} MiB, {sum(b["messages"].values())} messages, '
        f'{b["duration"]:.0f} s; recorder exit {rec["status"]}, received = written: '
        f'{complete}; lost {lost or "none"}; h4 bag info exit {b["info_status"]} | complete, '
        'nothing lost |'
    )
    print('\nh4 bag info:' + b['info'].rstrip())
    print(f'\nsoak {"met every goal" if ok else "missed a goal"}')
    return ok


def main(argv: list[str] | None = None) -> int:
    """Run the soak and print its figures; 0 when every goal is met."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--minutes', type=float, default=30.0, help='soak duration (min)')
    parser.add_argument(
        '--floor-seconds', type=float, default=60.0, help='bare-loop floor measurement (s)'
    )
    parser.add_argument('--seed', type=int, default=1, help='seed of the random targets')
    parser.add_argument('--keep-bag', metavar='DIR', help='record into DIR and keep it')
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args(argv)
    fig = soak(args)
    ok = report(fig)
    if args.json:
        Path(args.json).write_text(json.dumps(fig, indent=1, default=str) + '\n')
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
