"""The robot as a ``visualization_msgs/MarkerArray``: the skeleton, its ghost, the cube, the path.

Pure conversion (no rclpy): :class:`RobotMarkers` turns one ControllerState into the markers
the ``markers`` node publishes on ``/h4/robot_markers`` (as CDR bytes,
:mod:`h4_control.ros.marker_cdr`), every point from
:func:`h4_kinematics.skeleton.skeleton` (frame ``h4_base``: the controller's base frame, z up,
metres). Namespaces: ``robot`` (measured q, the nacelle from the forward model), ``ghost``
(the desired pose, one faint line list), ``workspace`` (the specified cube) and ``path`` (the
desired nacelle positions since the current move began, one per frame).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from h4_control.ros.marker_cdr import MarkerSpec, encode_markers
from h4_kinematics import H4KinematicsError
from h4_kinematics.skeleton import Skeleton, segments, skeleton, skeleton_of_joints

if TYPE_CHECKING:
    from h4_interfaces.msg import ControllerState
    from h4_kinematics import H4Kinematics
    from h4_kinematics.types import FloatArray

__all__ = ["BASE_FRAME", "MOVING_MODES", "PathTrace", "RobotMarkers", "cube_edges"]

BASE_FRAME = 'h4_base'
MOVING_MODES = (2, 5)  # ControllerState.MODE_MOVING, MODE_STOPPING: a move is running
PATH_STEP = 0.0005  # m, smallest distance between two points of the drawn path
PATH_POINTS = 5000  # most points kept of one move's path

# Colour (r, g, b) and line width (m) of each drawn group.
_STYLE: dict[str, tuple[tuple[float, float, float], float]] = {
    'base': ((0.45, 0.45, 0.5), 0.006),
    'arms': ((0.15, 0.35, 0.85), 0.014),
    'rods': ((0.6, 0.6, 0.65), 0.004),
    'bar': ((0.95, 0.55, 0.1), 0.012),
    'lateral': ((0.95, 0.55, 0.1), 0.008),
    'tool': ((0.85, 0.1, 0.1), 0.006),
}
_GROUP_IDS = {name: k for k, name in enumerate(_STYLE)}
JOINTS_ID = len(_STYLE)  # sphere list of every joint
NACELLE_ID = JOINTS_ID + 1  # sphere at the nacelle point D
GHOST_ALPHA = 0.25


def cube_edges(center: FloatArray, half: float) -> FloatArray:
    """The 12 edges of the cube of half edge ``half`` (m) at ``center`` (m), (12, 2, 3)."""
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
    edges = [
        (a, b)
        for a in range(8)
        for b in range(a + 1, 8)
        if np.count_nonzero(corners[a] != corners[b]) == 1
    ]
    pts = center + half * corners
    return np.array([[pts[a], pts[b]] for a, b in edges])


class PathTrace:
    """The desired nacelle positions of the current move, one every :data:`PATH_STEP`."""

    def __init__(self) -> None:
        self.points: list[tuple[float, float, float]] = []
        self._moving = False

    def add(self, mode: int, x_desired: FloatArray) -> None:
        """Take one state: a move that begins clears the path; a running move extends it."""
        moving = mode in MOVING_MODES
        if moving and not self._moving:
            self.points = []
        self._moving = moving
        if not moving:
            return
        p = (float(x_desired[0]), float(x_desired[1]), float(x_desired[2]))
        if self.points:
            last = self.points[-1]
            if sum((a - b) ** 2 for a, b in zip(p, last, strict=True)) < PATH_STEP**2:
                return
        if len(self.points) < PATH_POINTS:
            self.points.append(p)


class RobotMarkers:
    """Builds the markers of one ControllerState: as a MarkerArray, or as its CDR bytes.

    Args:
        kin: the kinematic models of the design.
        frame_id: frame of every marker.
    """

    def __init__(self, kin: H4Kinematics, frame_id: str = BASE_FRAME) -> None:
        self.kin = kin
        self.frame_id = frame_id
        self.path = PathTrace()
        self.forward_failures = 0
        g = kin.geometry
        self._cube = cube_edges(np.asarray(g.center), g.cube_half_size).reshape(-1, 3)

    @staticmethod
    def drawable(state: ControllerState) -> bool:
        """Whether ``state`` carries a measured q (not before the drive's first counts)."""
        return bool(np.all(np.isfinite(np.asarray(state.q, dtype=np.float64))))

    def measured(self, state: ControllerState) -> Skeleton:
        """The skeleton of the measured q, the nacelle from the forward model (hint: ``x``)."""
        q = np.asarray(state.q, dtype=np.float64)
        x = np.asarray(state.x, dtype=np.float64)
        try:
            return skeleton_of_joints(self.kin, q, x if np.all(np.isfinite(x)) else None)
        except H4KinematicsError:
            self.forward_failures += 1
            return skeleton(self.kin.geometry, q, x)

    def specs(self, state: ControllerState) -> list[MarkerSpec]:
        """The markers of ``state``: robot, ghost, workspace cube, path (takes the state)."""
        self.path.add(int(state.mode), np.asarray(state.x_desired))
        markers = _skeleton_specs('robot', self.measured(state), 1.0)
        desired = np.concatenate((state.q_desired, state.x_desired))
        if np.all(np.isfinite(desired)):  # no desired pose yet (not enabled): no ghost
            ghost = skeleton(self.kin.geometry, state.q_desired, state.x_desired)
            markers += _skeleton_specs('ghost', ghost, GHOST_ALPHA)
        markers.append(
            MarkerSpec(
                'workspace', 0, Marker.LINE_LIST, Marker.ADD, _IDENTITY, (0.002,) * 3,
                (0.3, 0.7, 0.3, 0.6), self._cube,
            )
        )  # fmt: skip
        path = np.array(self.path.points, dtype=np.float64).reshape(-1, 3)
        drawn = len(path) >= 2  # no move yet: nothing to draw
        markers.append(
            MarkerSpec(
                'path', 0, Marker.LINE_STRIP, Marker.ADD if drawn else Marker.DELETE,
                _IDENTITY, (0.003,) * 3, (0.8, 0.2, 0.8, 0.9), path if drawn else _NO_POINTS,
            )
        )  # fmt: skip
        return markers

    def encode(self, state: ControllerState) -> bytes:
        """The serialized MarkerArray of ``state``, stamped with its stamp."""
        return encode_markers(
            self.specs(state), state.stamp.sec, state.stamp.nanosec, self.frame_id
        )

    def build(self, state: ControllerState) -> MarkerArray:
        """The MarkerArray of ``state``, stamped with its stamp (the message objects)."""
        header = Header(
            stamp=Time(sec=state.stamp.sec, nanosec=state.stamp.nanosec), frame_id=self.frame_id
        )
        return MarkerArray(markers=[_message(header, m) for m in self.specs(state)])


_IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)
_NO_POINTS = np.zeros((0, 3))


