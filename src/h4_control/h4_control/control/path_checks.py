"""The planner's checks of sampled motion: the workspace, the joint ranges, the motor limits.

:func:`_check_path` refuses a path that leaves the reachable set, a joint range or (joint
moves) the cube, or is badly conditioned (:class:`~h4_control.errors.IllConditionedPathError`);
:func:`_limit_check` checks samples' joint speeds, accelerations and torques against a margin
of the motors' peaks. :mod:`h4_control.control.planner` runs them on a move's search grid and
table, :mod:`h4_control.control.program_planner` on a program's. Path limits the start
already violates are relaxed to the start's value: ``doc/planning.md``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.control.move_request import _fixed, _fmt, _fmt_pose
from h4_control.errors import IllConditionedPathError, OutOfWorkspaceError
from h4_control.interfaces import Space
from h4_kinematics import condition_batch, jacobians_batch

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from h4_control.control.planner import Limits
    from h4_control.control.trajectory import FloatArray, InverseDynamics, Kinematics, Setpoint

__all__: list[str] = []

_TOL = 1e-9


def _check_in_cube(x: FloatArray, lim: Limits, what: str) -> None:
    assert lim.center is not None
    assert lim.cube_half_size is not None
    assert lim.theta_limit is not None
    h = lim.cube_half_size
    for i, axis in enumerate("xyz"):
        c = lim.center[i]
        if abs(x[i] - c) > h + _TOL:
            msg = (
                f"{what} {axis} = {_fixed(x[i], 4)} m is outside the workspace cube "
                f"[{c - h:.4f}, {c + h:.4f}] m"
            )
            raise OutOfWorkspaceError(msg)
    if abs(x[3]) > lim.theta_limit + _TOL:
        msg = (
            f"{what} theta = {_fixed(math.degrees(x[3]), 2)} deg ({_fixed(x[3], 4)} rad) is "
            f"outside the limit +-{math.degrees(lim.theta_limit):.2f} deg"
        )
        raise OutOfWorkspaceError(msg)


def _check_joint_range(q: FloatArray, lim: Limits, what: str) -> None:
    if lim.joint_limits is None:
        return
    for i, (lo, hi) in enumerate(lim.joint_limits):
        if not lo - _TOL <= q[i] <= hi + _TOL:
            msg = (
                f"{what} needs q{i + 1} = {_fixed(q[i], 4)} rad, outside its over-travel range "
                f"[{lo:.4f}, {hi:.4f}] rad"
            )
            raise OutOfWorkspaceError(msg)


def _in_cube(X: FloatArray, lim: Limits) -> NDArray[np.bool_]:
    """Which of the (N, 4) poses X (m, rad) lie in the cube and theta range."""
    assert lim.center is not None
    assert lim.cube_half_size is not None
    assert lim.theta_limit is not None
    c = np.asarray(lim.center)
    inside = np.all(np.abs(X[:, :3] - c) <= lim.cube_half_size + _TOL, axis=1)
    out: NDArray[np.bool_] = inside & (np.abs(X[:, 3]) <= lim.theta_limit + _TOL)
    return out


def _check_path(kin: Kinematics, sp: Setpoint, s: FloatArray, lim: Limits, space: Space) -> None:
    """Reachability, joint ranges, cube (joint moves) and conditioning, sample by sample."""
    finite = np.all(np.isfinite(sp.q), axis=1) & np.all(np.isfinite(sp.x), axis=1)
    if not np.all(finite):
        k = int(np.argmin(finite))
        where = _fmt_pose(sp.x[k]) if np.all(np.isfinite(sp.x[k])) else f"joints {_fmt(sp.q[k])}"
        model = "inverse" if space == Space.CARTESIAN else "forward"
        msg = (
            f"path leaves the reachable workspace at s = {s[k]:.3f} ({where}): the {model} "
            "model has no solution there"
        )
        raise IllConditionedPathError(msg, float(s[k]))
    if lim.joint_limits is not None:
        lo = np.array([a for a, _ in lim.joint_limits])
        hi = np.array([b for _, b in lim.joint_limits])
        inside = (sp.q >= lo - _TOL) & (sp.q <= hi + _TOL)
        enforced = inside[0]
        bad = ~inside & enforced
        if np.any(bad):
            k, i = (int(v) for v in np.argwhere(bad)[0])
            msg = (
                f"path takes q{i + 1} to {sp.q[k, i]:.4f} rad at s = {s[k]:.3f}, outside its "
                f"over-travel range [{lo[i]:.4f}, {hi[i]:.4f}] rad"
            )
            raise IllConditionedPathError(msg, float(s[k]))
    if space == Space.JOINT:
        inside = _in_cube(sp.x, lim)
        if inside[0] and not np.all(inside):
            k = int(np.argmin(inside))
            msg = (
                f"joint-space path leaves the workspace cube at s = {s[k]:.3f} "
                f"({_fmt_pose(sp.x[k])}); a Cartesian move stays on the straight line"
            )
            raise IllConditionedPathError(msg, float(s[k]))
    Jx, jq = jacobians_batch(kin.geometry, sp.x, sp.q)
    cond = condition_batch(kin.geometry, Jx, jq)
    assert lim.condition_limit is not None
    limit = max(lim.condition_limit, float(cond[0]) if np.isfinite(cond[0]) else 0.0)
    bad = ~(cond <= limit)
    if np.any(bad):
        k = int(np.argmax(bad))
        msg = (
            f"path crosses a badly conditioned region at s = {s[k]:.3f} "
            f"({_fmt_pose(sp.x[k])}): scaled condition number {cond[k]:.4g} > limit "
            f"{limit:.4g}"
        )
        raise IllConditionedPathError(msg, float(s[k]))


# ------------------------------------------------------------------------- motor limits


class _Check(NamedTuple):
    """Result of a limit check: a reason when infeasible, and the peaks found."""

    reason: str | None
    peak_joint_speed: float
    peak_torque: float


def _limit_check(
    q: FloatArray,
    qd: FloatArray,
    qdd: FloatArray,
    x: FloatArray,
    dynamics_fn: InverseDynamics | None,
    lim: Limits,
    margin: float,
    speed_floor: FloatArray | None = None,
    torque_floor: FloatArray | None = None,
    tau: FloatArray | None = None,
) -> _Check:
    """Check joint speeds, accelerations and torques of samples against the margin.

    ``tau`` (N·m), when given, is used instead of evaluating ``dynamics_fn``.
    """
    speed = np.max(np.abs(qd), axis=0)
    speed_limit = np.full(4, margin * lim.peak_speed)
    if speed_floor is not None:
        speed_limit = np.maximum(speed_limit, speed_floor * (1.0 + 1e-9))
    peak_speed = float(np.max(speed))
    over = speed > speed_limit
    if np.any(over):
        i = int(np.argmax(speed / speed_limit))
        return _Check(
            f"joint {i + 1} needs {_fixed(speed[i], 3)} rad/s, above {margin:g} x "
            f"{lim.peak_speed:.3f} rad/s = {speed_limit[i]:.3f} rad/s",
            peak_speed,
            math.nan,
        )
    if lim.max_joint_acceleration is not None:
        acc = np.max(np.abs(qdd), axis=0)
        if np.any(acc > lim.max_joint_acceleration):
            i = int(np.argmax(acc))
            return _Check(
                f"joint {i + 1} needs {_fixed(acc[i], 1)} rad/s^2, above the limit "
                f"{lim.max_joint_acceleration:.1f} rad/s^2",
                peak_speed,
                math.nan,
            )
    if dynamics_fn is None:
        return _Check(None, peak_speed, math.nan)
    if tau is None:
        tau = np.asarray(dynamics_fn(q, qd, qdd, x), dtype=np.float64)
    peak = np.max(np.abs(tau), axis=0)
    torque_limit = np.full(4, margin * lim.peak_torque)
    if torque_floor is not None:
        torque_limit = np.maximum(torque_limit, torque_floor * (1.0 + 1e-9))
    if not np.all(np.isfinite(peak)):
        return _Check("the dynamic model gives a non-finite torque", peak_speed, math.inf)
    if np.any(peak > torque_limit):
        i = int(np.argmax(peak / torque_limit))
        return _Check(
            f"joint {i + 1} needs {_fixed(peak[i], 2)} N m, above {margin:g} x "
            f"{lim.peak_torque:.2f} N m = {torque_limit[i]:.2f} N m",
            peak_speed,
            float(np.max(peak)),
        )
    return _Check(None, peak_speed, float(np.max(peak)))
