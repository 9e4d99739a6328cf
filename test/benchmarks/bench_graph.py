"""Benchmark of the live graph: where the 1 kHz budget goes. Prints figures, asserts nothing.

In one run, one after the other on this machine (drive and controller started as processes
with the shipped ``config/*.yaml``, as a user starts them):

1. **floor**: two bare loops (:class:`h4_control.realtime.rt_loop.RtLoop` with an empty
   callback, one process each) on the drive's and the controller's deadlines, policy, CPU and
   spin window, with the graph stopped: the overruns and lateness this machine gives any loop;
2. **rest**: the graph enabled and holding still for ``--seconds``;
3. **moves**: random feasible Cartesian moves (fastest within the limits) back to back for
   ``--seconds``;
4. **burst**: ``--burst`` Move requests, half valid and half refused, sent as fast as the
   services answer while the robot holds;
5. **typical**: the paper's typical move ``--moves`` times in each control mode: tracking
   errors from ``/h4/state`` beside the paper's and the offline simulation's;

At rest it also prints the cost of each part of one cycle of each node (take, decode, physics
or control step, encode, publish), as the nodes report it in ``/diagnostics``
(``cycle split (us)``).

For phases 2-4: CPU share of each process and of each real-time thread (``rt-drive``,
``rt-controller``: ``/proc/PID/task/TID/schedstat``), overruns and lateness of both loops
(``/h4/loop_stats`` and the drive's ``/diagnostics``), and faults.

With ``--markers``, instead: **markers on/off**, the rest and moves phases twice, without
and with the ``markers`` node (``/h4/robot_markers`` at 30 Hz), side by side, and the ratio of
each figure with the markers to the one without (goal: within 10 %); ``--rounds N`` alternates
N graphs of each variant and compares medians, beside the spread between rounds of one variant.
With ``--pinning``, the same with the shipped pinning (each loop on a CPU of its own: the drive
the first, the controller the last) against both loops on the last CPU.

Usage (inside the environment, e.g. ``tools/with_env``)::

    python test/benchmarks/bench_graph.py [--seconds 60] [--moves 20] [--burst 100] [--json PATH]
    python test/benchmarks/bench_graph.py --markers [--seconds 60] [--rounds 3]
    python test/benchmarks/bench_graph.py --pinning [--seconds 60] [--rounds 3]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import platform
import re
import subprocess
import sys
import tempfile
import textwrap
import time
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'graph'))

from diagnostic_msgs.msg import DiagnosticArray
from report_figures import Figures
from std_srvs.srv import SetBool
from visualization_msgs.msg import MarkerArray

from h4_bringup.processes import allocate_domain, ros_environment
from h4_control.realtime.rt_loop import thread_os_name
from h4_control.simulation import typical_move
from h4_interfaces.msg import ControllerState, LoopStats
from h4_interfaces.srv import GetState, Move
from harness import CONFIG, Graph

START = [0.0, 0.0, -0.300, 0.0]
END = [0.025, 0.075, -0.500, math.radians(20.0)]
BUDGET_CPU = 0.15  # share of one CPU per real-time thread
BUDGET_COMPUTE = 100e-6  # s, compute p99 live
SPLIT_KEY = 'cycle split (us)'
# One part of its value, "step 47.5 (longest 93.0)": the mean and the longest (µs).
SPLIT_PART = re.compile(
    r'(?P<name>[a-z_]+) (?P<mean>[0-9.]+)(?: \(longest (?P<longest>[0-9.]+)\))?'
)
BUDGET_TYPICAL = (1e-3, 3e-3, math.radians(0.2))  # ff median, worst (m), theta median (rad)
FIGURES = Figures('bench_graph')

BARE_LOOP = textwrap.dedent('''
    import json, sys, time
    from h4_control.realtime.rt_loop import RtLoop, aligned_start_ns
    seconds, period, phase, priority, cpu, spin, name = sys.argv[1:8]
    loop = RtLoop(lambda k, d: None, float(period), name=name, priority=int(priority),
                  spin_window=float(spin), cpu=None if int(cpu) == -2 else int(cpu),
                  cpu_latency=0)
    loop.start(aligned_start_ns(float(period), float(phase)))
    t0 = time.monotonic()
    with open(f'/proc/self/task/{loop.native_id}/schedstat') as f:
        run0 = int(f.read().split()[0])
    time.sleep(float(seconds))
    with open(f'/proc/self/task/{loop.native_id}/schedstat') as f:
        run1 = int(f.read().split()[0])
    wall = time.monotonic() - t0
    cycles, overruns = loop.cycles, loop.overruns
    loop.stop()
    print(json.dumps({'cycles': cycles, 'overruns': overruns,
                      'cpu': (run1 - run0) / 1e9 / wall}))
''')


# --- CPU accounting ------------------------------------------------------------------------
def _schedstat_ns(path: str) -> int:
    with open(path) as f:
        return int(f.read().split()[0])


def cpu_times(pid: int) -> dict[str, int]:
    """Run time so far (ns) of each thread of ``pid`` by kernel name, and ``process``: the sum."""
    times: dict[str, int] = {}
    total = 0
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/comm') as f:
                name = f.read().strip()
            ns = _schedstat_ns(f'/proc/{pid}/task/{tid}/schedstat')
        except OSError:  # the thread ended meanwhile
            continue
        total += ns
        if name.startswith('rt-'):
            times[name] = times.get(name, 0) + ns
    times['process'] = total
    return times


class CpuMeter:
    """CPU share (of one CPU) of named processes and their real-time threads over a window."""

    def __init__(self, pids: dict[str, int]) -> None:
        self.pids = pids
        self.t0 = time.monotonic()
        self.start = {label: cpu_times(pid) for label, pid in pids.items()}

    def shares(self) -> dict[str, float]:
        """``{'drive': s, 'drive rt-drive': s, ...}`` since construction (fraction of a CPU)."""
        wall = time.monotonic() - self.t0
        out: dict[str, float] = {}
        for label, pid in self.pids.items():
            now = cpu_times(pid)
            for key, ns in now.items():
                name = label if key == 'process' else f'{label} {key}'
                out[name] = (ns - self.start[label].get(key, 0)) / 1e9 / wall
        return out


# --- loop statistics from the graph --------------------------------------------------------
@dataclass
class LoopWatch:
    """Collects the controller's LoopStats and the drive's diagnostics (1 Hz each)."""

    stats: list[LoopStats] = field(default_factory=list)
    drive: list[dict[str, float]] = field(default_factory=list)
    split: dict[str, list[str]] = field(default_factory=dict)

    def on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            values = {kv.key: kv.value for kv in status.values}
            side = status.name.rsplit('/', 1)[-1]
            if SPLIT_KEY in values:
                self.split.setdefault(side, []).append(values[SPLIT_KEY])
            if side == 'drive':
                with contextlib.suppress(KeyError, ValueError):  # an incomplete status
                    self.drive.append(
                        {
                            'cycles': float(values['cycles']),
                            'overruns': float(values['overruns']),
                            'lateness_p99': float(values['lateness p99 (s)']),
                            'compute_p99': float(values['compute p99 (s)']),
                        }
                    )

    def split_summary(self, side: str, since: int) -> str:
        """Median over the 1-s windows since ``since`` of each part's mean cost (µs), and
        the longest time of the part in one cycle over those windows."""
        rows = self.split.get(side, [])[since:]
        parts: dict[str, list[float]] = {}
        longest: dict[str, float] = {}
        for row in rows:
            for found in SPLIT_PART.finditer(row):
                name = found['name']
                parts.setdefault(name, []).append(float(found['mean']))
                if found['longest'] is not None:
                    longest[name] = max(longest.get(name, 0.0), float(found['longest']))
        return (
            ', '.join(
                f'{k} {np.median(v):.1f}' + (f' (longest {longest[k]:.0f})' if k in longest else '')
                for k, v in parts.items()
            )
            or 'not reported'
        )

    def mark(self) -> tuple[int, int]:
        return len(self.stats), len(self.drive)

    def summary(self, since: tuple[int, int]) -> dict[str, float]:
        """Overruns, cycles, and the median / worst of the 1-s windows' p99, since ``since``."""
        c = self.stats[since[0] :]
        d = self.drive[since[1] :]
        out = {
            k: math.nan
            for k in (
                'c_cycles',
                'c_overruns',
                'c_late',
                'c_late_max',
                'c_comp',
                'c_comp_max',
                'd_cycles',
                'd_overruns',
                'd_late',
                'd_late_max',
                'd_comp',
                'd_comp_max',
            )
        }
        if len(c) >= 2:
            out['c_cycles'] = c[-1].cycles - c[0].cycles
            out['c_overruns'] = c[-1].overruns - c[0].overruns
            late = np.array([s.lateness_p99 for s in c[1:]])
            comp = np.array([s.compute_p99 for s in c[1:]])
            out.update(
                c_late=np.median(late),
                c_late_max=late.max(),
                c_comp=np.median(comp),
                c_comp_max=comp.max(),
            )
        if len(d) >= 2:
            out['d_cycles'] = d[-1]['cycles'] - d[0]['cycles']
            out['d_overruns'] = d[-1]['overruns'] - d[0]['overruns']
            late = np.array([s['lateness_p99'] for s in d[1:]])
            comp = np.array([s['compute_p99'] for s in d[1:]])
            out.update(
                d_late=np.median(late),
                d_late_max=late.max(),
                d_comp=np.median(comp),
                d_comp_max=comp.max(),
            )
        return out


