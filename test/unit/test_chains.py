"""The chain constants and the scalar statements against the batch models of h4_kinematics."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from h4_kinematics import H4Geometry, H4Kinematics, chain_constants, chain_table, scalar
from h4_kinematics import chains as col
from h4_kinematics.jacobian import jacobians_batch
from h4_kinematics.workspace import cube_grid

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


@pytest.fixture(scope="module")
def kin() -> H4Kinematics:
    return H4Kinematics(H4Geometry.from_yaml(CONFIG))


def test_the_table_holds_the_constants(kin: H4Kinematics) -> None:
    g = kin.geometry
    cc = chain_constants(g)
    t = chain_table(g)
    assert t.shape == (4, col.N_CHAIN_COLUMNS)
    np.testing.assert_array_equal(t[:, col.D_X], g.chain_bar_joints[:, 0])
    np.testing.assert_array_equal(t[:, col.H_X : col.H_Z + 1], g.chain_offsets)
    np.testing.assert_array_equal(t[:, col.U_X : col.U_Z + 1], g.motor_axes)
    np.testing.assert_allclose(t[:, col.COS_A], np.cos(g.azimuths), rtol=0, atol=1e-16)
    assert np.all(t[:, col.ARM] == cc.arm)
    assert np.all(t[:, col.IK_K] == g.forearm_length**2 - g.arm_length**2)
    np.testing.assert_array_equal(cc.bar, g.chain_bar_joints)


def test_jacobian_rows_equal_the_batch_jacobians(kin: H4Kinematics) -> None:
    """Jx and Jq of the scalar statement against the vectorised one, to rounding."""
    t = chain_table(kin.geometry).tolist()
    X = cube_grid(kin.geometry, 5, 3)
    Q, ok = kin.inverse_batch(X)
    Jx, jq = jacobians_batch(kin.geometry, X[ok], Q[ok])
    for k, (x, q) in enumerate(zip(X[ok], Q[ok], strict=True)):
        ct, st = math.cos(x[3]), math.sin(x[3])
        for i in range(4):
            row = [0.0] * 4
            dcx, dcy, px, py, pz = scalar.chain_point(t[i], *x[:3], ct, st)
            value = scalar.jacobian_row(
                t[i], dcx, dcy, px, py, pz, math.cos(q[i]), math.sin(q[i]), row
            )
            np.testing.assert_allclose(row, Jx[k, i], rtol=0, atol=1e-15)
            assert value == pytest.approx(jq[k, i], abs=1e-15)


def test_solve4_equals_numpy_and_names_the_singular_column() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        A = rng.normal(size=(4, 4))
        b = rng.normal(size=4)
        x = [0.0] * 4
        assert scalar.solve4(A.tolist(), b.tolist(), x) == 0
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)
    rank3 = np.eye(4)
    rank3[3] = rank3[2]
    x = [0.0] * 4
    assert scalar.solve4(rank3.tolist(), [1.0] * 4, x) == 4
    assert x[0] == 0.0
