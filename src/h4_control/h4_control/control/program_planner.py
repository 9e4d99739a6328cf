"""Plan a program: its legs blended and timed, the whole run tabulated as one trajectory.

:func:`plan_program` validates a :class:`~h4_control.control.program.Program`, cuts it into
legs where the motion stops, blends and times each leg (:mod:`.path_timing`) and tabulates
the whole run as one :class:`~h4_control.control.trajectory.SampledTrajectory`, which then
passes the checks of a move's table. The steps: ``doc/programs.md`` (Planning a program).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.control.move_request import _fmt_pose, _margin, _vector4
from h4_control.control.path_checks import _check_path, _in_cube, _limit_check
from h4_control.control.path_timing import (
    BlendedPath,
    PathProfile,
    TimedProfile,
    profile_duration,
    smooth_profile,
    time_optimal,
    torque_coefficients,
)
from h4_control.control.planner import DEFAULT_DT, DEFAULT_MARGIN
from h4_control.control.program import Gripper, Program, parse_program, validate_program
from h4_control.control.time_scaling import PATH_ROWS, path_terms
from h4_control.control.trajectory import SampledTrajectory, Setpoint, cartesian_to_joint
from h4_control.errors import IllConditionedPathError, InfeasibleMoveError, InvalidMoveError
from h4_control.interfaces import Space
from h4_control.model.dynamics import H4Dynamics
from h4_kinematics import H4KinematicsError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from numpy.typing import ArrayLike, NDArray

    from h4_control.control.planner import Limits
    from h4_control.control.trajectory import FloatArray, InverseDynamics, Kinematics

__all__ = [
    "DEFAULT_GRID",
    "DEFAULT_WINDOW",
    "LegPlan",
    "ProgramPlan",
    "leg_bound",
    "plan_program",
    "program_path_terms",
]

DEFAULT_WINDOW = 0.003
"""Averaging window that makes a leg's acceleration continuous (s)."""
DEFAULT_GRID = 0.001
"""Step of the path-length grid the legs are timed on (m)."""
SAME_POSE = 2e-5
"""Poses closer than this are one point (m of path length): a few encoder counts."""
_RETRIES = 30
_TIGHTEN = 0.99


class LegPlan(NamedTuple):
    """One leg of a planned program: rest to rest along a blended path.

    Attributes:
        first_row: row of the table where it starts (at rest).
        last_row: row where it ends (at rest).
        duration: its duration (s).
        bound: the time-optimal duration of the same path within the same limits, without
            the continuity of the acceleration (s).
        length: path length (m, theta weighed by the characteristic length).
        carrying: the nominal model carries the payload along it.
        path: the leg's path.
        peak_speed: peak nacelle speed (m/s).
        peak_acceleration: peak nacelle acceleration (m/s²).
        peak_joint_speed: peak |qd| (rad/s).
        peak_torque: peak |tau_ff| (N·m).
    """

    first_row: int
    last_row: int
    duration: float
    bound: float
    length: float
    carrying: bool
    path: BlendedPath
    peak_speed: float
    peak_acceleration: float
    peak_joint_speed: float
    peak_torque: float


class ProgramPlan(NamedTuple):
    """A program planned as one trajectory, for the loop to follow like a move.

    Attributes:
        table: the whole run, every ``dt`` from rest to rest, with ``tau_ff``.
        events: ``(row, vacuum)`` pairs in row order: set the vacuum on or off from that row
            (the row of the arrival at the pick or place point; the model's ``tau_ff``
            changes from the next row on).
        waypoint_rows: (loop, M) int array, the row at which each waypoint is passed (a
            stop: where it arrives; a blended corner: the middle of its zone).
        legs: the legs, in order.
        duration: duration of the whole table (s).
        cycle_time: duration of one run of the program (s): the mean over the runs after
            the first when looped (the first starts from the current pose), else the whole.
        bound: the legs' time-optimal bounds plus the dwells for one run (s), like
            ``cycle_time``.
        peak_speed: peak nacelle speed (m/s).
        peak_acceleration: peak nacelle acceleration (m/s²).
        peak_joint_speed: peak |qd| (rad/s).
        peak_torque: peak |tau_ff| (N·m).
        torque_limit: ``margin * peak_torque`` (N·m).
        carrying: (N,) bool, the row's ``tau_ff`` is the model carrying the payload.
        periodic: the table ends where it starts, with the vacuum as at the start: it can
            be run again as it is.
        payload_mass: the payload of the model between a pick and a place (kg).
    """

    table: SampledTrajectory
    events: tuple[tuple[int, bool], ...]
    waypoint_rows: NDArray[np.int64]
    legs: tuple[LegPlan, ...]
    duration: float
    cycle_time: float
    bound: float
    peak_speed: float
    peak_acceleration: float
    peak_joint_speed: float
    peak_torque: float
    torque_limit: float
    carrying: NDArray[np.bool_]
    periodic: bool
    payload_mass: float


