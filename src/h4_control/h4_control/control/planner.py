"""Move planning: validate a request, choose the duration, check the path sample by sample.

:func:`plan_move` turns a ``Move`` request (target, space, duration) into a :class:`Plan` or
refuses it with a :class:`~h4_control.errors.PlanningError` whose message is the reason: a
malformed request, a target out of the workspace, a path that leaves it or is ill
conditioned, a move too fast for the motors. A duration of 0 asks for the shortest feasible
one. The request's checks are in :mod:`~h4_control.control.move_request`, the path's and
the motor limits' in :mod:`~h4_control.control.path_checks`. The refusals in order and the
duration search: ``doc/planning.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import partial
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.control.move_request import (
    MAX_DURATION,
    _fmt,
    _fmt_pose,
    _Request,
    _validate_request,
)
from h4_control.control.path_checks import (
    _Check,
    _check_in_cube,
    _check_joint_range,
    _check_path,
    _limit_check,
)
from h4_control.control.trajectory import (
    CartesianTrajectory,
    JointTrajectory,
    SampledTrajectory,
    Setpoint,
)
from h4_control.errors import (
    InfeasibleMoveError,
    InvalidMoveError,
    OutOfWorkspaceError,
)
from h4_control.interfaces import Space
from h4_kinematics import H4KinematicsError, quintic

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike

    from h4_control.control.trajectory import FloatArray, InverseDynamics, Kinematics
    from h4_control.model.robot_params import MotorParams
    from h4_kinematics import H4Geometry

__all__ = [
    "CHECK_SAMPLES",
    "DEFAULT_DT",
    "DEFAULT_MARGIN",
    "MAX_DURATION",
    "Limits",
    "Plan",
    "plan_move",
]

DEFAULT_MARGIN = 0.8
"""Fraction of the motors' peak speed and peak torque a planned move may use."""
DEFAULT_DT = 1e-3
"""Control period, the step of planned durations and of the trajectory table (s)."""
CHECK_SAMPLES = 201
"""Points of the normalised-time grid used to search the duration."""


@dataclass(frozen=True)
class Limits:
    """Limits a planned motion must respect.

    Workspace fields left at None are taken from the kinematics' geometry
    (``kin.geometry.center``, ``cube_half_size``, ``theta_limit``, ``condition_limit``).

    Attributes:
        peak_torque: peak motor torque (N·m).
        peak_speed: peak motor speed (rad/s).
        joint_limits: over-travel range per joint, 4 pairs (low, high) (rad); None = none.
        center: workspace cube centre (m).
        cube_half_size: half edge of the workspace cube (m).
        theta_limit: largest |theta| (rad).
        condition_limit: largest scaled condition number along a path (dimensionless).
        max_joint_acceleration: optional bound on |qdd| (rad/s²); None = none.
    """

    peak_torque: float
    peak_speed: float
    joint_limits: tuple[tuple[float, float], ...] | None = None
    center: tuple[float, float, float] | None = None
    cube_half_size: float | None = None
    theta_limit: float | None = None
    condition_limit: float | None = None
    max_joint_acceleration: float | None = None

    @classmethod
    def from_motors(cls, motors: MotorParams, **overrides: object) -> Limits:
        """Limits from the motor parameters (peak torque, peak speed, joint ranges).

        Args:
            motors: the ``motors:`` section of the robot design.
            **overrides: any other field of :class:`Limits`.

        Returns:
            The limits; workspace fields not overridden come from the geometry later.
        """
        base = cls(
            peak_torque=float(motors.peak_torque),
            peak_speed=float(motors.peak_speed),
            joint_limits=tuple((float(a), float(b)) for a, b in motors.joint_limits),
        )
        return replace(base, **overrides)  # type: ignore[arg-type]

    def resolved(self, geometry: H4Geometry) -> Limits:
        """These limits with every workspace field filled in from ``geometry``."""
        c = geometry.center
        return replace(
            self,
            center=self.center
            if self.center is not None
            else (float(c[0]), float(c[1]), float(c[2])),
            cube_half_size=(
                self.cube_half_size
                if self.cube_half_size is not None
                else float(geometry.cube_half_size)
            ),
            theta_limit=(
                self.theta_limit if self.theta_limit is not None else float(geometry.theta_limit)
            ),
            condition_limit=(
                self.condition_limit
                if self.condition_limit is not None
                else float(geometry.condition_limit)
            ),
        )