SIDES = ('drive', 'controller')


# --- the graph -----------------------------------------------------------------------------
class Bench:
    """One drive + controller graph on a domain of its own, and the measurements on it."""

    def __init__(self, graph: Graph) -> None:
        self.graph = graph
        self.watch = LoopWatch()
        graph.node.create_subscription(LoopStats, '/h4/loop_stats', self.watch.stats.append, 50)
        graph.node.create_subscription(
            DiagnosticArray, '/diagnostics', self.watch.on_diagnostics, 50
        )
        self.faults: list[str] = []

    def start(
        self,
        mode: str = 'feedforward',
        clock: str = 'realtime',
        factor: float = 1.0,
        drive_parameters: dict[str, Any] | None = None,
    ) -> dict[str, int]:
        g = self.graph
        on_clock = {} if clock == 'realtime' else {'clock': clock, 'use_sim_time': True}
        drive = g.start(
            'h4_control',
            'drive',
            params_file='drive.yaml',
            label=f'drive-{mode}',
            parameters={**on_clock, 'real_time_factor': factor, **(drive_parameters or {})},
        )
        controller = g.start(
            'h4_control',
            'controller',
            params_file='controller.yaml',
            parameters={'control_mode': mode, **on_clock},
            label=f'controller-{mode}',
        )
        g.wait_for_services(
            [('/h4/get_state', GetState), ('/h4/move', Move), ('/h4/enable', SetBool)], 60.0
        )
        g.spin_until(lambda: bool(np.all(np.isfinite(self.state().state.q))), 30.0, 'samples')
        self.enable()
        return {'drive': drive.pid, 'controller': controller.pid}

    def stop(self) -> None:
        for proc in self.graph.processes[-2:]:
            proc.stop()

    def state(self) -> GetState.Response:
        return self.graph.call(GetState, '/h4/get_state', GetState.Request(), resend=2.0)

    def enable(self) -> None:
        reply = self.graph.call(SetBool, '/h4/enable', SetBool.Request(data=True))
        if not reply.success:
            raise RuntimeError(f'cannot enable: {reply.message}')
        self.graph.spin_until(
            lambda: self.state().state.mode == ControllerState.MODE_IDLE, 10.0, 'IDLE after enable'
        )

    def move(
        self, target: list[float], duration: float = 0.0, space: int = Move.Request.SPACE_CARTESIAN
    ) -> Move.Response:
        return self.graph.call(
            Move, '/h4/move', Move.Request(target=target, duration=duration, space=space)
        )

    def settle(self, timeout: float = 10.0) -> GetState.Response:
        """Wait until the robot is no longer MOVING; re-enable after a fault (counted)."""
        box: dict[str, GetState.Response] = {}

        def done() -> bool:
            box['s'] = self.state()
            return box["s"].state.mode not in (
                ControllerState.MODE_MOVING,
                ControllerState.MODE_STOPPING,
            )

        self.graph.spin_until(done, timeout, 'the end of the move')
        final = box['s']
        if final.state.mode == ControllerState.MODE_FAULT:
            self.faults.extend(final.faults)
            self.enable()
        return final

    def recover(self) -> None:
        """Re-enable after a fault that came while holding (counted), else nothing."""
        now = self.state()
        if now.state.mode == ControllerState.MODE_FAULT:
            self.faults.extend(now.faults)
            self.enable()

    def pause(self, seconds: float) -> None:
        until = time.monotonic() + seconds
        self.graph.spin_until(lambda: time.monotonic() > until, seconds + 5.0, 'time passing')


