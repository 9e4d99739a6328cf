"""A move request's values checked, and the formatting of the planner's refusals.

:func:`_validate_request` checks every value of a ``Move`` request (target, space, duration,
margin, control period, ``max_speed``) and finds the current pose, or refuses the request with
an :class:`~h4_control.errors.InvalidMoveError` whose message is the reason; the formatting
helpers write the values (m, rad, mm, deg) of every refusal of
:mod:`h4_control.control.planner`. The refusals in order: ``doc/planning.md``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.errors import InvalidMoveError
from h4_control.interfaces import Space
from h4_kinematics import H4KinematicsError

if TYPE_CHECKING:
    from numpy.typing import ArrayLike

    from h4_control.control.trajectory import FloatArray, Kinematics

__all__ = ["MAX_DURATION"]

MAX_DURATION = 60.0
"""Longest duration the planner considers (s)."""


def _vector4(value: ArrayLike, what: str, unit: str) -> FloatArray:
    """``value`` as 4 finite numbers (in ``unit``), else :class:`InvalidMoveError`."""
    try:
        a = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        msg = f"{what} must be 4 numbers ({unit}), got {value!r}"
        raise InvalidMoveError(msg) from None
    if a.shape != (4,):
        shown = f"{a.tolist()}" if a.size <= 8 else f"{a[:8].tolist()} ..."
        msg = f"{what} must have 4 values ({unit}), got {a.size}: {shown}"
        raise InvalidMoveError(msg)
    if not np.all(np.isfinite(a)):
        msg = f"{what} {_fmt(a)} is not finite: every value must be a finite number ({unit})"
        raise InvalidMoveError(msg)
    return a


def _fmt(a: FloatArray) -> str:
    """Values in compact notation, ``[v1, v2, ...]``."""
    return "[" + ", ".join(f"{v:.6g}" for v in a) + "]"


def _fixed(value: float, decimals: int) -> str:
    """``value`` with ``decimals`` decimals, or in exponent notation from 1e6 up."""
    return f"{value:.{decimals}f}" if abs(value) < 1e6 else f"{value:.4g}"


def _fmt_pose(x: FloatArray) -> str:
    """A pose (m, rad) in mm and deg."""
    return (
        f"[{x[0] * 1e3:.1f} mm, {x[1] * 1e3:.1f} mm, {x[2] * 1e3:.1f} mm, "
        f"{math.degrees(x[3]):.2f} deg]"
    )


def _space(space: object) -> Space:
    """The :class:`Space` of an integer value (a bool or a fractional number is refused)."""
    value: int | None = None
    if isinstance(space, (bool, np.bool_)):
        value = None
    elif isinstance(space, (int, np.integer)) or (
        isinstance(space, (float, np.floating)) and float(space).is_integer()
    ):
        value = int(space)
    if value is not None and value in {s.value for s in Space}:
        return Space(value)
    choices = ", ".join(f"{s.value} ({s.name})" for s in Space)
    msg = f"unknown space {space!r}: expected one of {choices}"
    raise InvalidMoveError(msg)


def _number(value: object, what: str, unit: str) -> float:
    """``value`` as a float (in ``unit``), else :class:`InvalidMoveError`."""
    msg = f"{what} must be a number ({unit}), got {value!r}"
    if isinstance(value, (bool, np.bool_)) or not isinstance(
        value, (int, float, np.integer, np.floating)
    ):
        raise InvalidMoveError(msg)
    try:
        return float(value)
    except OverflowError:
        raise InvalidMoveError(msg) from None


def _duration(duration: object) -> float:
    """A requested duration (s): finite, not negative, at most :data:`MAX_DURATION`."""
    d = _number(duration, "duration", "s")
    if not math.isfinite(d):
        msg = f"duration {d} s is not finite"
        raise InvalidMoveError(msg)
    if d < 0.0:
        msg = f"duration {d:g} s is negative: give a positive duration, or 0 for the fastest move"
        raise InvalidMoveError(msg)
    if d > MAX_DURATION:
        msg = f"duration {d:g} s is longer than the longest move, {MAX_DURATION:g} s"
        raise InvalidMoveError(msg)
    return d


def _margin(margin: object, dt: object) -> None:
    """Refuse a margin outside (0, 1] (dimensionless) or a bad control period (s)."""
    if not (0.0 < _number(margin, "margin", "dimensionless") <= 1.0):
        msg = f"margin {margin!r} must be in (0, 1]"
        raise InvalidMoveError(msg)
    period = _number(dt, "control period", "s")
    if not (period > 0.0 and math.isfinite(period)):
        msg = f"control period {dt!r} s must be positive and finite"
        raise InvalidMoveError(msg)


class _Request(NamedTuple):
    """A Move request whose every value has been checked.

    Attributes:
        target: x, y, z (m), theta (rad) for a Cartesian move; q1..q4 (rad) for a joint one.
        space: the space of the move.
        duration: requested duration (s); 0 = the shortest within the limits.
        q0: current joints, at rest (rad).
        x0: current pose (m, rad).
        start_time: start time of the trajectory (s), on the controller's clock.
        max_speed: the paper's maximal velocity: m/s at the nacelle point (Cartesian), rad/s
            per joint (joint); 0 = none.
    """

    target: FloatArray
    space: Space
    duration: float
    q0: FloatArray
    x0: FloatArray
    start_time: float
    max_speed: float = 0.0


def _validate_request(
    kin: Kinematics,
    start_q: ArrayLike,
    target: ArrayLike,
    space: object,
    duration: object,
    start_x: ArrayLike | None,
    margin: object,
    dt: object,
    start_time: float,
    max_speed: object = 0.0,
) -> _Request:
    """Check every value of a Move request and find the current pose.

    Args:
        kin: the kinematics, for the pose of ``start_q``.
        start_q: current joints (rad).
        target: the target (m, m, m, rad or rad).
        space: the space value (0 or 1).
        duration: requested duration (s).
        start_x: current pose (m, rad); None = forward model from the workspace centre.
        margin: fraction of the motor limits (dimensionless).
        dt: control period (s).
        start_time: start time of the trajectory (s).
        max_speed: the maximal velocity (m/s or rad/s, >= 0; 0 = none).

    Returns:
        The checked request.

    Raises:
        InvalidMoveError: a malformed value, or a current pose the forward model cannot find.
    """
    target_v = _vector4(target, "target", "m, m, m, rad or rad")
    space_v = _space(space)
    duration_v = _duration(duration)
    _margin(margin, dt)
    q0 = _vector4(start_q, "current joint position", "rad")
    speed_unit = "m/s" if space_v == Space.CARTESIAN else "rad/s"
    speed = _number(max_speed, "max_speed", speed_unit)
    if not (speed >= 0.0 and math.isfinite(speed)):
        msg = f"move refused: max_speed {max_speed!r} {speed_unit} must be finite and >= 0"
        raise InvalidMoveError(msg)
    x0 = _start_pose(kin, q0, start_x)
    return _Request(target_v, space_v, duration_v, q0, x0, start_time, speed)


def _start_pose(kin: Kinematics, q0: FloatArray, start_x: ArrayLike | None) -> FloatArray:
    """The current pose (m, rad): ``start_x`` checked, or the forward model of ``q0`` (rad)."""
    try:
        if start_x is None:
            return kin.forward(q0, kin.geometry.center_pose)
        return _vector4(start_x, "current pose", "m, m, m, rad")
    except H4KinematicsError as err:
        msg = f"current pose unknown: the forward model fails at joints {_fmt(q0)}: {err}"
        raise InvalidMoveError(msg) from None
