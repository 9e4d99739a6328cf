"""Offline closed-loop simulation: the controller core and the drive model in lockstep at 1 kHz.

:func:`simulate` runs scripted orders (:func:`enable`, :func:`move`, :func:`stop`, ...)
through the core against the drive model with the live graph's one-sample delay; pure and
deterministic. :func:`typical_move` runs the paper's typical move, and
``python -m h4_control.simulation`` prints its tracking errors in both control modes. The
cycle's order and the scripting rules: ``doc/controller.md`` (The offline simulation).
"""

from __future__ import annotations

import math
import sys
from dataclasses import replace
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.control.control_law import Gains
from h4_control.control.core import ControllerConfig, ControllerCore
from h4_control.errors import ParameterError
from h4_control.interfaces import STATE_ROW_NAMES, Mode, Space
from h4_control.model.robot_params import PlantFactors, default_robot_file, load_robot
from h4_control.plant.drive_model import DriveConfig, DriveModel
from h4_kinematics import paper

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import NDArray

    from h4_control.model.robot_params import RobotModel

    FloatArray = NDArray[np.float64]

__all__ = [
    "PAPER_START",
    "PAPER_TARGET",
    "Metrics",
    "Order",
    "Reply",
    "SimulationResult",
    "enable",
    "gains",
    "main",
    "metrics",
    "move",
    "pause",
    "program",
    "simulate",
    "speed",
    "stop",
    "typical_move",
]

CONFIG = default_robot_file()
"""The robot design of the workspace (``config/h4.yaml``, the installed copy if installed)."""
PAPER_START = paper.TYPICAL_START
"""Start of the paper's typical move (m, m, m, rad), :mod:`h4_kinematics.paper`."""
PAPER_TARGET = paper.TYPICAL_TARGET
"""Target of the paper's typical move (m, m, m, rad), :mod:`h4_kinematics.paper`."""
PAPER_DURATION = paper.TYPICAL_DURATION
"""Duration of the paper's typical move (s), :mod:`h4_kinematics.paper`."""


class Order(NamedTuple):
    """A scripted order to the controller's executor side.

    Attributes:
        t: time at which it is given (s), rounded to a cycle.
        kind: ``"enable"``, ``"disable"``, ``"move"``, ``"program"``, ``"stop"``,
            ``"pause"``, ``"resume"``, ``"speed"`` or ``"gains"``.
        target: move target (m, m, m, rad or rad).
        space: move space (0 Cartesian, 1 joint).
        duration: move duration (s); 0 = the fastest.
        gains: new gains for ``"gains"``.
        value: the speed override of ``"speed"`` (0..1); the ``max_speed`` of ``"move"``
            (m/s or rad/s, 0 = none); the runs of ``"program"``.
        waypoints: the waypoints of ``"program"``.
    """

    t: float
    kind: str
    target: tuple[float, ...] = ()
    space: int = int(Space.CARTESIAN)
    duration: float = 0.0
    gains: Gains | None = None
    value: float = 0.0
    waypoints: tuple[object, ...] = ()


def enable(t: float, on: bool = True) -> Order:
    """An enable (or, with ``on = False``, a disable) order at time ``t`` (s)."""
    return Order(t, "enable" if on else "disable")


def move(
    t: float,
    target: Sequence[float],
    space: int = int(Space.CARTESIAN),
    duration: float = 0.0,
    max_speed: float = 0.0,
) -> Order:
    """A move order at time ``t`` (s) to ``target`` (m, rad) in ``duration`` (s)."""
    target_v = tuple(float(v) for v in target)
    return Order(t, "move", target_v, int(space), float(duration), value=float(max_speed))


def stop(t: float) -> Order:
    """A stop order at time ``t`` (s)."""
    return Order(t, "stop")


def program(t: float, waypoints: Sequence[object], loop: int = 1) -> Order:
    """A program order at time ``t`` (s): ``waypoints`` run ``loop`` times."""
    return Order(t, "program", value=float(loop), waypoints=tuple(waypoints))


def pause(t: float, on: bool = True) -> Order:
    """A pause (or, with ``on = False``, a resume) order at time ``t`` (s)."""
    return Order(t, "pause" if on else "resume")


def speed(t: float, value: float) -> Order:
    """The speed override ``value`` (0..1) from time ``t`` (s)."""
    return Order(t, "speed", value=float(value))


def gains(t: float, new: Gains) -> Order:
    """A change of gains at time ``t`` (s)."""
    return Order(t, "gains", gains=new)


