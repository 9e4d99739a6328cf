"""A program planned as one table: rest to rest, within the limits, events and waypoint rows."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from h4_control.control.cycle import standard_cycle
from h4_control.control.path_checks import _limit_check
from h4_control.control.planner import Limits
from h4_control.control.program import Gripper, parse_program
from h4_control.control.program_planner import leg_bound, plan_program
from h4_control.errors import InvalidMoveError, OutOfWorkspaceError
from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import default_robot_file, load_robot

PAYLOAD = 0.1


@pytest.fixture(scope="module")
def robot():
    return load_robot(default_robot_file())


@pytest.fixture(scope="module")
def setup(robot):
    kin = robot.kin
    dyn = H4Dynamics(kin, replace(robot.dynamics, payload_mass=PAYLOAD))
    lim = Limits.from_motors(robot.motors)
    program = standard_cycle(kin.geometry, dwell=0.02, count=3)
    start = np.array(program.waypoints[0].target)
    plan = plan_program(kin, dyn, lim, program, kin.inverse(start), start_x=start)
    return kin, dyn, lim, program, plan


def test_table_is_rest_to_rest_and_within_the_limits(setup):
    kin, dyn, lim, _, plan = setup
    t = plan.table.table
    for a in (t.qd, t.qdd, t.xd, t.xdd):
        np.testing.assert_allclose(a[[0, -1]], 0.0, atol=1e-9)
    assert plan.table.dt == 1e-3
    assert plan.table.n == round(plan.duration / 1e-3) + 1
    resolved = lim.resolved(kin.geometry)
    check = _limit_check(t.q, t.qd, t.qdd, t.x, dyn.inverse_dynamics, resolved, 0.8, tau=t.tau_ff)
    assert check.reason is None
    assert plan.peak_torque <= plan.torque_limit + 1e-9
    assert plan.peak_joint_speed <= 0.8 * lim.peak_speed


def test_rows_are_consistent_and_the_acceleration_continuous(setup):
    _, _, _, _, plan = setup
    t = plan.table.table
    dt = plan.table.dt
    np.testing.assert_allclose(np.gradient(t.x, dt, axis=0)[1:-1], t.xd[1:-1], atol=0.02)
    # A bang-bang profile steps by up to twice the peak acceleration within one row; the
    # averaging window (3 ms) spreads every step over three rows at least.
    steps = np.max(np.linalg.norm(np.diff(t.xdd[:, :3], axis=0), axis=1))
    assert steps < 0.8 * plan.peak_acceleration


def test_feedforward_carries_the_payload_between_pick_and_place(setup):
    _, dyn, _, _, plan = setup
    t = plan.table.table
    events = plan.events
    assert [on for _, on in events] == [True, False] * 3
    pick, place = events[2][0], events[3][0]
    inside = slice(pick + 1, place)
    loaded = dyn.with_payload(True).inverse_dynamics(
        t.q[inside], t.qd[inside], t.qdd[inside], t.x[inside]
    )
    np.testing.assert_allclose(t.tau_ff[inside], loaded, atol=1e-9)
    after = slice(place + 1, events[4][0])
    empty = dyn.inverse_dynamics(t.q[after], t.qd[after], t.qdd[after], t.x[after])
    np.testing.assert_allclose(t.tau_ff[after], empty, atol=1e-9)


def test_waypoint_rows_and_dwells(setup):
    _, _, _, program, plan = setup
    t = plan.table.table
    rows = plan.waypoint_rows
    assert rows.shape == (3, len(program.waypoints))
    assert np.all(np.diff(rows.reshape(-1)) >= 0)
    for run in range(3):
        for i, w in enumerate(program.waypoints):
            x = t.x[rows[run, i]]
            if w.stops:
                np.testing.assert_allclose(x, w.target, atol=3e-5)
            else:  # a blended corner passes within its zone
                assert np.linalg.norm(x[:3] - np.array(w.target[:3])) < w.blend
    # The place's 20 ms dwell: 20 rows at rest after the arrival.
    place = rows[1, [w.gripper for w in program.waypoints].index(Gripper.PLACE)]
    np.testing.assert_allclose(t.qd[place : place + 21], 0.0, atol=1e-12)
    # Runs 2 and 3 are the same motion.
    a, b = rows[1, 0], rows[2, 0]
    n = b - a
    np.testing.assert_allclose(t.q[a : a + n], t.q[b : b + n], atol=1e-12)


def test_cycle_beats_the_quintic_moves_and_nears_the_bound(setup, robot):
    kin, dyn, lim, _, plan = setup
    assert plan.cycle_time < 0.582 + 0.04  # six quintic moves from rest, plus the dwells
    assert plan.bound <= plan.cycle_time <= 1.10 * plan.bound
    leg = plan.legs[-1]
    b = leg_bound(kin, dyn.with_payload(leg.carrying), lim, leg.path)
    assert b == pytest.approx(leg.bound)
    assert leg.bound < leg.duration


def test_refusals_name_the_waypoint(setup):
    kin, dyn, lim, _, _ = setup
    start = np.array([0.0, 0.0, -0.5, 0.0])
    q0 = kin.inverse(start)
    bad = parse_program([{"target": [0, 0, -0.5, 0]}, {"target": [0, 0, -0.7, 0]}])
    with pytest.raises(OutOfWorkspaceError, match="waypoint 1 z"):
        plan_program(kin, dyn, lim, bad, q0, start_x=start)
    with pytest.raises(InvalidMoveError, match="10000 waypoints"):
        plan_program(kin, dyn, lim, [{"target": [0, 0, -0.5, 0]}] * 10_000, q0, start_x=start)
    with pytest.raises(InvalidMoveError, match="empty program"):
        plan_program(kin, dyn, lim, [], q0, start_x=start)


def test_a_blended_program_of_lines(setup):
    kin, dyn, lim, _, _ = setup
    start = np.array([0.0, 0.0, -0.5, 0.0])
    waypoints = [
        {"target": [0.05, 0.0, -0.5, 0.0], "blend": 0.02},
        {"target": [0.05, 0.05, -0.45, 0.2], "blend": 0.02},
        {"target": [-0.05, 0.05, -0.45, 0.0]},
    ]
    plan = plan_program(kin, dyn, lim, waypoints, kin.inverse(start), start_x=start)
    assert len(plan.legs) == 1  # the blends keep it moving through the corners
    t = plan.table.table
    inner = t.xd[1:-1, :3]
    assert np.min(np.linalg.norm(inner, axis=1)) > 0.0
    np.testing.assert_allclose(t.x[-1], waypoints[-1]["target"], atol=1e-9)


def test_path_terms_take_each_rows_model(setup):
    from h4_control.control.program_planner import program_path_terms
    from h4_control.control.time_scaling import P_G, path_terms

    _, dyn, _, _, plan = setup
    assert plan.payload_mass == PAYLOAD
    terms = program_path_terms(plan, H4Dynamics(dyn.kin, replace(dyn.params, payload_mass=0.0)))
    assert terms.shape[0] == plan.table.n
    assert plan.carrying.sum() > 0
    assert not plan.carrying.all()
    t = plan.table.table
    k = int(np.argmax(plan.carrying))
    model = dyn.with_payload(True)
    zero = np.zeros((1, 4))
    np.testing.assert_allclose(
        terms[k, P_G], model.inverse_dynamics(t.q[k : k + 1], zero, zero, t.x[k : k + 1])[0]
    )
    whole = path_terms(plan.table, dyn.inverse_dynamics)
    np.testing.assert_array_equal(terms[~plan.carrying], whole[~plan.carrying])


def test_the_loops_entry_point_takes_the_models_method_and_a_payload(setup, robot):
    from h4_control.control.program import Waypoint

    kin, _, lim, _, plan = setup
    empty = H4Dynamics(kin, robot.dynamics)
    program = standard_cycle(kin.geometry, dwell=0.02)
    start = np.array(program.waypoints[0].target)
    one = plan_program(
        kin,
        empty.inverse_dynamics,
        lim,
        list(program.waypoints),
        kin.inverse(start),
        start_x=start,
        margin=0.8,
        dt=1e-3,
        payload_mass=PAYLOAD,
    )
    assert one.periodic  # the cycle ends at its pick point: it can run again as it is
    a, b = plan.waypoint_rows[1, 0], plan.waypoint_rows[2, 0]
    np.testing.assert_allclose(
        one.table.table.tau_ff, plan.table.table.tau_ff[a : b + 1], atol=1e-9
    )
    assert one.cycle_time == pytest.approx(plan.cycle_time)
    away = plan_program(
        kin, empty, lim, [Waypoint((0.0, 0.0, -0.45, 0.0))], kin.inverse(start), start_x=start
    )
    assert not away.periodic
    with pytest.raises(InvalidMoveError, match="nominal model"):
        plan_program(kin, print, lim, program, kin.inverse(start), start_x=start)