class Plan(NamedTuple):
    """An accepted motion.

    Attributes:
        trajectory: the analytic trajectory (any time, see :mod:`h4_control.control.trajectory`).
        table: the trajectory tabulated every control period with its feedforward torque;
            the controller follows this one.
        space: the space of the move.
        duration: planned duration (s).
        min_duration: shortest feasible duration for this path (s).
        peak_speed: peak nacelle speed |(xd, yd, zd)| (m/s).
        peak_acceleration: peak nacelle acceleration |(xdd, ydd, zdd)| (m/s²).
        peak_joint_speed: peak |qd| over the joints (rad/s).
        peak_torque: peak |tau_ff| over the joints (N·m), NaN without a dynamic model.
        message: a remark on the plan, empty when there is none.
        path: the table's samples with the torque terms of time scaling
            (:func:`~h4_control.control.time_scaling.path_terms`); None until computed.
    """

    trajectory: JointTrajectory | CartesianTrajectory
    table: SampledTrajectory
    space: Space
    duration: float
    min_duration: float
    peak_speed: float
    peak_acceleration: float
    peak_joint_speed: float
    peak_torque: float
    message: str = ""
    path: FloatArray | None = None


def _search(feasible: Callable[[int], bool], n_lo: int, n_max: int) -> int | None:
    """Smallest n in [n_lo, n_max] with feasible(n), assuming monotonic feasibility."""
    if feasible(n_lo):
        return n_lo
    bad, n = n_lo, max(n_lo * 2, n_lo + 1)
    while not feasible(n):
        bad = n
        if n >= n_max:
            return None
        n = min(n * 2, n_max)
    good = n
    while good - bad > 1:
        mid = (good + bad) // 2
        if feasible(mid):
            good = mid
        else:
            bad = mid
    return good


def _plan_from(
    trajectory: JointTrajectory | CartesianTrajectory,
    space: Space,
    dt: float,
    dynamics_fn: InverseDynamics | None,
    min_duration: float,
    message: str = "",
) -> Plan:
    table = trajectory.tabulate(dt, dynamics_fn)
    t = table.table
    peak_torque = float(np.max(np.abs(t.tau_ff))) if dynamics_fn is not None else math.nan
    return Plan(
        trajectory=trajectory,
        table=table,
        space=space,
        duration=trajectory.duration,
        min_duration=min_duration,
        peak_speed=float(np.max(np.linalg.norm(t.xd[:, :3], axis=1))),
        peak_acceleration=float(np.max(np.linalg.norm(t.xdd[:, :3], axis=1))),
        peak_joint_speed=float(np.max(np.abs(t.qd))),
        peak_torque=peak_torque,
        message=message,
    )


# ------------------------------------------------------------------------------ planner


@dataclass(frozen=True)
class _MoveProblem:
    """What the duration search of one move works on.

    Attributes:
        kin: the kinematics.
        dynamics_fn: nominal inverse dynamics (N·m), None = no torque check.
        lim: the limits, workspace fields resolved.
        margin: fraction of peak speed and torque the move may use (dimensionless).
        dt: control period (s).
        request: the checked request.
        unit: the path at unit duration on the search grid (:data:`CHECK_SAMPLES` samples).
        s: path parameter of each grid sample (dimensionless, 0 at the start, 1 at the target).
    """

    kin: Kinematics
    dynamics_fn: InverseDynamics | None
    lim: Limits
    margin: float
    dt: float
    request: _Request
    unit: Setpoint
    s: FloatArray


