"""Programs: parsing, YAML, and the refusals made before any motion (naming the waypoint)."""

from __future__ import annotations

import numpy as np
import pytest

from h4_control.control.cycle import cycle_points, standard_cycle
from h4_control.control.planner import Limits
from h4_control.control.program import (
    MAX_WAYPOINTS,
    Gripper,
    Waypoint,
    load_program,
    parse_program,
    validate_program,
)
from h4_control.errors import InvalidMoveError, OutOfWorkspaceError
from h4_control.interfaces import Space
from h4_control.model.robot_params import default_robot_file, load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot(default_robot_file())


@pytest.fixture(scope="module")
def lim(robot):
    return Limits.from_motors(robot.motors).resolved(robot.kin.geometry)


START = np.array([0.0, 0.0, -0.5, 0.0])


def _wp(x, y, z, theta=0.0, **kw):
    return {"target": [x, y, z, theta], **kw}


def test_parse_reads_mappings_with_names_and_defaults():
    p = parse_program([_wp(0, 0, -0.5), _wp(0, 0, -0.45, gripper="pick", dwell=0.02)], 3)
    assert p.loop == 3
    assert p.waypoints[0] == Waypoint((0.0, 0.0, -0.5, 0.0))
    assert p.waypoints[1].gripper == Gripper.PICK
    assert p.waypoints[1].stops


def test_loop_zero_means_once():
    assert parse_program([_wp(0, 0, -0.5)], 0).loop == 1


@pytest.mark.parametrize(
    ("waypoints", "match"),
    [
        ([], "empty program"),
        ([_wp(0, 0, -0.5)] * 10_000, "10000 waypoints: at most 1000"),
        ("not a list", "must be a list"),
        ([42], "waypoint 0 must be a mapping"),
        ([_wp(0, 0, -0.5), {"target": [0, 0]}], "waypoint 1 target must have 4 values"),
        ([_wp(0, 0, -0.5), {"target": ["a", 0, 0, 0]}], "waypoint 1 target must be 4 numbers"),
        ([_wp(0, 0, -0.5, dwell=-0.1)], "waypoint 0: dwell -0.1 s must be in"),
        ([_wp(0, 0, -0.5, blend="x")], "waypoint 0: blend must be a number"),
        ([_wp(0, 0, -0.5, blend=-1.0)], "waypoint 0: blend -1 m must be finite"),
        ([_wp(0, 0, -0.5, gripper="squeeze")], "waypoint 0: unknown gripper action"),
        ([_wp(0, 0, -0.5, space=7)], "waypoint 0: unknown space 7"),
        ([{"target": [0, 0, -0.5, 0], "speed": 1}], "waypoint 0: unknown key"),
    ],
)
def test_malformed_programs_are_refused_naming_the_waypoint(waypoints, match):
    with pytest.raises(InvalidMoveError, match=match):
        parse_program(waypoints)


def test_the_largest_program_is_accepted():
    assert len(parse_program([_wp(0, 0, -0.5)] * MAX_WAYPOINTS).waypoints) == MAX_WAYPOINTS


def test_unreachable_and_out_of_cube_waypoints_are_refused(robot, lim):
    kin = robot.kin
    p = parse_program([_wp(0, 0, -0.5), _wp(0.2, 0, -0.5)])
    with pytest.raises(OutOfWorkspaceError, match=r"waypoint 1 x = 0\.2000 m is outside"):
        validate_program(kin, lim, p, START)
    p = parse_program([_wp(0, 0, -0.5), {"target": [3.0, 0, 0, 0], "space": "joint"}])
    with pytest.raises(OutOfWorkspaceError, match="waypoint 1 needs q1"):
        validate_program(kin, lim, p, START)


def test_a_blend_wider_than_half_a_segment_is_refused(robot, lim):
    kin = robot.kin
    ok = [_wp(0, 0, -0.5), _wp(0, 0, -0.45, blend=0.025), _wp(0.1, 0, -0.45)]
    validate_program(kin, lim, parse_program(ok), START)
    wide = [_wp(0, 0, -0.5), _wp(0, 0, -0.45, blend=0.026), _wp(0.1, 0, -0.45)]
    with pytest.raises(InvalidMoveError, match=r"waypoint 1: blend 26.0 mm .* previous segment"):
        validate_program(kin, lim, parse_program(wide), START)
    last = [_wp(0, 0, -0.5), _wp(0, 0, -0.45, blend=0.01)]
    with pytest.raises(InvalidMoveError, match=r"waypoint 1: blend 10\.0 mm at the last"):
        validate_program(kin, lim, parse_program(last), START)


def test_joint_waypoints_get_their_pose(robot, lim):
    kin = robot.kin
    q = kin.inverse(np.array([0.05, 0.02, -0.45, 0.1]))
    p = parse_program([{"target": list(q), "space": int(Space.JOINT)}])
    X, Q = validate_program(kin, lim, p, START)
    np.testing.assert_allclose(X[0], [0.05, 0.02, -0.45, 0.1], atol=1e-9)
    np.testing.assert_allclose(Q[0], q)


def test_yaml_round_trip(tmp_path):
    f = tmp_path / "p.yaml"
    f.write_text(
        "loop: 2\nwaypoints:\n  - {target: [0, 0, -0.5, 0]}\n"
        "  - {target: [0, 0, -0.45, 0], gripper: place, dwell: 0.02}\n"
    )
    p = load_program(f)
    assert p.loop == 2
    assert p.waypoints[1].gripper == Gripper.PLACE
    assert load_program(f, loop=5).loop == 5
    (tmp_path / "bad.yaml").write_text("waypoints: 3\n")
    with pytest.raises(InvalidMoveError, match="must be a list"):
        load_program(tmp_path / "bad.yaml")
    with pytest.raises(InvalidMoveError, match="cannot read"):
        load_program(tmp_path / "missing.yaml")


def test_standard_cycle_is_valid_and_spans_305_mm(robot, lim):
    geo = robot.kin.geometry
    pick, place = cycle_points(geo)
    assert np.linalg.norm(np.subtract(place[:3], pick[:3])) == pytest.approx(0.305)
    assert 4.0 * (place[3] - pick[3]) == pytest.approx(np.pi / 2)
    p = standard_cycle(geo, dwell=0.02, count=3)
    assert p.loop == 3
    assert [w.gripper for w in p.waypoints].count(Gripper.PICK) == 1
    validate_program(robot.kin, lim, p, np.array(pick))


def test_the_documented_example_plans(tmp_path, robot):
    import h4_control.control.program as module
    from h4_control.control.program_planner import plan_program
    from h4_control.model.dynamics import H4Dynamics

    doc = module.__doc__
    block = doc[doc.index("    loop: 1") :].split("\n\"\"\"")[0]
    text = "\n".join(line[4:] for line in block.splitlines())
    (tmp_path / "example.yaml").write_text(text)
    program = load_program(tmp_path / "example.yaml")
    assert len(program.waypoints) == 5
    kin = robot.kin
    start = np.array([0.0, 0.0, -0.45, 0.0])
    plan = plan_program(
        kin,
        H4Dynamics(kin, robot.dynamics),
        Limits.from_motors(robot.motors),
        program,
        kin.inverse(start),
        start_x=start,
        payload_mass=0.5,
    )
    assert [on for _, on in plan.events] == [True]
    assert not plan.periodic