class Reply(NamedTuple):
    """The core's answer to a scripted order.

    Attributes:
        t: time of the order (s).
        cycle: cycle before whose step it was given.
        kind: the order's kind.
        accepted: success or acceptance.
        message: the answer's message.
        duration: planned duration of a move (s), else 0.
    """

    t: float
    cycle: int
    kind: str
    accepted: bool
    message: str
    duration: float = 0.0


class Metrics(NamedTuple):
    """Summary of a window of a run.

    Attributes:
        max_position_error: max ``|(x - x_desired)[:3]|``, x from the forward model of the
            encoder counts (m).
        max_theta_error: max ``|theta - theta_desired|`` (rad), idem.
        max_true_position_error: the same with the drive's true pose (m).
        max_true_theta_error: the same with the drive's true pose (rad).
        peak_speed: peak nacelle speed of the true motion, central differences (m/s).
        peak_acceleration: peak nacelle acceleration of the true motion (m/s²).
        final_position_error: ``|(x_true - x_desired)[:3]|`` at the window's end (m).
        final_theta_error: ``|theta_true - theta_desired|`` at the window's end (rad).
        final_speed: true nacelle speed at the window's end (m/s).
        max_voltage: largest ``|voltage|`` commanded (V).
    """

    max_position_error: float
    max_theta_error: float
    max_true_position_error: float
    max_true_theta_error: float
    peak_speed: float
    peak_acceleration: float
    final_position_error: float
    final_theta_error: float
    final_speed: float
    max_voltage: float


class SimulationResult(NamedTuple):
    """Per-cycle arrays of a run (row k = cycle k) and its summary.

    The seven (N, 4) arrays from ``q`` to ``voltage`` are the controller's state rows
    (:data:`h4_control.interfaces.STATE_ROWS`, same names, order and units), one per cycle.

    Attributes:
        t: time of the sample read at each cycle (s), (N,).
        mode: the controller mode after each cycle, (N,) int.
        q: measured joints (rad), (N, 4).
        q_desired: joint setpoint (rad), (N, 4).
        qd: estimated joint rates (rad/s), (N, 4).
        qd_desired: joint rate setpoint (rad/s), (N, 4).
        x: pose from the forward model of the counts (m, rad), (N, 4).
        x_desired: pose setpoint (m, rad), (N, 4).
        voltage: command (V), (N, 4).
        enable: command enable flag, (N,) bool.
        status: drive status bits of the sample, (N,) int.
        q_true: true joints at the sample's time (rad), (N, 4).
        x_true: true pose at the sample's time (m, rad), (N, 4).
        compute_time: duration of each step (s), (N,); the only non-deterministic array.
        replies: the answers to the scripted orders.
        faults: the faults listed at the end of the run.
        metrics: summary over the window given to :func:`simulate`.
    """

    t: FloatArray
    mode: NDArray[np.int64]
    q: FloatArray
    q_desired: FloatArray
    qd: FloatArray
    qd_desired: FloatArray
    x: FloatArray
    x_desired: FloatArray
    voltage: FloatArray
    enable: NDArray[np.bool_]
    status: NDArray[np.int64]
    q_true: FloatArray
    x_true: FloatArray
    compute_time: FloatArray
    replies: tuple[Reply, ...]
    faults: tuple[str, ...]
    metrics: Metrics


def metrics(result: SimulationResult, t_start: float = 0.0, t_end: float = math.inf) -> Metrics:
    """Tracking errors and peaks over the cycles with ``t_start <= t <= t_end`` (s).

    Args:
        result: a run.
        t_start: window start (s).
        t_end: window end (s).

    Returns:
        The :class:`Metrics` (NaN when the window is empty).
    """
    sel = (result.t >= t_start - 1e-12) & (result.t <= t_end + 1e-12)
    if not np.any(sel):
        return Metrics(*([math.nan] * len(Metrics._fields)))
    idx = np.flatnonzero(sel)
    e = result.x[idx] - result.x_desired[idx]
    et = result.x_true[idx] - result.x_desired[idx]
    dt = float(result.t[1] - result.t[0]) if result.t.size > 1 else 1.0
    xt = result.x_true[:, :3]
    v = np.gradient(xt, dt, axis=0)
    a = np.gradient(v, dt, axis=0)
    speed = np.linalg.norm(v[idx], axis=1)
    acc = np.linalg.norm(a[idx], axis=1)
    last = idx[-1]
    return Metrics(
        max_position_error=float(np.nanmax(np.linalg.norm(e[:, :3], axis=1))),
        max_theta_error=float(np.nanmax(np.abs(e[:, 3]))),
        max_true_position_error=float(np.nanmax(np.linalg.norm(et[:, :3], axis=1))),
        max_true_theta_error=float(np.nanmax(np.abs(et[:, 3]))),
        peak_speed=float(np.max(speed)),
        peak_acceleration=float(np.max(acc)),
        final_position_error=float(np.linalg.norm(et[-1, :3])),
        final_theta_error=float(abs(et[-1, 3])),
        final_speed=float(np.linalg.norm(v[last])),
        max_voltage=float(np.max(np.abs(result.voltage[idx]))),
    )