def _resolve_target(kin: Kinematics, lim: Limits, request: _Request) -> FloatArray:
    """The joints of the target (rad), refused outside the cube, reach or joint ranges.

    A Cartesian target (m, m, m, rad) must lie in the cube and theta range, be reachable by
    the inverse model, and need joints inside their over-travel ranges; a joint target (rad)
    must be inside those ranges (its pose is checked on the sampled path).

    Raises:
        OutOfWorkspaceError: the target is outside one of those limits.
    """
    target = request.target
    if request.space != Space.CARTESIAN:
        _check_joint_range(target, lim, "target")
        return target
    _check_in_cube(target, lim, "target")
    try:
        q_target = np.asarray(kin.inverse(target), dtype=np.float64)
    except H4KinematicsError as err:
        msg = f"target {_fmt_pose(target)} is unreachable: {err}"
        raise OutOfWorkspaceError(msg) from None
    _check_joint_range(q_target, lim, "target")
    return q_target


def _make_trajectory(
    kin: Kinematics, request: _Request, duration: float
) -> JointTrajectory | CartesianTrajectory:
    """The quintic trajectory of the request with the given duration (s).

    Raises:
        InvalidMoveError: the forward model fails at the start of a joint-space move.
    """
    r = request
    if r.space == Space.CARTESIAN:
        return CartesianTrajectory(kin, r.x0, r.target, duration, r.start_time)
    try:
        return JointTrajectory(kin, r.q0, r.target, duration, r.start_time, x_start=r.x0)
    except H4KinematicsError as err:
        msg = f"current pose unknown: the forward model fails at joints {_fmt(r.q0)}: {err}"
        raise InvalidMoveError(msg) from None


def _sample_path(kin: Kinematics, request: _Request) -> tuple[Setpoint, FloatArray]:
    """The path at unit duration on the search grid of :data:`CHECK_SAMPLES` normalised times.

    Returns:
        The samples (a :class:`Setpoint` of (N, 4) arrays for ``T = 1 s``: rad, rad/s,
        rad/s²; m, m/s, m/s² and rad, rad/s, rad/s²) and the path parameter ``s`` of each
        (dimensionless).
    """
    tau = np.linspace(0.0, 1.0, CHECK_SAMPLES)
    unit = _make_trajectory(kin, request, 1.0).unit_batch(tau)
    return unit, quintic(tau)[0]


def _check_sampled_path(problem: _MoveProblem) -> None:
    """Refuse a path leaving the reach, the joint ranges or the cube, or badly conditioned.

    The pose of a joint-space target (m, rad) must lie in the cube and theta range; every
    grid sample is checked by :func:`_check_path`.

    Raises:
        OutOfWorkspaceError: the pose of a joint-space target is outside the cube.
        IllConditionedPathError: a sample leaves those limits or exceeds the condition limit.
    """
    p = problem
    space = p.request.space
    if space == Space.JOINT and np.all(np.isfinite(p.unit.x[-1])):
        _check_in_cube(p.unit.x[-1], p.lim, "target pose")
    _check_path(p.kin, p.unit, p.s, p.lim, space)


def _check_holding(problem: _MoveProblem) -> None:
    """Refuse a path along which holding still against gravity needs too much torque (N·m).

    Raises:
        InfeasibleMoveError: the static torque exceeds ``margin * peak_torque`` somewhere.
    """
    p = problem
    zeros = np.zeros_like(p.unit.q)
    static = _limit_check(p.unit.q, zeros, zeros, p.unit.x, p.dynamics_fn, p.lim, p.margin)
    if static.reason is not None:
        msg = f"move infeasible at any duration: holding the path against gravity, {static.reason}"
        raise InfeasibleMoveError(msg, p.request.duration, math.inf)