@dataclass(frozen=True)
class _Timing:
    """What timing a leg needs."""

    kin: Kinematics
    lim: Limits
    margin: float
    dt: float
    window: float
    grid: float


class _LegTable(NamedTuple):
    """A leg tabulated from its row 0 (rest at its start) to its last row (rest at its end)."""

    rows: Setpoint
    duration: float
    bound: float
    corner_rows: tuple[int, ...]
    path: BlendedPath


def _leg_profile(
    t: _Timing, dyn: H4Dynamics, path: BlendedPath, scale: FloatArray | None = None
) -> tuple[PathProfile, FloatArray]:
    """The time-optimal profile of ``path`` and its grid (m).

    Args:
        t: the limits and steps.
        dyn: the nominal model.
        path: the path.
        scale: factor on the speed and torque limits at each point of the grid
            (dimensionless, (N + 1,)); None = 1.
    """
    s = _grid(t, path)
    scale = np.ones(s.shape[0]) if scale is None else scale
    X, X1, X2 = path.evaluate(s)
    Q, Q1, Q2 = cartesian_to_joint(t.kin, X, X1, X2)
    if not np.all(np.isfinite(Q2)):
        k = int(np.argmin(np.all(np.isfinite(Q2), axis=1)))
        msg = f"the path leaves the reachable workspace at {_fmt_pose(X[k])}"
        raise IllConditionedPathError(msg, float(s[k] / path.length))
    a, b, c = torque_coefficients(dyn.inverse_dynamics, Q, Q1, Q2, X)
    v_lim = scale * t.margin * t.lim.peak_speed
    with np.errstate(divide="ignore"):
        x_max = (v_lim / np.max(np.abs(Q1), axis=1)) ** 2
    x_max = np.minimum(x_max, 100.0)
    # Friction f = b_v q' sdot + F tanh(...), bounded by lines in x = sdot² (sqrt x <= (x + r)
    # / (2 sqrt r)), tangent at the speed limit r.
    r = np.sqrt(x_max)[:, None]
    e = dyn.viscous * Q1
    pos = Q1 > 0.0
    neg = Q1 < 0.0
    F = dyn.coulomb
    b_high = np.where(pos, e / (2.0 * r), 0.0)
    c_high = c + np.where(pos, e * r / 2.0 + F, 0.0)
    b_low = np.where(neg, e / (2.0 * r), 0.0)
    c_low = c + np.where(neg, e * r / 2.0 - F, 0.0)
    tau = (scale * t.margin * t.lim.peak_torque)[:, None]
    try:
        profile = time_optimal(s, a, b, c_high, c_low, b_high, b_low, tau, x_max)
    except ValueError as err:
        raise InfeasibleMoveError(str(err), 0.0, math.inf) from None
    return profile, s


def _grid(t: _Timing, path: BlendedPath) -> FloatArray:
    """The path-length grid a leg is timed on (m)."""
    n = max(20, math.ceil(path.length / t.grid))
    return np.linspace(0.0, path.length, n + 1)


def _tabulate(
    t: _Timing, dyn: H4Dynamics, path: BlendedPath, timed: TimedProfile
) -> tuple[Setpoint, FloatArray]:
    """Rows of a timed leg every ``dt`` (with ``tau_ff``) and the path length of each row."""
    n = round(timed.duration / t.dt)
    times = np.minimum(np.arange(n + 1) * t.dt, timed.duration)
    s, sd, sdd = timed.sample(times)
    s[-1] = path.length
    sd[-1] = 0.0
    sdd[-1] = 0.0
    X, X1, X2 = path.evaluate(s)
    Xd = X1 * sd[:, None]
    Xdd = X1 * sdd[:, None] + X2 * (sd * sd)[:, None]
    Q, Qd, Qdd = cartesian_to_joint(t.kin, X, Xd, Xdd)
    tau = np.asarray(dyn.inverse_dynamics(Q, Qd, Qdd, X), dtype=np.float64)
    return Setpoint(Q, Qd, Qdd, X, Xd, Xdd, tau), s