def _give(core: ControllerCore, order: Order) -> tuple[bool, str, float]:
    if order.kind == "enable":
        ok, msg = core.handle_enable(True)
        return ok, msg, 0.0
    if order.kind == "disable":
        ok, msg = core.handle_enable(False)
        return ok, msg, 0.0
    if order.kind == "move":
        r = core.handle_move(order.target, order.space, order.duration, order.value)
        return r.accepted, r.message, r.duration
    if order.kind == "stop":
        ok, msg = core.handle_stop()
        return ok, msg, 0.0
    if order.kind == "program":
        r, _plan = core.handle_program(order.waypoints, int(order.value))
        return r.accepted, r.message, r.duration
    if order.kind in ("pause", "resume"):
        ok, msg = core.handle_pause(order.kind == "pause")
        return ok, msg, 0.0
    if order.kind == "speed":
        try:
            core.set_speed_scaling(order.value)
        except ParameterError as err:
            return False, str(err), 0.0
        return True, f"speed scaling {order.value:g}", 0.0
    if order.kind == "gains" and order.gains is not None:
        core.set_gains(order.gains)
        return True, "gains set", 0.0
    return False, f"unknown order {order.kind!r}", 0.0


def simulate(
    orders: Sequence[Order],
    duration: float,
    *,
    robot: RobotModel | None = None,
    config: ControllerConfig | None = None,
    drive_config: DriveConfig | None = None,
    factors: PlantFactors | None = None,
    window: tuple[float, float] = (0.0, math.inf),
) -> SimulationResult:
    """Run the controller core against the drive model for ``duration`` seconds.

    Args:
        orders: scripted orders, in any order (sorted by time; equal times keep their order).
        duration: simulated time (s).
        robot: the robot design; None = ``config/h4.yaml``.
        config: controller settings (``order_timeout`` is forced to 0); None = defaults.
        drive_config: drive settings; None = defaults (brakes on, start at ``[0, 0, -0.3,
            0]``).
        factors: true-plant factors; None = the default :class:`PlantFactors`.
        window: ``(t_start, t_end)`` of the metrics (s).

    Returns:
        The :class:`SimulationResult`.
    """
    robot = load_robot(CONFIG) if robot is None else robot
    cfg = replace(config if config is not None else ControllerConfig(), order_timeout=0.0)
    dt = cfg.period
    core = ControllerCore(robot, cfg)
    drive = DriveModel(robot, factors, drive_config)
    n = max(1, round(duration / dt))
    script = sorted(orders, key=lambda o: o.t)
    cycles = [max(0, round(o.t / dt)) for o in script]
    t = np.arange(n, dtype=np.float64) * dt
    mode = np.zeros(n, dtype=np.int64)
    blocks = np.zeros((n, len(STATE_ROW_NAMES), 4))  # the state block of each cycle
    q_true, x_true = np.zeros((n, 4)), np.zeros((n, 4))
    en = np.zeros(n, dtype=bool)
    status = np.zeros(n, dtype=np.int64)
    compute = np.zeros(n)
    replies: list[Reply] = []
    sample_counts = drive.counts()
    sample_status = int(drive.status)
    sample_echo = 0
    q0, _, x0, _ = drive.state()
    sample_q, sample_x = q0, x0
    pending = None
    j = 0
    for k in range(n):
        while j < len(script) and cycles[j] <= k:
            ok, msg, planned = _give(core, script[j])
            replies.append(Reply(script[j].t, k, script[j].kind, ok, msg, planned))
            j += 1
        out = core.step(sample_counts, sample_status, sample_echo, k)
        snap = core.snapshot()
        mode[k] = int(snap.mode)
        blocks[k] = snap.block
        en[k] = out.enable
        status[k] = sample_status
        compute[k] = snap.compute_time
        q_true[k], x_true[k] = sample_q, sample_x
        if pending is not None:
            drive.command(pending.voltage, pending.enable, pending.seq, vacuum=pending.vacuum)
        sample = drive.step(dt)
        sample_counts, sample_status, sample_echo = (
            sample.counts,
            int(sample.status),
            sample.command_seq,
        )
        sample_q, sample_x = sample.q, sample.x
        pending = out
    rows = {name: np.ascontiguousarray(blocks[:, i]) for i, name in enumerate(STATE_ROW_NAMES)}
    result = SimulationResult(
        t=t,
        mode=mode,
        **rows,
        enable=en,
        status=status,
        q_true=q_true,
        x_true=x_true,
        compute_time=compute,
        replies=tuple(replies),
        faults=core.snapshot().faults,
        metrics=Metrics(*([math.nan] * len(Metrics._fields))),
    )
    return result._replace(metrics=metrics(result, *window))