def random_moves(bench: Bench, seconds: float, rng: np.random.Generator) -> tuple[int, int]:
    """Random feasible Cartesian moves for ``seconds``; return (accepted, refused)."""
    center = np.array([0.0, 0.0, -0.4, 0.0])
    span = np.array([0.1, 0.1, 0.1, math.radians(30.0)])
    accepted = refused = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        target = (center + rng.uniform(-1.0, 1.0, 4) * span).tolist()
        reply = bench.move(target)
        if reply.accepted:
            accepted += 1
            bench.settle()
        else:
            refused += 1
            if reply.message.startswith('faulted'):  # a fault while holding
                bench.recover()
    return accepted, refused


def burst(bench: Bench, count: int, rng: np.random.Generator) -> tuple[int, int]:
    """``count`` Move requests while holding: even ones refused (too fast), odd ones valid."""
    bench.recover()
    bench.move(START)
    bench.settle()
    answered = moved = 0
    for k in range(count):
        if k % 2 == 0:
            reply = bench.move(END, 0.01)  # below the minimum feasible duration: refused
        else:
            target = [float(rng.uniform(-0.02, 0.02)), float(rng.uniform(-0.02, 0.02)), -0.3, 0.0]
            reply = bench.move(target, 0.0)
            if reply.accepted:
                moved += 1
                bench.settle()
        answered += 1
    return answered, moved


