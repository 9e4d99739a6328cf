"""The operator's side of programs: ``h4 cycle`` and ``h4 program FILE.yaml``.

Both send a goal to the controller's ``/h4/run_program`` action
(``h4_interfaces/action/RunProgram``) and wait for its result, printing the cycle time
(mean, min, max), the peak speed and acceleration of the plan, the largest tracking error
and the faults; ``--json`` prints one JSON object. Ctrl-C cancels the goal (the in-loop stop)
and waits for its result. ``h4 cycle`` runs the standard pick-and-place cycle
(:mod:`h4_control.control.cycle`); ``--payload`` first sets ``payload_mass`` on the drive
(what the gripper holds) and on the controller (its model).

    h4 cycle [--z -500] [--count N] [--payload KG] [--dwell S] [--blend MM] [--json]
    h4 program FILE.yaml [--loop N] [--json]
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from h4_control.control.cycle import DEFAULT_Z, standard_cycle
from h4_control.control.program import Program, load_program, parse_program
from h4_control.errors import CommandError, OperatorError, PlanningError, UsageError

if TYPE_CHECKING:
    import argparse

    from rclpy.node import Node

    from h4_kinematics import H4Geometry

__all__ = [
    "RUN_PROGRAM",
    "add_program_parsers",
    "execute_program",
    "format_program_record",
    "program_goal",
    "program_of",
    "run_program",
]

RUN_PROGRAM = "/h4/run_program"
"""The controller's action (h4_interfaces/action/RunProgram)."""
STALL_TIMEOUT = 10.0
"""Longest wait without feedback or result from a running program (s)."""
PAYLOAD_NODES = ("/h4/drive", "/h4/controller")
"""The nodes whose ``payload_mass`` ``--payload`` sets: the plant's and the model's."""


def add_program_parsers(sub: Any) -> None:
    """Add the ``cycle`` and ``program`` commands to the ``h4`` parser's sub-parsers."""
    cycle = sub.add_parser(
        "cycle",
        help="the standard pick-and-place cycle: 25 mm up, 305 mm across, 25 mm down, back",
    )
    cycle.add_argument(
        "--z", type=float, default=DEFAULT_Z * 1e3, help="height of the pick and place (mm)"
    )
    cycle.add_argument("--count", type=int, default=1, help="cycles to run (default 1)")
    cycle.add_argument(
        "--payload",
        type=float,
        default=None,
        help="set payload_mass (kg) on the drive and the controller first",
    )
    cycle.add_argument(
        "--dwell",
        type=float,
        default=0.0,
        help="the gripper's set-up time at the pick and at the place (s)",
    )
    cycle.add_argument(
        "--blend", type=float, default=None, help="corner zone at the top (mm; default 12.5)"
    )
    cycle.add_argument("--json", action="store_true", help="print one JSON object")
    program = sub.add_parser("program", help="run a program of waypoints from a YAML file (SI)")
    program.add_argument("file", help="the program (YAML: waypoints, loop)")
    program.add_argument("--loop", type=int, default=None, help="runs (default: the file's)")
    program.add_argument("--json", action="store_true", help="print one JSON object")


def program_of(args: argparse.Namespace, geometry: H4Geometry) -> Program:
    """The program of a parsed ``cycle`` or ``program`` command.

    Raises:
        UsageError: a bad count, dwell, blend or payload.
        CommandError: an unreadable or bad program file.
    """
    if args.command == "cycle":
        if not 1 <= args.count <= 100_000:
            msg = f"--count {args.count} must be in [1, 100000]"
            raise UsageError(msg)
        for name in ("z", "dwell", "blend", "payload"):
            value = getattr(args, name)
            if value is not None and not math.isfinite(value):
                msg = f"--{name} {value} is not a finite number"
                raise UsageError(msg)
        if args.payload is not None and args.payload < 0.0:
            msg = f"--payload {args.payload:g} kg must not be negative"
            raise UsageError(msg)
        blend = None if args.blend is None else args.blend * 1e-3
        try:
            program = standard_cycle(
                geometry, args.z * 1e-3, dwell=args.dwell, blend=blend, count=args.count
            )
            return parse_program(program.waypoints, program.loop)
        except PlanningError as err:
            raise UsageError(str(err)) from None
    try:
        return load_program(args.file, args.loop)
    except PlanningError as err:
        raise CommandError(str(err)) from None


