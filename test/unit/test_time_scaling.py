"""The time scaling of the active trajectory: path terms, the ramp, the scaled setpoint."""

from __future__ import annotations

import numpy as np
import pytest

from h4_control.control import time_scaling as ts
from h4_control.control.orders import prepare_track
from h4_control.control.planner import Limits, plan_move
from h4_control.control.records import ControllerConfig
from h4_control.interfaces import Space
from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import load_robot
from h4_control.simulation import CONFIG, PAPER_START, PAPER_TARGET

DT = 1e-3
RATE, ACCELERATION = 50.0, 2500.0  # the shipped ramp bounds (1/s, 1/s^2)


@pytest.fixture(scope="module")
def move():
    """The paper's typical move: its track, its dynamics model and the ramp's parameters."""
    robot = load_robot(CONFIG)
    dyn = H4Dynamics(robot.kin, robot.dynamics)
    limits = Limits.from_motors(robot.motors).resolved(robot.kin.geometry)
    q0 = robot.kin.inverse(np.asarray(PAPER_START))
    plan = plan_move(
        robot.kin,
        dyn.inverse_dynamics,
        limits,
        q0,
        PAPER_TARGET,
        Space.CARTESIAN,
        0.15,
        start_x=PAPER_START,
    )
    path = ts.path_terms(plan.table, dyn.inverse_dynamics)
    track = prepare_track(plan.table, path, ControllerConfig())
    torque = 0.8 * limits.peak_torque
    prm = ts.scale_params(
        ts.ScaleLimits(RATE, ACCELERATION, torque),
        DT,
        2.0,
        0.0,
        (dyn.viscous, dyn.coulomb, dyn.friction_velocity),
    )
    return plan, path, track, prm, dyn, torque


def _ramp(path, prm, s, r, target, cycles):
    """Run the ramp; return the states and the setpoint rows of each cycle."""
    sc = np.array([s, r, 0.0, target, 0.0, 0.0])
    states, rows = [], []
    out = np.zeros((5, 4))
    for _ in range(cycles):
        status = ts.advance(path, sc, prm, 1)
        ts.scaled_setpoint(path, sc, prm, out)
        states.append(sc.copy())
        rows.append(out.copy())
        if status != ts.ADVANCING:
            break
    return np.array(states), np.array(rows), status


def test_the_path_terms_give_back_the_planned_torque_at_full_speed(move):
    plan, path, _track, prm, _dyn, _torque = move
    t = plan.table.table
    friction = np.array([[ts._friction(v, j, prm) for j, v in enumerate(row)] for row in t.qd])
    rebuilt = path[:, ts.P_G] + path[:, ts.P_I] + friction
    np.testing.assert_allclose(rebuilt, t.tau_ff, atol=1e-9)


def test_at_full_speed_the_scaled_setpoint_is_the_prepared_row(move):
    _plan, path, track, prm, _dyn, _torque = move
    out = np.zeros((5, 4))
    for k in (0, 1, 40, 75, track.rows.shape[0] - 3, track.rows.shape[0] - 1):
        ts.scaled_setpoint(path, np.array([k, 1.0, 0.0, 1.0, 0.0, 0.0]), prm, out)
        np.testing.assert_allclose(out, track.rows[k], rtol=1e-12, atol=1e-9)


def test_the_scaled_torque_is_the_model_of_the_scaled_motion(move):
    """(T1): the inverse dynamics of qd = r q', qdd = r^2 q'' + rd q'."""
    plan, path, _track, prm, dyn, _torque = move
    t = plan.table.table
    k, r, rd = 60, 0.6, -12.0
    no_lookahead = prm.copy()
    no_lookahead[4] = 0.0
    out = np.zeros((5, 4))
    ts.scaled_setpoint(path, np.array([k, r, rd, 0.0, 0.0, 0.0]), no_lookahead, out)
    qd = r * t.qd[k]
    qdd = r * r * t.qdd[k] + rd * t.qd[k]
    want = dyn.inverse_dynamics(t.q[k][None], qd[None], qdd[None], t.x[k][None])[0]
    np.testing.assert_allclose(out[2], want, atol=1e-9)
    np.testing.assert_allclose(out[3], qd)


@pytest.mark.parametrize("at", [20, 50, 75, 110])
def test_a_stop_ramps_to_rest_on_the_line_within_the_torque_limit(move, at):
    plan, path, _track, prm, _dyn, torque = move
    states, rows, status = _ramp(path, prm, float(at), 1.0, 0.0, 2000)
    assert status in (ts.AT_REST, ts.AT_END)
    assert states[-1, ts.S_R] == 0.0 or status == ts.AT_END
    # The time scale never leaves [0, 1], its rate and second derivative stay bounded.
    r = states[:, ts.S_R]
    assert np.all((r >= 0.0) & (r <= 1.0))
    assert np.max(np.abs(states[:, ts.S_RD])) <= RATE + 1e-9
    assert np.max(np.abs(np.diff(states[:, ts.S_RD]))) <= ACCELERATION * DT + 1e-9
    # The model's torque within the limit (to 1e-5: its bound is taken at the state the
    # step reaches, by a second pass), or where the planned move itself was.
    planned = np.max(np.abs(plan.table.table.tau_ff))
    assert np.max(np.abs(rows[:, 2])) <= max(torque, planned) * (1 + 1e-5)
    # x_desired on the planned line (Hermite between samples of a straight path).
    a, b = np.asarray(PAPER_START[:3]), np.asarray(PAPER_TARGET[:3])
    u = (b - a) / np.linalg.norm(b - a)
    d = rows[:, 4, :3] - a
    np.testing.assert_allclose(d - np.outer(d @ u, u), 0.0, atol=1e-8)
    # The path position only moves forward.
    assert np.all(np.diff(states[:, ts.S_POS]) >= 0.0)


def test_the_prediction_is_the_ramp_itself(move):
    _plan, path, _track, prm, _dyn, _torque = move
    states, rows, status = _ramp(path, prm, 50.0, 1.0, 0.0, 2000)
    assert status == ts.AT_REST
    cycles, length = ts.predict_rest(path, 50.0, 1.0, 0.0, prm)
    assert cycles == len(states)
    x0 = np.zeros((5, 4))
    ts.scaled_setpoint(path, np.array([50.0, 1.0, 0.0, 0.0, 0.0, 0.0]), prm, x0)
    xs = np.vstack([x0[4, :3], rows[:, 4, :3]])
    assert length == pytest.approx(np.sum(np.linalg.norm(np.diff(xs, axis=0), axis=1)))


def test_an_override_settles_on_its_target_and_resumes(move):
    _plan, path, _track, prm, _dyn, _torque = move
    states, _rows, _status = _ramp(path, prm, 10.0, 1.0, 0.5, 60)
    assert states[-1, ts.S_R] == 0.5
    assert states[-1, ts.S_RD] == 0.0
    back, _, _ = _ramp(path, prm, states[-1, ts.S_POS], 0.5, 1.0, 60)
    assert back[-1, ts.S_R] == 1.0


def test_a_path_of_one_sample_is_at_its_end(move):
    _plan, _path, _track, prm, _dyn, _torque = move
    one = np.zeros((1, ts.PATH_ROWS, 4))
    sc = np.array([0.0, 1.0, 0.0, 1.0, 0.0, 0.0])
    assert ts.advance(one, sc, prm, 1) == ts.AT_END
    out = np.full((5, 4), np.nan)
    ts.scaled_setpoint(one, sc, prm, out)
    assert np.all(np.isfinite(out))