def typical_errors(bench: Bench, moves: int) -> tuple[list[tuple[float, float]], int]:
    """The typical move ``moves`` times; the (position m, theta rad) errors and faults."""
    states = bench.graph.collect(ControllerState, '/h4/state', qos=5000)
    errors: list[tuple[float, float]] = []
    faults = 0
    for _ in range(moves):
        bench.recover()
        bench.move(START)
        if bench.settle().state.mode == ControllerState.MODE_FAULT:
            faults += 1
            continue
        bench.pause(0.2)
        before = bench.state().state.cycle
        reply = bench.move(END, 0.15)
        if not reply.accepted:
            raise RuntimeError(f'typical move refused: {reply.message}')
        final = bench.settle()
        if final.state.mode == ControllerState.MODE_FAULT:
            faults += 1
            continue
        # This process takes the 1 kHz states as it spins: wait until it has them all.
        bench.graph.spin_until(
            lambda c=final.state.cycle: bool(states) and states[-1].cycle >= c,
            20.0,
            'the states of the move',
        )
        moving = [s for s in states if s.cycle > before and s.mode == ControllerState.MODE_MOVING]
        del states[:]
        if len(moving) < 140:
            print(f'  (this process received {len(moving)} of the move\'s ~150 states)')
        if not moving:
            continue
        x = np.array([s.x for s in moving])
        xd = np.array([s.x_desired for s in moving])
        errors.append(
            (
                float(np.linalg.norm(x[:, :3] - xd[:, :3], axis=1).max()),
                float(np.abs(x[:, 3] - xd[:, 3]).max()),
            )
        )
    return errors, faults


def lockstep_factors(domain_id: int, seconds: float, rng: np.random.Generator) -> None:
    """The real-time factor the lockstep graph reaches: paced to 1.0 (rest, moves), and unpaced."""
    print(f'\n[lockstep] real-time factor reached ({seconds:g} s each; /h4/loop_stats)')
    for factor in (1.0, 0.0):
        graph = Graph(domain_id, Path(tempfile.mkdtemp(prefix='h4-bench-')))
        bench = Bench(graph)
        try:
            bench.start(clock='lockstep', factor=factor)
            for phase in ('rest', 'moves'):
                mark = len(bench.watch.stats)
                if phase == 'rest':
                    bench.pause(seconds)
                else:
                    random_moves(bench, seconds, rng)
                rtf = [s.real_time_factor for s in bench.watch.stats[mark + 1 :]]
                rtf = [v for v in rtf if math.isfinite(v)] or [math.nan]
                pace = 'paced' if factor else 'as fast as possible'
                print(
                    f'  real_time_factor {factor:g} ({pace}), {phase:5s}: median '
                    f'{np.median(rtf):.3f}, lowest {min(rtf):.3f} (1-s windows)'
                )
                FIGURES.add(
                    f'lockstep {pace}, {phase}: real-time factor, median',
                    float(np.median(rtf)),
                    '',
                    note=f'paced to {factor:g}' if factor else 'unpaced',
                )
        finally:
            graph.stop_all()
            graph.close()