def leg_bound(
    kin: Kinematics,
    dynamics: H4Dynamics,
    limits: Limits,
    path: BlendedPath,
    *,
    margin: float = DEFAULT_MARGIN,
    grid: float = DEFAULT_GRID,
) -> float:
    """The time-optimal duration of ``path`` within the limits (s), bang-bang (no smoothing).

    Args:
        kin: the kinematics.
        dynamics: the nominal model, carrying the payload or not as along the leg.
        limits: the motor limits (workspace fields resolved or not).
        path: the leg's path.
        margin: fraction of peak speed and peak torque.
        grid: path-length step (m).
    """
    t = _Timing(kin, limits.resolved(kin.geometry), float(margin), DEFAULT_DT, 0.0, float(grid))
    profile, _ = _leg_profile(t, dynamics, path)
    return profile_duration(profile)


def _excess(t: _Timing, rows: Setpoint) -> FloatArray:
    """Per row, how far the speed or torque is over its margin (ratio, <= 1 when within)."""
    speed = np.max(np.abs(rows.qd), axis=1) / (t.margin * t.lim.peak_speed)
    torque = np.max(np.abs(rows.tau_ff), axis=1) / (t.margin * t.lim.peak_torque)
    out: FloatArray = np.maximum(speed, torque)
    return out


def _time_leg(t: _Timing, dyn: H4Dynamics, path: BlendedPath) -> _LegTable:
    """Time a leg, tabulate it, and tighten its limits where its rows fail the checks.

    The averaging window mixes path accelerations over ``w``: a row over a limit has its
    limits tightened on the grid points the window spans around it, and the leg is timed
    again (at most :data:`_RETRIES` times).
    """
    bound = profile_duration(_leg_profile(t, dyn, path)[0])
    grid = _grid(t, path)
    scale = np.ones(grid.shape[0])
    reason = "no attempt"
    for _ in range(_RETRIES):
        profile, _ = _leg_profile(t, dyn, path, scale)
        timed = smooth_profile(profile, t.window, t.dt)
        rows, s = _tabulate(t, dyn, path, timed)
        check = _limit_check(
            rows.q,
            rows.qd,
            rows.qdd,
            rows.x,
            dyn.inverse_dynamics,
            t.lim,
            t.margin,
            tau=rows.tau_ff,
        )
        if check.reason is None:
            corners = tuple(int(np.searchsorted(s, c - 1e-12)) for c in path.corners[1:-1])
            return _LegTable(rows, timed.duration, bound, corners, path)
        reason = check.reason
        excess = _excess(t, rows)
        speed = np.linalg.norm(rows.xd[:, :3], axis=1)
        reach = speed * (t.window + 2.0 * t.dt) + 2.0 * t.grid
        for k in np.flatnonzero(excess > 1.0):
            near = np.abs(grid - s[k]) <= reach[k]
            scale[near] = np.minimum(scale[near], scale[near] * _TIGHTEN / excess[k])
    msg = f"leg of {path.length * 1e3:.1f} mm cannot be timed within the limits: {reason}"
    raise InfeasibleMoveError(msg, 0.0, math.inf)


def _rest_rows(dyn: H4Dynamics, q: FloatArray, x: FloatArray, n: int) -> Setpoint:
    """``n`` rows at rest at ``(q, x)`` holding against gravity (N·m)."""
    Q = np.repeat(q[None, :], n, axis=0)
    X = np.repeat(x[None, :], n, axis=0)
    zero = np.zeros_like(Q)
    tau = np.asarray(dyn.inverse_dynamics(Q, zero, zero, X), dtype=np.float64)
    return Setpoint(Q, zero, zero.copy(), X, zero.copy(), zero.copy(), tau)


class _Stop(NamedTuple):
    """A waypoint occurrence in run order: the pose, its corner zone, and what happens there."""

    run: int
    waypoint: int
    x: FloatArray
    q: FloatArray
    blend: float
    stops: bool
    dwell: float
    gripper: Gripper


def _occurrences(program: Program, X: FloatArray, Q: FloatArray) -> list[_Stop]:
    out = []
    for r in range(program.loop):
        for i, w in enumerate(program.waypoints):
            last = r == program.loop - 1 and i == len(program.waypoints) - 1
            out.append(_Stop(r, i, X[i], Q[i], w.blend, w.stops or last, w.dwell, w.gripper))
    return out


