"""Programs of waypoints: the record, its YAML form, and the checks made before any motion.

A :class:`Program` is a list of :class:`Waypoint`; :func:`load_program` reads its YAML form
and :func:`validate_program` refuses, before anything moves, a program that cannot run
(the checks: ``doc/programs.md``). The YAML form (``h4 program FILE.yaml``; m, rad, s)::

    loop: 1                       # optional: times to run it
    waypoints:
      - {target: [0.0, 0.0, -0.5, 0.0]}
      - {target: [0.0, 0.0, -0.475, 0.0], blend: 0.0125}
      - {target: [0.1, 0.1, -0.475, 0.39], blend: 0.0125}
      - {target: [0.1, 0.1, -0.5, 0.39], gripper: pick, dwell: 0.02}
      - {target: [0.083, 0.293, 0.52, 0.575], space: joint}
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np
import yaml

from h4_control.control.move_request import _fmt_pose, _number, _space, _vector4
from h4_control.control.path_checks import _check_in_cube, _check_joint_range
from h4_control.errors import InvalidMoveError, OutOfWorkspaceError
from h4_control.interfaces import Space
from h4_kinematics import H4KinematicsError

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from numpy.typing import ArrayLike, NDArray

    from h4_control.control.planner import Limits
    from h4_control.control.trajectory import Kinematics

    FloatArray = NDArray[np.float64]

__all__ = [
    "MAX_WAYPOINTS",
    "Gripper",
    "Program",
    "Waypoint",
    "load_program",
    "parse_program",
    "validate_program",
]

MAX_WAYPOINTS = 1000
"""Most waypoints a program may have."""
MAX_DWELL = 60.0
"""Longest dwell at one waypoint (s)."""
MAX_LOOP = 100_000
"""Most runs of one program."""
SEGMENT_MIN = 1e-6
"""Shortest segment between two waypoints (m of path length); shorter ones are merged."""


class Gripper(IntEnum):
    """The gripper action at a waypoint (``Waypoint.GRIPPER_*``)."""

    NONE = 0
    PICK = 1
    PLACE = 2


@dataclass(frozen=True)
class Waypoint:
    """One waypoint of a program.

    Attributes:
        target: x, y, z (m), theta (rad) for ``Space.CARTESIAN``; q1..q4 (rad) for
            ``Space.JOINT``.
        space: the space of ``target``.
        blend: corner zone on either side of the waypoint (m); 0 = stop here.
        dwell: rest at the waypoint (s); > 0 also stops here.
        gripper: vacuum on (PICK) or off (PLACE) on arrival; either stops here.
    """

    target: tuple[float, float, float, float]
    space: Space = Space.CARTESIAN
    blend: float = 0.0
    dwell: float = 0.0
    gripper: Gripper = Gripper.NONE

    @property
    def stops(self) -> bool:
        """The motion comes to rest at this waypoint."""
        return self.blend <= 0.0 or self.dwell > 0.0 or self.gripper != Gripper.NONE


@dataclass(frozen=True)
class Program:
    """Waypoints run in order, ``loop`` times (at least once).

    Attributes:
        waypoints: the waypoints.
        loop: runs of the program (>= 1).
    """

    waypoints: tuple[Waypoint, ...]
    loop: int = 1


def _gripper(value: object, where: str) -> Gripper:
    """A gripper action from its number or name (``none``, ``pick``, ``place``)."""
    if isinstance(value, str) and value.upper() in Gripper.__members__:
        return Gripper[value.upper()]
    if (
        isinstance(value, (int, np.integer))
        and not isinstance(value, bool)
        and int(value) in {g.value for g in Gripper}
    ):
        return Gripper(int(value))
    names = ", ".join(f"{g.value} ({g.name.lower()})" for g in Gripper)
    msg = f"{where}: unknown gripper action {value!r}: expected one of {names}"
    raise InvalidMoveError(msg)


def _waypoint(i: int, raw: object) -> Waypoint:
    """Waypoint ``i`` from a :class:`Waypoint`, a message-like object or a mapping."""
    where = f"waypoint {i}"
    if isinstance(raw, Waypoint):
        fields: Mapping[str, object] = raw.__dict__
    elif isinstance(raw, dict):
        unknown = sorted(set(map(str, raw)) - {"target", "space", "blend", "dwell", "gripper"})
        if unknown:
            msg = f"{where}: unknown key(s) {', '.join(unknown)}"
            raise InvalidMoveError(msg)
        fields = raw
    elif hasattr(raw, "target"):
        fields = {k: getattr(raw, k) for k in ("target", "space", "blend", "dwell", "gripper")}
    else:
        msg = f"{where} must be a mapping with a target, got {type(raw).__name__} {raw!r}"
        raise InvalidMoveError(msg)
    if "target" not in fields:
        msg = f"{where} has no target"
        raise InvalidMoveError(msg)
    target = _vector4(cast("ArrayLike", fields["target"]), f"{where} target", "m, m, m, rad or rad")
    try:
        space_raw = fields.get("space", Space.CARTESIAN)
        if isinstance(space_raw, str) and space_raw.upper() in Space.__members__:
            space_raw = Space[space_raw.upper()]
        space = _space(space_raw)
        blend = _number(fields.get("blend", 0.0), "blend", "m")
        dwell = _number(fields.get("dwell", 0.0), "dwell", "s")
    except InvalidMoveError as err:
        msg = f"{where}: {err}"
        raise InvalidMoveError(msg) from None
    if not (math.isfinite(blend) and blend >= 0.0):
        msg = f"{where}: blend {blend:g} m must be finite and not negative"
        raise InvalidMoveError(msg)
    if not (math.isfinite(dwell) and 0.0 <= dwell <= MAX_DWELL):
        msg = f"{where}: dwell {dwell:g} s must be in [0, {MAX_DWELL:g}] s"
        raise InvalidMoveError(msg)
    gripper = _gripper(fields.get("gripper", Gripper.NONE), where)
    t = (float(target[0]), float(target[1]), float(target[2]), float(target[3]))
    return Waypoint(t, space, blend, dwell, gripper)


def parse_program(waypoints: object, loop: object = 1) -> Program:
    """A :class:`Program` from waypoints (records, messages or mappings) and a run count.

    Args:
        waypoints: a sequence of waypoints.
        loop: runs of the program; 0 is taken as 1 (the action's "once").

    Returns:
        The program, every value checked for type and range (not yet for reach).

    Raises:
        InvalidMoveError: an empty program, too many waypoints, or a bad value.
    """
    if isinstance(waypoints, (str, bytes, dict)) or not hasattr(waypoints, "__len__"):
        msg = f"a program's waypoints must be a list, got {type(waypoints).__name__}"
        raise InvalidMoveError(msg)
    items: Sequence[object] = waypoints  # type: ignore[assignment]
    if len(items) == 0:
        msg = "empty program: give at least one waypoint"
        raise InvalidMoveError(msg)
    if len(items) > MAX_WAYPOINTS:
        msg = f"program of {len(items)} waypoints: at most {MAX_WAYPOINTS} are allowed"
        raise InvalidMoveError(msg)
    runs = _number(loop, "loop", "runs")
    if not (float(runs).is_integer() and 0 <= runs <= MAX_LOOP):
        msg = f"loop {loop!r} must be a whole number in [0, {MAX_LOOP}]"
        raise InvalidMoveError(msg)
    return Program(tuple(_waypoint(i, w) for i, w in enumerate(items)), max(1, int(runs)))


def load_program(path: str | Path, loop: int | None = None) -> Program:
    """Read a program from a YAML file (see the module docstring).

    Args:
        path: the file.
        loop: runs; None = the file's ``loop`` (default 1).

    Raises:
        InvalidMoveError: an unreadable file or a bad program.
    """
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as err:
        msg = f"cannot read program {str(path)!r}: {err}"
        raise InvalidMoveError(msg) from None
    if isinstance(data, list):
        data = {"waypoints": data}
    if not isinstance(data, dict) or "waypoints" not in data:
        msg = f"program {str(path)!r}: expected a mapping with 'waypoints' (a list)"
        raise InvalidMoveError(msg)
    unknown = sorted(set(map(str, data)) - {"waypoints", "loop"})
    if unknown:
        msg = f"program {str(path)!r}: unknown key(s) {', '.join(unknown)}"
        raise InvalidMoveError(msg)
    runs = data.get("loop", 1) if loop is None else loop
    return parse_program(data["waypoints"], runs)


def waypoint_poses(
    kin: Kinematics, lim: Limits, program: Program, start_x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """The pose (m, rad) and joints (rad) of every waypoint, each checked for reach.

    Args:
        kin: the kinematics.
        lim: the limits, workspace fields resolved.
        program: the program.
        start_x: the current pose (m, rad), the forward model's first guess.

    Returns:
        ``(X, Q)``, (M, 4) each.

    Raises:
        OutOfWorkspaceError: a waypoint outside the cube, the theta range, the reach or a
            joint's range (the message names its index).
    """
    n = len(program.waypoints)
    X = np.empty((n, 4))
    Q = np.empty((n, 4))
    guess = np.asarray(start_x, dtype=np.float64)
    for i, w in enumerate(program.waypoints):
        where = f"waypoint {i}"
        target = np.asarray(w.target, dtype=np.float64)
        try:
            if w.space == Space.CARTESIAN:
                _check_in_cube(target, lim, where)
                q = np.asarray(kin.inverse(target), dtype=np.float64)
                x = target
            else:
                _check_joint_range(target, lim, where)
                q = target
                x = np.asarray(kin.forward(target, guess), dtype=np.float64)
                _check_in_cube(x, lim, f"{where} (joint target) pose")
        except H4KinematicsError as err:
            msg = f"{where} target {_fmt_pose(target)} is unreachable: {err}"
            raise OutOfWorkspaceError(msg) from None
        _check_joint_range(q, lim, where)
        X[i] = x
        Q[i] = q
        guess = x
    return X, Q


def validate_program(
    kin: Kinematics, lim: Limits, program: Program, start_x: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Check reach and blends of every waypoint; the poses and joints of the waypoints.

    Segments are measured as path length: ``|dxyz|`` with theta weighed by the geometry's
    characteristic length (m). A blend may not exceed half of either adjacent segment (the
    one from the previous waypoint, or from the start pose for waypoint 0, and the next).

    Args:
        kin: the kinematics.
        lim: the limits, workspace fields resolved.
        program: the program (see :func:`parse_program`).
        start_x: the current pose (m, rad).

    Returns:
        ``(X, Q)`` of :func:`waypoint_poses`.

    Raises:
        OutOfWorkspaceError: an unreachable waypoint.
        InvalidMoveError: a blend too wide.
    """
    X, Q = waypoint_poses(kin, lim, program, start_x)
    lc = float(kin.geometry.characteristic_length)
    weights = np.array([1.0, 1.0, 1.0, lc])
    # The program runs from the start pose, and again from its last waypoint when looped.
    prev_points = [np.asarray(start_x, dtype=np.float64), *X[:-1]]
    for i, w in enumerate(program.waypoints):
        if w.blend <= 0.0 or w.stops:
            continue
        before = float(np.linalg.norm((X[i] - prev_points[i]) * weights))
        if program.loop > 1 and i == 0:
            before = min(before, float(np.linalg.norm((X[0] - X[-1]) * weights)))
        after = (
            float(np.linalg.norm((X[i + 1] - X[i]) * weights))
            if i + 1 < len(X)
            else (float(np.linalg.norm((X[0] - X[i]) * weights)) if program.loop > 1 else 0.0)
        )
        if i + 1 == len(X) and program.loop <= 1:
            msg = (
                f"waypoint {i}: blend {w.blend * 1e3:.1f} mm at the last waypoint, where the "
                "program stops: give 0"
            )
            raise InvalidMoveError(msg)
        shortest = min(before, after)
        if w.blend > 0.5 * shortest + 1e-12:
            side = "previous" if before <= after else "next"
            msg = (
                f"waypoint {i}: blend {w.blend * 1e3:.1f} mm is wider than half of the "
                f"{side} segment ({shortest * 1e3:.1f} mm long): at most "
                f"{shortest * 0.5e3:.1f} mm"
            )
            raise InvalidMoveError(msg)
    return X, Q