MARKERS_FIGURES = (  # summary key, label, unit scale, unit
    ('c_comp', 'controller compute p99', 1e6, 'us'),
    ('c_late', 'controller lateness p99', 1e6, 'us'),
    ('c_overruns', 'controller overruns', 1.0, ''),
    ('d_comp', 'drive compute p99', 1e6, 'us'),
    ('d_late', 'drive lateness p99', 1e6, 'us'),
    ('d_overruns', 'drive overruns', 1.0, ''),
)
MARKERS_TOLERANCE = 0.10  # figures with the markers within 10 % of those without


def graph_variant(
    domain_id: int,
    seconds: float,
    seed: int,
    *,
    markers: bool = False,
    drive_cpu: int | None = None,
) -> dict[str, dict[str, float]]:
    """One graph, with or without the markers node, the drive's loop on ``drive_cpu`` (None:
    the shipped ``rt_cpu``): {phase: figures}.

    Every variant runs the same random moves (the same seed).
    """
    rng = np.random.default_rng(seed)
    graph = Graph(domain_id, Path(tempfile.mkdtemp(prefix='h4-bench-')))
    bench = Bench(graph)
    figures: dict[str, dict[str, float]] = {}
    drive_parameters = {} if drive_cpu is None else {'rt_cpu': drive_cpu}
    try:
        pids = bench.start('feedforward', drive_parameters=drive_parameters)
        if markers:
            pids['markers'] = graph.start('h4_control', 'markers').pid
            seen: list[object] = []
            graph.node.create_subscription(MarkerArray, '/h4/robot_markers', seen.append, 10)
            graph.spin_until(lambda seen=seen: len(seen) >= 3, 30.0, 'markers')
        bench.pause(3.0)
        for phase in ('rest', 'moves'):
            mark, meter = bench.watch.mark(), CpuMeter(pids)
            if phase == 'rest':
                bench.pause(seconds)
            else:
                random_moves(bench, seconds, rng)
            out = bench.watch.summary(mark)
            shares = meter.shares()
            for side in SIDES:
                out[f'{side}_rt_cpu'] = shares.get(f'{side} {thread_os_name(side)}', math.nan)
            out['markers_cpu'] = shares.get('markers', math.nan)
            figures[phase] = out
    finally:
        graph.stop_all()
        graph.close()
    return figures


def markers_comparison(domain_id: int, seconds: float, seed: int, rounds: int = 1) -> None:
    """The graph's figures at rest and moving, without and with the markers node."""
    print(
        f'\n[markers] without and with the markers node, {seconds:g} s per phase,'
        f' {rounds} round(s) of each'
    )
    side_by_side(
        'markers',
        {'off': {}, 'on': {'markers': True}},
        domain_id,
        seconds,
        seed,
        rounds,
        extra='markers_cpu',
    )


def pinning_comparison(domain_id: int, seconds: float, seed: int, rounds: int = 1) -> None:
    """The graph's figures with the shipped pinning (``off``: the drive's loop on the first
    CPU, the controller's on the last) and with both loops on the last CPU (``on``)."""
    print(
        f"\n[pinning] the drive's loop on CPU 0 (off) and on the controller's CPU (on),"
        f' {seconds:g} s per phase, {rounds} round(s) of each'
    )
    side_by_side('pinning', {'off': {}, 'on': {'drive_cpu': -1}}, domain_id, seconds, seed, rounds)


