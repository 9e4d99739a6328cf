"""Benchmark of the live graph (issue 5, item 7): prints figures, asserts nothing about time.

In one run, one after the other on this machine:

1. the live typical move, ``--moves`` times in each control mode (drive + controller
   processes, the params files of config/): max position and theta tracking error from the
   controller's 1 kHz ``/h4/state``, next to the paper's 15 mm / 3 deg and the goals
   1 mm / 0.2 deg, and the offline simulation's figures for the same move;
2. the controller's loop statistics while the graph holds still for ``--seconds``;
3. a bare Python loop on the same deadlines and policy (SCHED_FIFO 50, 100 µs spin, the
   controller's CPU) for the same time;
4. an rclpy 1 kHz timer (a node spun by a SingleThreadedExecutor) for the same time.

Usage (inside the environment): ``python test/benchmarks/bench_graph.py [--seconds 60]``.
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
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'graph'))

from std_srvs.srv import SetBool

from h4_bringup.processes import allocate_domain, ros_environment
from h4_control.simulation import typical_move
from h4_interfaces.msg import ControllerState
from h4_interfaces.srv import GetState, Move
from harness import Graph

START = [0.0, 0.0, -0.300, 0.0]
END = [0.025, 0.075, -0.500, math.radians(20.0)]

BARE_LOOP = textwrap.dedent('''
    import os, sys, time
    import numpy as np
    seconds = float(sys.argv[1])
    os.sched_setaffinity(0, {(os.cpu_count() or 1) - 1})
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
    fd = os.open('/dev/cpu_dma_latency', os.O_WRONLY); os.write(fd, (0).to_bytes(4, 'little'))
    period, spin = 1_000_000, 100_000
    deadline = time.monotonic_ns() + period
    end = deadline + int(seconds * 1e9)
    late, overruns = [], 0
    while deadline < end:
        now = time.monotonic_ns()
        if deadline - now > spin:
            time.sleep((deadline - now - spin) / 1e9)
        while time.monotonic_ns() < deadline:
            pass
        late.append(time.monotonic_ns() - deadline)
        deadline += period
        now = time.monotonic_ns()
        if now >= deadline:
            missed = (now - deadline) // period + 1
            overruns += missed
            deadline += missed * period
    late = np.array(late) / 1e9
    print(len(late), overruns, np.percentile(late, 99), late.max())
''')

RCLPY_TIMER = textwrap.dedent('''
    import sys, time
    import numpy as np, rclpy
    from rclpy.executors import SingleThreadedExecutor
    seconds = float(sys.argv[1])
    rclpy.init()
    node = rclpy.create_node('bench_timer')
    late = []
    start = time.monotonic_ns()
    def tick():
        late.append(time.monotonic_ns())
    node.create_timer(0.001, tick)
    ex = SingleThreadedExecutor(); ex.add_node(node)
    while time.monotonic_ns() - start < seconds * 1e9:
        ex.spin_once(timeout_sec=0.01)
    t = np.array(late)
    k = np.round((t - t[0]) / 1e6)
    lateness = (t - t[0] - k * 1e6) / 1e9
    missed = int(k[-1] + 1 - len(t))
    print(len(t), missed, np.percentile(lateness, 99), lateness.max())
''')


def run_script(code: str, seconds: float, env: dict[str, str]) -> list[float]:
    """Run a measurement in its own process; return the numbers it prints."""
    out = subprocess.run([sys.executable, '-c', code, str(seconds)], env=env, check=True,
                         capture_output=True, text=True, timeout=seconds + 60)
    return [float(v) for v in out.stdout.split()]


def live_moves(graph: Graph, mode: str, moves: int) -> tuple[list[tuple[float, float]], int]:
    """Run the typical move ``moves`` times in ``mode``.

    Returns:
        The (position (m), theta (rad)) errors of the moves that completed, and the number
        of attempts that ended in a fault (a stall of this machine, typically) or whose
        states this process did not receive.
    """
    graph.start('h4_control', 'drive', params_file='drive.yaml', label=f'drive-{mode}')
    graph.start('h4_control', 'controller', params_file='controller.yaml',
                parameters={'control_mode': mode}, label=f'controller-{mode}')
    graph.wait_for_services([('/h4/get_state', GetState), ('/h4/move', Move)], 30.0)

    def state() -> GetState.Response:
        return graph.call(GetState, '/h4/get_state', GetState.Request())

    graph.spin_until(lambda: bool(np.all(np.isfinite(state().state.q))), 20.0, 'samples')
    states = graph.collect(ControllerState, '/h4/state', qos=5000)
    errors = []
    faults = 0
    while len(errors) < moves and faults < 3 * moves:
        for _ in range(20):
            enabled = graph.call(SetBool, '/h4/enable', SetBool.Request(data=True))
            if enabled.success:
                break
            time.sleep(0.2)
        else:
            raise RuntimeError(f'cannot enable: {enabled.message}')
        for target, duration in ((START, 0.0), (END, 0.15)):
            graph.spin_until(lambda: state().state.mode != ControllerState.MODE_MOVING, 10.0,
                             'at rest')
            time.sleep(0.2)
            del states[:]
            reply = graph.call(Move, '/h4/move', Move.Request(target=target, duration=duration))
            if not reply.accepted:
                break
        graph.spin_until(lambda: state().state.mode != ControllerState.MODE_MOVING, 10.0,
                         'the end of the move')
        if not reply.accepted or state().state.mode == ControllerState.MODE_FAULT:
            faults += 1
            continue
        moving = [s for s in states if s.mode == ControllerState.MODE_MOVING]
        if len(moving) < 10:  # this process missed the move's states: not a measurement
            faults += 1
            continue
        x = np.array([s.x for s in moving])
        xd = np.array([s.x_desired for s in moving])
        errors.append((float(np.linalg.norm(x[:, :3] - xd[:, :3], axis=1).max()),
                       float(np.abs(x[:, 3] - xd[:, 3]).max())))
    for proc in graph.processes[-2:]:
        proc.stop()
    return errors, faults


def main() -> None:
    """Run the benchmark and print its tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='each timing run (s)')
    parser.add_argument('--moves', type=int, default=3, help='typical moves per mode')
    args = parser.parse_args()
    lease = allocate_domain()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env = ros_environment(lease.domain_id)
    graph = Graph(lease.domain_id, Path(tempfile.mkdtemp(prefix='h4-bench-')))
    try:
        print("Paper's typical move, 150 ms; max tracking error (mm, deg)")
        print(f"{'':14s}{'live median':>14s}{'live worst':>14s}{'offline':>14s}"
              f"{'faulted runs':>14s}")
        print(f"{'paper (2001)':14s}{'15.0 / 3.00':>14s}")
        print(f"{'goal':14s}{'1.0 / 0.20':>14s}")
        for mode in ('feedforward', 'paper'):
            errors, faults = live_moves(graph, mode, args.moves)
            live = np.array(errors or [(math.nan, math.nan)])
            sim = typical_move(mode).metrics
            med = np.median(live, axis=0)
            worst = live.max(axis=0)
            print(f'{mode:14s}{med[0] * 1e3:8.2f} / {math.degrees(med[1]):.2f}'
                  f'{worst[0] * 1e3:8.2f} / {math.degrees(worst[1]):.2f}'
                  f'{sim.max_position_error * 1e3:8.3f} / {math.degrees(sim.max_theta_error):.3f}'
                  f'{faults:8d} of {faults + len(errors)}')

        graph.start('h4_control', 'drive', params_file='drive.yaml', label='drive-idle')
        graph.start('h4_control', 'controller', params_file='controller.yaml',
                    label='controller-idle')
        graph.wait_for_services([('/h4/get_state', GetState)], 30.0)
        first = graph.call(GetState, '/h4/get_state', GetState.Request()).loop_stats
        time.sleep(args.seconds)
        last = graph.call(GetState, '/h4/get_state', GetState.Request()).loop_stats
        for proc in graph.processes[-2:]:
            proc.stop()
        bare = run_script(BARE_LOOP, args.seconds, env)
        timer = run_script(RCLPY_TIMER, args.seconds, env)
        print(f'\nLoop timing over {args.seconds:g} s each, 1 kHz (lateness in us)')
        print(f"{'':34s}{'cycles':>8s}{'overruns':>10s}{'p99':>9s}{'max':>9s}")
        print(f"{'controller loop (last 1 s window)':34s}{last.cycles - first.cycles:8d}"
              f'{last.overruns - first.overruns:10d}{last.lateness_p99 * 1e6:9.1f}'
              f'{last.lateness_max * 1e6:9.1f}   compute p99 {last.compute_p99 * 1e6:.0f} us')
        print(f"{'bare Python loop, same policy':34s}{int(bare[0]):8d}{int(bare[1]):10d}"
              f'{bare[2] * 1e6:9.1f}{bare[3] * 1e6:9.1f}')
        print(f"{'rclpy 1 kHz timer':34s}{int(timer[0]):8d}{int(timer[1]):10d}"
              f'{timer[2] * 1e6:9.1f}{timer[3] * 1e6:9.1f}')
    finally:
        graph.stop_all()
        graph.close()
        lease.release()


if __name__ == '__main__':
    main()
