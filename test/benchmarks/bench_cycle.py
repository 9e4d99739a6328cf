"""Benchmark of the standard pick-and-place cycle, offline: plan, bound and closed loop.

The standard cycle (25 mm up, 305 mm across the cube's diagonal, 25 mm down and back, the
tool turning 90 degrees; :mod:`h4_control.control.cycle`) at z = -500 mm, planned by
:func:`h4_control.control.program_planner.plan_program` within the controller's
``program_margin`` and run in the offline closed loop (:mod:`h4_control.program_simulation`:
the controller core in feedforward mode against the drive model with its true-plant
factors), at 0.1 and 1 kg, without and with the gripper's 20 ms set-up time at the pick and
at the place. Prints per case the cycle time of the steady runs, the time-optimal bound of
the same path and limits (0.25 mm grid, no continuity of the acceleration) and their ratio,
the peaks (speed, acceleration, feedforward torque against ``program_margin * 15 N m``, the
largest command of the loop against the 10 V = 15 N m of the amplifiers), the largest
tracking error (forward model of the counts against the setpoint) and the wall time of the
case, planning included; then the 0.1 kg cycle within the single moves' ``margin``, and the
anchors. ``--json`` also carries the table as markdown (BENCHMARKS.md's section).

    python test/benchmarks/bench_cycle.py [--runs N] [--json PATH]
"""

from __future__ import annotations

import sys
import textwrap
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path[:0] = [str(ROOT / "src" / "h4_kinematics"), str(ROOT / "src" / "h4_control")]

from report_figures import Figures, json_option  # noqa: E402

from h4_control.control.cycle import standard_cycle  # noqa: E402
from h4_control.control.planner import Limits  # noqa: E402
from h4_control.control.program_planner import leg_bound  # noqa: E402
from h4_control.control.records import ControllerConfig  # noqa: E402
from h4_control.model.dynamics import H4Dynamics  # noqa: E402
from h4_control.model.robot_params import (  # noqa: E402
    RobotModel,
    default_robot_file,
    load_robot,
)
from h4_control.program_simulation import ProgramRun, simulate_program  # noqa: E402

GOAL_CYCLE = 0.40  # s, mean cycle time at 0.1 kg (issue's target)
GOAL_RATIO = 1.10  # achieved / bound
GOAL_TRACKING = 1e-3  # m, feedforward
ANCHORS = (
    ("six quintic moves from rest (before programs)", 0.582, None),
    ("Adept (Omron) Quattro s650H", 0.30, 0.36),
    ("ABB IRB 360-1/1130", 0.300, 0.353),
)
HEADER = (
    "| payload | dwell | cycle | bound | ratio | peak speed | peak accel. | torque ff / limit "
    "| largest command | tracking | faults |"
)


