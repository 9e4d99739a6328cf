"""Benchmark of the controller core: cost of the real-time step and of the planning orders.

Prints (µs for the step, ms for the orders), the step's figures beside its goals (p50 <= 25 µs,
p99 <= 50 µs):

* the kernels' warm-up in this process (the cache load, or the compile on a first start) and,
  with ``--cold``, the compile from an empty cache in a fresh process (a temporary
  ``NUMBA_CACHE_DIR``: the real cache is not touched);
* the step's cost, p50/p99, in the offline closed loop of the paper's typical move
  (:func:`h4_control.simulation.typical_move`, so the step runs between the drive model's
  ticks as in the live graph), per control mode and per phase (moving / holding), the median
  over ``--runs`` runs together (the snapshot's ``compute_time``: wall time, so on a shared
  machine the p99 also holds the moments another process had the CPU);
* the step alone, holding at rest (no drive model between steps), per call;
* the split of one holding cycle: the forward model (:func:`~h4_control.control.core_kernels.
  sample_pose`), the law (``CascadeController.step``), the snapshot (the state block, its
  copy and the :class:`~h4_control.control.records.CoreSnapshot`), and the rest of the step
  (sample checks, orders, faults, setpoint, command), so that the next bottleneck shows;
* the loop's lateness with and without planning in another thread: an
  :class:`~h4_control.realtime.rt_loop.RtLoop` runs the step at 1 kHz (switch interval and spin
  window of the shipped ``config/controller.yaml``; ``--priority`` for SCHED_FIFO, as the
  node) while
  a second thread plans the typical move again and again (the executor side of
  ``/h4/move``): in this process (numpy holding the GIL in slices), and through a
  :class:`~h4_control.control.planner_process.PlannerProcess` as the node plans;
* ``handle_move`` for the typical move (explicit 150 ms, and duration 0 = the fastest), and
  ``handle_stop`` in the middle of a 0.6 s joint move (the brake planning).

The offline tracking errors are checked first (the figures mean nothing if the loop does not
track). Usage::

    python test/benchmarks/bench_controller_core.py [--runs 5] [--repeat 20] [--cold]
"""

from __future__ import annotations

import argparse
import hashlib
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
import timeit
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT / "src" / "h4_kinematics"), str(ROOT / "src" / "h4_control")]

from report_figures import Figures  # noqa: E402

from h4_control.control import core_kernels as ck  # noqa: E402
from h4_control.control.control_law import CascadeController  # noqa: E402
from h4_control.control.core import ControllerConfig, ControllerCore  # noqa: E402
from h4_control.control.planner_process import Planner, PlannerProcess  # noqa: E402
from h4_control.interfaces import Mode, Space  # noqa: E402
from h4_control.model.robot_params import load_robot  # noqa: E402
from h4_control.plant.drive_model import DriveConfig, DriveModel  # noqa: E402
from h4_control.realtime.rt_loop import RtLoop  # noqa: E402
from h4_control.simulation import CONFIG, PAPER_START, PAPER_TARGET, typical_move  # noqa: E402

GOAL_P50 = 25.0  # µs
GOAL_P99 = 50.0  # µs
FIGURES = Figures("bench_controller_core")


def _percentiles(values: np.ndarray) -> str:
    p50, p99 = np.percentile(values, [50, 99])
    return f"p50 {p50:7.1f}  p99 {p99:7.1f}  max {np.max(values):7.1f}"


def _against_goals(p50: float, p99: float) -> str:
    ok = "ok" if p50 <= GOAL_P50 and p99 <= GOAL_P99 else "OVER"
    return f"p50 {p50:6.1f} (goal {GOAL_P50:.0f})  p99 {p99:6.1f} (goal {GOAL_P99:.0f})  {ok}"


