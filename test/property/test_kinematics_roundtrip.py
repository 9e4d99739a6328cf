"""Property tests of h4_kinematics over the specified cube and theta range."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from h4_kinematics import H4Geometry, H4Kinematics

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"
KIN = H4Kinematics(H4Geometry.from_yaml(CONFIG))
G = KIN.geometry
H = G.cube_half_size

unit = st.floats(-1.0, 1.0, allow_nan=False)


@st.composite
def cube_poses(draw):
    """A pose in the 300 mm cube with |theta| <= 45 deg (m, rad)."""
    u = draw(arrays(np.float64, 4, elements=unit))
    return np.array([*(G.center + H * u[:3]), G.theta_limit * u[3]])


def wrapped(d):
    d = np.array(d, dtype=float)
    d[..., 3] = np.angle(np.exp(1j * d[..., 3]))
    return d


@settings(max_examples=150, deadline=None)
@given(cube_poses())
def test_forward_of_inverse_is_identity(x):
    q = KIN.inverse(x)
    xf = KIN.forward(q, G.center_pose)
    assert np.max(np.abs(xf[:3] - x[:3])) < 1e-9
    assert abs(xf[3] - x[3]) < 1e-9


@settings(max_examples=100, deadline=None)
@given(cube_poses(), arrays(np.float64, 4, elements=st.floats(-1e-3, 1e-3)))
def test_forward_from_a_nearby_previous_pose(x, dx):
    q = KIN.inverse(x)
    res = KIN.forward_newton(q, x + dx)
    assert np.max(np.abs(res.x - x)) < 1e-9
    assert res.iterations <= 4


@settings(max_examples=150, deadline=None)
@given(arrays(np.float64, (8, 4), elements=unit))
def test_both_ik_forms_equal(u):
    X = np.column_stack([G.center + H * u[:, :3], G.theta_limit * u[:, 3]])
    Qa, oka = KIN.inverse_batch(X, form="atan2")
    Qt, okt = KIN.inverse_batch(X, form="tan_half")
    assert oka.all()
    assert okt.all()
    assert np.max(np.abs(Qa - Qt)) < 1e-10


@settings(max_examples=100, deadline=None)
@given(cube_poses(), arrays(np.float64, 4, elements=unit))
def test_jacobians_against_finite_differences(x, direction):
    xd = direction / max(np.linalg.norm(direction), 1e-3)
    h = 1e-6
    qd = (KIN.inverse(x + h * xd) - KIN.inverse(x - h * xd)) / (2 * h)
    Jx, Jq = KIN.jacobians(x)
    assert np.allclose(Jx @ xd, Jq @ qd, atol=1e-8)
    J = KIN.jacobian(x)
    assert np.allclose(J @ qd, xd, atol=1e-7)


@settings(max_examples=60, deadline=None)
@given(cube_poses())
def test_forward_all_contains_the_newton_solution(x):
    q = KIN.inverse(x)
    newton = KIN.forward(q, G.center_pose)
    modes = KIN.forward_all(q)
    assert np.min(np.max(np.abs(wrapped(modes - newton)), axis=1)) < 1e-9


@settings(max_examples=100, deadline=None)
@given(cube_poses())
def test_condition_bounded_and_batch_equals_single(x):
    c = KIN.condition(x)
    assert 1.0 <= c <= G.condition_limit
    Q, ok = KIN.inverse_batch(x[None])
    assert ok[0]
    assert np.max(np.abs(Q[0] - KIN.inverse(x))) < 1e-13


@settings(max_examples=100, deadline=None)
@given(cube_poses(), arrays(np.float64, 4, elements=st.floats(-5.0, 5.0)))
def test_velocity_maps_round_trip(x, qd):
    xd = KIN.joint_to_cartesian_velocity(x, qd)
    assert np.allclose(KIN.cartesian_to_joint_velocity(x, xd), qd, atol=1e-9)
