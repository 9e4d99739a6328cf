"""Benchmark of h4_control.plant.drive_model: cost of one 1 ms tick, accuracy, typical-move peaks.

Prints: the time the plant's kernels took to get ready (compiled, or loaded from numba's
cache); the torque and speed peaks of the typical move (150 ms quintic Cartesian line
[0, 0, -0.3, 0] -> [0.025, 0.075, -0.5, 20 deg]) by inverse dynamics with the nominal and
the true parameters, against 15 N·m and 2.4 rev/s; for several substep rates and geometry
refresh intervals, the joint and pose errors against a 200 kHz reference along an open-loop
run of that move (the accuracy table of the drive_model docstring) with the median cost of
a tick; then the cost of one 1 ms tick at the default settings, p50 and p99 of
``command()`` + ``step()`` (the API) and of ``command()`` + ``tick()`` (the drive node's
path), next to the goal (p50 <= 30 µs, offline on an idle core). Each percentile is the best
of several runs of the 170-tick open-loop move (on a shared machine, the least disturbed).

    python test/benchmarks/bench_drive_model.py [config/h4.yaml] [--json PATH]
"""

from __future__ import annotations

import gc
import math
import sys
import time
import timeit
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT / "src" / "h4_kinematics"), str(ROOT / "src" / "h4_control")]

from report_figures import Figures, json_option  # noqa: E402

from h4_control.model.dynamics import H4Dynamics, ScalarInverseDynamics  # noqa: E402
from h4_control.model.robot_params import (  # noqa: E402
    PlantFactors,
    RobotModel,
    apply_plant_factors,
    load_robot,
)
from h4_control.plant.drive_model import DriveConfig, DriveModel  # noqa: E402

START = np.array([0.0, 0.0, -0.300, 0.0])
END = np.array([0.025, 0.075, -0.500, math.radians(20.0)])
DURATION = 0.150
DT = 1e-3


def typical_move(robot: RobotModel, dyn: H4Dynamics, n: int) -> dict[str, np.ndarray]:
    """Joint motion and inverse-dynamics torques of the typical move, n samples."""
    s = np.linspace(0.0, 1.0, n)
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / DURATION
    ddp = (60 * s - 180 * s**2 + 120 * s**3) / DURATION**2
    delta = END - START
    x = START + p[:, None] * delta
    q, ok = robot.kin.inverse_batch(x)
    assert ok.all()
    xd = dp[:, None] * delta
    qd, qdd = dyn.joint_rates(q, x, xd, ddp[:, None] * delta)
    tau = dyn.inverse_dynamics(q, qd, qdd, x)
    return {"x": x, "xd": xd, "xdd": ddp[:, None] * delta, "q": q, "qd": qd, "tau": tau}