def _skeleton_specs(ns: str, s: Skeleton, alpha: float) -> list[MarkerSpec]:
    """The links (a line list per group), joints and nacelle; a ghost (alpha < 1): one list."""
    out = []
    groups = segments(s)
    if alpha < 1.0:
        every = np.concatenate([v.reshape(-1, 3) for v in groups.values()])
        out.append(
            MarkerSpec(
                ns, 0, Marker.LINE_LIST, Marker.ADD, _IDENTITY, (0.01,) * 3,
                (0.13, 0.67, 0.53, alpha), every,
            )
        )  # fmt: skip
    else:
        for name, segs in groups.items():
            rgb, width = _STYLE[name]
            out.append(
                MarkerSpec(
                    ns, _GROUP_IDS[name], Marker.LINE_LIST, Marker.ADD, _IDENTITY,
                    (width,) * 3, (*rgb, alpha), segs.reshape(-1, 3),
                )
            )  # fmt: skip
        joints = np.concatenate([s.motors, s.elbows, s.forearm_ends[:, 1], s.bar, s.tool[1:]])
        out.append(
            MarkerSpec(
                ns, JOINTS_ID, Marker.SPHERE_LIST, Marker.ADD, _IDENTITY, (0.02,) * 3,
                (0.2, 0.2, 0.25, alpha), joints,
            )
        )  # fmt: skip
    d = s.nacelle
    half = 0.5 * float(d[3])
    pose = (float(d[0]), float(d[1]), float(d[2]), 0.0, 0.0, math.sin(half), math.cos(half))
    out.append(
        MarkerSpec(
            ns, NACELLE_ID, Marker.SPHERE, Marker.ADD, pose, (0.035,) * 3,
            (0.95, 0.55, 0.1, alpha), _NO_POINTS,
        )
    )  # fmt: skip
    return out


def _message(header: Header, spec: MarkerSpec) -> Marker:
    """The Marker message of ``spec``."""
    m = Marker(header=header, ns=spec.ns, id=spec.id, type=spec.type, action=spec.action)
    p = spec.pose
    m.pose.position = Point(x=p[0], y=p[1], z=p[2])
    m.pose.orientation.x, m.pose.orientation.y = p[3], p[4]
    m.pose.orientation.z, m.pose.orientation.w = p[5], p[6]
    m.scale.x, m.scale.y, m.scale.z = spec.scale
    m.color = ColorRGBA(r=spec.color[0], g=spec.color[1], b=spec.color[2], a=spec.color[3])
    m.points = [Point(x=float(v[0]), y=float(v[1]), z=float(v[2])) for v in spec.points]
    return m