def _bound(run: ProgramRun, robot: RobotModel, payload: float, margin: float, runs: int) -> float:
    """The time-optimal bound of one steady run (s): its legs on a 0.25 mm grid, its dwells."""
    plan = run.plan
    kin = robot.kin
    limits = Limits.from_motors(robot.motors)
    dynamics = H4Dynamics(kin, replace(robot.dynamics, payload_mass=payload))
    steady = [leg for leg in plan.legs if leg.first_row >= int(plan.waypoint_rows[1, 0])]
    steady = steady[: len(steady) // (runs - 1)] if runs > 1 else steady
    dwells = plan.cycle_time - sum(leg.duration for leg in steady)
    return dwells + sum(
        leg_bound(
            kin, dynamics.with_payload(leg.carrying), limits, leg.path, margin=margin, grid=2.5e-4
        )
        for leg in steady
    )


def main() -> int:
    """Run every case, print the table and the anchors."""
    json_path, argv = json_option()
    runs = int(argv[argv.index("--runs") + 1]) if "--runs" in argv else 3
    figures = Figures("bench_cycle", title="Pick-and-place cycle (offline)")
    robot = load_robot(default_robot_file())
    kin = robot.kin
    config = ControllerConfig()
    margin = config.program_margin
    print(
        f"Standard cycle at z = -500 mm, {runs} runs each, offline closed loop (feedforward, "
        "true plant: nacelle +10 %, arm inertia +5 %, extra friction), program_margin "
        f"{margin:g}"
    )
    print(
        f"{'payload':>8s}{'dwell':>7s}{'cycle':>8s}{'bound':>8s}{'ratio':>7s}{'speed':>7s}"
        f"{'accel':>7s}{'torque':>8s}{'cmd':>7s}{'track':>8s}{'wall':>7s}  faults"
    )
    print(
        f"{'(kg)':>8s}{'(ms)':>7s}{'(s)':>8s}{'(s)':>8s}{'':>7s}{'(m/s)':>7s}{'(g)':>7s}"
        f"{'/limit':>8s}{'(V)':>7s}{'(mm)':>8s}{'(s)':>7s}"
    )
    table = [HEADER, "|---|---|---|---|---|---|---|---|---|---|---|"]
    for payload in (0.1, 1.0):
        for dwell in (0.0, 0.020):
            program = standard_cycle(kin.geometry, dwell=dwell, count=runs)
            t0 = time.perf_counter()
            run = simulate_program(program, robot=robot, config=config, payload_mass=payload)
            elapsed = time.perf_counter() - t0
            plan = run.plan
            bound = _bound(run, robot, payload, margin, runs)
            m = run.result.metrics
            faults = "; ".join(run.result.faults) or "none"
            torque = plan.peak_torque / plan.torque_limit
            print(
                f"{payload:8.1f}{dwell * 1e3:7.0f}{plan.cycle_time:8.3f}{bound:8.3f}"
                f"{plan.cycle_time / bound:7.3f}{plan.peak_speed:7.2f}"
                f"{plan.peak_acceleration / 9.81:7.1f}{torque:8.3f}{m.max_voltage:7.2f}"
                f"{m.max_position_error * 1e3:8.3f}{elapsed:7.1f}  {faults}"
            )
            table.append(
                f"| {payload:g} kg | {dwell * 1e3:g} ms | {plan.cycle_time:.3f} s | {bound:.3f} s "
                f"| {plan.cycle_time / bound:.3f} | {plan.peak_speed:.2f} m/s "
                f"| {plan.peak_acceleration / 9.81:.1f} g | {plan.peak_torque:.2f} of "
                f"{plan.torque_limit:.2f} N m | {m.max_voltage:.2f} of 10 V "
                f"| {m.max_position_error * 1e3:.3f} mm | {faults} |"
            )
            case = f"{payload:g} kg, dwell {dwell * 1e3:g} ms"
            goal = GOAL_CYCLE if payload == 0.1 and dwell == 0.0 else None
            figures.add(f"cycle time, {case}", plan.cycle_time, "s", goal)
            figures.add(f"ratio to the bound, {case}", plan.cycle_time / bound, "", GOAL_RATIO)
            figures.add(
                f"largest tracking error, {case}",
                m.max_position_error * 1e3,
                "mm",
                GOAL_TRACKING * 1e3 if payload == 0.1 else None,
            )
            figures.add(f"largest command, {case}", m.max_voltage, "V")
    # The same cycle within the single moves' margin: what the program's own margin buys.
    program = standard_cycle(kin.geometry, count=runs)
    single = replace(config, program_margin=config.margin)
    narrow = simulate_program(program, robot=robot, config=single, payload_mass=0.1)
    m = narrow.result.metrics
    bound = _bound(narrow, robot, 0.1, config.margin, runs)
    print(
        f"within margin {config.margin:g} (single moves'), 0.1 kg, no dwell: cycle "
        f"{narrow.plan.cycle_time:.3f} s, bound {bound:.3f} s, tracking "
        f"{m.max_position_error * 1e3:.3f} mm, largest command {m.max_voltage:.2f} V of 10 V"
    )
    figures.add(
        f"cycle time, 0.1 kg, dwell 0 ms, within margin {config.margin:g}",
        narrow.plan.cycle_time,
        "s",
    )
    print(
        "Anchors (vendors' figures on the same cycle; whether a gripper dwell is counted varies):"
    )
    anchors = ["| robot | 0.1 kg | 1 kg |", "|---|---|---|"]
    for name, light, heavy in ANCHORS:
        both = f"{light:.3f} s at 0.1 kg" + (f", {heavy:.3f} s at 1 kg" if heavy else "")
        print(f"  {name}: {both}")
        anchors.append(f"| {name} | {light:.3f} s | {f'{heavy:.3f} s' if heavy else '-'} |")
    intro = (
        f"The standard cycle at z = -500 mm (25 mm up, 305 mm across the cube's diagonal, 25 mm "
        f"down, and back; the tool turning 90 degrees), {runs} runs a case, the figures of the "
        f"steady runs; planned within `program_margin` {margin:g} of the motors, run in the "
        "offline closed loop (`h4_control.program_simulation`: feedforward, the true plant's "
        "nacelle +10 %, arm inertia +5 %, extra friction), so that the figures do not depend "
        "on the machine's load (the wall time does). Dwell: the gripper's set-up time at the "
        "pick and at the place, counted in the cycle. Bound: the same paths and limits, "
        "time-optimal without the continuity of the acceleration (0.25 mm grid). Peaks: of the "
        "whole program. Largest command: the loop's, feedback included (10 V = 15 N m)."
    )
    narrow_text = (
        f"Within the single moves' `margin` {config.margin:g} (the same corners): "
        f"{narrow.plan.cycle_time:.3f} s (bound {bound:.3f} s), tracking "
        f"{m.max_position_error * 1e3:.3f} mm, largest command {m.max_voltage:.2f} V."
    )
    figures.markdown = [
        *textwrap.wrap(intro, 95),
        "",
        *table,
        "",
        *textwrap.wrap(narrow_text, 95),
        "",
        "The anchors (vendors' figures on the same cycle; whether they count a dwell varies):",
        "",
        *anchors,
    ]
    figures.write(json_path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
