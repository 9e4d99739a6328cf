"""Tests of the joint <-> nacelle rate mappings (h4_kinematics.rates) by finite differences."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from h4_kinematics import (
    H4Geometry,
    H4Kinematics,
    acceleration_bias,
    cartesian_accelerations,
    cartesian_rates,
    jacobian_rates,
    jacobians_batch,
    joint_accelerations,
    joint_rates,
)

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"
X0 = np.array([0.01, -0.02, -0.40, 0.10])
V = np.array([0.30, 0.50, -0.70, 2.0])
"""Initial nacelle velocity (m/s, rad/s)."""
A = np.array([-4.0, 3.0, 6.0, -20.0])
"""Constant nacelle acceleration (m/s², rad/s²)."""
TIMES = np.array([0.0, 0.01, 0.02, 0.03])
"""Sample times along the motion (s)."""


@pytest.fixture(scope="module")
def kin() -> H4Kinematics:
    return H4Kinematics(H4Geometry.from_yaml(CONFIG))


def motion(kin, t):
    """The parabola ``x(t) = X0 + V t + A t^2 / 2``: poses, joints and the Jacobians."""
    t = np.asarray(t)[:, None]
    X = X0 + V * t + 0.5 * A * t * t
    Xd = V + A * t
    Xdd = np.broadcast_to(A, X.shape).copy()
    Q, ok = kin.inverse_batch(X)
    assert np.all(ok)
    Jx, jq = jacobians_batch(kin.geometry, X, Q)
    return X, Xd, Xdd, Q, Jx, jq


def test_joint_rates_are_the_derivative_of_the_inverse_model(kin):
    h = 1e-6
    _, Xd, _, _, Jx, jq = motion(kin, TIMES)
    _, _, _, Qp, _, _ = motion(kin, TIMES + h)
    _, _, _, Qm, _, _ = motion(kin, TIMES - h)
    np.testing.assert_allclose(joint_rates(Jx, jq, Xd), (Qp - Qm) / (2 * h), rtol=1e-6, atol=1e-6)


def test_joint_accelerations_are_the_derivative_of_the_joint_rates(kin):
    h = 1e-6
    X, Xd, Xdd, Q, Jx, jq = motion(kin, TIMES)
    Qd = joint_rates(Jx, jq, Xd)
    qdd = joint_accelerations(Jx, jq, Xdd, acceleration_bias(kin.geometry, X, Q, Xd, Qd))
    rates = []
    for dt in (h, -h):
        _, Xdk, _, _, Jxk, jqk = motion(kin, TIMES + dt)
        rates.append(joint_rates(Jxk, jqk, Xdk))
    np.testing.assert_allclose(qdd, (rates[0] - rates[1]) / (2 * h), rtol=1e-5, atol=1e-4)


def test_jacobian_rates_match_finite_differences(kin):
    h = 1e-7
    X, Xd, _, Q, Jx, jq = motion(kin, TIMES)
    Jx_d, jq_d = jacobian_rates(kin.geometry, X, Q, Xd, joint_rates(Jx, jq, Xd))
    _, _, _, _, Jxp, jqp = motion(kin, TIMES + h)
    _, _, _, _, Jxm, jqm = motion(kin, TIMES - h)
    np.testing.assert_allclose(Jx_d, (Jxp - Jxm) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(jq_d, (jqp - jqm) / (2 * h), atol=1e-5)


def test_cartesian_mappings_invert_the_joint_mappings(kin):
    X, Xd, Xdd, Q, Jx, jq = motion(kin, TIMES)
    Qd = joint_rates(Jx, jq, Xd)
    c = acceleration_bias(kin.geometry, X, Q, Xd, Qd)
    Qdd = joint_accelerations(Jx, jq, Xdd, c)
    np.testing.assert_allclose(cartesian_rates(Jx, jq, Qd), Xd, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(cartesian_accelerations(Jx, jq, Qdd, c), Xdd, rtol=1e-9, atol=1e-9)


def test_one_sample_and_a_stack_agree(kin):
    _, Xd, _, _, Jx, jq = motion(kin, TIMES)
    Qd = joint_rates(Jx, jq, Xd)
    for k in range(len(TIMES)):
        np.testing.assert_allclose(joint_rates(Jx[k], jq[k], Xd[k]), Qd[k], rtol=1e-14)
        np.testing.assert_allclose(cartesian_rates(Jx[k], jq[k], Qd[k]), Xd[k], rtol=1e-10)
        assert cartesian_rates(Jx[k], jq[k], Qd[k]).shape == (4,)


def test_singular_or_non_finite_rows_give_nan_not_an_error(kin):
    _, Xd, _, _, Jx, jq = motion(kin, TIMES)
    Jx = Jx.copy()
    Jx[1] = 0.0
    Jx[2, 0, 0] = np.nan
    xd = cartesian_rates(Jx, jq, np.ones((len(TIMES), 4)))
    assert np.all(np.isfinite(xd[[0, 3]]))
    assert np.all(np.isnan(xd[[1, 2]]))
    jq = jq.copy()
    jq[0, 2] = 0.0
    qd = joint_rates(Jx, jq, Xd)
    assert not np.isfinite(qd[0, 2])
    assert np.all(np.isfinite(qd[3]))