def program_goal(program: Program) -> Any:
    """The ``RunProgram`` goal of a program (SI units, as on the wire)."""
    from h4_interfaces.action import RunProgram
    from h4_interfaces.msg import Waypoint

    goal = RunProgram.Goal()
    goal.waypoints = [
        Waypoint(
            target=[float(v) for v in w.target],
            space=int(w.space),
            blend=float(w.blend),
            dwell=float(w.dwell),
            gripper=int(w.gripper),
        )
        for w in program.waypoints
    ]
    goal.loop = int(program.loop)
    return goal


def _spin(node: Node, future: Any, seconds: float) -> bool:
    """Spin ``node``'s executor until ``future`` is done or ``seconds`` (s) have passed."""
    executor = node.executor
    if executor is None:
        import rclpy

        rclpy.spin_until_future_complete(node, future, timeout_sec=seconds)
    else:
        executor.spin_until_future_complete(future, timeout_sec=seconds)
    return bool(future.done())


@dataclass
class _Seen:
    """When the last feedback came (monotonic s)."""

    last: float


def run_program(
    node: Node,
    goal: Any,
    *,
    timeout: float = 5.0,
    stall: float = STALL_TIMEOUT,
    on_feedback: Any = None,
) -> dict[str, Any]:
    """Send a ``RunProgram`` goal and wait for its result; Ctrl-C cancels it.

    The node must be spun by the calling thread (its executor, or none yet).

    Args:
        node: the operator's node.
        goal: the ``RunProgram.Goal``.
        timeout: longest wait for the action server and for the goal's acceptance (s).
        stall: longest wait without feedback or result while it runs (s).
        on_feedback: called with each feedback message, if given.

    Returns:
        The result as a record: ``success``, ``message``, ``cycles``, ``waypoint``,
        ``cycle_time_mean``, ``cycle_time_min``, ``cycle_time_max`` (s, the controller's
        time: simulated time on the lockstep clock), ``tracking_error_max`` (m),
        ``cancelled``.

    Raises:
        OperatorError: no server, the goal refused, or the run silent for ``stall`` seconds.
    """
    from rclpy.action.client import ActionClient

    from h4_interfaces.action import RunProgram

    client = ActionClient(node, RunProgram, RUN_PROGRAM)
    try:
        if not client.wait_for_server(timeout_sec=timeout):
            msg = (
                f"action {RUN_PROGRAM} not available after {timeout:g} s: is the controller "
                "running?"
            )
            raise OperatorError(msg)
        seen = _Seen(time.monotonic())

        def feedback_cb(message: Any) -> None:
            seen.last = time.monotonic()
            if on_feedback is not None:
                on_feedback(message.feedback)

        sent = client.send_goal_async(goal, feedback_callback=feedback_cb)
        if not _spin(node, sent, timeout):
            msg = f"no answer from {RUN_PROGRAM} within {timeout:g} s"
            raise OperatorError(msg)
        handle = sent.result()
        if handle is None or not handle.accepted:
            msg = f"program refused by {RUN_PROGRAM}"
            raise OperatorError(msg)
        result_future = handle.get_result_async()
        cancelled = False
        try:
            while not _spin(node, result_future, 0.1):
                if time.monotonic() - seen.last > stall:
                    msg = f"no feedback from {RUN_PROGRAM} for {stall:g} s"
                    raise OperatorError(msg)
        except KeyboardInterrupt:
            cancelled = True
            cancel = handle.cancel_goal_async()
            _spin(node, cancel, timeout)
            _spin(node, result_future, timeout)
            if not result_future.done():
                raise
        result = result_future.result().result
        return {
            "success": bool(result.success),
            "message": str(result.message),
            "cycles": int(result.cycles),
            "waypoint": int(result.waypoint),
            "cycle_time_mean": float(result.cycle_time_mean),
            "cycle_time_min": float(result.cycle_time_min),
            "cycle_time_max": float(result.cycle_time_max),
            "tracking_error_max": float(result.tracking_error_max),
            "cancelled": cancelled,
        }
    finally:
        client.destroy()


def set_payload(node: Node, mass: float, timeout: float = 5.0) -> None:
    """Set ``payload_mass`` (kg) on the drive and the controller (:data:`PAYLOAD_NODES`).

    Raises:
        OperatorError: a node is missing or refuses the value (with its reason).
    """
    from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
    from rcl_interfaces.srv import SetParameters

    from h4_control.ros import client as ros_client

    executor = node.executor
    for name in PAYLOAD_NODES:
        client = node.create_client(SetParameters, f"{name}/set_parameters")
        try:
            if not ros_client.wait_ready(client, timeout):
                msg = f"{name} not available after {timeout:g} s: cannot set its payload_mass"
                raise OperatorError(msg)
            value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(mass))
            request = SetParameters.Request(
                parameters=[Parameter(name="payload_mass", value=value)]
            )
            wait = ros_client.spinning(executor) if executor is not None else ros_client.in_thread
            response = ros_client.call(client, request, timeout=timeout, wait=wait, resend=True)
            outcome = response.results[0]
            if not outcome.successful:
                msg = f"{name} refused payload_mass = {mass:g} kg: {outcome.reason}"
                raise OperatorError(msg)
        finally:
            node.destroy_client(client)