def _grid_check(problem: _MoveProblem, duration: float) -> _Check:
    """Motor limits of the search grid scaled to ``duration`` (s): rates as 1/T and 1/T²."""
    p = problem
    T = duration
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        qd = p.unit.qd / T
        qdd = p.unit.qdd / (T * T)
    check = _limit_check(p.unit.q, qd, qdd, p.unit.x, p.dynamics_fn, p.lim, p.margin)
    if check.reason is None and p.request.max_speed > 0.0:
        peak = _unit_speed(p) / T
        if peak > p.request.max_speed * (1.0 + 1e-9):
            unit = "m/s at the nacelle" if p.request.space == Space.CARTESIAN else "rad/s"
            reason = f"the peak speed {peak:.3f} {unit} exceeds max_speed {p.request.max_speed:g}"
            return check._replace(reason=reason)
    return check


def _unit_speed(problem: _MoveProblem) -> float:
    """Peak speed of the path at unit duration, in the units of ``max_speed``.

    The nacelle point's speed (m/s) for a Cartesian move, the fastest joint's (rad/s) for a
    joint move; at duration ``T`` it is this divided by ``T``.
    """
    unit = problem.unit
    if problem.request.space == Space.CARTESIAN:
        return float(np.max(np.linalg.norm(unit.xd[:, :3], axis=1)))
    return float(np.max(np.abs(unit.qd)))


def _grid_feasible(problem: _MoveProblem, n: int) -> bool:
    """True when the grid check passes for a duration of ``n`` control periods."""
    return _grid_check(problem, _ticks(n, problem.dt)).reason is None


def _table_check(
    problem: _MoveProblem, trajectory: JointTrajectory | CartesianTrajectory
) -> tuple[_Check, Plan]:
    """Tabulate ``trajectory`` at the control period and check every row the loop follows.

    Returns:
        The motor-limit check of the rows and the plan (``min_duration`` NaN).

    Raises:
        IllConditionedPathError: a row leaves the reach, a range or the cube, or is badly
            conditioned.
    """
    p = problem
    space = p.request.space
    plan = _plan_from(trajectory, space, p.dt, p.dynamics_fn, math.nan)
    t = plan.table.table
    times = np.minimum(np.arange(plan.table.n) * p.dt, trajectory.duration)
    _check_path(p.kin, t, quintic(times / trajectory.duration)[0], p.lim, space)
    tau_ff = t.tau_ff if p.dynamics_fn is not None else None
    check = _limit_check(t.q, t.qd, t.qdd, t.x, p.dynamics_fn, p.lim, p.margin, tau=tau_ff)
    return check, plan


def _fastest(problem: _MoveProblem) -> tuple[float, Plan | None]:
    """The shortest feasible duration, a whole number of control periods, and its plan.

    The joint speed bound gives a lower bound (exact on the grid, speed scales as 1/T); a
    bisection on the grid check finds the shortest grid-feasible duration, and durations
    from there are tried period by period until the tabulated rows pass too.

    Returns:
        The duration (s) and the plan, or ``(inf, None)`` when nothing up to
        :data:`MAX_DURATION` is feasible.
    """
    p = problem
    dt = p.dt
    speed_unit = float(np.max(np.abs(p.unit.qd)))
    n_lo = max(1, math.ceil(speed_unit / (p.margin * p.lim.peak_speed) / dt - 1e-9))
    if p.request.max_speed > 0.0:  # the maximal velocity: peak speed scales as 1/T
        n_lo = max(n_lo, math.ceil(_unit_speed(p) / p.request.max_speed / dt - 1e-9))
    n_max = math.ceil(MAX_DURATION / dt)
    n = _search(partial(_grid_feasible, p), n_lo, n_max)
    while n is not None and n <= n_max:
        T = _ticks(n, dt)
        check, plan = _table_check(p, _make_trajectory(p.kin, p.request, T))
        if check.reason is None:
            return T, plan._replace(min_duration=T)
        n += 1
    return math.inf, None


def _plan_fastest(problem: _MoveProblem) -> Plan:
    """The plan of a request with duration 0: the shortest feasible duration.

    Raises:
        InfeasibleMoveError: no duration up to :data:`MAX_DURATION` is within the limits.
    """
    _, plan = _fastest(problem)
    if plan is None:
        msg = f"move infeasible: no duration up to {MAX_DURATION:g} s is within the limits"
        raise InfeasibleMoveError(msg, problem.request.duration, math.inf)
    return plan


