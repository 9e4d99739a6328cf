"""The MarkerArray of one state: frame, stamp, the design's lengths, the ghost, the path."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import Marker, MarkerArray

from h4_control.ros.robot_markers import (
    BASE_FRAME,
    GHOST_ALPHA,
    NACELLE_ID,
    RobotMarkers,
    cube_edges,
)
from h4_interfaces.msg import ControllerState
from h4_kinematics import H4Geometry, H4Kinematics

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


@pytest.fixture(scope="module")
def kin() -> H4Kinematics:
    return H4Kinematics(H4Geometry.from_yaml(CONFIG))


def state_at(kin, x, x_desired, mode=ControllerState.MODE_MOVING, sec=12, nanosec=345):
    s = ControllerState()
    s.stamp.sec, s.stamp.nanosec = sec, nanosec
    s.mode = mode
    s.q = kin.inverse(x).tolist()
    s.x = [float(v) + 1e-5 for v in x]  # the controller's FK, a little off: only a hint
    s.q_desired = kin.inverse(x_desired).tolist()
    s.x_desired = list(map(float, x_desired))
    return s


def by_key(array):
    return {(m.ns, m.id): m for m in array.markers}


def pairs(marker):
    p = np.array([[v.x, v.y, v.z] for v in marker.points])
    return p.reshape(-1, 2, 3)


def test_markers_draw_the_measured_robot_in_the_base_frame(kin):
    x = np.array([0.05, -0.03, -0.45, 0.3])
    xd = np.array([0.06, -0.03, -0.44, 0.3])
    array = RobotMarkers(kin).build(state_at(kin, x, xd))
    markers = by_key(array)
    assert {m.header.frame_id for m in array.markers} == {BASE_FRAME}
    assert {(m.header.stamp.sec, m.header.stamp.nanosec) for m in array.markers} == {(12, 345)}
    nacelle = markers['robot', NACELLE_ID].pose.position
    np.testing.assert_allclose([nacelle.x, nacelle.y, nacelle.z], x[:3], atol=1e-9)
    ghost = markers['ghost', NACELLE_ID]
    np.testing.assert_allclose([ghost.pose.position.x, ghost.pose.position.z], xd[[0, 2]])
    assert ghost.color.a == pytest.approx(GHOST_ALPHA)
    g = kin.geometry
    arms = pairs(markers['robot', 1])
    rods = pairs(markers['robot', 2])
    np.testing.assert_allclose(
        np.linalg.norm(arms[:, 1] - arms[:, 0], axis=1), g.arm_length, atol=1e-6
    )
    np.testing.assert_allclose(
        np.linalg.norm(rods[:, 1] - rods[:, 0], axis=1), g.forearm_length, atol=1e-6
    )
    links = sum(len(markers['robot', k].points) for k in range(6))
    assert len(markers['ghost', 0].points) == links  # every link, in one faint list
    assert [m.ns for m in array.markers].count('ghost') == 2  # the links, the nacelle
    cube = pairs(markers['workspace', 0])
    assert cube.shape == (12, 2, 3)
    np.testing.assert_allclose(
        np.linalg.norm(cube[:, 1] - cube[:, 0], axis=1), 2 * g.cube_half_size
    )


def test_the_path_is_the_current_moves(kin):
    builder = RobotMarkers(kin)
    a = np.array([0.0, 0.0, -0.4, 0.0])
    b = np.array([0.1, 0.0, -0.4, 0.0])
    hold = builder.build(state_at(kin, a, a, mode=ControllerState.MODE_HOLDING))
    assert by_key(hold)['path', 0].action == Marker.DELETE
    for s in np.linspace(0.0, 1.0, 101):
        xd = a + s * (b - a)
        array = builder.build(state_at(kin, a, xd))
    path = np.array([[p.x, p.y, p.z] for p in by_key(array)['path', 0].points])
    assert by_key(array)['path', 0].action == Marker.ADD
    assert len(path) == 101  # 1 mm apart, above the drawing step
    np.testing.assert_allclose(path[[0, -1]], [a[:3], b[:3]], atol=1e-12)
    builder.build(state_at(kin, b, b, mode=ControllerState.MODE_HOLDING))
    assert len(builder.path.points) == 101  # kept after the move
    builder.build(state_at(kin, b, b + np.array([0.0, 0.001, 0.0, 0.0])))  # the next move
    assert len(builder.path.points) == 1


def test_cube_edges_are_twelve_of_the_full_length():
    edges = cube_edges(np.array([0.0, 0.0, -0.4]), 0.15)
    lengths = np.linalg.norm(edges[:, 1] - edges[:, 0], axis=1)
    np.testing.assert_allclose(lengths, 0.3)
    assert len({tuple(np.round(p, 9)) for p in edges.reshape(-1, 3)}) == 8


@pytest.mark.parametrize("mode", [ControllerState.MODE_HOLDING, ControllerState.MODE_MOVING])
def test_the_cdr_bytes_are_the_message(kin, mode):
    a, b = RobotMarkers(kin), RobotMarkers(kin)
    x = np.array([0.05, -0.03, -0.45, 0.3])
    for k in range(5):  # a path of several points when moving
        xd = x + np.array([0.002 * k, 0.0, 0.0, 0.0])
        s = state_at(kin, x, xd, mode=mode, sec=1_700_000_123, nanosec=987_654_321)
        raw, message = a.encode(s), b.build(s)
        assert len(raw) == len(serialize_message(message))  # the same layout (padding aside)
        reference = deserialize_message(serialize_message(message), MarkerArray)  # float32s
        assert deserialize_message(raw, MarkerArray) == reference


def test_a_state_without_measurement_or_desired_pose_draws_no_error(kin):
    """Before the drive's first counts (q NaN) nothing is drawn; before enable, no ghost."""
    x = np.array([0.0, 0.0, -0.4, 0.0])
    s = state_at(kin, x, x)
    builder = RobotMarkers(kin)
    assert builder.drawable(s)
    s.q_desired = [float("nan")] * 4
    s.x_desired = [float("nan")] * 4
    spaces = {m.ns for m in builder.build(s).markers}
    assert "robot" in spaces
    assert "ghost" not in spaces
    s.q = [float("nan")] * 4
    assert not builder.drawable(s)