def open_loop(
    robot: RobotModel, config: DriveConfig, volts: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Run the plant on a voltage sequence; return joints and poses."""
    model = DriveModel(robot, PlantFactors(), config)
    qs = np.empty((len(volts), 4))
    xs = np.empty((len(volts), 4))
    for k, v in enumerate(volts):
        model.command(v, True, k)
        sample = model.step(DT)
        qs[k] = sample.q
        xs[k] = sample.x
    return qs, xs


def tick_costs(
    model: DriveModel, volts: np.ndarray, node_path: bool, runs: int
) -> tuple[float, float]:
    """Best-of-``runs`` p50 and p99 of one tick (s): command + step, or command + tick."""
    commands = [[float(v) for v in row] for row in volts]
    costs = np.empty(len(commands))
    clock = time.perf_counter_ns
    p50 = p99 = math.inf
    for _ in range(runs):
        model.reset()
        gc.collect()
        gc.disable()
        for k, v in enumerate(commands):
            t0 = clock()
            model.command(v, True, k)
            if node_path:
                model.tick(DT)
            else:
                model.step(DT)
            costs[k] = clock() - t0
        gc.enable()
        p50 = min(p50, float(np.percentile(costs, 50)) * 1e-9)
        p99 = min(p99, float(np.percentile(costs, 99)) * 1e-9)
    return p50, p99


GOAL_P50 = 30e-6
"""Goal for the median cost of a 1 ms tick, command included (s)."""


def main() -> int:
    json_path, argv = json_option()
    figures = Figures("bench_drive_model")
    config_path = Path(argv[0]) if argv else ROOT / "config" / "h4.yaml"
    robot = load_robot(config_path)
    true = H4Dynamics(robot.kin, apply_plant_factors(robot.dynamics, PlantFactors()))
    nominal = H4Dynamics(robot.kin, robot.dynamics)
    gain = robot.motors.amplifier_gain
    seconds, compiled = DriveModel(robot).warm_up()
    print(f"plant kernels ready in {seconds:.3f} s ({'compiled' if compiled else 'cached'})\n")
    figures.add("plant kernels ready", seconds, "s", note="compiled" if compiled else "cached")

    # --- the typical move ---------------------------------------------------------------
    print("typical move, 150 ms quintic Cartesian line (inverse dynamics, 1501 samples):")
    for name, dyn in (("nominal", nominal), ("true", true)):
        move = typical_move(robot, dyn, 1501)
        tau = np.abs(move["tau"]).max(axis=0)
        qd = np.abs(move["qd"]).max(axis=0)
        print(
            f"  {name:8s} peak |tau| per joint {np.round(tau, 2)} N m, max {tau.max():.2f} "
            f"(limit {robot.motors.peak_torque:.1f}, {100 * tau.max() / 15.0:.0f} %)"
        )
        print(
            f"  {name:8s} peak |qd|  per joint {np.round(qd, 2)} rad/s, max {qd.max():.2f} "
            f"= {qd.max() / (2 * math.pi):.2f} rev/s (limit 2.40 rev/s)"
        )
        speed = np.linalg.norm(move["xd"][:, :3], axis=1).max()
        acc = np.linalg.norm(move["xdd"][:, :3], axis=1).max()
        print(
            f"  {name:8s} nacelle peak speed {speed:.2f} m/s, peak acceleration {acc / 9.81:.1f} g"
        )

    # --- accuracy, with the true-model feedforward of the move (open loop) -------------
    # Torques at the middle of each 1 ms interval (held for the interval), then the hold.
    move = typical_move(robot, true, 2 * round(DURATION / DT) + 1)
    volts = np.vstack([move["tau"][1::2] / gain, np.repeat(move["tau"][-1:] / gain, 20, axis=0)])
    ref_q, ref_x = open_loop(robot, DriveConfig(substep_rate=200_000.0), volts)
    plan = move["x"][2::2, :3]
    plan_err = np.abs(ref_x[: len(plan), :3] - plan).max()
    print(
        f"\nopen-loop feedforward on the true plant (200 kHz reference): max nacelle "
        f"deviation from the plan {1e3 * plan_err:.3f} mm over the move"
    )
    print("\nsubsteps/ms  refresh  max |q - q_ref| (rad)  max |x - x_ref| (m)   tick p50 (µs)")
    for rate, refresh in (
        (10_000.0, 1),
        (10_000.0, 2),
        (10_000.0, 5),
        (20_000.0, 1),
        (20_000.0, 4),
        (40_000.0, 1),
    ):
        config = DriveConfig(substep_rate=rate, geometry_refresh=refresh)
        q, x = open_loop(robot, config, volts)
        p50, _ = tick_costs(DriveModel(robot, PlantFactors(), config), volts, False, runs=5)
        print(
            f"  {round(rate * DT):9d}  {refresh:7d}  {np.abs(q - ref_q).max():20.2e}  "
            f"{np.abs(x[:, :3] - ref_x[:, :3]).max():19.2e}  {1e6 * p50:13.1f}"
        )

    # --- the cost of a tick at the default settings ---------------------------------------
    model = DriveModel(robot)
    model.warm_up()
    print(f"\ncost of a 1 ms tick, default settings (best of 20 runs of {len(volts)} ticks):")
    for name, node_path in (("command() + step()", False), ("command() + tick(), the node", True)):
        p50, p99 = tick_costs(model, volts, node_path, runs=20)
        verdict = "ok" if p50 <= GOAL_P50 else "MISSED"
        figures.add(f"tick p50, {name}", 1e6 * p50, "us", 1e6 * GOAL_P50)
        figures.add(f"tick p99, {name}", 1e6 * p99, "us")
        print(
            f"  {name:30s} p50 {1e6 * p50:6.1f} µs  p99 {1e6 * p99:6.1f} µs   "
            f"(goal p50 <= {1e6 * GOAL_P50:.0f} µs: {verdict})"
        )

    # --- the controller's and the planner's calls ----------------------------------------
    move = typical_move(robot, nominal, 151)
    k = 75
    q, qd, x = move["q"][k], move["qd"][k], move["x"][k]
    qdd = nominal.joint_rates(q, x, move["xd"][k], move["xdd"][k])[1]
    fast = ScalarInverseDynamics(nominal)
    args = [list(map(float, v)) for v in (q, qd, qdd, x)]
    assert np.allclose(fast(*args), nominal.inverse_dynamics(q, qd, qdd, x), atol=1e-9)
    per_call = {
        "ScalarInverseDynamics, one sample": (lambda: fast(*args), 2000),
        "H4Dynamics.inverse_dynamics, one sample": (
            lambda: nominal.inverse_dynamics(q, qd, qdd, x),
            500,
        ),
        "H4Dynamics.inverse_dynamics, batch of 150": (
            lambda: nominal.inverse_dynamics(move["q"], move["qd"], move["qd"], move["x"]),
            50,
        ),
        "H4Dynamics.joint_rates, batch of 150": (
            lambda: nominal.joint_rates(move["q"], move["x"], move["xd"], move["xdd"]),
            50,
        ),
    }
    print()
    for name, (stmt, number) in per_call.items():
        best = min(timeit.repeat(stmt, number=number, repeat=5)) / number
        print(f"  {name:44s} {1e6 * best:8.1f} µs")
        figures.add(name, 1e6 * best, "us")
    figures.write(json_path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
