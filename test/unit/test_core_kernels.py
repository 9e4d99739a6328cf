"""Tests of the controller's compiled kernels against their references.

* the forward recurrence (:func:`~h4_control.control.core_kernels.forward_recurrence`,
  :func:`~h4_control.control.core_kernels.sample_pose`) against ``H4Kinematics.forward``, the
  readable reference of h4_kinematics, over the workspace and in every failure it reports;
* every kernel compiled against its own Python function (``kernel.py_func``).

Bound 1e-12 (m, rad, V): the kernels perform the reference's operations in the same order in
IEEE double precision without fastmath, and the transcendental functions (cos, sin, atan2,
sqrt, exp, fmod) come from the same C library, so the results are in practice identical to
the bit; 1e-12 leaves room only for a libm that rounds a transcendental function differently
in the last place (one ulp of a pose of ~0.5 m is 1e-16 m, amplified by at most the
recurrence's condition, ~10, per update).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from h4_control.control import core_kernels as ck
from h4_control.control.control_law import CascadeController, Gains
from h4_control.control.core import FK_MAX_ITER, FK_STEP_TOLERANCE
from h4_control.control.trajectory import CartesianTrajectory
from h4_control.model.robot_params import load_robot
from h4_control.simulation import CONFIG, PAPER_START, PAPER_TARGET
from h4_kinematics.errors import H4KinematicsError, SingularPose
from h4_kinematics.forward import NewtonSolver
from h4_kinematics.inverse import InverseSolver
from h4_kinematics.scalar import WORK_ROWS
from h4_kinematics.workspace import cube_grid

BOUND = 1e-12


@pytest.fixture(scope="module")
def robot():
    return load_robot(CONFIG)


@pytest.fixture(scope="module")
def geometry(robot):
    return ck.forward_geometry(robot.kin.geometry)


def _kernel_solve(g, q, x0, tol, max_iter=FK_MAX_ITER):
    out = np.full(4, np.nan)
    info = np.zeros(ck.INFO_SIZE)
    status = ck.forward_recurrence(
        g,
        np.asarray(q, dtype=np.float64),
        np.asarray(x0, dtype=np.float64),
        tol,
        max_iter,
        out,
        info,
    )
    return status, out, info


# ------------------------------------------------------------- against h4_kinematics


def test_forward_recurrence_matches_the_reference_over_the_workspace(robot, geometry):
    """Poses of the whole cube and theta range; starts near (the loop) and far (damping)."""
    kin = robot.kin
    rng = np.random.default_rng(5)
    poses = cube_grid(kin.geometry, 7, 5)
    worst = 0.0
    count = 0
    for x in poses:
        q = kin.inverse(x)
        starts = (
            x + rng.normal(0.0, 1e-4, 4),
            x + rng.normal(0.0, 3e-2, 4),
            kin.geometry.center_pose,
        )
        for x0 in starts:
            for tol in (FK_STEP_TOLERANCE, 1e-12):
                try:
                    ref = kin.forward_newton(q, x0, tol=tol)
                except H4KinematicsError:
                    continue  # the failures are the next test's
                status, out, info = _kernel_solve(geometry, q, x0, tol)
                assert status == ck.ForwardStatus.CONVERGED
                assert int(info[0]) == ref.iterations
                assert info[1] == pytest.approx(ref.step, abs=BOUND)
                worst = max(worst, float(np.max(np.abs(out - ref.x))))
                count += 1
    assert count > 0.9 * 6 * len(poses)
    assert worst <= BOUND


@pytest.mark.parametrize(
    ("case", "status"),
    [
        ("not converged", ck.ForwardStatus.NOT_CONVERGED),
        ("unreachable start", ck.ForwardStatus.UNREACHABLE),
        ("unreachable after damping", ck.ForwardStatus.UNREACHABLE),
    ],
)
def test_failures_give_the_reference_status_and_message(robot, geometry, case, status):
    kin = robot.kin
    max_iter = FK_MAX_ITER
    if case == "not converged":
        q = kin.inverse([0.1, 0.1, -0.5, 0.6])
        x0, tol, max_iter = kin.geometry.center_pose, FK_STEP_TOLERANCE, 1
    elif case == "unreachable start":
        q, x0, tol = kin.inverse(kin.geometry.center_pose), [0.0, 0.0, -3.0, 0.0], 1e-12
    else:  # a NaN joint: the update is NaN, every halving of it is outside the workspace
        q = kin.inverse(kin.geometry.center_pose)
        q[2] = math.nan
        x0, tol = kin.geometry.center_pose, FK_STEP_TOLERANCE
    with pytest.raises(H4KinematicsError) as raised:
        kin.forward(q, x0, tol=tol, max_iter=max_iter)
    got, out, info = _kernel_solve(geometry, q, x0, tol, max_iter)
    assert got == status
    assert np.all(np.isnan(out))  # not written
    assert ck.forward_message(got, info, tol, max_iter) == str(raised.value)


def test_singular_jx_gives_the_reference_status_and_message(robot):
    """Four identical chains: the rows of Jx are equal, the second pivot is exactly zero."""
    geo = robot.kin.geometry
    same = dataclasses.replace(
        geo,
        motor_points=np.tile(geo.motor_points[0], (4, 1)),
        motor_axes=np.tile(geo.motor_axes[0], (4, 1)),
        azimuths=np.full(4, geo.azimuths[0]),
        bar_joints=np.tile(geo.bar_joints[0], (2, 1)),
        attachments=np.tile(geo.attachments[0], (4, 1)),
        branches=np.full(4, geo.branches[0]),
    )
    x = [float(v) for v in geo.center_pose]
    q = InverseSolver(same).solve(*x)
    x0 = [x[0] + 1e-3, x[1], x[2], x[3]]
    with pytest.raises(SingularPose) as raised:
        NewtonSolver(same).solve(q, x0, FK_STEP_TOLERANCE)
    status, _, info = _kernel_solve(ck.forward_geometry(same), q, x0, FK_STEP_TOLERANCE)
    assert status == ck.ForwardStatus.SINGULAR
    assert ck.forward_message(status, info, FK_STEP_TOLERANCE, FK_MAX_ITER) == str(raised.value)


def _loop_state(robot, x0):
    rt = np.full((ck.SNAPSHOT_ROWS, 4), np.nan)
    fk = np.zeros(ck.FK_STATE_SIZE)
    fk[0:4] = x0
    fk[4:8] = x0
    fk[17] = 2.0 * math.pi / robot.motors.encoder_counts_per_rev
    fk[18] = FK_STEP_TOLERANCE
    fk[19] = FK_MAX_ITER
    return rt, fk


def test_sample_pose_follows_the_reference_along_the_typical_move(robot, geometry):
    """The loop's use: counts in, one solve from the extrapolated pose, as the core did."""
    kin = robot.kin
    rpc = 2.0 * math.pi / robot.motors.encoder_counts_per_rev
    path = CartesianTrajectory(kin, np.array(PAPER_START), np.array(PAPER_TARGET), 0.15)
    rt, fk = _loop_state(robot, kin.geometry.center_pose)
    counts = np.zeros(4, dtype=np.int64)
    guess = np.array(kin.geometry.center_pose)
    prev = None
    worst = 0.0
    for t in np.arange(0.0, 0.16, 1e-3):
        sample = np.round(path.sample(t).q / rpc).astype(np.int64)
        assert ck.sample_pose(sample, counts, rt, fk, geometry) == ck.ForwardStatus.CONVERGED
        np.testing.assert_array_equal(counts, sample)
        q = sample * rpc
        np.testing.assert_array_equal(rt[ck.Q_ROW], q)
        x = kin.forward(q, guess, tol=FK_STEP_TOLERANCE)
        prev = x if prev is None else prev
        guess = 2.0 * x - prev
        prev = x
        worst = max(
            worst, float(np.max(np.abs(rt[ck.X_ROW] - x))), float(np.max(np.abs(fk[0:4] - guess)))
        )
    assert worst <= BOUND