def typical_move(
    mode: str = "feedforward",
    *,
    robot: RobotModel | None = None,
    config: ControllerConfig | None = None,
    factors: PlantFactors | None = None,
    settle: float = 0.1,
) -> SimulationResult:
    """The paper's typical move, closed loop: the metrics cover that move and its settling.

    Script: the drive starts at rest at the workspace centre; enable at 2 ms; a 200 ms
    Cartesian move to :data:`PAPER_START`; at 260 ms the typical move to
    :data:`PAPER_TARGET` in 150 ms; ``settle`` seconds more. 0.51 s of robot time by default.

    Args:
        mode: control mode, ``"feedforward"`` or ``"paper"``.
        robot: the robot design; None = ``config/h4.yaml``.
        config: controller settings (its gains' ``control_mode`` is replaced by ``mode``).
        factors: true-plant factors; None = the default :class:`PlantFactors`.
        settle: time simulated after the end of the typical move (s).

    Returns:
        The run; ``metrics`` over ``[start of the typical move, end + settle]``.
    """
    robot = load_robot(CONFIG) if robot is None else robot
    base = config if config is not None else ControllerConfig()
    cfg = replace(base, gains=replace(base.gains, control_mode=mode))
    cx, cy, cz, ctheta = (float(v) for v in robot.kin.geometry.center_pose)
    center = (cx, cy, cz, ctheta)
    t_move = 0.260
    orders = (
        enable(0.002),
        move(0.010, PAPER_START, duration=0.200),
        move(t_move, PAPER_TARGET, duration=PAPER_DURATION),
    )
    end = t_move + PAPER_DURATION + settle
    return simulate(
        orders,
        end + 2e-3,
        robot=robot,
        config=cfg,
        drive_config=DriveConfig(initial_pose=center),
        factors=factors,
        window=(t_move, end),
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Print the typical move's offline tracking errors in both modes (``-m`` entry point)."""
    del argv
    robot = load_robot(CONFIG)
    print(
        "Paper's typical move [0, 0, -300 mm, 0] -> [25, 75, -500 mm, 20 deg], 150 ms, "
        "offline closed loop (controller core + drive model, 1 kHz, one-sample delay)"
    )
    header = (
        f"{'':14s}{'max |xyz err|':>15s}{'max |theta err|':>17s}{'true xyz':>10s}"
        f"{'true theta':>12s}{'peak speed':>12s}{'peak accel':>12s}{'final err':>11s}"
    )
    print(header)
    print(
        f"{'':14s}{'(mm)':>15s}{'(deg)':>17s}{'(mm)':>10s}{'(deg)':>12s}{'(m/s)':>12s}"
        f"{'(m/s^2)':>12s}{'(mm)':>11s}"
    )
    print(f"{'paper (2001)':14s}{15.0:15.1f}{3.0:17.1f}")
    print(f"{'goal':14s}{1.0:15.1f}{0.2:17.1f}")
    status = 0
    for mode in ("feedforward", "paper"):
        run = typical_move(mode, robot=robot)
        m = run.metrics
        if run.faults or np.any(run.mode == int(Mode.FAULT)):
            status = 1
        print(
            f"{mode:14s}{1e3 * m.max_position_error:15.3f}"
            f"{math.degrees(m.max_theta_error):17.3f}{1e3 * m.max_true_position_error:10.3f}"
            f"{math.degrees(m.max_true_theta_error):12.3f}{m.peak_speed:12.2f}"
            f"{m.peak_acceleration:12.1f}{1e3 * m.final_position_error:11.4f}"
            + (f"   faults: {'; '.join(run.faults)}" if run.faults else "")
        )
    return status


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
