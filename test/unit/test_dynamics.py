"""Tests of h4_control.model.dynamics: the lumped rigid-body model of the H4 in joint space."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from h4_control.model.dynamics import H4Dynamics, ScalarInverseDynamics
from h4_control.model.robot_params import PlantFactors, RobotModel, apply_plant_factors, load_robot

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"
START = np.array([0.0, 0.0, -0.300, 0.0])
END = np.array([0.025, 0.075, -0.500, np.radians(20.0)])


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return load_robot(CONFIG)


@pytest.fixture(scope="module")
def dyn(robot: RobotModel) -> H4Dynamics:
    return H4Dynamics(robot.kin, robot.dynamics)


def sample_states(robot: RobotModel, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Random poses in the workspace cube (|theta| <= 30 deg) and their IK."""
    rng = np.random.default_rng(seed)
    geo = robot.kin.geometry
    half = 0.8 * geo.cube_half_size
    xyz = np.asarray(geo.center) + rng.uniform(-half, half, size=(n, 3))
    theta = rng.uniform(-np.radians(30.0), np.radians(30.0), size=(n, 1))
    x = np.hstack([xyz, theta])
    q, ok = robot.kin.inverse_batch(x)
    assert np.all(ok)
    return q, x


def fk(robot: RobotModel, q: np.ndarray, guess: np.ndarray) -> np.ndarray:
    return np.asarray(robot.kin.forward(q, guess), dtype=float)


def test_jacobians_match_the_kinematics(robot: RobotModel, dyn: H4Dynamics) -> None:
    q, x = sample_states(robot, 20, seed=1)
    terms = dyn.terms(q, x)
    for k in range(len(q)):
        jx, jq = robot.kin.jacobians(x[k], q[k])
        np.testing.assert_allclose(terms.jx[k], jx, atol=1e-12)
        np.testing.assert_allclose(terms.jq[k], np.diag(jq) if np.ndim(jq) == 2 else jq, atol=1e-12)


def test_jacobian_matches_finite_differences_of_fk(robot: RobotModel, dyn: H4Dynamics) -> None:
    q, x = sample_states(robot, 5, seed=2)
    eps = 1e-6
    for k in range(len(q)):
        j = dyn.jacobian(q[k], x[k])
        for col in range(4):
            dq = np.zeros(4)
            dq[col] = eps
            numeric = (fk(robot, q[k] + dq, x[k]) - fk(robot, q[k] - dq, x[k])) / (2 * eps)
            np.testing.assert_allclose(j[:, col], numeric, atol=1e-7)


def test_mass_matrix_is_symmetric_positive_definite(robot: RobotModel, dyn: H4Dynamics) -> None:
    q, x = sample_states(robot, 30, seed=3)
    m = dyn.mass_matrix(q, x)
    np.testing.assert_allclose(m, np.swapaxes(m, -1, -2), rtol=1e-12, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(m) > 0.0)
    # At least the arm inertias, never less.
    assert np.all(np.linalg.eigvalsh(m).min(axis=-1) >= dyn.arm_inertia.min() * (1 - 1e-9))


def test_kinetic_energy_of_the_bodies(robot: RobotModel, dyn: H4Dynamics) -> None:
    """T from the bodies' velocities (FK finite differences) equals qd^T M qd / 2."""
    p = robot.dynamics
    q, x = sample_states(robot, 5, seed=4)
    rng = np.random.default_rng(5)
    l = robot.kin.geometry.arm_length  # noqa: E741
    for k in range(len(q)):
        qd = rng.uniform(-5.0, 5.0, 4)
        eps = 1e-6
        xd = (fk(robot, q[k] + eps * qd, x[k]) - fk(robot, q[k] - eps * qd, x[k])) / (2 * eps)
        m_n = p.nacelle_mass + 0.5 * sum(p.forearm_mass)
        arms = sum(
            (p.arm_inertia[i] + 0.5 * p.forearm_mass[i] * l * l) * qd[i] ** 2 for i in range(4)
        )
        expected = 0.5 * (arms + m_n * xd[:3] @ xd[:3] + p.theta_inertia * xd[3] ** 2)
        assert dyn.kinetic_energy(q[k], qd, x[k]) == pytest.approx(expected, rel=1e-7)


