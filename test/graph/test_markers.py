"""The markers node on the live graph: rate, frame, and the robot drawn where the FK puts it."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from test_controller import END, SERVICES, START, move, start_graph, wait_for_samples, wait_mode
from visualization_msgs.msg import MarkerArray

from h4_control.ros.robot_markers import BASE_FRAME, NACELLE_ID
from h4_interfaces.msg import ControllerState
from h4_kinematics import H4Geometry, H4Kinematics

ROOT = Path(__file__).resolve().parents[2]


def stamp_ns(stamp) -> int:
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def take_all(sub) -> list[ControllerState]:
    out = []
    while (taken := sub.handle.take_message(sub.msg_type, False)) is not None:
        out.append(taken[0])
    return out


def nacelle(array: MarkerArray) -> np.ndarray:
    m = next(m for m in array.markers if m.ns == 'robot' and m.id == NACELLE_ID)
    return np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])


def test_markers_follow_the_robot_at_30_hz(graph):
    from std_srvs.srv import SetBool

    kin = H4Kinematics(H4Geometry.from_yaml(ROOT / 'config' / 'h4.yaml'))
    start_graph(graph)
    graph.start('h4_control', 'markers')
    graph.wait_for_services(SERVICES, timeout=30.0)
    wait_for_samples(graph)
    arrays = graph.collect(MarkerArray, '/h4/robot_markers', qos=100)
    states = graph.polled(ControllerState, '/h4/state', depth=5000)
    graph.spin_until(lambda: len(arrays) >= 3, 20.0, 'markers on /h4/robot_markers')

    # The rate over 2 s, on the wall clock of the test.
    arrays.clear()
    take_all(states)
    t0 = time.monotonic()
    graph.spin_until(lambda: time.monotonic() - t0 >= 2.0, 5.0, '2 s of markers')
    rate = len(arrays) / (time.monotonic() - t0)
    assert rate >= 25.0, f'{rate:.1f} marker arrays a second'
    assert {m.header.frame_id for a in arrays for m in a.markers} == {BASE_FRAME}

    # Each array drawn from a state of the same stamp: the nacelle is the FK of its q.
    by_stamp = {stamp_ns(s.stamp): s for s in take_all(states)}
    matched = 0
    for a in arrays:
        s = by_stamp.get(stamp_ns(a.markers[0].header.stamp))
        if s is None:
            continue
        matched += 1
        x = kin.forward(np.asarray(s.q), np.asarray(s.x))
        assert np.max(np.abs(nacelle(a) - x[:3])) <= 1e-4
    assert matched >= len(arrays) // 2, f'{matched} of {len(arrays)} stamps found in /h4/state'

    # A move: the drawn nacelle goes with it, and the path of the move appears.
    assert graph.call(SetBool, '/h4/enable', SetBool.Request(data=True)).success
    assert move(graph, START).accepted
    wait_mode(graph, (ControllerState.MODE_HOLDING,), timeout=15.0)
    before = nacelle(arrays[-1])
    assert move(graph, END, duration=1.0).accepted  # the path is drawn at the frame rate
    wait_mode(graph, (ControllerState.MODE_HOLDING,), timeout=15.0)
    n = len(arrays)
    graph.spin_until(lambda: len(arrays) >= n + 3, 5.0, 'markers after the move')
    after = nacelle(arrays[-1])
    np.testing.assert_allclose(before, START[:3], atol=2e-3)
    np.testing.assert_allclose(after, END[:3], atol=2e-3)
    path = next(m for m in arrays[-1].markers if m.ns == 'path')
    points = np.array([[p.x, p.y, p.z] for p in path.points])
    assert len(points) >= 20
    np.testing.assert_allclose(points[-1], END[:3], atol=2e-3)
