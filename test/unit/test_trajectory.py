"""Tests of the quintic trajectories, the brake and the move planner."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from h4_control.control.planner import Limits, plan_move
from h4_control.control.trajectory import (
    CartesianTrajectory,
    JointTrajectory,
    Space,
)
from h4_control.errors import (
    IllConditionedPathError,
    InfeasibleMoveError,
    InvalidMoveError,
    OutOfWorkspaceError,
)
from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import load_robot

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"
X0 = np.array([0.0, 0.0, -0.300, 0.0])
X1 = np.array([0.025, 0.075, -0.500, math.radians(20.0)])


@pytest.fixture(scope="module")
def robot():
    return load_robot(CONFIG)


@pytest.fixture(scope="module")
def kin(robot):
    return robot.kin


@pytest.fixture(scope="module")
def inverse_dynamics(robot):
    return H4Dynamics(robot.kin, robot.dynamics).inverse_dynamics


@pytest.fixture(scope="module")
def limits(robot):
    return Limits.from_motors(robot.motors)


def _plan(kin, dyn, limits, target=X1, space=Space.CARTESIAN, duration=0.15, **kw):
    q0 = kin.inverse(X0)
    return plan_move(kin, dyn, limits, q0, target, space, duration, start_x=X0, **kw)


# ---------------------------------------------------------------- trajectories


def test_cartesian_trajectory_ends_at_rest_on_the_targets(kin):
    traj = CartesianTrajectory(kin, X0, X1, 0.15, start_time=1.0)
    for t, x, q in (
        (0.0, X0, kin.inverse(X0)),
        (1.0, X0, kin.inverse(X0)),
        (1.15, X1, kin.inverse(X1)),
        (5.0, X1, kin.inverse(X1)),
    ):
        sp = traj.sample(t)
        np.testing.assert_allclose(sp.x, x, atol=1e-12)
        np.testing.assert_allclose(sp.q, q, atol=1e-9)
        for rate in (sp.qd, sp.qdd, sp.xd, sp.xdd):
            np.testing.assert_allclose(rate, 0.0, atol=1e-12)


def test_cartesian_path_is_a_straight_line(kin):
    traj = CartesianTrajectory(kin, X0, X1, 0.2)
    b = traj.sample_batch(np.linspace(0.0, 0.2, 41))
    d = X1 - X0
    lam = (b.x - X0) @ d / (d @ d)
    np.testing.assert_allclose(b.x, X0 + lam[:, None] * d, atol=1e-12)
    # ... and the joints really reach it: forward kinematics of q is on the line.
    for k in range(0, 41, 8):
        np.testing.assert_allclose(kin.forward(b.q[k], b.x[k]), b.x[k], atol=1e-9)


@pytest.mark.parametrize("space", [*Space])
def test_rates_match_finite_differences(kin, space):
    q0, q1 = kin.inverse(X0), kin.inverse(X1)
    if space == Space.CARTESIAN:
        traj = CartesianTrajectory(kin, X0, X1, 0.15)
    else:
        traj = JointTrajectory(kin, q0, q1, 0.15, x_start=X0)
    t = np.linspace(0.005, 0.145, 15)
    h = 1e-6
    b, bp, bm = (traj.sample_batch(t + dt) for dt in (0.0, h, -h))
    np.testing.assert_allclose(b.qd, (bp.q - bm.q) / (2 * h), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(b.qdd, (bp.qd - bm.qd) / (2 * h), rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(b.xd, (bp.x - bm.x) / (2 * h), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(b.xdd, (bp.xd - bm.xd) / (2 * h), rtol=1e-4, atol=1e-3)


def test_table_rows_equal_the_analytic_samples(kin, inverse_dynamics):
    traj = CartesianTrajectory(kin, X0, X1, 0.1505, start_time=2.0)
    table = traj.tabulate(1e-3, inverse_dynamics)
    assert table.n == 152
    for k in (0, 17, 150):
        np.testing.assert_allclose(table.sample_index(k).q, traj.sample(2.0 + k * 1e-3).q)
    np.testing.assert_allclose(table.sample_index(151).x, X1, atol=1e-12)
    np.testing.assert_allclose(table.sample_index(10**6).x, X1, atol=1e-12)
    np.testing.assert_allclose(table.sample(-1.0).x, X0, atol=1e-12)
    mid = table.sample(2.0 + 0.0175)
    lo, hi = table.sample_index(17).q, table.sample_index(18).q
    np.testing.assert_allclose(mid.q, 0.5 * (lo + hi))
    sp = table.sample_index(40)
    np.testing.assert_allclose(
        sp.tau_ff, inverse_dynamics(sp.q[None], sp.qd[None], sp.qdd[None], sp.x[None])[0]
    )


def test_typical_move_is_accepted(kin, inverse_dynamics, limits):
    plan = _plan(kin, inverse_dynamics, limits)
    assert plan.duration == pytest.approx(0.15)
    assert 1.0 < plan.peak_speed < 6.0  # paper: close to 3 m/s
    assert 10.0 < plan.peak_acceleration < 100.0  # paper: 5 g
    assert plan.peak_joint_speed <= 0.8 * limits.peak_speed
    assert plan.peak_torque <= 0.8 * limits.peak_torque
    np.testing.assert_allclose(plan.table.sample_index(plan.table.n - 1).x, X1, atol=1e-12)


@pytest.mark.parametrize("space", [*Space])
def test_fastest_duration_is_feasible_and_one_period_less_is_refused(
    kin, inverse_dynamics, limits, space
):
    target = X1 if space == Space.CARTESIAN else kin.inverse(X1)
    plan = _plan(kin, inverse_dynamics, limits, target, space, 0.0)
    assert plan.min_duration == plan.duration
    assert plan.duration < 0.15
    again = _plan(kin, inverse_dynamics, limits, target, space, plan.duration)
    assert again.duration == plan.duration
    assert again.peak_joint_speed <= 0.8 * limits.peak_speed
    assert again.peak_torque <= 0.8 * limits.peak_torque
    with pytest.raises(InfeasibleMoveError, match="minimum feasible duration") as err:
        _plan(kin, inverse_dynamics, limits, target, space, plan.duration - 1e-3)
    assert err.value.min_duration == pytest.approx(plan.duration)
    assert f"{plan.duration:.3f} s" in str(err.value)


def test_margin_changes_the_fastest_duration(kin, inverse_dynamics, limits):
    slow = _plan(kin, inverse_dynamics, limits, duration=0.0, margin=0.5)
    fast = _plan(kin, inverse_dynamics, limits, duration=0.0, margin=1.0)
    assert slow.duration > fast.duration


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"target": [np.nan, 0.0, -0.4, 0.0]}, InvalidMoveError, "not finite"),
        ({"target": [np.inf, 0.0, -0.4, 0.0]}, InvalidMoveError, "not finite"),
        ({"target": [0.0, 0.0, -0.4]}, InvalidMoveError, "4 values"),
        ({"space": 7}, InvalidMoveError, "unknown space 7"),
        ({"duration": -0.1}, InvalidMoveError, "negative"),
        ({"duration": math.nan}, InvalidMoveError, "not finite"),
        ({"margin": 1.5}, InvalidMoveError, "margin"),
        ({"target": [0.2, 0.0, -0.4, 0.0]}, OutOfWorkspaceError, "x = 0.2000 m is outside"),
        ({"target": [0.0, 0.0, -0.6, 0.0]}, OutOfWorkspaceError, "z = -0.6000 m is outside"),
        ({"target": [0.0, 0.0, -0.4, 1.0]}, OutOfWorkspaceError, "theta = 57.30 deg"),
        ({"duration": 0.05}, InfeasibleMoveError, "too fast.*minimum feasible duration"),
    ],
)
def test_refusals(kin, inverse_dynamics, limits, kwargs, error, match):
    with pytest.raises(error, match=match):
        _plan(kin, inverse_dynamics, limits, **kwargs)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"space": 1.5}, "unknown space 1.5"),
        ({"space": True}, "unknown space True"),
        ({"space": math.nan}, "unknown space nan"),
        ({"space": "0"}, "unknown space '0'"),
        ({"space": None}, "unknown space None"),
        ({"space": 2**70}, "unknown space"),
        ({"duration": "0.1"}, "duration must be a number"),
        ({"duration": None}, "duration must be a number"),
        ({"duration": 10**400}, "duration must be a number"),
        ({"duration": 61.0}, "longer than the longest move"),
        ({"duration": -math.inf}, "not finite"),
        ({"margin": None}, "margin must be a number"),
        ({"margin": math.nan}, "margin nan"),
        ({"dt": 0.0}, "control period 0.0 s"),
        ({"dt": "1e-3"}, "control period must be a number"),
        ({"target": "abc"}, "target must be 4 numbers"),
        ({"target": [0.0, 0.0, -0.4, 1j]}, "target must be 4 numbers"),
        ({"target": list(range(1000))}, r"got 1000: \[0\.0, .*\.\.\.$"),
    ],
)
def test_malformed_requests_are_refused_with_a_reason(kin, inverse_dynamics, limits, kwargs, match):
    with pytest.raises(InvalidMoveError, match=match):
        _plan(kin, inverse_dynamics, limits, **kwargs)


def test_an_integral_space_value_of_any_number_type_is_accepted(kin, inverse_dynamics, limits):
    ref = _plan(kin, inverse_dynamics, limits)
    for space in (0.0, np.int64(0), np.uint8(0)):
        plan = _plan(kin, inverse_dynamics, limits, space=space)
        assert plan.space == Space.CARTESIAN
        assert plan.duration == ref.duration


@pytest.mark.parametrize(
    ("target", "space", "words"),
    [
        ([1e300, 0.0, -0.4, 0.0], Space.CARTESIAN, "x = 1e+300 m is outside the workspace cube"),
        ([0.0, 0.0, -0.4, -1e300], Space.CARTESIAN, "theta = -5.73e+301 deg (-1e+300 rad)"),
        ([1e300, 0.0, 0.0, 0.0], Space.JOINT, "q1 = 1e+300 rad, outside its over-travel"),
    ],
)
def test_huge_targets_are_refused_in_a_short_message(
    kin, inverse_dynamics, limits, target, space, words
):
    with pytest.raises(OutOfWorkspaceError) as err:
        _plan(kin, inverse_dynamics, limits, target=target, space=space)
    assert words in str(err.value)
    assert len(str(err.value)) < 200, str(err.value)


@pytest.mark.parametrize("duration", [1e-300, 5e-324, 1e-9])
def test_a_tiny_duration_gives_the_minimum_in_a_short_message(
    kin, inverse_dynamics, limits, duration, recwarn
):
    with pytest.raises(InfeasibleMoveError, match="minimum feasible duration") as err:
        _plan(kin, inverse_dynamics, limits, duration=duration)
    assert len(str(err.value)) < 300, str(err.value)
    fastest = _plan(kin, inverse_dynamics, limits, duration=0.0)
    assert err.value.min_duration == fastest.duration
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]


def test_unreachable_target_inside_a_wide_cube_is_refused(kin, inverse_dynamics, limits):
    wide = Limits(limits.peak_torque, limits.peak_speed, limits.joint_limits, cube_half_size=2.0)
    with pytest.raises(OutOfWorkspaceError, match="unreachable"):
        _plan(kin, inverse_dynamics, wide, target=[0.0, 0.0, -1.5, 0.0])


def test_joint_target_outside_its_range_is_refused(kin, inverse_dynamics, limits):
    q = kin.inverse(X1)
    q[2] = limits.joint_limits[2][1] + 0.1
    with pytest.raises(OutOfWorkspaceError, match=r"q3 = .* over-travel"):
        _plan(kin, inverse_dynamics, limits, q, Space.JOINT)


def test_badly_conditioned_path_is_refused(kin, inverse_dynamics, limits):
    # Both ends are better conditioned than the middle; a limit between the two refuses it.
    a = np.array([-0.14, -0.14, -0.26, 0.7])
    b = np.array([0.14, -0.14, -0.26, -0.7])
    cond = kin.condition_batch(a + np.linspace(0, 1, 101)[:, None] * (b - a))
    ends = max(cond[0], cond[-1])
    assert np.max(cond) > ends + 0.1  # premise: the middle is worse than the ends
    tight = Limits(
        limits.peak_torque,
        limits.peak_speed,
        limits.joint_limits,
        condition_limit=0.5 * (ends + np.max(cond)),
    )
    with pytest.raises(IllConditionedPathError, match="badly conditioned region") as err:
        plan_move(kin, inverse_dynamics, tight, kin.inverse(a), b, Space.CARTESIAN, 1.0, start_x=a)
    assert 0.0 < err.value.s < 1.0
    ok = plan_move(
        kin, inverse_dynamics, limits, kin.inverse(a), b, Space.CARTESIAN, 1.0, start_x=a
    )
    assert ok.duration == 1.0


def test_joint_path_leaving_the_cube_is_refused(kin, inverse_dynamics, limits):
    a = np.array([0.09, 0.09, -0.31, 0.4])
    b = np.array([-0.09, -0.09, -0.31, -0.4])
    q0 = kin.inverse(a)
    mid = JointTrajectory(kin, q0, kin.inverse(b), 1.0, x_start=a).sample(0.5).x
    assert mid[2] < a[2] - 0.01  # premise: the joint-space path sags between its ends
    # A cube whose bottom face lies between the ends and the sag.
    center = (0.0, 0.0, a[2] + 0.1 - 0.005)
    small = Limits(
        limits.peak_torque,
        limits.peak_speed,
        limits.joint_limits,
        center=center,
        cube_half_size=0.1,
        theta_limit=0.5,
    )
    with pytest.raises(IllConditionedPathError, match="leaves the workspace cube"):
        plan_move(kin, inverse_dynamics, small, q0, kin.inverse(b), Space.JOINT, 1.0, start_x=a)
    # The straight line between the same ends is accepted.
    plan_move(kin, inverse_dynamics, small, q0, b, Space.CARTESIAN, 1.0, start_x=a)


def test_gravity_alone_over_the_limit_is_refused(kin, inverse_dynamics, limits):
    weak = Limits(0.1, limits.peak_speed, limits.joint_limits)
    with pytest.raises(InfeasibleMoveError, match="against gravity") as err:
        _plan(kin, inverse_dynamics, weak, duration=1.0)
    assert err.value.min_duration == math.inf


def test_max_speed_bounds_the_fastest_cartesian_move(kin, inverse_dynamics, limits):
    fastest = _plan(kin, inverse_dynamics, limits, duration=0.0)
    bound = 0.5 * fastest.peak_speed
    slow = _plan(kin, inverse_dynamics, limits, duration=0.0, max_speed=bound)
    assert slow.peak_speed <= bound * (1 + 1e-6)
    assert slow.duration > fastest.duration
    # The shortest within it: one period less is above the bound (peak speed ~ 1/T).
    assert slow.peak_speed * slow.duration / (slow.duration - 1e-3) > bound


def test_max_speed_bounds_each_joint_of_a_joint_move(kin, inverse_dynamics, limits):
    q0 = kin.inverse(X0)
    target = q0 + np.array([0.3, -0.2, 0.1, 0.25])
    plan = plan_move(
        kin, inverse_dynamics, limits, q0, target, Space.JOINT, 0.0, start_x=X0, max_speed=2.0
    )
    assert plan.peak_joint_speed <= 2.0 * (1 + 1e-6)
    assert plan.peak_joint_speed > 1.9


def test_an_explicit_duration_faster_than_max_speed_is_refused(kin, inverse_dynamics, limits):
    with pytest.raises(InfeasibleMoveError, match=r"exceeds max_speed 0\.5"):
        _plan(kin, inverse_dynamics, limits, duration=0.3, max_speed=0.5)


@pytest.mark.parametrize("max_speed", [-1.0, math.nan, math.inf, "fast"])
def test_a_bad_max_speed_is_refused(kin, inverse_dynamics, limits, max_speed):
    with pytest.raises(InvalidMoveError, match="max_speed"):
        _plan(kin, inverse_dynamics, limits, duration=0.0, max_speed=max_speed)