def hand_gravity_torque(robot: RobotModel, q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Static holding torques by Newton-Euler statics, from the bodies (not the Jacobian).

    Nacelle: the four forearm tensions t_i along the unit vectors n_i = A_iB_i/|A_iB_i| carry
    its weight, with the torque about z of each taken at its bar joint C_j (the lateral parts
    translate only). Arm i: the motor torque balances, about u_i, the forearm pull -t_i n_i at
    the elbow and the weights of the arm (at r_a) and of the half forearm (at the elbow).
    """
    geo = robot.kin.geometry
    p = robot.dynamics
    g = p.gravity
    l = geo.arm_length  # noqa: E741
    m_n = p.nacelle_mass + 0.5 * sum(p.forearm_mass)
    ct, st = np.cos(x[3]), np.sin(x[3])
    rot = np.array([[ct, -st, 0.0], [st, ct, 0.0], [0.0, 0.0, 1.0]])
    rows, lever, elbow, arm_dir = [], [], [], []
    for i in range(4):
        a = geo.azimuths[i]
        e = np.cos(q[i]) * np.array([np.cos(a), np.sin(a), 0.0]) + np.sin(q[i]) * np.array(
            [0.0, 0.0, -1.0]
        )
        b = geo.motor_points[i] + l * e
        dc = rot @ geo.bar_joints[geo.chain_bar[i]]
        a_pt = x[:3] + dc + geo.attachments[i]
        n = (b - a_pt) / np.linalg.norm(b - a_pt)
        rows.append(n)
        lever.append(dc)
        elbow.append(b)
        arm_dir.append(e)
    force = np.array(rows).T  # column i: force per unit tension on the nacelle
    moment = np.array([np.cross(lever[i], rows[i])[2] for i in range(4)])
    tension = np.linalg.solve(np.vstack([force, moment]), np.array([0.0, 0.0, m_n * g, 0.0]))
    weight = np.array([0.0, 0.0, -g])
    tau = np.empty(4)
    for i in range(4):
        u = geo.motor_axes[i]
        pb = elbow[i] - geo.motor_points[i]
        pull = np.cross(pb, -tension[i] * rows[i])
        arm_w = np.cross(p.arm_com[i] * arm_dir[i], p.arm_mass[i] * weight)
        elbow_w = np.cross(pb, 0.5 * p.forearm_mass[i] * weight)
        tau[i] = -u @ (pull + arm_w + elbow_w)
    return tau


def test_gravity_torque_matches_newton_euler_statics(robot: RobotModel, dyn: H4Dynamics) -> None:
    poses = [START, END, np.array([*robot.kin.geometry.center, 0.0])]
    for x in poses:
        q = robot.kin.inverse(x)
        np.testing.assert_allclose(
            dyn.gravity_torque(q, x), hand_gravity_torque(robot, q, x), rtol=1e-9, atol=1e-12
        )


def test_gravity_torque_of_the_arms_alone(robot: RobotModel) -> None:
    """No nacelle and forearm mass: g_i = -g m_a r_a cos q_i exactly (a hand formula)."""
    p = replace(robot.dynamics, nacelle_mass=1e-12, forearm_mass=(0.0,) * 4)
    dyn = H4Dynamics(robot.kin, p)
    q = robot.kin.inverse(START)
    expected = -p.gravity * np.array(p.arm_mass) * np.array(p.arm_com) * np.cos(q)
    np.testing.assert_allclose(dyn.gravity_torque(q, START), expected, atol=1e-9)


def test_gravity_is_the_gradient_of_the_potential(robot: RobotModel, dyn: H4Dynamics) -> None:
    q, x = sample_states(robot, 4, seed=6)
    eps = 1e-6
    for k in range(len(q)):
        numeric = np.empty(4)
        for i in range(4):
            dq = np.zeros(4)
            dq[i] = eps
            up = dyn.potential_energy(q[k] + dq, fk(robot, q[k] + dq, x[k]))
            down = dyn.potential_energy(q[k] - dq, fk(robot, q[k] - dq, x[k]))
            numeric[i] = (up - down) / (2 * eps)
        np.testing.assert_allclose(dyn.gravity_torque(q[k], x[k]), numeric, atol=2e-6)


def test_coriolis_satisfies_lagrange_equations(robot: RobotModel, dyn: H4Dynamics) -> None:
    """bias - gravity == d/dt(M) qd - dT/dq, all by finite differences of M and T."""
    q, x = sample_states(robot, 4, seed=7)
    rng = np.random.default_rng(8)
    eps = 1e-5
    for k in range(len(q)):
        qd = rng.uniform(-8.0, 8.0, 4)
        xp = fk(robot, q[k] + eps * qd, x[k])
        xm = fk(robot, q[k] - eps * qd, x[k])
        mdot = (dyn.mass_matrix(q[k] + eps * qd, xp) - dyn.mass_matrix(q[k] - eps * qd, xm)) / (
            2 * eps
        )
        dtdq = np.empty(4)
        for i in range(4):
            dq = np.zeros(4)
            dq[i] = eps
            tp = dyn.kinetic_energy(q[k] + dq, qd, fk(robot, q[k] + dq, x[k]))
            tm = dyn.kinetic_energy(q[k] - dq, qd, fk(robot, q[k] - dq, x[k]))
            dtdq[i] = (tp - tm) / (2 * eps)
        coriolis = dyn.bias(q[k], qd, x[k]) - dyn.gravity_torque(q[k], x[k])
        expected = mdot @ qd - dtdq
        np.testing.assert_allclose(coriolis, expected, atol=1e-5 * (1 + np.abs(expected).max()))
        assert np.abs(coriolis).max() > 1e-3  # the term is not trivially zero


def test_inverse_and_forward_dynamics_agree(robot: RobotModel, dyn: H4Dynamics) -> None:
    q, x = sample_states(robot, 25, seed=9)
    rng = np.random.default_rng(10)
    qd = rng.uniform(-10.0, 10.0, q.shape)
    qdd = rng.uniform(-300.0, 300.0, q.shape)
    tau = dyn.inverse_dynamics(q, qd, qdd, x)
    np.testing.assert_allclose(dyn.forward_dynamics(q, qd, tau, x), qdd, rtol=1e-9, atol=1e-8)
    tau0 = dyn.inverse_dynamics(q, qd, qdd, x, with_friction=False)
    np.testing.assert_allclose(tau - tau0, dyn.friction(qd), atol=1e-12)
    np.testing.assert_allclose(
        tau0, np.einsum("nij,nj->ni", dyn.mass_matrix(q, x), qdd) + dyn.bias(q, qd, x), atol=1e-9
    )


def test_batch_equals_sample_by_sample(robot: RobotModel, dyn: H4Dynamics) -> None:
    q, x = sample_states(robot, 6, seed=11)
    rng = np.random.default_rng(12)
    qd = rng.uniform(-5.0, 5.0, q.shape)
    qdd = rng.uniform(-100.0, 100.0, q.shape)
    batch = dyn.inverse_dynamics(q, qd, qdd, x)
    for k in range(len(q)):
        np.testing.assert_allclose(
            batch[k], dyn.inverse_dynamics(q[k], qd[k], qdd[k], x[k]), rtol=1e-12, atol=1e-12
        )
    assert batch.shape == (6, 4)


def test_friction_is_odd_smooth_and_zero_at_rest(dyn: H4Dynamics) -> None:
    speeds = np.array([0.0, 1e-4, 0.5, 5.0])
    f = dyn.friction(np.stack([speeds, -speeds]))
    np.testing.assert_allclose(f[0], -f[1])
    assert np.all(f[:, 0] == 0.0)
    fast = dyn.friction(np.full(4, 5.0))
    np.testing.assert_allclose(fast, dyn.viscous * 5.0 + dyn.coulomb, rtol=1e-9)


def test_cartesian_and_joint_rates_round_trip(robot: RobotModel, dyn: H4Dynamics) -> None:
    q, x = sample_states(robot, 10, seed=13)
    rng = np.random.default_rng(14)
    qd = rng.uniform(-5.0, 5.0, q.shape)
    qdd = rng.uniform(-100.0, 100.0, q.shape)
    xd, xdd = dyn.cartesian_rates(q, qd, qdd, x)
    qd2, qdd2 = dyn.joint_rates(q, x, xd, xdd)
    np.testing.assert_allclose(qd2, qd, atol=1e-9)
    np.testing.assert_allclose(qdd2, qdd, atol=1e-7)


def test_cartesian_acceleration_matches_fk_second_difference(
    robot: RobotModel, dyn: H4Dynamics
) -> None:
    q, x = sample_states(robot, 3, seed=15)
    rng = np.random.default_rng(16)
    h = 1e-4
    for k in range(len(q)):
        qd = rng.uniform(-5.0, 5.0, 4)
        qdd = rng.uniform(-100.0, 100.0, 4)
        xs = [fk(robot, q[k] + qd * t + 0.5 * qdd * t * t, x[k]) for t in (-h, 0.0, h)]
        numeric = (xs[0] - 2 * xs[1] + xs[2]) / (h * h)
        _, xdd = dyn.cartesian_rates(q[k], qd, qdd, x[k])
        np.testing.assert_allclose(xdd, numeric, atol=1e-3 * (1 + np.abs(numeric).max()))


def typical_move(robot: RobotModel, dyn: H4Dynamics, n: int = 301) -> dict[str, np.ndarray]:
    """The paper's move: 150 ms quintic Cartesian line, torques by inverse dynamics."""
    duration = 0.150
    s = np.linspace(0.0, 1.0, n)
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    dp = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    ddp = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    delta = END - START
    x = START + p[:, None] * delta
    q, ok = robot.kin.inverse_batch(x)
    assert np.all(ok)
    qd, qdd = dyn.joint_rates(q, x, dp[:, None] * delta, ddp[:, None] * delta)
    return {"q": q, "qd": qd, "qdd": qdd, "x": x, "tau": dyn.inverse_dynamics(q, qd, qdd, x)}


@pytest.mark.parametrize("plant", ["nominal", "true"])
def test_typical_move_is_within_the_motor_limits(robot: RobotModel, plant: str) -> None:
    params = robot.dynamics
    if plant == "true":
        params = apply_plant_factors(params, PlantFactors())
    dyn = H4Dynamics(robot.kin, params)
    move = typical_move(robot, dyn)
    # Joint speeds from the Jacobian agree with finite differences of the IK.
    dt = 0.150 / (len(move["q"]) - 1)
    np.testing.assert_allclose(
        np.gradient(move["q"], dt, axis=0)[1:-1],
        move["qd"][1:-1],
        atol=0.02 * np.abs(move["qd"]).max(),
    )
    # Margin for the feedback: 80 % of the peak torque, 80 % of the peak speed.
    assert np.abs(move["tau"]).max() <= 0.8 * robot.motors.peak_torque
    assert np.abs(move["qd"]).max() <= 0.8 * robot.motors.peak_speed
    # It is a demanding move: more than 5 % of the peak torque somewhere.
    assert np.abs(move["tau"]).max() >= 0.05 * robot.motors.peak_torque


def test_scalar_inverse_dynamics_equals_the_vectorised_one(
    robot: RobotModel, dyn: H4Dynamics
) -> None:
    fast = ScalarInverseDynamics(dyn)
    q, x = sample_states(robot, 20, seed=17)
    rng = np.random.default_rng(18)
    qd = rng.uniform(-10.0, 10.0, q.shape)
    qdd = rng.uniform(-300.0, 300.0, q.shape)
    expected = dyn.inverse_dynamics(q, qd, qdd, x)
    for k in range(len(q)):
        tau = fast(list(q[k]), list(qd[k]), list(qdd[k]), list(x[k]))
        np.testing.assert_allclose(tau, expected[k], rtol=1e-9, atol=1e-9)