def _planned(program: Program, payload: float | None, margin: float) -> dict[str, float]:
    """The plan's figures of the program run from its first waypoint, on this machine."""
    from dataclasses import replace

    from h4_control.control.planner import Limits
    from h4_control.control.program_planner import plan_program
    from h4_control.model.dynamics import H4Dynamics
    from h4_control.model.robot_params import default_robot_file, load_robot

    robot = load_robot(default_robot_file())
    kin = robot.kin
    mass = robot.dynamics.payload_mass if payload is None else payload
    dynamics = H4Dynamics(kin, replace(robot.dynamics, payload_mass=mass))
    start = program.waypoints[0].target
    plan = plan_program(
        kin,
        dynamics,
        Limits.from_motors(robot.motors),
        program,
        kin.inverse(start),
        start_x=start,
        margin=margin,
    )
    return {
        "cycle_time": plan.cycle_time,
        "bound": plan.bound,
        "peak_speed": plan.peak_speed,
        "peak_acceleration": plan.peak_acceleration,
        "peak_torque": plan.peak_torque,
        "torque_limit": plan.torque_limit,
    }


def format_program_record(record: dict[str, Any]) -> str:
    """The text of a program's run (:func:`execute_program`'s record)."""

    def ms(key: str) -> str:
        v = record.get(key)
        return "-" if v is None else f"{v:.3f} s"

    lines = [
        f"{record['what']}: {'done' if record['success'] else 'FAILED'} "
        f"({record['cycles']} of {record['runs']} runs): {record['message']}",
        f"cycle time: mean {ms('cycle_time_mean')}, min {ms('cycle_time_min')}, "
        f"max {ms('cycle_time_max')}",
    ]
    plan = record.get("planned")
    if plan:
        lines.append(
            f"planned: {plan['cycle_time']:.3f} s a run (time-optimal bound {plan['bound']:.3f} s,"
            f" ratio {plan['cycle_time'] / plan['bound']:.3f}), peak speed "
            f"{plan['peak_speed']:.2f} m/s, peak acceleration {plan['peak_acceleration']:.1f} "
            f"m/s^2 ({plan['peak_acceleration'] / 9.81:.1f} g), torque {plan['peak_torque']:.2f} "
            f"of {plan['torque_limit']:.2f} N m"
        )
    lines.append(f"largest tracking error: {record['tracking_error_max'] * 1e3:.3f} mm")
    lines.append("faults: " + ("; ".join(record["faults"]) or "none"))
    return "\n".join(lines)


def execute_program(operator: Any, args: argparse.Namespace) -> str:
    """Carry out a parsed ``cycle`` or ``program`` command; return what to print.

    Args:
        operator: the operator node (:class:`h4_control.ros.nodes.operator.Operator`): its
            ``timeout``, ``state()`` and ``get_parameters()`` are used.
        args: the parsed command.

    Raises:
        UsageError: bad arguments.
        CommandError: a bad program file.
        OperatorError: the controller refused or failed the program (the record is in the
            message).
    """
    from h4_control.model.robot_params import default_robot_file, load_robot

    geometry = load_robot(default_robot_file()).kin.geometry
    program = program_of(args, geometry)
    if args.command == "cycle" and args.payload is not None:
        set_payload(operator, args.payload, operator.timeout)
    from h4_control.control.records import ControllerConfig
    from h4_control.ros.client import python_value

    value = python_value(operator.get_parameters(["program_margin"])[0])
    margin = float(value) if isinstance(value, (int, float)) else ControllerConfig().program_margin
    try:
        planned = _planned(program, getattr(args, "payload", None), margin)
    except PlanningError as err:
        raise CommandError(f"program refused: {err}") from None
    result = run_program(operator, program_goal(program), timeout=operator.timeout)
    faults = list(operator.state().faults)
    what = (
        f"standard cycle at z = {args.z:g} mm"
        if args.command == "cycle"
        else f"program {args.file}"
    )
    record = {"what": what, "runs": program.loop, **result, "planned": planned, "faults": faults}
    text = json.dumps(record, indent=2) if args.json else format_program_record(record)
    if not result["success"] and not result["cancelled"]:
        raise OperatorError(text)
    return text