def _same(a: FloatArray, b: FloatArray, weights: FloatArray) -> bool:
    """The poses are one point: closer than :data:`SAME_POSE` (m of path length)."""
    return float(np.linalg.norm((a - b) * weights)) <= SAME_POSE


class _Builder:
    """Accumulates rows, events and waypoint rows while the legs are added in order."""

    def __init__(self, q0: FloatArray, x0: FloatArray, dyn: H4Dynamics, carrying: bool) -> None:
        self.parts: list[Setpoint] = [_rest_rows(dyn.with_payload(carrying), q0, x0, 1)]
        self.rows = 1
        self.events: list[tuple[int, bool]] = []
        self.legs: list[LegPlan] = []
        self.q = q0
        self.x = x0

    def add(self, part: Setpoint) -> None:
        self.parts.append(part)
        self.rows += part.q.shape[0]
        self.q = part.q[-1]
        self.x = part.x[-1]


def _nominal_model(
    dynamics: H4Dynamics | InverseDynamics, payload_mass: float | None
) -> H4Dynamics:
    """The empty-handed nominal model, from the model or its ``inverse_dynamics`` method."""
    owner = dynamics if isinstance(dynamics, H4Dynamics) else getattr(dynamics, "__self__", None)
    if not isinstance(owner, H4Dynamics):
        msg = (
            "a program is planned on the nominal model: give an H4Dynamics or its "
            f"inverse_dynamics method, got {type(dynamics).__name__}"
        )
        raise InvalidMoveError(msg)
    owner = owner.with_payload(False)
    if payload_mass is None or payload_mass == owner.params.payload_mass:
        return owner
    if not (math.isfinite(payload_mass) and payload_mass >= 0.0):
        msg = f"payload mass {payload_mass!r} kg must be finite and not negative"
        raise InvalidMoveError(msg)
    return H4Dynamics(owner.kin, replace(owner.params, payload_mass=float(payload_mass)))


