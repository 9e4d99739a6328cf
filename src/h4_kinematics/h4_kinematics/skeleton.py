"""Every joint of the robot for a q: the one statement each picture of the H4 is drawn from.

:func:`skeleton` gives the points of every joint for q and the nacelle pose;
:func:`skeleton_of_joints` takes the pose from the forward model of q. The markers, the
panel's views and the movie of ``h4 analyze --movie`` all draw them:
``doc/kinematics.md`` (The skeleton).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .tool import nacelle_to_tool

if TYPE_CHECKING:
    from .geometry import H4Geometry
    from .kinematics import H4Kinematics
    from .types import FloatArray, Pose, Vec3, Vec3x4

__all__ = [
    "ROD_HALF_SPACING",
    "TOOL_DROP",
    "TOOL_RADIUS",
    "Skeleton",
    "segments",
    "skeleton",
    "skeleton_of_joints",
]

ROD_HALF_SPACING = 0.025
"""Half the spacing of a forearm parallelogram's two rods, along the motor axis (m); drawing
only: the kinematics depend on neither rod."""
TOOL_DROP = 0.040
"""Tool point below the nacelle point D (m), drawing only."""
TOOL_RADIUS = 0.025
"""Radius of the tool's angle mark (m): the 25 mm tool of ``workspace.characteristic_length``."""


class Skeleton(NamedTuple):
    """The robot's points for one q, base frame (m), chains 1..4 in order.

    Attributes:
        base: (4, 3) corners of the base plate, the motor points in drawing order.
        motors: (4, 3) motor points P_i.
        elbows: (4, 3) arm ends (elbow centres) B_i.
        forearm_ends: (4, 2, 3) each forearm from ``B_i`` to ``A_i``.
        rods: (4, 2, 2, 3) the two rods of each parallelogram, ends at ``B_i +- w u_i`` and
            ``A_i +- w u_i`` (w = :data:`ROD_HALF_SPACING`): parallel, both of length L.
        nacelle: (4,) pose ``[x, y, z, theta]`` (m, rad); ``nacelle[:3]`` is D.
        bar: (2, 3) the central bar's joints C_1, C_2 (``D + Rz(theta) d_j``).
        lateral: (4, 2, 3) each lateral part's link from its bar joint C_j to ``A_i``.
        tool: (2, 3) tool axis, from D to the tool point :data:`TOOL_DROP` below it.
        tool_mark: (2, 3) from the tool point along the tool angle, :data:`TOOL_RADIUS` long.
        tool_angle: tool angle ``gear_ratio * theta`` (rad).
    """

    base: Vec3x4
    motors: Vec3x4
    elbows: Vec3x4
    forearm_ends: FloatArray
    rods: FloatArray
    nacelle: Pose
    bar: FloatArray
    lateral: FloatArray
    tool: FloatArray
    tool_mark: FloatArray
    tool_angle: float


class _Constants(NamedTuple):
    motors: Vec3x4
    directions: Vec3x4  # arm directions at q = 0
    rods: FloatArray  # (4, 1, 3) rod half spacing along each motor axis
    bar_joints: FloatArray  # (2, 3) d_j
    chain_bar: np.ndarray  # (4,) bar joint of each chain
    attachments: Vec3x4  # c_i
    base: Vec3x4  # the base plate's outline


@functools.lru_cache(maxsize=8)
def _constants(geometry: H4Geometry) -> _Constants:
    """The design's arrays a skeleton is made of, once per design (it is frozen)."""
    motors = np.array(geometry.motor_points, dtype=np.float64)
    c = motors.mean(axis=0)
    order = np.argsort(np.arctan2(motors[:, 1] - c[1], motors[:, 0] - c[0]))
    k = _Constants(
        motors=motors,
        directions=np.array(geometry.arm_directions),
        rods=ROD_HALF_SPACING * np.asarray(geometry.motor_axes)[:, None, :],
        bar_joints=np.array(geometry.bar_joints, dtype=np.float64),
        chain_bar=np.array(geometry.chain_bar),
        attachments=np.array(geometry.attachments, dtype=np.float64),
        base=motors[order],
    )
    for array in k:
        array.setflags(write=False)  # shared by every skeleton of the design
    return k