def _enabled_core(robot, pose) -> tuple[ControllerCore, DriveModel]:
    core = ControllerCore(robot, ControllerConfig())
    core.warm_up()
    drive = DriveModel(robot, config=DriveConfig(initial_pose=tuple(pose)))
    counts = drive.counts()
    core.step(counts, int(drive.status), 0, 0)
    core.handle_enable(True)
    for k in range(1, 5):
        core.step(counts, 1, k - 2, k)
    assert core.snapshot().mode == Mode.IDLE, core.snapshot().faults
    return core, drive


def _cold_compile_seconds() -> float:
    """Warm-up of a fresh process from an empty kernel cache (s), the real cache untouched."""
    code = (
        "import sys; sys.path[:0] = sys.argv[1:3]\n"
        "from h4_control.control.core import ControllerCore\n"
        "from h4_control.model.robot_params import load_robot\n"
        "from h4_control.simulation import CONFIG\n"
        "print(ControllerCore(load_robot(CONFIG)).warm_up())\n"
    )
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run(
            [
                sys.executable,
                "-c",
                code,
                str(ROOT / "src" / "h4_kinematics"),
                str(ROOT / "src" / "h4_control"),
            ],
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
    return float(out.stdout.strip().splitlines()[-1])


def closed_loop(robot, runs: int) -> None:
    print(f"step() in the closed loop of the typical move (µs), {runs} runs:")
    skip = 20  # the enable and the first move's start
    for mode in ("feedforward", "paper"):
        every: dict[str, list[np.ndarray]] = {}
        for _ in range(runs):
            run = typical_move(mode, robot=robot)
            m = run.metrics
            assert not run.faults, run.faults
            assert m.max_position_error < (1e-3 if mode == "feedforward" else 30e-3)
            us = run.compute_time[skip:] * 1e6
            phase = run.mode[skip:]
            for name, sel in (
                ("all", slice(None)),
                ("moving", phase == int(Mode.MOVING)),
                ("holding", phase == int(Mode.HOLDING)),
            ):
                every.setdefault(name, []).append(us[sel])
        for name, values in every.items():
            p50, p99 = np.percentile(np.concatenate(values), [50, 99])
            print(f"  {mode:12s} {name:8s} {_against_goals(p50, p99)}")
            FIGURES.add(f"step p50, closed loop, {mode}, {name}", p50, "us", GOAL_P50)
            FIGURES.add(f"step p99, closed loop, {mode}, {name}", p99, "us", GOAL_P99)
        print(
            f"  {mode:12s} tracking max {1e3 * m.max_position_error:.3f} mm, "
            f"{math.degrees(m.max_theta_error):.3f} deg"
        )


def holding_alone(robot, runs: int) -> None:
    core, drive = _enabled_core(robot, PAPER_START)
    counts = drive.counts()
    k = 10
    wall = np.empty(runs * 2000)
    for i in range(wall.size):
        t0 = time.perf_counter_ns()
        core.step(counts, 1, k - 2, k)
        wall[i] = time.perf_counter_ns() - t0
        k += 1
    p50, p99 = np.percentile(wall / 1e3, [50, 99])
    print(f"\nstep() alone, holding, {wall.size} calls (µs): {_against_goals(p50, p99)}")
    FIGURES.add("step p50, alone, holding", p50, "us", GOAL_P50)
    FIGURES.add("step p99, alone, holding", p99, "us", GOAL_P99)


def split(robot, number: int = 2000) -> None:
    """The cost of each part of one holding cycle, best of 7 (µs)."""
    core, drive = _enabled_core(robot, PAPER_START)
    counts = drive.counts()
    cycle = [10]

    def step() -> None:
        core.step(counts, 1, cycle[0] - 2, cycle[0])
        cycle[0] += 1

    for _ in range(200):
        step()
    # Scratch copies of the step's state with the same types: the core itself is untouched.
    rc = core._sample.counts.copy()
    block = core._block.copy()
    fk = core._sample.fk.copy()
    geometry = core._sample.geometry
    hold = core._hold.rows.copy()
    motors = robot.motors
    law = CascadeController(
        core.config.gains,
        amplifier_gain=motors.amplifier_gain,
        counts_per_rev=motors.encoder_counts_per_rev,
    )
    law.reset(rc)

    def snapshot() -> None:  # the step's own last part: the same rows again, harmless
        core._publish(0.0, time.perf_counter_ns())

    def best(fn) -> float:
        return min(timeit.repeat(fn, number=number, repeat=7)) / number * 1e6

    total = best(step)
    parts = {
        "forward model": best(lambda: ck.sample_pose(counts, rc, block, fk, geometry)),
        "law": best(lambda: law.step(rc, hold, 1e-3)),
        "snapshot": best(snapshot),
    }
    rest = total - sum(parts.values())
    print(
        f"\nsplit of one holding cycle (best of 7 x {number}, µs): step {total:.1f} = "
        + ", ".join(f"{k} {v:.1f}" for k, v in parts.items())
        + f", rest {rest:.1f}"
    )
    for k, v in {"step": total, **parts, "rest": rest}.items():
        FIGURES.add(f"holding cycle split: {k}", v, "us")


def planning_vs_loop(robot, seconds: float, priority: int) -> None:
    """Lateness of a 1 kHz loop running the step, with and without planning beside it.

    Beside the loop thread: nothing; a thread planning the typical move again and again in
    this process (numpy, holding the GIL in slices:
    :class:`~h4_control.control.planner_process.Planner`); a thread asking a
    :class:`~h4_control.control.planner_process.PlannerProcess` for the same plans, as the
    controller node does (the planning in a process of its own, the thread waiting
    without the GIL); or a thread as busy but without the GIL (hashing large buffers, which
    CPython does with the GIL released), which shows what is CPU contention rather than the
    GIL. GIL switch interval
    and spin window as the shipped ``config/controller.yaml`` sets them. ``priority`` > 0
    runs the loop thread SCHED_FIFO (as the node does).
    """
    shipped = yaml.safe_load((ROOT / "config" / "controller.yaml").read_text())
    params = shipped["/h4/controller"]["ros__parameters"]
    interval, spin = float(params["switch_interval"]), float(params["spin_window"])

    core, drive = _enabled_core(robot, PAPER_START)
    counts = drive.counts()
    snap = core.snapshot()
    late: list[int] = []
    cost: list[int] = []

    def callback(cycle: int, deadline_ns: int) -> None:
        late.append(time.monotonic_ns() - deadline_ns)
        t0 = time.perf_counter_ns()
        core.step(counts, 1, cycle + 3, cycle + 5)
        cost.append(time.perf_counter_ns() - t0)

    stop = threading.Event()
    done: list[float] = []

    def planner(where: Planner) -> None:
        while not stop.is_set():
            t0 = time.perf_counter()
            where.move(
                snap.q_desired,
                PAPER_TARGET,
                Space.CARTESIAN,
                0.0,
                start_x=snap.x_desired,
                margin=0.8,
                dt=1e-3,
            )
            done.append(time.perf_counter() - t0)

    def burner() -> None:
        data = bytes(1 << 20)
        while not stop.is_set():
            t0 = time.perf_counter()
            hashlib.sha256(data).digest()  # about a millisecond without the GIL
            done.append(time.perf_counter() - t0)

    policy = f"SCHED_FIFO {priority}" if priority > 0 else "normal scheduling"
    print(
        f"\nloop lateness (µs) over {seconds:g} s per line, an RtLoop at 1 kHz running step() "
        f"({policy}; switch interval {interval * 1e6:.0f} µs, spin window {spin * 1e6:.0f} µs "
        "as config/controller.yaml):"
    )
    child = PlannerProcess(core.planner.context)
    cases = (
        ("alone", None, ()),
        ("planning in this process", planner, (core.planner,)),
        ("planning in a PlannerProcess", planner, (child,)),
        ("busy thread without GIL", burner, ()),
    )
    for _ in range(2):
        for what, work, args in cases:
            late.clear()
            cost.clear()
            done.clear()
            stop.clear()
            loop = RtLoop(
                callback,
                1e-3,
                name="bench",
                switch_interval=interval,
                spin_window=spin,
                window=10_000,
                priority=priority,
            )
            thread = threading.Thread(target=work, args=args) if work is not None else None
            loop.start()
            if thread is not None:
                thread.start()
            time.sleep(seconds)
            stop.set()
            if thread is not None:
                thread.join()
            loop.stop()
            lateness = np.array(late[50:]) / 1e3
            step_us = np.array(cost[50:]) / 1e3
            extra = f" ({len(done)} x {1e3 * np.median(done):.0f} ms)" if work is planner else ""
            p50, p90, p99 = np.percentile(lateness, [50, 90, 99])
            print(
                f"  {what + extra:38s} lateness p50 {p50:6.1f} p90 {p90:6.1f} p99 {p99:7.1f}, "
                f"> 50 µs {100 * np.mean(lateness > 50):4.1f} % | step p50 "
                f"{np.percentile(step_us, 50):5.1f} p99 {np.percentile(step_us, 99):6.1f} | "
                f"overruns {loop.stats().overruns}"
            )
            FIGURES.add(f"loop lateness p99, {what}", p99, "us")
    child.close()


def orders(robot, repeat: int) -> None:
    print("\nexecutor-side orders (ms):")
    times = []
    for _ in range(repeat):
        core, _ = _enabled_core(robot, PAPER_START)
        t0 = time.perf_counter()
        result = core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.150)
        times.append(1e3 * (time.perf_counter() - t0))
        assert result.accepted, result.message
    print(f"  handle_move typical move, 150 ms      {_percentiles(np.array(times))}")
    FIGURES.add("handle_move typical move 150 ms, p50", float(np.median(times)), "ms")
    times = []
    for _ in range(repeat):
        core, _ = _enabled_core(robot, PAPER_START)
        t0 = time.perf_counter()
        result = core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.0)
        times.append(1e3 * (time.perf_counter() - t0))
        assert result.accepted, result.message
    print(
        f"  handle_move typical move, fastest     {_percentiles(np.array(times))}  "
        f"({result.duration:.3f} s)"
    )
    FIGURES.add("handle_move typical move fastest, p50", float(np.median(times)), "ms")
    center = robot.kin.geometry.center_pose
    q_target = robot.kin.inverse([0.1, -0.1, -0.45, 0.5])
    times = []
    for _ in range(max(3, repeat // 4)):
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
    print(f"  handle_stop mid joint move            {_percentiles(np.array(times))}  ({msg})")
    FIGURES.add("handle_stop mid joint move, p50", float(np.median(times)), "ms")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="closed-loop runs per mode")
    parser.add_argument("--repeat", type=int, default=20, help="planning calls per figure")
    parser.add_argument(
        "--planning-seconds",
        type=float,
        default=3.0,
        help="duration of each phase of the lateness measurement (s)",
    )
    parser.add_argument(
        "--priority",
        type=int,
        default=0,
        help="SCHED_FIFO priority of the loop in the lateness measurement",
    )
    parser.add_argument(
        "--cold",
        action="store_true",
        help="also measure a compile from an empty cache (fresh process)",
    )
    parser.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    args = parser.parse_args()
    robot = load_robot(CONFIG)

    seconds = ControllerCore(robot).warm_up()
    print(
        f"kernels' warm-up in this process: {seconds:.3f} s (cache load, or the compile "
        "on a first start)"
    )
    FIGURES.add("kernels' warm-up in this process", seconds, "s")
    if args.cold:
        cold = _cold_compile_seconds()
        print(f"compile from an empty cache, fresh process: {cold:.2f} s")
        FIGURES.add("compile from an empty cache", cold, "s")
    closed_loop(robot, args.runs)
    holding_alone(robot, args.runs)
    split(robot)
    planning_vs_loop(robot, args.planning_seconds, args.priority)
    orders(robot, args.repeat)
    FIGURES.write(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
