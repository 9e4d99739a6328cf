"""The robot as a ``visualization_msgs/MarkerArray``: the skeleton, its ghost, the cube, the path.

Pure conversion (no rclpy): :class:`RobotMarkers` turns one ControllerState into the markers
the ``markers`` node publishes on ``/h4/robot_markers``, every point from
:func:`h4_kinematics.skeleton.skeleton` (frame ``h4_base``: the controller's base frame, z up,
metres). Namespaces: ``robot`` (measured q, the nacelle from the forward model), ``ghost``
(the desired pose, faint), ``workspace`` (the specified cube) and ``path`` (the desired
nacelle positions since the current move began).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray  # type: ignore[import-untyped]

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


def _color(rgb: tuple[float, float, float], alpha: float) -> ColorRGBA:
    return ColorRGBA(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha)


def _points(array: FloatArray) -> list[Point]:
    return [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in array.reshape(-1, 3)]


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
    """Builds the MarkerArray of one ControllerState.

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
        self._cube = _points(cube_edges(np.asarray(g.center), g.cube_half_size))

    def measured(self, state: ControllerState) -> Skeleton:
        """The skeleton of the measured q, the nacelle from the forward model (hint: ``x``)."""
        q = np.asarray(state.q, dtype=np.float64)
        x = np.asarray(state.x, dtype=np.float64)
        try:
            return skeleton_of_joints(self.kin, q, x if np.all(np.isfinite(x)) else None)
        except H4KinematicsError:
            self.forward_failures += 1
            return skeleton(self.kin.geometry, q, x)

    def build(self, state: ControllerState) -> MarkerArray:
        """The markers of ``state``, stamped with its stamp."""
        self.path.add(int(state.mode), np.asarray(state.x_desired))
        header = Header(
            stamp=Time(sec=state.stamp.sec, nanosec=state.stamp.nanosec), frame_id=self.frame_id
        )
        markers = self._skeleton_markers(header, 'robot', self.measured(state), 1.0)
        ghost = skeleton(self.kin.geometry, state.q_desired, state.x_desired)
        markers += self._skeleton_markers(header, 'ghost', ghost, GHOST_ALPHA)
        cube = self._marker(header, 'workspace', 0, Marker.LINE_LIST, 0.002)
        cube.color = _color((0.3, 0.7, 0.3), 0.6)
        cube.points = self._cube
        markers.append(cube)
        path = self._marker(header, 'path', 0, Marker.LINE_STRIP, 0.003)
        path.color = _color((0.8, 0.2, 0.8), 0.9)
        path.points = [Point(x=p[0], y=p[1], z=p[2]) for p in self.path.points]
        if len(path.points) < 2:
            path.action = Marker.DELETE  # no move yet: nothing to draw
        markers.append(path)
        return MarkerArray(markers=markers)

    def _marker(self, header: Header, ns: str, mid: int, kind: int, width: float) -> Marker:
        m = Marker(header=header, ns=ns, id=mid, type=kind, action=Marker.ADD)
        m.pose.orientation.w = 1.0
        m.scale.x = m.scale.y = m.scale.z = width
        m.frame_locked = False
        return m

    def _skeleton_markers(self, header: Header, ns: str, s: Skeleton, alpha: float) -> list[Marker]:
        out = []
        for name, segs in segments(s).items():
            rgb, width = _STYLE[name]
            m = self._marker(header, ns, _GROUP_IDS[name], Marker.LINE_LIST, width)
            m.color = _color(rgb, alpha)
            m.points = _points(segs)
            out.append(m)
        joints = np.concatenate(
            [s.motors, s.elbows, s.forearm_ends[:, 1], s.bar, s.tool[1:]], axis=0
        )
        spheres = self._marker(header, ns, JOINTS_ID, Marker.SPHERE_LIST, 0.02)
        spheres.color = _color((0.2, 0.2, 0.25), alpha)
        spheres.points = _points(joints)
        out.append(spheres)
        nacelle = self._marker(header, ns, NACELLE_ID, Marker.SPHERE, 0.035)
        nacelle.color = _color((0.95, 0.55, 0.1), alpha)
        d = s.nacelle
        nacelle.pose.position = Point(x=float(d[0]), y=float(d[1]), z=float(d[2]))
        half = 0.5 * float(d[3])
        nacelle.pose.orientation.z = float(np.sin(half))
        nacelle.pose.orientation.w = float(np.cos(half))
        out.append(nacelle)
        return out
