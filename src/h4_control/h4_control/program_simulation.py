"""Offline closed loop of a program: the core follows its table, the plant its vacuum.

The drive model carries the payload while the vacuum is on.

The loop is :func:`h4_control.simulation.simulate`'s (the core's step against the drive
model at 1 kHz, with the graph's one-sample delay), and the program is planned by
:func:`h4_control.control.program_planner.plan_program` from the hold setpoint and handed to
the core as one move (its table followed row by row, like a move's). The vacuum of each
command follows the plan's events, ``feedforward_lookahead`` rows early as the feedforward
torque is: the command computed at the cycle of row ``k`` carries the vacuum set at or before
row ``k + feedforward_lookahead``, and reaches the drive one cycle later, like the voltages.

``python -m h4_control.program_simulation`` prints the standard cycle's figures
(:mod:`h4_control.control.cycle`) at 0.1 and 1 kg, with and without the gripper's dwell.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
from dataclasses import replace
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from h4_control.control.core import ControllerConfig, ControllerCore
from h4_control.control.cycle import standard_cycle
from h4_control.control.planner import Plan
from h4_control.control.planner_process import Planner, PlanningContext
from h4_control.control.program_planner import DEFAULT_WINDOW, ProgramPlan, plan_program
from h4_control.interfaces import AHEAD_CYCLES, STATE_ROW_NAMES, Mode, Space
from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import PlantFactors, default_robot_file, load_robot
from h4_control.plant.drive_model import DriveConfig, DriveModel
from h4_control.simulation import Metrics, Reply, SimulationResult, metrics

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike, NDArray

    from h4_control.control.program import Program
    from h4_control.control.records import DriveOutput
    from h4_control.model.robot_params import RobotModel

    _Sample = tuple[NDArray[np.int64], int, int, NDArray[np.float64], NDArray[np.float64]]

__all__ = ["ProgramRun", "main", "simulate_program"]


class ProgramRun(NamedTuple):
    """An offline run of a program.

    Attributes:
        result: the per-cycle arrays and the metrics over the program and its settling.
        plan: the program's plan.
        start_cycle: cycle at which the loop took row 0 of the plan's table.
        vacuum: the vacuum of the command computed at each cycle, (N,) bool.
        cycle_metrics: the metrics of each run of the program (its rows), in order.
    """

    result: SimulationResult
    plan: ProgramPlan
    start_cycle: int
    vacuum: NDArray[np.bool_]
    cycle_metrics: tuple[Metrics, ...]


class _ProgramPlanner(Planner):
    """A planner whose next move is the program: its table from the hold setpoint.

    The program is planned within ``margin`` (the controller's ``program_margin``), as the
    controller plans a program, not within the margin of the move it stands for.
    """

    def __init__(
        self,
        context: PlanningContext,
        program: Program,
        dynamics: H4Dynamics,
        window: float,
        margin: float,
    ) -> None:
        super().__init__(context)
        self.program = program
        self.dynamics = dynamics
        self.window = window
        self.margin = margin
        self.plan: ProgramPlan | None = None

    def move(
        self,
        start_q: ArrayLike,
        target: ArrayLike,
        space: int | Space,
        duration: float,
        *,
        start_x: ArrayLike | None,
        margin: float,
        dt: float,
        **_: Any,
    ) -> Plan:
        """The program planned from ``start_q`` (rad) (the target, duration, margin unused)."""
        del target, space, duration, margin
        ctx = self.context
        plan = plan_program(
            ctx.kin,
            self.dynamics,
            ctx.limits,
            self.program,
            start_q,
            start_x=start_x,
            margin=self.margin,
            dt=dt,
            window=self.window,
        )
        self.plan = plan
        return Plan(
            trajectory=None,  # type: ignore[arg-type]  # a program has no analytic form
            table=plan.table,
            space=Space.CARTESIAN,
            duration=plan.duration,
            min_duration=math.nan,
            peak_speed=plan.peak_speed,
            peak_acceleration=plan.peak_acceleration,
            peak_joint_speed=plan.peak_joint_speed,
            peak_torque=plan.peak_torque,
        )


def simulate_program(
    program: Program,
    *,
    robot: RobotModel | None = None,
    config: ControllerConfig | None = None,
    factors: PlantFactors | None = None,
    payload_mass: float = 0.0,
    model_payload: float | None = None,
    mode: str = "feedforward",
    window: float = DEFAULT_WINDOW,
    settle: float = 0.05,
    stall: tuple[int, int] | None = None,
) -> ProgramRun:
    """Run ``program`` closed loop from rest at its first waypoint (a Cartesian one).

    Script: the drive starts at rest at the first waypoint; enable at 2 ms; at 10 ms the
    program (planned from the hold setpoint); ``settle`` seconds after its table ends.

    Args:
        program: the program.
        robot: the robot design; None = ``config/h4.yaml``.
        config: controller settings (``order_timeout`` forced to 0, the gains' mode to
            ``mode``); the program is planned within its ``program_margin``.
        factors: true-plant factors; None = the default :class:`PlantFactors`.
        payload_mass: the payload the drive's plant carries while the vacuum is on (kg).
        model_payload: the payload of the controller's model (kg); None = ``payload_mass``.
        mode: control mode, ``"feedforward"`` or ``"paper"``.
        window: averaging window of each leg's acceleration (s).
        settle: time simulated after the table's end (s).
        stall: ``(cycle, cycles)``: the controller misses ``cycles`` cycles from the
            ``cycle``-th after the motion starts, while the drive runs on the cycles its
            last command planned (a shared machine's stall; ``doc/controller.md``). Their
            rows repeat the last cycle's state.

    Returns:
        The :class:`ProgramRun`; ``result.metrics`` over the program's rows and the settling.

    Raises:
        PlanningError: the program is refused (the reason).
    """
    robot = load_robot(default_robot_file()) if robot is None else robot
    base = config if config is not None else ControllerConfig()
    cfg = replace(base, order_timeout=0.0, gains=replace(base.gains, control_mode=mode))
    model_mass = payload_mass if model_payload is None else model_payload
    nominal = replace(robot.dynamics, payload_mass=float(model_mass))
    dynamics = H4Dynamics(robot.kin, nominal)
    t0_pose = program.waypoints[0].target
    start = (float(t0_pose[0]), float(t0_pose[1]), float(t0_pose[2]), float(t0_pose[3]))
    made: list[_ProgramPlanner] = []

    def planner(context: PlanningContext) -> Planner:
        p = _ProgramPlanner(context, program, dynamics, window, cfg.program_margin)
        made.append(p)
        return p

    core = ControllerCore(robot, cfg, planner=planner)
    drive = DriveModel(
        robot,
        factors,
        DriveConfig(initial_pose=start, payload_mass=float(payload_mass)),
    )
    dt = cfg.period
    t_enable, t_program = 0.002, 0.010
    replies: list[Reply] = []
    # Enable, then plan the program before the loop runs: its length sets the run's.
    rows = _Rows.allocate(round((t_program + settle) / dt) + 2)
    k = _run(core, drive, rows, 0, round(t_program / dt), {round(t_enable / dt): "enable"}, replies)
    r = core.handle_move(start, int(Space.CARTESIAN), 0.0)
    replies.append(Reply(k * dt, k, "program", r.accepted, r.message, r.duration))
    plan = made[0].plan
    if not r.accepted or plan is None:
        from h4_control.errors import PlanningError

        raise PlanningError(r.message)
    n = k + plan.table.n + round(settle / dt) + 2
    rows = rows.grow(n)
    # The feedforward is read ``feedforward_lookahead`` rows ahead: the vacuum goes with it,
    # so that the plant's mass changes when the model's does.
    lead = round(cfg.feedforward_lookahead)
    events = {max(0, row - lead): on for row, on in plan.events}
    end = _run(core, drive, rows, k, n, {}, replies, events=events, stall=stall)
    del end
    start_cycle = int(np.argmax(rows.mode == int(Mode.MOVING)))
    result = rows.result(dt, tuple(replies), core.snapshot().faults)
    t0 = start_cycle * dt
    window_end = t0 + plan.duration + settle
    result = result._replace(metrics=metrics(result, t0, window_end))
    per_run = []
    marks = [int(v) for v in plan.waypoint_rows[:, 0]] + [plan.table.n - 1]
    for a, b in itertools.pairwise(marks):
        per_run.append(metrics(result, t0 + a * dt, t0 + b * dt))
    return ProgramRun(result, plan, start_cycle, rows.vacuum.copy(), tuple(per_run))


def _planned_vacuum(events: dict[int, bool], first: int, on: bool) -> int:
    """Bit ``d``: the vacuum of cycle ``first + d`` after the motion's start, from ``on``."""
    bits = 0
    for d in range(AHEAD_CYCLES):
        on = events.get(first + d, on)
        bits |= int(on) << d
    return bits


class _Rows:
    """The per-cycle arrays of a run, grown as the run's length becomes known."""

    def __init__(self, n: int) -> None:
        self.mode = np.zeros(n, dtype=np.int64)
        self.blocks = np.zeros((n, len(STATE_ROW_NAMES), 4))
        self.q_true = np.zeros((n, 4))
        self.x_true = np.zeros((n, 4))
        self.enable = np.zeros(n, dtype=bool)
        self.vacuum = np.zeros(n, dtype=bool)
        self.status = np.zeros(n, dtype=np.int64)
        self.compute = np.zeros(n)
        self.sample: _Sample | None = None  # the sample the next cycle reads
        self.pending: tuple[DriveOutput, bool] | None = None  # the command, its vacuum

    @classmethod
    def allocate(cls, n: int) -> _Rows:
        return cls(n)

    def grow(self, n: int) -> _Rows:
        out = _Rows(n)
        m = self.mode.shape[0]
        for name in ("mode", "blocks", "q_true", "x_true", "enable", "vacuum", "status", "compute"):
            getattr(out, name)[:m] = getattr(self, name)
        out.sample = self.sample
        out.pending = self.pending
        return out

    def result(
        self, dt: float, replies: tuple[Reply, ...], faults: tuple[str, ...]
    ) -> SimulationResult:
        n = self.mode.shape[0]
        state = {
            name: np.ascontiguousarray(self.blocks[:, i]) for i, name in enumerate(STATE_ROW_NAMES)
        }
        return SimulationResult(
            t=np.arange(n, dtype=np.float64) * dt,
            mode=self.mode,
            **state,
            enable=self.enable,
            status=self.status,
            q_true=self.q_true,
            x_true=self.x_true,
            compute_time=self.compute,
            replies=replies,
            faults=faults,
            metrics=Metrics(*([math.nan] * len(Metrics._fields))),
        )


def _run(
    core: ControllerCore,
    drive: DriveModel,
    rows: _Rows,
    k0: int,
    k1: int,
    orders: dict[int, str],
    replies: list[Reply],
    *,
    events: dict[int, bool] | None = None,
    stall: tuple[int, int] | None = None,
) -> int:
    """Cycles ``k0`` to ``k1 - 1`` of the loop of :func:`h4_control.simulation.simulate`.

    In a ``stall`` (cycles after the motion's start) the core does not run and the drive
    gets no command.
    """
    dt = core.config.period
    if rows.sample is None:
        q, _, x, _ = drive.state()
        rows.sample = (drive.counts(), int(drive.status), 0, q, x)
    vacuum = bool(rows.vacuum[k0 - 1]) if k0 > 0 else False
    start = -1
    missed = range(0) if stall is None else range(stall[0], stall[0] + stall[1])
    for k in range(k0, k1):
        if k in orders:
            ok, msg = core.handle_enable(True)
            replies.append(Reply(k * dt, k, orders[k], ok, msg))
        counts, status, echo, q, x = rows.sample
        rows.q_true[k], rows.x_true[k] = q, x
        rows.status[k] = status
        stalled = start >= 0 and k - start in missed
        if stalled:  # the core does not run: its rows stay as they were
            for a in (rows.mode, rows.blocks, rows.enable, rows.compute):
                a[k] = a[k - 1]
        else:
            out = core.step(counts, status, echo, k)
            snap = core.snapshot()
            rows.mode[k] = int(snap.mode)
            rows.blocks[k] = snap.block
            rows.enable[k] = out.enable
            rows.compute[k] = snap.compute_time
            if start < 0 and events is not None and snap.mode == Mode.MOVING:
                start = k
        if events is not None and start >= 0 and k - start in events:
            vacuum = events[k - start]
        rows.vacuum[k] = vacuum
        if rows.pending is not None:  # in a stall, the last command, sent before it
            p_out, p_vacuum = rows.pending
            ahead = p_out.ahead
            if stalled and ahead is not None and events is not None:  # this core has no events
                ahead = ahead._replace(vacuum=_planned_vacuum(events, k - start, p_vacuum))
            drive.command(p_out.voltage, p_out.enable, p_out.seq, vacuum=p_vacuum, ahead=ahead)
        sample = drive.step(dt)
        rows.sample = (sample.counts, int(sample.status), sample.command_seq, sample.q, sample.x)
        rows.pending = None if stalled else (out, vacuum)
    return k1


def main(argv: Sequence[str] | None = None) -> int:
    """Print the standard cycle's offline figures (``-m`` entry point)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument("--z", type=float, default=-500.0, help="height of the cycle (mm)")
    parser.add_argument("--count", type=int, default=3, help="runs of the cycle")
    parser.add_argument("--window", type=float, default=DEFAULT_WINDOW * 1e3, help="ms")
    args = parser.parse_args(argv)
    robot = load_robot(default_robot_file())
    print(
        f"Standard cycle at z = {args.z:g} mm, {args.count} runs, offline closed loop "
        f"(feedforward), averaging window {args.window:g} ms"
    )
    print(
        f"{'payload':>8s}{'dwell':>7s}{'cycle':>8s}{'bound':>8s}{'ratio':>7s}{'speed':>7s}"
        f"{'accel':>7s}{'torque':>8s}{'track':>8s}{'true':>8s}  faults"
    )
    print(
        f"{'(kg)':>8s}{'(ms)':>7s}{'(s)':>8s}{'(s)':>8s}{'':>7s}{'(m/s)':>7s}{'(g)':>7s}"
        f"{'/limit':>8s}{'(mm)':>8s}{'(mm)':>8s}"
    )
    status = 0
    for payload in (0.1, 1.0):
        for dwell in (0.0, 0.020):
            program = standard_cycle(
                robot.kin.geometry, args.z * 1e-3, dwell=dwell, count=args.count
            )
            run = simulate_program(
                program, robot=robot, payload_mass=payload, window=args.window * 1e-3
            )
            p = run.plan
            m = run.result.metrics
            if run.result.faults:
                status = 1
            print(
                f"{payload:8.1f}{dwell * 1e3:7.0f}{p.cycle_time:8.3f}{p.bound:8.3f}"
                f"{p.cycle_time / p.bound:7.3f}{p.peak_speed:7.2f}"
                f"{p.peak_acceleration / 9.81:7.1f}{p.peak_torque / p.torque_limit:8.3f}"
                f"{m.max_position_error * 1e3:8.3f}{m.max_true_position_error * 1e3:8.3f}  "
                + ("; ".join(run.result.faults) or "none")
            )
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