def test_sample_pose_failure_clears_the_pose_and_the_extrapolation(robot, geometry):
    rt, fk = _loop_state(robot, [0.0, 0.0, -3.0, 0.0])  # an unreachable start
    fk[16] = 1.0
    counts = np.zeros(4, dtype=np.int64)
    status = ck.sample_pose(counts, counts, rt, fk, geometry)
    assert status == ck.ForwardStatus.UNREACHABLE
    assert np.all(np.isnan(rt[ck.X_ROW]))
    assert fk[16] == 0.0
    np.testing.assert_array_equal(fk[0:4], [0.0, 0.0, -3.0, 0.0])  # the start is kept


# ------------------------------------------------------------- compiled vs Python


def _compare(kernel, *args):
    """Run the kernel compiled and as Python on copies of args; return both results."""
    a = [v.copy() if isinstance(v, np.ndarray) else v for v in args]
    b = [v.copy() if isinstance(v, np.ndarray) else v for v in args]
    ra = kernel(*a)
    rb = kernel.py_func(*b)
    assert ra == rb
    for va, vb in zip(a, b, strict=True):
        if isinstance(va, np.ndarray):
            if va.dtype == np.bool_:
                np.testing.assert_array_equal(va, vb)
            else:
                np.testing.assert_allclose(va, vb, rtol=0.0, atol=BOUND, equal_nan=True)
    return ra


