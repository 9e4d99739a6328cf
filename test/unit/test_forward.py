"""Tests of the forward model: the paper's Newton recurrence and the all-modes solver."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from h4_kinematics import (
    ForwardConvergenceError,
    H4Geometry,
    H4Kinematics,
    H4KinematicsError,
    UnreachablePose,
)
from h4_kinematics.design_report import TYPICAL_DURATION, TYPICAL_END, TYPICAL_START
from h4_kinematics.forward import _circle, _closure
from h4_kinematics.inverse import attachment_points_batch, elbows_batch
from h4_kinematics.workspace import cube_grid

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


@pytest.fixture(scope="module")
def kin() -> H4Kinematics:
    return H4Kinematics(H4Geometry.from_yaml(CONFIG))


def typical_path(rate):
    t = np.arange(0.0, TYPICAL_DURATION + 0.5 / rate, 1.0 / rate)
    s = (
        10 * (t / TYPICAL_DURATION) ** 3
        - 15 * (t / TYPICAL_DURATION) ** 4
        + 6 * (t / TYPICAL_DURATION) ** 5
    )
    return TYPICAL_START + s[:, None] * (TYPICAL_END - TYPICAL_START)


def closure_error(kin, x, q):
    A = attachment_points_batch(kin.geometry, np.atleast_2d(x))
    B = elbows_batch(kin.geometry, np.tile(q, (A.shape[0], 1)))
    return np.abs(np.linalg.norm(B - A, axis=2) - kin.geometry.forearm_length).max(axis=1)


def test_forward_inverts_inverse_from_the_centre(kin):
    for x in cube_grid(kin.geometry, 5, 3)[::7]:
        q = kin.inverse(x)
        assert np.max(np.abs(kin.forward(q, kin.geometry.center_pose) - x)) < 1e-10


def test_typical_move_at_1khz_needs_at_most_three_iterations(kin):
    path = typical_path(1000.0)
    Q, _ = kin.inverse_batch(path)
    x_prev = path[0]
    for x, q in zip(path[1:], Q[1:], strict=True):
        res = kin.forward_newton(q, x_prev, tol=1e-9)
        assert res.iterations <= 3
        assert np.max(np.abs(res.x - x)) < 1e-9
        x_prev = res.x


def test_already_converged_start_returns_after_one_evaluation(kin):
    x = np.array([0.05, -0.02, -0.45, 0.3])
    res = kin.forward_newton(kin.inverse(x), x)
    assert res.iterations == 1
    assert res.step < 1e-12
    assert np.max(np.abs(res.x - x)) < 1e-14


def test_recurrence_converges_quadratically(kin):
    x = np.array([0.05, -0.02, -0.45, 0.3])
    q = kin.inverse(x)
    x0 = x + np.array([3e-3, -2e-3, 2e-3, 0.01])
    steps = []
    xn = x0.copy()
    for _ in range(3):
        dx = np.array(kin._newton.step(*xn, list(q)))
        steps.append(np.max(np.abs(dx)))
        xn = xn + dx
    assert steps[1] < 10 * steps[0] ** 2
    assert steps[2] < 10 * steps[1] ** 2


def test_no_convergence_raises(kin):
    x = np.array([0.1, 0.1, -0.5, 0.6])
    with pytest.raises(ForwardConvergenceError, match="did not converge in 1 iterations") as e:
        kin.forward(kin.inverse(x), kin.geometry.center_pose, max_iter=1)
    assert e.value.iterations == 1
    assert e.value.step > 1e-3


def test_unreachable_start_raises(kin):
    q = kin.inverse(kin.geometry.center_pose)
    with pytest.raises(UnreachablePose, match="Newton estimate"):
        kin.forward(q, [0.0, 0.0, -3.0, 0.0])


def test_damping_recovers_from_a_far_start(kin):
    # Start close to the boundary: the first full update would leave the workspace.
    x = np.array([0.1, 0.1, -0.52, 0.7])
    q = kin.inverse(x)
    x0 = np.array([-0.35, -0.2, -0.25, -0.5])
    assert np.max(np.abs(kin.forward(q, x0, max_iter=60) - x)) < 1e-10


def test_forward_without_start_uses_the_working_mode(kin):
    x = np.array(TYPICAL_END)
    assert np.max(np.abs(kin.forward(kin.inverse(x)) - x)) < 1e-12


@pytest.mark.parametrize(
    "x", [[0.0, 0.0, -0.4, 0.0], [0.025, 0.075, -0.5, 0.349], [-0.15, 0.15, -0.25, -0.785]]
)
def test_forward_all_contains_the_newton_solution(kin, x):
    q = kin.inverse(x)
    modes = kin.forward_all(q)
    newton = kin.forward(q, kin.geometry.center_pose)
    d = modes - newton
    d[:, 3] = np.angle(np.exp(1j * d[:, 3]))
    assert np.min(np.max(np.abs(d), axis=1)) < 1e-9
    assert 1 <= len(modes) <= 8


def test_every_mode_closes_the_chains_and_modes_are_distinct(kin):
    for x in cube_grid(kin.geometry, 3, 3):
        q = kin.inverse(x)
        modes = kin.forward_all(q)
        assert np.max(closure_error(kin, modes, q)) < 1e-9
        for i in range(len(modes)):
            for j in range(i):
                assert np.max(np.abs(modes[i] - modes[j])) > 1e-7
        assert np.all((modes[:, 3] >= -math.pi) & (modes[:, 3] < math.pi))


def test_forward_all_agrees_with_newton_from_many_starts(kin):
    # Newton from random starts can only land on modes; every landing must be listed.
    rng = np.random.default_rng(5)
    x = np.array([0.06, -0.04, -0.42, 0.2])
    q = kin.inverse(x)
    modes = kin.forward_all(q)
    found = 0
    for _ in range(40):
        x0 = x + rng.normal(scale=[0.3, 0.3, 0.3, 1.5])
        try:
            xn = kin.forward(q, x0, max_iter=60)
        except H4KinematicsError:  # diverging or unreachable starts are skipped
            continue
        xn[3] = (xn[3] + math.pi) % (2 * math.pi) - math.pi
        d = modes - xn
        d[:, 3] = np.angle(np.exp(1j * d[:, 3]))
        assert np.min(np.max(np.abs(d), axis=1)) < 1e-8
        found += 1
    assert found > 5


def eliminant_sign_changes(kin, q, samples=20000):
    """Real roots of the eliminant F(phi_1), counted by sign changes on a dense grid."""
    g = kin.geometry
    W = kin.elbows(q) - g.attachments
    c1 = _circle(W[0], W[3], g.forearm_length)
    c2 = _circle(W[1], W[2], g.forearm_length)
    if c1 is None or c2 is None:
        return 0
    phi = np.linspace(0.0, 2 * math.pi, samples, endpoint=False)
    K, u, _ = _closure(phi, c1, c2, g.bar_joints[0] - g.bar_joints[1])
    det = K[:, 0, 0] * K[:, 1, 1] - K[:, 0, 1] * K[:, 1, 0]
    adj0 = K[:, 1, 1] * u[:, 0] - K[:, 0, 1] * u[:, 1]
    adj1 = -K[:, 1, 0] * u[:, 0] + K[:, 0, 0] * u[:, 1]
    F = adj0**2 + adj1**2 - det**2
    return int(np.count_nonzero(np.sign(F) != np.sign(np.roll(F, 1))))


def test_mode_count_matches_an_independent_root_count(kin):
    rng = np.random.default_rng(11)
    counts = set()
    for _ in range(40):
        q = rng.uniform(-1.2, 1.8, 4)
        modes = kin.forward_all(q)
        assert len(modes) == eliminant_sign_changes(kin, q)
        if len(modes):
            assert np.max(closure_error(kin, modes, q)) < 1e-9
        counts.add(len(modes))
    assert 0 in counts  # some joint vectors admit no assembly at all
    assert len(counts) >= 3


def test_working_mode_is_the_pose(kin):
    x = np.array([-0.1, 0.12, -0.3, -0.4])
    assert np.max(np.abs(kin.working_mode(kin.inverse(x)) - x)) < 1e-10