def _plan_explicit(problem: _MoveProblem) -> Plan:
    """The plan of a request with an explicit duration (s), checked on the grid and the rows.

    Raises:
        IllConditionedPathError: a tabulated row leaves the limits of :func:`_check_path`.
        InfeasibleMoveError: too fast for the motors; the message gives the minimum feasible
            duration (s).
    """
    p = problem
    T = p.request.duration
    reason = _grid_check(p, T).reason
    plan = None
    if reason is None:
        check, plan = _table_check(p, _make_trajectory(p.kin, p.request, T))
        reason = check.reason
    if reason is not None:
        t_min, _ = _fastest(p)
        msg = (
            f"move too fast for the motors: in {T:.4g} s {reason}; minimum "
            f"feasible duration {t_min:.3f} s (margin {p.margin:g})"
        )
        raise InfeasibleMoveError(msg, T, t_min)
    assert plan is not None
    return plan._replace(min_duration=math.nan)


def plan_move(
    kin: Kinematics,
    dynamics_fn: InverseDynamics | None,
    limits: Limits,
    start_q: ArrayLike,
    target: ArrayLike,
    space: int | Space,
    duration: float = 0.0,
    *,
    start_x: ArrayLike | None = None,
    margin: float = DEFAULT_MARGIN,
    dt: float = DEFAULT_DT,
    start_time: float = 0.0,
    max_speed: float = 0.0,
) -> Plan:
    """Plan a quintic move from rest at ``start_q`` to ``target``, or refuse it.

    The steps, in order: validate the request, resolve the target, sample the path on the
    search grid, check its reach, ranges and conditioning, check that holding it against
    gravity is possible, then find the feasible duration and build the trajectory.

    Args:
        kin: the kinematics.
        dynamics_fn: ``tau = f(q, qd, qdd, x)`` on (N, 4) arrays (N·m), the nominal inverse
            dynamics (:meth:`h4_control.model.dynamics.H4Dynamics.inverse_dynamics`); None skips
            the torque check and gives a zero feedforward.
        limits: motor and workspace limits.
        start_q: current joints, at rest (rad).
        target: x, y, z (m), theta (rad) for ``Space.CARTESIAN``; q1..q4 (rad) for
            ``Space.JOINT``.
        space: ``Space.CARTESIAN`` (0, straight line) or ``Space.JOINT`` (1, quintic per
            joint).
        duration: duration (s); 0 = the shortest within the limits.
        start_x: pose of ``start_q`` (m, rad); None = forward model from the workspace centre.
        margin: fraction of peak speed and peak torque the move may use (default 0.8).
        dt: control period (s): the table step and the step of chosen durations.
        start_time: start time of the trajectory (s), on the controller's clock.
        max_speed: the paper's "maximal velocity": the peak nacelle speed (m/s, Cartesian)
            or joint speed (rad/s, joint) the move may reach; 0 = only the motor limits.
            With ``duration`` 0 the move is the shortest within it as well.

    Returns:
        The :class:`Plan`.

    Raises:
        InvalidMoveError: a malformed request.
        OutOfWorkspaceError: a target outside the cube, theta range, reachable set or a
            joint range.
        IllConditionedPathError: a path leaving those limits or badly conditioned.
        InfeasibleMoveError: too fast for the motors (``min_duration`` in the message).
    """
    request = _validate_request(
        kin, start_q, target, space, duration, start_x, margin, dt, start_time, max_speed
    )
    lim = limits.resolved(kin.geometry)
    _resolve_target(kin, lim, request)
    unit, s = _sample_path(kin, request)
    problem = _MoveProblem(kin, dynamics_fn, lim, float(margin), float(dt), request, unit, s)
    _check_sampled_path(problem)
    _check_holding(problem)
    if request.duration == 0.0:
        return _plan_fastest(problem)
    return _plan_explicit(problem)


def _ticks(n: int, dt: float) -> float:
    """Duration of n control periods (s), rounded to 1 ns."""
    return round(n * dt, 9)
