"""The offline time-optimal bound of the standard pick-and-place cycle, beside the plan.

For the same blended path and the same limits as the planner (the nominal model's torques
within ``margin * peak_torque``, joint speeds within ``margin * peak_speed``, ``margin`` the
controller's ``program_margin``), each leg's time-optimal duration without the continuity
of the acceleration (a bang-bang profile, by reachability analysis on a path-length grid),
on grids of 1, 0.5 and 0.25 mm so that the figure's convergence shows. The bound of a
cycle is the sum of its legs' plus its dwells.

    tools/with_env python tools/cycle_bound.py [--z MM] [--payload KG] [--dwell S] [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import replace

from h4_control.control.cycle import standard_cycle
from h4_control.control.planner import Limits
from h4_control.control.program_planner import leg_bound, plan_program
from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import default_robot_file, load_robot

GRIDS = (0.001, 0.0005, 0.00025)
"""Path-length steps of the bound (m)."""


def main(argv: list[str] | None = None) -> int:
    """Print the plan's cycle time, its bound on each grid, and their ratio."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--z", type=float, default=-500.0, help="height of the cycle (mm)")
    parser.add_argument("--payload", type=float, default=0.1, help="payload (kg)")
    parser.add_argument("--dwell", type=float, default=0.0, help="gripper set-up time (s)")
    parser.add_argument(
        "--margin", type=float, default=None, help="default: the controller's program_margin"
    )
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    robot = load_robot(default_robot_file())
    kin = robot.kin
    from h4_control.control.records import ControllerConfig

    margin = ControllerConfig().program_margin if args.margin is None else args.margin
    limits = Limits.from_motors(robot.motors)
    dynamics = H4Dynamics(kin, replace(robot.dynamics, payload_mass=args.payload))
    program = standard_cycle(kin.geometry, args.z * 1e-3, dwell=args.dwell, count=2)
    start = program.waypoints[0].target
    t0 = time.perf_counter()
    plan = plan_program(
        kin, dynamics, limits, program, kin.inverse(start), start_x=start, margin=margin
    )
    planning = time.perf_counter() - t0
    run2 = [leg for leg in plan.legs if leg.first_row >= int(plan.waypoint_rows[1, 0])]
    dwells = plan.cycle_time - sum(leg.duration for leg in run2)
    bounds = {}
    for grid in GRIDS:
        total = dwells
        for leg in run2:
            total += leg_bound(
                kin, dynamics.with_payload(leg.carrying), limits, leg.path, margin=margin, grid=grid
            )
        bounds[grid] = total
    best = bounds[GRIDS[-1]]
    out = {
        "z": args.z * 1e-3,
        "payload": args.payload,
        "dwell": args.dwell,
        "margin": margin,
        "cycle_time": plan.cycle_time,
        "bound": {f"{g * 1e3:g} mm": b for g, b in bounds.items()},
        "ratio": plan.cycle_time / best,
        "legs": [
            {"duration": leg.duration, "bound_1mm": leg.bound, "carrying": leg.carrying}
            for leg in run2
        ],
        "peak_speed": plan.peak_speed,
        "peak_acceleration": plan.peak_acceleration,
        "peak_torque": plan.peak_torque,
        "torque_limit": plan.torque_limit,
        "planning_time": planning,
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    print(
        f"Standard cycle at z = {args.z:g} mm, payload {args.payload:g} kg, dwell "
        f"{args.dwell * 1e3:g} ms at the pick and at the place, margin {margin:g}"
    )
    print(f"  planned cycle          {plan.cycle_time:.4f} s  (planning {planning:.2f} s)")
    for grid, b in bounds.items():
        print(f"  bound, {grid * 1e3:5.2f} mm grid    {b:.4f} s")
    print(f"  ratio to the bound     {plan.cycle_time / best:.3f}")
    print(
        f"  peaks: {plan.peak_speed:.2f} m/s, {plan.peak_acceleration / 9.81:.1f} g, torque "
        f"{plan.peak_torque:.2f} N m of {plan.torque_limit:.2f} N m"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