def plan_program(
    kin: Kinematics,
    inverse_dynamics: H4Dynamics | InverseDynamics,
    limits: Limits,
    waypoints: Program | Sequence[object],
    start_q: ArrayLike,
    *,
    start_x: ArrayLike | None = None,
    margin: float = DEFAULT_MARGIN,
    dt: float = DEFAULT_DT,
    payload_mass: float | None = None,
    loop: int | None = None,
    start_time: float = 0.0,
    carrying: bool = False,
    window: float = DEFAULT_WINDOW,
    grid: float = DEFAULT_GRID,
) -> ProgramPlan:
    """Plan a program from rest at ``start_q`` as one table, or refuse it before any motion.

    The table is :attr:`ProgramPlan.periodic` when it ends where it starts: it can then be
    run again as it is; otherwise plan the next run from its last row.

    Args:
        kin: the kinematics.
        inverse_dynamics: the nominal model (:class:`~h4_control.model.dynamics.H4Dynamics`)
            or its ``inverse_dynamics`` method.
        limits: motor and workspace limits.
        waypoints: a :class:`Program`, or a sequence of waypoints (records, messages or
            mappings, see :func:`~h4_control.control.program.parse_program`).
        start_q: current joints, at rest (rad).
        start_x: pose of ``start_q`` (m, rad); None = forward model from the centre.
        margin: fraction of peak speed and peak torque the motion may use.
        dt: control period (s), the table's step.
        payload_mass: the payload the model carries between a pick and a place (kg); None =
            the model's own ``params.payload_mass``.
        loop: runs of the program in the table; None = ``waypoints.loop`` (1 for a
            sequence).
        start_time: time of row 0 (s), on the controller's clock.
        carrying: the vacuum is on at the start (the model carries the payload).
        window: averaging window of each leg's acceleration (s).
        grid: path-length step the legs are timed on (m).

    Returns:
        The :class:`ProgramPlan`.

    Raises:
        InvalidMoveError: a malformed program or value (naming the waypoint).
        OutOfWorkspaceError: an unreachable waypoint (naming it).
        IllConditionedPathError: a blended path leaving the reach, the ranges, the cube or
            the conditioning limit.
        InfeasibleMoveError: a leg that no timing keeps within the limits.
    """
    if not isinstance(waypoints, Program):
        program = parse_program(waypoints, 1 if loop is None else loop)
    elif loop is not None:
        program = parse_program(waypoints.waypoints, loop)
    else:
        program = waypoints
    dynamics = _nominal_model(inverse_dynamics, payload_mass)
    _margin(margin, dt)
    if not (math.isfinite(window) and 0.0 <= window <= 0.1):
        msg = f"averaging window {window!r} s must be in [0, 0.1] s"
        raise InvalidMoveError(msg)
    q0 = _vector4(start_q, "current joint position", "rad")
    lim = limits.resolved(kin.geometry)
    try:
        x0 = (
            kin.forward(q0, kin.geometry.center_pose)
            if start_x is None
            else _vector4(start_x, "current pose", "m, m, m, rad")
        )
    except H4KinematicsError as err:
        msg = f"current pose unknown: the forward model fails at joints {q0.tolist()}: {err}"
        raise InvalidMoveError(msg) from None
    X, Q = validate_program(kin, lim, program, x0)
    timing = _Timing(kin, lim, float(margin), float(dt), float(window), float(grid))
    weights = np.array([1.0, 1.0, 1.0, float(kin.geometry.characteristic_length)])
    empty = dynamics.with_payload(False)
    loaded = dynamics.with_payload(True)
    cache: dict[tuple[bytes, bytes, bool], _LegTable] = {}
    initially = carrying
    b = _Builder(q0, x0, empty, carrying)
    occurrences = _occurrences(program, X, Q)
    wp_rows = np.zeros((program.loop, len(program.waypoints)), dtype=np.int64)
    run_rows: list[int] = []
    run_bounds: list[float] = []
    bound_run = 0.0
    pending: list[_Stop] = []  # the blended waypoints of the leg being gathered
    aliases: list[tuple[_Stop, int]] = []  # repeats of a pending waypoint (its index)
    for occ in occurrences:
        if occ.waypoint == 0:
            run_rows.append(b.rows - 1)
            if occ.run > 0:
                run_bounds.append(bound_run)
            bound_run = 0.0
        previous = pending[-1].x if pending else b.x
        if _same(occ.x, previous, weights):
            wp_rows[occ.run, occ.waypoint] = b.rows - 1
            if pending and not occ.stops:  # passed with the blended waypoint it repeats
                aliases.append((occ, len(pending) - 1))
            if not occ.stops:
                continue
        else:
            pending.append(occ)
            if not occ.stops:
                continue
        if pending:
            points = np.vstack([b.x[None, :], *[p.x[None, :] for p in pending]])
            blends = np.array([0.0, *[p.blend for p in pending[:-1]], 0.0])
            dyn = loaded if carrying else empty
            key = (points.tobytes(), blends.tobytes(), carrying)
            leg = cache.get(key)
            if leg is None:
                try:
                    path = BlendedPath(points, blends, weights[3])
                except ValueError as err:
                    raise InvalidMoveError(f"waypoint {pending[-1].waypoint}: {err}") from None
                leg = _time_leg(timing, dyn, path)
                cache[key] = leg
            first = b.rows - 1
            rows = Setpoint(*(a[1:] for a in leg.rows))
            b.add(rows)
            for p, row in zip(pending[:-1], leg.corner_rows, strict=True):
                wp_rows[p.run, p.waypoint] = first + row
            wp_rows[occ.run, occ.waypoint] = b.rows - 1
            for alias, k in aliases:
                original = pending[k]
                wp_rows[alias.run, alias.waypoint] = wp_rows[original.run, original.waypoint]
            aliases = []
            t = leg.rows
            b.legs.append(
                LegPlan(
                    first_row=first,
                    last_row=b.rows - 1,
                    duration=leg.duration,
                    bound=leg.bound,
                    length=leg.path.length,
                    carrying=carrying,
                    path=leg.path,
                    peak_speed=float(np.max(np.linalg.norm(t.xd[:, :3], axis=1))),
                    peak_acceleration=float(np.max(np.linalg.norm(t.xdd[:, :3], axis=1))),
                    peak_joint_speed=float(np.max(np.abs(t.qd))),
                    peak_torque=float(np.max(np.abs(t.tau_ff))),
                )
            )
            bound_run += leg.bound
            pending = []
        if occ.gripper != Gripper.NONE:
            on = occ.gripper == Gripper.PICK
            b.events.append((b.rows - 1, on))
            carrying = on
        n_dwell = round(occ.dwell / dt)
        if n_dwell > 0:
            b.add(_rest_rows(loaded if carrying else empty, b.q, b.x, n_dwell))
            bound_run += n_dwell * dt
    run_bounds.append(bound_run)
    parts = b.parts
    table_rows = Setpoint(*(np.concatenate([p[k] for p in parts]) for k in range(7)))
    duration = round((b.rows - 1) * dt, 9)
    table = SampledTrajectory(start_time, dt, duration, table_rows)
    _check_table(timing, empty, table)
    run_rows.append(b.rows - 1)
    spans = np.diff(run_rows) * dt
    cycle_time = float(np.mean(spans[1:])) if spans.size > 1 else float(spans[0])
    bound = float(np.mean(run_bounds[1:])) if len(run_bounds) > 1 else float(run_bounds[0])
    t = table.table
    return ProgramPlan(
        table=table,
        events=tuple(b.events),
        waypoint_rows=wp_rows,
        legs=tuple(b.legs),
        duration=duration,
        cycle_time=cycle_time,
        bound=bound,
        peak_speed=float(np.max(np.linalg.norm(t.xd[:, :3], axis=1))),
        peak_acceleration=float(np.max(np.linalg.norm(t.xdd[:, :3], axis=1))),
        peak_joint_speed=float(np.max(np.abs(t.qd))),
        peak_torque=float(np.max(np.abs(t.tau_ff))),
        torque_limit=float(margin) * lim.peak_torque,
        carrying=_carrying_rows(table.n, b.events, initially),
        periodic=_same(t.x[0], t.x[-1], weights) and bool(carrying == initially),
        payload_mass=float(dynamics.params.payload_mass),
    )


