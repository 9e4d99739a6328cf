"""Tests of Jx, Jq and J = Jx^-1 Jq (paper equation 2), velocity maps and conditioning."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from h4_kinematics import H4Geometry, H4Kinematics, SingularPose, UnreachablePose
from h4_kinematics.jacobian import jacobians_batch, scaled_condition, solve4

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"
POSES = [
    [0.0, 0.0, -0.4, 0.0],
    [0.025, 0.075, -0.5, 0.349],
    [-0.15, 0.15, -0.55, 0.785],
    [0.14, -0.12, -0.26, -0.7],
]


@pytest.fixture(scope="module")
def kin() -> H4Kinematics:
    return H4Kinematics(H4Geometry.from_yaml(CONFIG))


def boundary_pose(kin, direction):
    """A pose just inside the workspace boundary along a ray from the centre."""
    c = kin.geometry.center_pose
    lo, hi = 0.0, 2.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        _, ok = kin.inverse_batch((c + mid * np.asarray(direction))[None])
        lo, hi = (mid, hi) if ok[0] else (lo, mid)
    return c + lo * np.asarray(direction)


@pytest.mark.parametrize("x", POSES)
def test_equation_2_against_finite_differences(kin, x):
    x = np.array(x)
    rng = np.random.default_rng(1)
    xd = rng.normal(size=4)
    h = 1e-6
    qd = (kin.inverse(x + h * xd) - kin.inverse(x - h * xd)) / (2 * h)
    Jx, Jq = kin.jacobians(x)
    assert np.allclose(Jx @ xd, Jq @ qd, atol=1e-8)


@pytest.mark.parametrize("x", POSES)
def test_jacobian_is_the_derivative_of_the_forward_model(kin, x):
    x = np.array(x)
    q = kin.inverse(x)
    J = kin.jacobian(x)
    h = 1e-6
    fd = np.empty((4, 4))
    for k in range(4):
        dq = np.zeros(4)
        dq[k] = h
        fd[:, k] = (kin.forward(q + dq, x) - kin.forward(q - dq, x)) / (2 * h)
    assert np.allclose(J, fd, atol=1e-7)


def test_rows_follow_the_paper(kin):
    g = kin.geometry
    x = np.array(POSES[1])
    q = kin.inverse(x)
    Jx, Jq = kin.jacobians(x, q)
    A = kin.attachment_points(x)
    B = kin.elbows(q)
    c, s = np.cos(x[3]), np.sin(x[3])
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    DC1, DC2 = Rz @ g.bar_joints[0], Rz @ g.bar_joints[1]
    for i, DC in enumerate([DC1, DC2, DC2, DC1]):
        AB = B[i] - A[i]
        assert np.allclose(Jx[i, :3], AB)
        assert np.isclose(Jx[i, 3], np.cross(DC, AB)[2])
        PB = B[i] - g.motor_points[i]
        assert np.isclose(Jq[i, i], np.cross(PB, AB) @ g.motor_axes[i])
    assert np.count_nonzero(Jq - np.diag(np.diag(Jq))) == 0


def test_batch_matches_single(kin):
    X = np.array(POSES)
    Q, _ = kin.inverse_batch(X)
    Jx_b, Jq_b = jacobians_batch(kin.geometry, X, Q)
    for k, x in enumerate(X):
        Jx, Jq = kin.jacobians(x)
        assert np.allclose(Jx, Jx_b[k], atol=1e-14)
        assert np.allclose(np.diag(Jq), Jq_b[k], atol=1e-14)


def test_velocity_maps_are_inverse(kin):
    x = np.array(POSES[2])
    q = kin.inverse(x)
    qd = np.array([1.0, -2.0, 0.5, 3.0])
    xd = kin.joint_to_cartesian_velocity(x, qd, q)
    assert np.allclose(xd, kin.jacobian(x, q) @ qd)
    assert np.allclose(kin.cartesian_to_joint_velocity(x, xd), qd, atol=1e-12)


def test_known_q_and_unchecked_path_agree(kin):
    x = np.array(POSES[3])
    q = kin.inverse(x)
    assert np.allclose(kin.jacobian(x), kin.jacobian(x, q, check=False))


def test_condition_scaling(kin):
    x = np.array(POSES[1])
    J = kin.jacobian(x)
    lc = kin.geometry.characteristic_length
    S = np.diag([1, 1, 1, lc])
    assert np.isclose(kin.condition(x), np.linalg.cond(S @ J))
    assert np.isclose(scaled_condition(J, lc), np.linalg.cond(S @ J))
    assert np.isclose(kin.condition_batch(x[None])[0], kin.condition(x))


def test_condition_at_centre_is_well_below_the_limit(kin):
    assert 1.0 <= kin.condition(kin.geometry.center_pose) < kin.geometry.condition_limit / 2


def test_near_the_boundary_raises_singular_pose(kin):
    x = boundary_pose(kin, [0.0, 0.0, -1.0, 0.0])
    assert kin.condition(x) > 1e3
    with pytest.raises(SingularPose, match="too close to a singularity") as err:
        kin.jacobian(x)
    assert err.value.condition > err.value.limit == kin.geometry.condition_limit
    kin.jacobian(x, check=False)  # the unchecked path still returns a matrix


def test_just_past_the_condition_limit_raises(kin):
    g = kin.geometry
    c = g.center_pose
    direction = np.array([0.0, 0.0, -1.0, 0.0])
    lo, hi = 0.0, float(boundary_pose(kin, direction)[2] - c[2]) * -1
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if kin.condition(c + mid * direction) <= g.condition_limit else (lo, mid)
    kin.jacobian(c + lo * direction)
    with pytest.raises(SingularPose, match=r"> limit 7.5"):
        kin.jacobian(c + hi * direction)


def test_serial_singularity_in_joint_velocity_map(kin, monkeypatch):
    x = boundary_pose(kin, [1.0, 0.0, 0.0, 0.0])
    rows, jq = kin._jac.matrices(*x, list(kin.inverse(x)))
    assert min(abs(v) for v in jq) < 1e-6

    def zero_jq(*args):
        r, j = rows, list(jq)
        j[int(np.argmin(np.abs(j)))] = 0.0
        return r, j

    monkeypatch.setattr(kin._jac, "matrices", zero_jq)
    with pytest.raises(SingularPose, match=r"chain \d is at a serial singularity"):
        kin.cartesian_to_joint_velocity(x, [0.1, 0, 0, 0])


def test_unreachable_pose_in_jacobian(kin):
    with pytest.raises(UnreachablePose, match="unreachable"):
        kin.jacobian([0.0, 0.0, -2.0, 0.0])


def test_solve4_matches_numpy_and_detects_singular():
    rng = np.random.default_rng(3)
    for _ in range(20):
        A = rng.normal(size=(4, 4))
        b = rng.normal(size=4)
        x = solve4(A.tolist(), b.tolist())
        assert np.allclose(x, np.linalg.solve(A, b))
    rank2 = [[1.0, 2.0, 0.0, 0.0], [2.0, 4.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 1.0, 0.0]]
    with pytest.raises(SingularPose, match=r"Jx is singular \(pivot 0.0 in column 2\)"):
        solve4(rank2, [1.0] * 4)