def side_by_side(
    name: str,
    variants: dict[str, dict[str, Any]],
    domain_id: int,
    seconds: float,
    seed: int,
    rounds: int,
    extra: str | None = None,
) -> None:
    """Two variants of the graph (``off`` and ``on``: :func:`graph_variant` keywords), their
    figures at rest and moving and the ratio of each, on / off.

    With ``rounds`` > 1 the variants alternate (off, on, on, off, off, on, ...) and each figure
    is the median over its rounds; beside each ratio, the spread of the figure between rounds of
    the same variant (max / min of the off rounds): what one round can resolve.
    """
    order = [('off', 'on') if k % 2 == 0 else ('on', 'off') for k in range(rounds)]
    runs: dict[str, list[dict[str, dict[str, float]]]] = {'off': [], 'on': []}
    for pair in order:
        for variant in pair:
            runs[variant].append(graph_variant(domain_id, seconds, seed, **variants[variant]))
    rows = [
        *MARKERS_FIGURES,
        ('drive_rt_cpu', 'drive rt thread CPU', 100.0, '%'),
        ('controller_rt_cpu', 'controller rt thread CPU', 100.0, '%'),
    ]
    for phase in ('rest', 'moves'):
        header = f'  {phase}: {"":28s}{"off":>10s}{"on":>10s}{"on / off":>10s}'
        print(header + (f'{"off spread":>12s}' if rounds > 1 else ''))
        for key, label, scale, unit in rows:
            offs = [r[phase][key] * scale for r in runs['off']]
            off = float(np.median(offs))
            on = float(np.median([r[phase][key] * scale for r in runs['on']]))
            ratio = on / off if off else (1.0 if on == off else math.inf)
            spread = max(offs) / min(offs) if min(offs) > 0 else math.inf
            line = f'    {label + " (" + unit + ")":34s}{off:10.1f}{on:10.1f}{ratio:10.2f}'
            print(line + (f'{spread:12.2f}' if rounds > 1 else ''))
            FIGURES.add(
                f'{name} {phase}: {label}, on / off',
                ratio,
                'x',
                1.0 + MARKERS_TOLERANCE,
                note=f'{off:.1f} -> {on:.1f} {unit}'
                + (f', off rounds spread {spread:.2f}' if rounds > 1 else ''),
            )
        if extra is not None:
            cpu = float(np.median([r[phase][extra] for r in runs['on']])) * 100
            print(f'    markers process CPU (%){"":11s}{"":10s}{cpu:10.1f}')
            FIGURES.add(f'{name} {phase}: markers process CPU', cpu, '%')


# --- the floor -----------------------------------------------------------------------------
def rt_config(name: str) -> dict[str, Any]:
    with open(CONFIG / f'{name}.yaml') as f:
        return yaml.safe_load(f)[f'/h4/{name}']['ros__parameters']


def bare_loops(seconds: float, env: dict[str, str]) -> dict[str, dict[str, float]]:
    """Two bare loops alone, one per node's settings, at the same time; their figures."""
    procs = {}
    for name in ('drive', 'controller'):
        p = rt_config(name)
        argv = [
            sys.executable,
            '-c',
            BARE_LOOP,
            str(seconds),
            str(1.0 / p['rate']),
            str(p['rt_phase']),
            str(p['rt_priority']),
            str(p['rt_cpu']),
            str(p['spin_window']),
            f'bare-{name}',
        ]
        procs[name] = subprocess.Popen(argv, env=env, stdout=subprocess.PIPE, text=True)
    out = {}
    for name, proc in procs.items():
        stdout, _ = proc.communicate(timeout=seconds + 60)
        out[name] = json.loads(stdout.strip().splitlines()[-1])
    return out


# --- report --------------------------------------------------------------------------------
def _us(v: float) -> str:
    return f'{v * 1e6:7.1f}' if math.isfinite(v) else '      -'


def print_phase(
    name: str,
    cpu: dict[str, float],
    loops: dict[str, float],
    extra: str = '',
    floor: dict[str, dict[str, float]] | None = None,
) -> None:
    print(f'\n[{name}] {extra}')
    print(
        '  CPU share (of one CPU):  '
        + ', '.join(f'{k} {v * 100:.1f} %' for k, v in sorted(cpu.items()))
    )
    for side, key in (('drive', 'd'), ('controller', 'c')):
        rt = cpu.get(f'{side} {thread_os_name(side)}', math.nan)
        print(
            f'  {side:10s} rt thread {rt * 100:5.1f} % (goal <= {BUDGET_CPU * 100:.0f} %)'
            f'  cycles {loops[key + "_cycles"]:8.0f}  overruns {loops[key + "_overruns"]:5.0f}'
            f'  lateness p99 {_us(loops[key + "_late"])} us (worst window'
            f' {_us(loops[key + "_late_max"])})  compute p99 {_us(loops[key + "_comp"])} us'
            f' (worst {_us(loops[key + "_comp_max"])}; goal <= {BUDGET_COMPUTE * 1e6:.0f})'
        )
        FIGURES.add(f'{name}: {side} rt thread CPU', rt * 100, '%', BUDGET_CPU * 100)
        FIGURES.add(f'{name}: {side} process CPU', cpu.get(side, math.nan) * 100, '%')
        FIGURES.add(
            f'{name}: {side} compute p99', loops[key + '_comp'] * 1e6, 'us', BUDGET_COMPUTE * 1e6
        )
        FIGURES.add(f'{name}: {side} lateness p99', loops[key + '_late'] * 1e6, 'us')
        if floor is not None:
            bare = floor[side]['overruns']
            ratio = loops[key + '_overruns'] / bare if bare else math.inf
            if bare == 0 and loops[key + '_overruns'] == 0:
                ratio = 0.0
            FIGURES.add(
                f'{name}: {side} overruns / bare loop',
                ratio,
                'x',
                2.0,
                note=f'{loops[key + "_overruns"]:.0f} vs {bare} in the same run',
            )


