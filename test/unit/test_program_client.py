"""The operator's program commands: parsing, the goal, the printed record (no ROS graph)."""

from __future__ import annotations

import argparse
import json

import pytest

from h4_control.control.program import Gripper
from h4_control.errors import CommandError, UsageError
from h4_control.model.robot_params import default_robot_file, load_robot
from h4_control.operator.program_client import (
    add_program_parsers,
    format_program_record,
    program_goal,
    program_of,
)


@pytest.fixture(scope="module")
def geometry():
    return load_robot(default_robot_file()).kin.geometry


def _parse(*words):
    parser = argparse.ArgumentParser(prog="h4")
    sub = parser.add_subparsers(dest="command", required=True)
    add_program_parsers(sub)
    return parser.parse_args(list(words))


def test_cycle_command_builds_the_standard_cycle(geometry):
    args = _parse("cycle", "--count", "100", "--dwell", "0.02", "--payload", "1", "--json")
    assert (args.count, args.dwell, args.payload, args.json) == (100, 0.02, 1.0, True)
    program = program_of(args, geometry)
    assert program.loop == 100
    assert len(program.waypoints) == 7
    assert program.waypoints[0].gripper == Gripper.PICK
    assert program.waypoints[0].target[2] == pytest.approx(-0.5)
    lower = program_of(_parse("cycle", "--z", "-450", "--blend", "5"), geometry)
    assert lower.waypoints[1].target[2] == pytest.approx(-0.425)
    assert lower.waypoints[1].blend == pytest.approx(0.005)


@pytest.mark.parametrize(
    ("words", "match"),
    [
        (("cycle", "--count", "0"), "--count 0"),
        (("cycle", "--payload", "-1"), "--payload -1 kg"),
        (("cycle", "--dwell", "-0.1"), "dwell -0.1 s"),
        (("cycle", "--z", "nan"), "--z nan"),
    ],
)
def test_bad_cycle_arguments_are_usage_errors(geometry, words, match):
    with pytest.raises(UsageError, match=match):
        program_of(_parse(*words), geometry)


def test_program_command_reads_the_file(tmp_path, geometry):
    f = tmp_path / "p.yaml"
    f.write_text("waypoints:\n  - {target: [0, 0, -0.5, 0]}\n  - {target: [0, 0, -0.45, 0]}\n")
    program = program_of(_parse("program", str(f), "--loop", "3"), geometry)
    assert program.loop == 3
    goal = program_goal(program)
    assert goal.loop == 3
    assert [list(w.target) for w in goal.waypoints] == [[0, 0, -0.5, 0], [0, 0, -0.45, 0]]
    f.write_text("waypoints: []\n")
    with pytest.raises(CommandError, match="empty program"):
        program_of(_parse("program", str(f)), geometry)


def test_goal_carries_every_field(geometry):
    goal = program_goal(program_of(_parse("cycle", "--dwell", "0.02"), geometry))
    w = goal.waypoints[3]
    assert w.gripper == Gripper.PLACE
    assert w.dwell == pytest.approx(0.02)
    assert goal.waypoints[1].blend == pytest.approx(0.0125)


def test_record_text_and_json():
    record = {
        "what": "standard cycle at z = -500 mm",
        "runs": 2,
        "success": True,
        "message": "done",
        "cycles": 2,
        "waypoint": 6,
        "cycle_time_mean": 0.41,
        "cycle_time_min": 0.40,
        "cycle_time_max": 0.42,
        "tracking_error_max": 0.0006,
        "cancelled": False,
        "planned": {
            "cycle_time": 0.406,
            "bound": 0.398,
            "peak_speed": 4.4,
            "peak_acceleration": 84.0,
            "peak_torque": 11.98,
            "torque_limit": 12.0,
        },
        "faults": [],
    }
    text = format_program_record(record)
    assert "cycle time: mean 0.410 s, min 0.400 s, max 0.420 s" in text
    assert "largest tracking error: 0.600 mm" in text
    assert "ratio 1.020" in text
    assert "faults: none" in text
    assert json.loads(json.dumps(record)) == record