def test_forward_kernels_match_their_python_functions(robot, geometry):
    kin = robot.kin
    rng = np.random.default_rng(7)
    statuses = set()
    for x in cube_grid(kin.geometry, 4, 3):
        q = kin.inverse(x)
        info = np.zeros(ck.INFO_SIZE)
        for x0 in (x + rng.normal(0.0, 1e-3, 4), np.array([0.0, 0.0, -3.0, 0.0])):
            d = np.zeros(4)
            work = np.zeros((WORK_ROWS, 4))
            statuses.add(_compare(ck.forward_update, geometry, *x0, q, d, info, work))
            statuses.add(
                _compare(
                    ck.forward_recurrence,
                    geometry,
                    q,
                    x0,
                    FK_STEP_TOLERANCE,
                    FK_MAX_ITER,
                    np.zeros(4),
                    info,
                )
            )
            statuses.add(
                _compare(ck.forward_recurrence, geometry, q, x0, 1e-14, 2, np.zeros(4), info)
            )
        rt, fk = _loop_state(robot, x + rng.normal(0.0, 1e-4, 4))
        counts = np.round(q / fk[17]).astype(np.int64)
        statuses.add(
            _compare(ck.sample_pose, counts, np.zeros(4, dtype=np.int64), rt, fk, geometry)
        )
    assert statuses == {0, 1, 2}


@pytest.mark.parametrize("mode", ["feedforward", "paper"])
def test_cascade_step_matches_its_python_function(mode):
    ctl = CascadeController(
        Gains(control_mode=mode, kd_position=0.2), amplifier_gain=1.5, counts_per_rev=654000
    )
    rng = np.random.default_rng(3)
    statuses = set()
    for k in range(300):
        counts = rng.integers(-5000, 5000, 4)
        ref = rng.normal(0.0, 0.005 if k % 3 else 1.0, (5, 4))
        ref[0] += counts * ctl.rad_per_count
        if k % 50 == 7:
            ref[2, 1] = math.nan
        h = 1e-3 * (1 + k % 3)
        state = rng.normal(0.0, 1.0, (ck.LAW_STATE_ROWS, 4))
        state[ck.LAW_MISC, 2] = float(k % 2)
        for c in (counts, counts.astype(np.float64)):
            statuses.add(
                _compare(ck.cascade_step, c, ref, h, ctl._params, state, np.zeros(4, dtype=bool))
            )
    assert statuses == {0, 1, 2}


def test_publish_rows_matches_its_python_function():
    rng = np.random.default_rng(11)
    for measured in (False, True):
        for command in (ck.COMMAND_KEEP, ck.COMMAND_LAW, ck.COMMAND_ZERO):
            rt = rng.normal(size=(ck.SNAPSHOT_ROWS, 4))
            sp = rng.normal(size=(ck.SETPOINT_ROWS, 4))
            law = rng.normal(size=(ck.LAW_STATE_ROWS, 4))
            _compare(ck.publish_rows, rt, sp, measured, law, command)
            before = rt.copy()
            ck.publish_rows(rt, sp, measured, law, command)
            np.testing.assert_array_equal(rt[ck.QD_ROW], law[ck.LAW_QD])
            expected = {
                ck.COMMAND_KEEP: before[ck.VOLTAGE_ROW],
                ck.COMMAND_ZERO: 0.0,
                ck.COMMAND_LAW: law[ck.LAW_VOLTAGE],
            }[command]
            np.testing.assert_array_equal(rt[ck.VOLTAGE_ROW], expected)
            rows = (rt[ck.Q_ROW], np.zeros(4), rt[ck.X_ROW]) if measured else (sp[0], sp[3], sp[4])
            for row, want in zip(
                (ck.Q_DESIRED_ROW, ck.QD_DESIRED_ROW, ck.X_DESIRED_ROW), rows, strict=True
            ):
                np.testing.assert_array_equal(rt[row], want)