def main() -> None:
    """Run the benchmark and print its tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=60.0, help='each timed phase (s)')
    parser.add_argument('--moves', type=int, default=20, help='typical moves per mode')
    parser.add_argument('--burst', type=int, default=100, help='Move requests in the burst')
    parser.add_argument('--seed', type=int, default=1)
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    parser.add_argument('--skip-lockstep', action='store_true', help='no lockstep phase')
    parser.add_argument(
        '--markers',
        action='store_true',
        help='only compare the graph without and with the markers node (rest, moves)',
    )
    parser.add_argument(
        '--pinning',
        action='store_true',
        help="only compare the drive's loop on CPU 0 (shipped) and on the controller's CPU",
    )
    parser.add_argument(
        '--rounds',
        type=int,
        default=1,
        help='with --markers or --pinning: rounds of each variant, alternated; medians',
    )
    args = parser.parse_args()
    if args.rounds < 1:
        parser.error(f'--rounds {args.rounds}: at least 1')
    if args.markers and args.pinning:
        parser.error('--markers and --pinning: one comparison at a time')
    rng = np.random.default_rng(args.seed)
    lease = allocate_domain()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    env = ros_environment(lease.domain_id)
    print(
        f'h4 live graph benchmark, {datetime.now(UTC):%Y-%m-%d %H:%M} UTC, '
        f'{platform.node()}: {os.cpu_count()} CPUs, {platform.processor() or platform.machine()}'
        f', Python {platform.python_version()}'
    )
    if args.markers or args.pinning:
        compare = markers_comparison if args.markers else pinning_comparison
        try:
            compare(lease.domain_id, args.seconds, args.seed, args.rounds)
        finally:
            lease.release()
            FIGURES.write(args.json)
        return
    try:
        floor = bare_loops(args.seconds, env)
        print(f'\n[floor] bare loops alone, graph stopped, {args.seconds:g} s, same deadlines')
        for name, f in floor.items():
            print(
                f'  {name:10s} cycles {f["cycles"]:8d}  overruns {f["overruns"]:5d}'
                f'  CPU {f["cpu"] * 100:5.1f} %'
            )
            FIGURES.add(
                f'floor: bare {name} loop overruns in {args.seconds:g} s', f['overruns'], ''
            )

        graph = Graph(lease.domain_id, Path(tempfile.mkdtemp(prefix='h4-bench-')))
        bench = Bench(graph)
        try:
            pids = bench.start('feedforward')
            bench.pause(3.0)
            mark, meter = bench.watch.mark(), CpuMeter(pids)
            split_mark = {side: len(bench.watch.split.get(side, [])) for side in SIDES}
            bench.pause(args.seconds)
            rest = bench.watch.summary(mark)
            print_phase('rest', meter.shares(), rest, f'IDLE, holding, {args.seconds:g} s', floor)
            print('  mean cost of one cycle by part (us, median of the 1-s windows):')
            for side in SIDES:
                print(f'    {side:10s} {bench.watch.split_summary(side, split_mark[side])}')

            mark, meter, faults0 = bench.watch.mark(), CpuMeter(pids), len(bench.faults)
            accepted, refused = random_moves(bench, args.seconds, rng)
            moving = bench.watch.summary(mark)
            print_phase(
                'moves',
                meter.shares(),
                moving,
                f'{accepted} random moves ({refused} refused), '
                f'{len(bench.faults) - faults0} faults {bench.faults[faults0:][:3]}',
                floor,
            )
            FIGURES.add('moves: faults', len(bench.faults) - faults0, '', 0.0)

            mark, meter, faults0 = bench.watch.mark(), CpuMeter(pids), len(bench.faults)
            t0 = time.monotonic()
            answered, moved = burst(bench, args.burst, rng)
            bench.pause(2.0)
            burst_loops = bench.watch.summary(mark)
            print_phase(
                'burst',
                meter.shares(),
                burst_loops,
                f'{answered} Move requests answered in {time.monotonic() - t0:.1f} s '
                f'({moved} executed), {len(bench.faults) - faults0} faults',
            )
            print(
                f'  controller lateness p99 during the burst {_us(burst_loops["c_late"])} us'
                f' vs at rest {_us(rest["c_late"])} us'
            )
            FIGURES.add(
                'burst: controller lateness p99 / at rest',
                burst_loops['c_late'] / rest['c_late'],
                'x',
                1.0,
                note=f'{answered} requests, same run',
            )

            print(
                f"\n[typical] the paper's move, {args.moves} runs per mode; max tracking "
                'error (mm / deg)'
            )
            print(f"  {'':12s}{'median':>16s}{'worst':>16s}{'offline':>16s}{'faults':>8s}")
            print(f"  {'paper 2001':12s}{'15.0 / 3.00':>16s}")
            print(f"  {'goal (ff)':12s}{'1.0 / 0.20':>16s}{'3.0':>16s}")
            for mode in ('feedforward', 'paper'):
                if mode != 'feedforward':
                    bench.stop()
                    bench.start(mode)
                faults0 = len(bench.faults)
                try:
                    errors, faulted = typical_errors(bench, args.moves)
                except (RuntimeError, AssertionError) as err:  # the graph gave up
                    print(f'  {mode:12s} stopped: {err}')
                    FIGURES.add(f'typical {mode}: runs completed', 0, '', note=str(err)[:80])
                    continue
                live = np.array(errors or [(math.nan, math.nan)])
                sim = typical_move(mode).metrics
                med, worst = np.median(live, axis=0), live.max(axis=0)
                print(
                    f'  {mode:12s}{med[0] * 1e3:9.2f} / {math.degrees(med[1]):.2f}'
                    f'{worst[0] * 1e3:9.2f} / {math.degrees(worst[1]):.2f}'
                    f'{sim.max_position_error * 1e3:9.3f} / '
                    f'{math.degrees(sim.max_theta_error):.3f}{faulted:8d}'
                    f'  {bench.faults[faults0:][:2]}'
                )
                ff = mode == 'feedforward'
                FIGURES.add(
                    f'typical {mode}: max position error, median',
                    med[0] * 1e3,
                    'mm',
                    BUDGET_TYPICAL[0] * 1e3 if ff else None,
                    note=f'offline {sim.max_position_error * 1e3:.3f} mm',
                )
                FIGURES.add(
                    f'typical {mode}: max position error, worst',
                    worst[0] * 1e3,
                    'mm',
                    BUDGET_TYPICAL[1] * 1e3 if ff else None,
                )
                FIGURES.add(
                    f'typical {mode}: max theta error, median',
                    math.degrees(med[1]),
                    'deg',
                    math.degrees(BUDGET_TYPICAL[2]) if ff else None,
                )
                FIGURES.add(f'typical {mode}: faults in {args.moves} runs', faulted, '', 0.0)
        finally:
            graph.stop_all()
            graph.close()
        try:
            if not args.skip_lockstep:
                lockstep_factors(lease.domain_id, args.seconds / 2, rng)
        except (RuntimeError, AssertionError) as err:
            print(f'  lockstep stopped: {err}')
        print(
            f'\nfloor check: controller overruns at rest {rest["c_overruns"]:.0f}, moving '
            f'{moving["c_overruns"]:.0f}; bare loop {floor["controller"]["overruns"]} '
            f'(goal: at most twice); drive {rest["d_overruns"]:.0f} / '
            f'{moving["d_overruns"]:.0f} vs bare {floor["drive"]["overruns"]}'
        )
    finally:
        lease.release()
        FIGURES.write(args.json)


if __name__ == '__main__':
    main()