def skeleton(
    geometry: H4Geometry, q: Sequence[float] | FloatArray, x: Sequence[float] | Pose
) -> Skeleton:
    """The robot's points for joint angles q and the nacelle pose x they give.

    Elbow ``B_i = P_i + l (cos q_i (cos a_i, sin a_i, 0) + sin q_i (0, 0, -1))``, bar joints
    ``C_j = D + Rz(theta) d_j``, forearm ends ``A_i = C_j + c_i`` (DESIGN.md section 4). x
    must be the forward model of q for the forearms to have their length L.

    Args:
        geometry: the robot design.
        q: (4,) joint angles (rad).
        x: (4,) nacelle pose ``[x, y, z, theta]`` (m, rad).

    Returns:
        The points (see :class:`Skeleton`).
    """
    k = _constants(geometry)
    qq = np.asarray(q, dtype=np.float64)
    xx = np.array(x, dtype=np.float64)
    elbows = k.motors + geometry.arm_length * k.directions * np.cos(qq)[:, None]
    elbows[:, 2] -= geometry.arm_length * np.sin(qq)
    d_point: Vec3 = xx[:3]
    ct, st = math.cos(xx[3]), math.sin(xx[3])
    rot = np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])
    bar = d_point + k.bar_joints @ rot.T
    joints = bar[k.chain_bar]
    ends = joints + k.attachments
    forearm_ends = np.stack([elbows, ends], axis=1)
    rods = np.stack([forearm_ends + k.rods, forearm_ends - k.rods], axis=1)
    lateral = np.stack([joints, ends], axis=1)
    tool_point = d_point.copy()
    tool_point[2] -= TOOL_DROP
    angle = float(nacelle_to_tool(float(xx[3]), geometry.gear_ratio))
    mark = tool_point.copy()
    mark[0] += TOOL_RADIUS * math.cos(angle)
    mark[1] += TOOL_RADIUS * math.sin(angle)
    return Skeleton(
        base=k.base,
        motors=k.motors,
        elbows=elbows,
        forearm_ends=forearm_ends,
        rods=rods,
        nacelle=xx,
        bar=bar,
        lateral=lateral,
        tool=np.stack([d_point, tool_point]),
        tool_mark=np.stack([tool_point, mark]),
        tool_angle=angle,
    )


def skeleton_of_joints(
    kin: H4Kinematics, q: Sequence[float] | FloatArray, x0: Sequence[float] | Pose | None = None
) -> Skeleton:
    """The robot's points for joint angles q, the nacelle pose from the forward model.

    Args:
        kin: the kinematic models of the design.
        q: (4,) joint angles (rad).
        x0: (4,) start of the forward model's Newton recurrence (m, rad), e.g. the previous
            pose or the controller's own ``x``; None: the working assembly mode.

    Returns:
        The points (see :class:`Skeleton`).

    Raises:
        ForwardConvergenceError, UnreachablePose, SingularPose: as
            :meth:`~h4_kinematics.H4Kinematics.forward`.

    Examples:
        >>> from pathlib import Path
        >>> from h4_kinematics import H4Geometry, H4Kinematics
        >>> path = Path(__file__).resolve().parents[3] / "config" / "h4.yaml"
        >>> kin = H4Kinematics(H4Geometry.from_yaml(path))
        >>> s = skeleton_of_joints(kin, kin.inverse([0.0, 0.0, -0.4, 0.2]))
        >>> [round(float(v), 9) + 0.0 for v in s.nacelle]
        [0.0, 0.0, -0.4, 0.2]
        >>> round(float(s.tool_angle), 9)
        0.8
        >>> round(float(np.linalg.norm(s.forearm_ends[0, 1] - s.forearm_ends[0, 0])), 9)
        0.48
    """
    return skeleton(kin.geometry, q, kin.forward(q, x0))


def segments(s: Skeleton) -> dict[str, FloatArray]:
    """The skeleton as named groups of line segments, each (K, 2, 3) (m), for drawing.

    Groups: ``base`` (the plate's outline), ``arms`` (P_i to B_i), ``rods`` (both rods of the
    four parallelograms), ``bar`` (C_1 to C_2), ``lateral`` (C_j to A_i), ``tool`` (axis and
    angle mark).
    """
    base = np.stack([s.base, np.roll(s.base, -1, axis=0)], axis=1)
    return {
        "base": base,
        "arms": np.stack([s.motors, s.elbows], axis=1),
        "rods": s.rods.reshape(8, 2, 3),
        "bar": s.bar[None],
        "lateral": s.lateral,
        "tool": np.stack([s.tool, s.tool_mark]),
    }
