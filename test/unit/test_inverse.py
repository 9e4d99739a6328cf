"""Tests of the inverse model: both closed forms, branches, batch and single paths."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from h4_kinematics import H4Geometry, H4Kinematics, UnreachablePose
from h4_kinematics.inverse import (
    attachment_points_batch,
    elbows_batch,
    ik_coefficients,
    solve_atan2_acos,
    solve_tan_half,
)
from h4_kinematics.workspace import cube_grid

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


@pytest.fixture(scope="module")
def kin() -> H4Kinematics:
    return H4Kinematics(H4Geometry.from_yaml(CONFIG))


@pytest.fixture(scope="module")
def poses(kin) -> np.ndarray:
    return cube_grid(kin.geometry, 7, 5)


def forearm_lengths(kin, X, Q):
    A = attachment_points_batch(kin.geometry, X)
    B = elbows_batch(kin.geometry, Q)
    return np.linalg.norm(B - A, axis=2)


def test_solution_closes_every_forearm(kin, poses):
    Q, ok = kin.inverse_batch(poses)
    assert ok.all()
    assert np.max(np.abs(forearm_lengths(kin, poses, Q) - kin.geometry.forearm_length)) < 1e-12


def test_equation_1_holds(kin, poses):
    M, N, G = ik_coefficients(kin.geometry, poses)
    Q, _ = kin.inverse_batch(poses)
    assert np.max(np.abs(M * np.cos(Q) + N * np.sin(Q) - G)) < 1e-12


def test_both_forms_are_equal(kin, poses):
    Qa, oka = kin.inverse_batch(poses, form="atan2")
    Qt, okt = kin.inverse_batch(poses, form="tan_half")
    assert oka.all()
    assert okt.all()
    assert np.max(np.abs(Qa - Qt)) < 1e-12


def test_other_branch_is_the_other_root(kin, poses):
    M, N, G = ik_coefficients(kin.geometry, poses)
    q_plus, _ = solve_atan2_acos(M, N, G, np.ones(4))
    q_minus, _ = solve_atan2_acos(M, N, G, -np.ones(4))
    assert np.max(np.abs(M * np.cos(q_minus) + N * np.sin(q_minus) - G)) < 1e-12
    assert np.min(np.abs(q_plus - q_minus)) > 1e-3
    t_minus, _ = solve_tan_half(M, N, G, -np.ones(4))
    assert np.max(np.abs(t_minus - q_minus)) < 1e-12


def test_elbow_out_branch_puts_elbows_outside(kin):
    g = kin.geometry
    q = kin.inverse(g.center_pose)
    B = kin.elbows(q)
    radial = np.einsum("ij,ij->i", B - g.motor_points, g.arm_directions)
    assert np.all(radial > 0.0)


def test_tan_half_near_its_singularity_matches_atan2():
    # q = pi makes a = G + M = 0: the paper's tan-half-angle formula divides by zero there.
    q_true = np.array([[math.pi - 1e-9, 2.0, -1.0, 0.3]])
    M = np.array([[0.3, 0.2, 0.25, 0.1]])
    N = np.array([[-0.1, 0.15, 0.05, -0.2]])
    G = M * np.cos(q_true) + N * np.sin(q_true)
    for s in (-1.0, 1.0):
        qa, _ = solve_atan2_acos(M, N, G, np.full(4, s))
        qt, _ = solve_tan_half(M, N, G, np.full(4, s))
        d = np.angle(np.exp(1j * (qa - qt)))
        assert np.max(np.abs(d)) < 1e-7


def test_single_equals_batch_and_is_wrapped(kin, poses):
    Q, _ = kin.inverse_batch(poses[::13])
    for x, q in zip(poses[::13], Q, strict=True):
        qs = kin.inverse(x)
        assert qs.shape == (4,)
        assert np.max(np.abs(qs - q)) < 1e-13
        assert np.all((qs >= -math.pi) & (qs < math.pi))


def test_unreachable_single_pose_names_the_chain(kin):
    with pytest.raises(UnreachablePose, match=r"chain \d nacelle joint is too far") as err:
        kin.inverse([0.0, 0.0, -1.5, 0.0])
    assert err.value.chain in (1, 2, 3, 4)
    assert err.value.pose == (0.0, 0.0, -1.5, 0.0)


def test_unreachable_names_the_right_chain(kin):
    # Far along -x only chain 1 (motor at +x) runs out of reach first.
    x = [-0.9, 0.0, -0.4, 0.0]
    Mi, Ni, Gi = ik_coefficients(kin.geometry, np.array([x]))
    failing = np.flatnonzero(np.abs(Gi[0]) > np.hypot(Mi[0], Ni[0]))
    with pytest.raises(UnreachablePose, match=rf"chain {failing[0] + 1} ") as err:
        kin.inverse(x)
    assert err.value.chain == failing[0] + 1


def test_nacelle_too_close_to_a_motor(kin):
    g = kin.geometry
    # Put A_1 on the motor axis: |P_1A_1| = 0 < L - l, unreachable from "too close".
    a1 = g.motor_points[0] - g.bar_joints[0] - g.attachments[0]
    with pytest.raises(UnreachablePose, match="chain 1 nacelle joint is too close"):
        kin.inverse([*a1, 0.0])


def test_batch_marks_unreachable_rows_with_nan(kin):
    X = np.array([[0.0, 0.0, -0.4, 0.0], [0.0, 0.0, -2.0, 0.0], [0.1, -0.1, -0.5, 0.5]])
    for form in ("atan2", "tan_half"):
        Q, ok = kin.inverse_batch(X, form=form)
        assert ok.tolist() == [True, False, True]
        assert np.isnan(Q[1]).all()
        assert np.isfinite(Q[[0, 2]]).all()


def test_batch_rejects_wrong_shape(kin):
    with pytest.raises(ValueError, match=r"shape \(N, 4\)"):
        kin.inverse_batch(np.zeros((3, 3)))