def _carrying_rows(n: int, events: list[tuple[int, bool]], initially: bool) -> NDArray[np.bool_]:
    """Per row, whether its ``tau_ff`` is the loaded model's (from the row after an event)."""
    out = np.full(n, initially)
    for row, on in events:
        out[row + 1 :] = on
    return out


def program_path_terms(
    plan: ProgramPlan, inverse_dynamics: H4Dynamics | InverseDynamics
) -> FloatArray:
    """:func:`~h4_control.control.time_scaling.path_terms` of a program's table.

    Each stretch of rows takes its terms from the model that gave its ``tau_ff``: carrying
    the plan's payload or not (:attr:`ProgramPlan.carrying`).

    Args:
        plan: the program's plan.
        inverse_dynamics: the nominal model or its ``inverse_dynamics`` method, as given to
            :func:`plan_program` (its payload is the plan's).

    Returns:
        (N, PATH_ROWS, 4) float64, C-contiguous.
    """
    dynamics = _nominal_model(inverse_dynamics, plan.payload_mass)
    table = plan.table
    out = np.empty((table.n, PATH_ROWS, 4))
    edges = [0, *(int(k) + 1 for k in np.flatnonzero(np.diff(plan.carrying))), table.n]
    for a, b in itertools.pairwise(edges):
        rows = Setpoint(*(column[a:b] for column in table.table))
        part = SampledTrajectory(
            table.start_time + a * table.dt, table.dt, (b - a - 1) * table.dt, rows
        )
        model = dynamics.with_payload(bool(plan.carrying[a]))
        out[a:b] = path_terms(part, model.inverse_dynamics)
    return np.ascontiguousarray(out)


def _check_table(t: _Timing, dyn: H4Dynamics, table: SampledTrajectory) -> None:
    """The planner's checks of a move's table, on the whole program's table.

    Raises:
        IllConditionedPathError: a row leaves the reach, a joint range, the cube or the
            conditioning limit.
        InfeasibleMoveError: a row over the speed or torque margin.
    """
    rows = table.table
    progress = np.arange(table.n) / max(1, table.n - 1)
    _check_path(t.kin, rows, progress, t.lim, Space.CARTESIAN)
    inside = _in_cube(rows.x, t.lim)
    if not np.all(inside):
        k = int(np.argmin(inside))
        msg = f"program path leaves the workspace cube at row {k} ({_fmt_pose(rows.x[k])})"
        raise IllConditionedPathError(msg, float(progress[k]))
    check = _limit_check(
        rows.q, rows.qd, rows.qdd, rows.x, dyn.inverse_dynamics, t.lim, t.margin, tau=rows.tau_ff
    )
    if check.reason is not None:
        msg = f"program too fast for the motors: {check.reason}"
        raise InfeasibleMoveError(msg, table.duration, math.inf)
