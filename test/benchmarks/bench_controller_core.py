"""Benchmark of the controller core: cost of the real-time step and of the planning orders.

Prints (µs for the step, ms for the orders):

* the step's cost, p50/p99/max, measured in the offline closed loop of the paper's typical
  move (:func:`h4_control.simulation.typical_move`, so the step runs on a cache shared with
  the drive model as in the live process), per control mode and per phase (moving / holding);
* the step alone, best-of-five mean, holding at rest (no drive model between steps);
* ``handle_move`` for the typical move (explicit 150 ms, and duration 0 = the fastest), and
  ``handle_stop`` in the middle of a 0.6 s joint move (the brake planning).

The offline tracking errors are checked first (the figures mean nothing if the loop does not
track). Usage::

    python test/benchmarks/bench_controller_core.py [--repeat 20]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from h4_control.controller_core import ControllerConfig, ControllerCore, Mode
from h4_control.drive_model import DriveConfig, DriveModel
from h4_control.robot_params import load_robot
from h4_control.simulation import CONFIG, PAPER_START, PAPER_TARGET, typical_move
from h4_control.trajectory import Space


def _percentiles(values: np.ndarray) -> str:
    p50, p99 = np.percentile(values, [50, 99])
    return f"p50 {p50:7.1f}  p99 {p99:7.1f}  max {np.max(values):7.1f}"


def _enabled_core(robot, pose) -> tuple[ControllerCore, DriveModel]:
    core = ControllerCore(robot, ControllerConfig())
    drive = DriveModel(robot, config=DriveConfig(initial_pose=tuple(pose)))
    counts = drive.counts()
    core.step(counts, int(drive.status), 0, 0)
    core.handle_enable(True)
    for k in range(1, 5):
        core.step(counts, 1, k - 2, k)
    assert core.snapshot().mode == Mode.IDLE, core.snapshot().faults
    return core, drive


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20, help="planning calls per figure")
    args = parser.parse_args()
    robot = load_robot(CONFIG)

    print("step() cost in the closed loop of the typical move (µs):")
    for mode in ("feedforward", "paper"):
        run = typical_move(mode, robot=robot)
        m = run.metrics
        assert not run.faults, run.faults
        assert m.max_position_error < (1e-3 if mode == "feedforward" else 30e-3)
        us = run.compute_time * 1e6
        moving = run.mode == int(Mode.MOVING)
        holding = run.mode == int(Mode.HOLDING)
        print(f"  {mode:12s} all      {_percentiles(us)}")
        print(f"  {mode:12s} moving   {_percentiles(us[moving])}")
        print(f"  {mode:12s} holding  {_percentiles(us[holding])}")
        print(f"  {mode:12s} tracking max {1e3 * m.max_position_error:.3f} mm, "
              f"{math.degrees(m.max_theta_error):.3f} deg")

    core, drive = _enabled_core(robot, PAPER_START)
    counts = drive.counts()
    best = math.inf
    k = 10
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(2000):
            core.step(counts, 1, k - 2, k)
            k += 1
        best = min(best, (time.perf_counter() - t0) / 2000)
    print(f"\nstep() alone, holding, best of 5 x 2000: {1e6 * best:.1f} µs (budget 200 µs)")

    print("\nexecutor-side orders (ms):")
    times = []
    for _ in range(args.repeat):
        core, _ = _enabled_core(robot, PAPER_START)
        t0 = time.perf_counter()
        result = core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.150)
        times.append(1e3 * (time.perf_counter() - t0))
        assert result.accepted, result.message
    print(f"  handle_move typical move, 150 ms      {_percentiles(np.array(times))}")
    times = []
    for _ in range(args.repeat):
        core, _ = _enabled_core(robot, PAPER_START)
        t0 = time.perf_counter()
        result = core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.0)
        times.append(1e3 * (time.perf_counter() - t0))
        assert result.accepted, result.message
    print(f"  handle_move typical move, fastest     {_percentiles(np.array(times))}  "
          f"({result.duration:.3f} s)")
    center = robot.kin.geometry.center_pose
    q_target = robot.kin.inverse([0.1, -0.1, -0.45, 0.5])
    times = []
    for _ in range(max(3, args.repeat // 4)):
        core, drive = _enabled_core(robot, center)
        result = core.handle_move(q_target, Space.JOINT, 0.6)
        assert result.accepted, result.message
        counts = drive.counts()
        for k in range(5, 200):
            core.step(counts, 1, k - 2, k)  # the robot does not follow: timing only
        t0 = time.perf_counter()
        ok, msg = core.handle_stop()
        times.append(1e3 * (time.perf_counter() - t0))
        assert ok, msg
    print(f"  handle_stop mid joint move            {_percentiles(np.array(times))}  "
          f"({msg})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
