"""The offline closed loop of a program: the core follows its table, the plant its vacuum."""

from __future__ import annotations

import numpy as np
import pytest

from h4_control.control.cycle import standard_cycle
from h4_control.interfaces import Mode
from h4_control.model.robot_params import default_robot_file, load_robot
from h4_control.program_simulation import simulate_program


@pytest.fixture(scope="module")
def robot():
    return load_robot(default_robot_file())


def test_standard_cycle_tracks_within_a_millimetre(robot):
    program = standard_cycle(robot.kin.geometry, dwell=0.02, count=1)
    run = simulate_program(program, robot=robot, payload_mass=0.1, settle=0.02)
    r = run.result
    assert r.faults == ()
    assert not np.any(r.mode == int(Mode.FAULT))
    assert r.metrics.max_position_error < 1e-3
    assert r.metrics.final_position_error < 5e-4  # 20 ms after the end, settling
    k0 = run.start_cycle
    # The command's vacuum follows the plan's events, as early as the feedforward.
    on, off = (row for row, _ in run.plan.events)
    assert not run.vacuum[k0 - 1]
    assert run.vacuum[k0 + on]
    assert not run.vacuum[k0 + off]
    assert np.all(run.vacuum[k0 + on : k0 + off - 2])
    np.testing.assert_allclose(
        r.x_desired[k0 + run.plan.table.n - 1], program.waypoints[-1].target, atol=1e-9
    )


def test_a_wrong_payload_in_the_model_shows_in_the_tracking(robot):
    program = standard_cycle(robot.kin.geometry, count=1)
    right = simulate_program(program, robot=robot, payload_mass=1.0, settle=0.0)
    wrong = simulate_program(program, robot=robot, payload_mass=1.0, model_payload=0.0, settle=0.0)
    assert right.result.metrics.max_position_error < 2e-3
    assert wrong.result.metrics.max_position_error > 5.0 * right.result.metrics.max_position_error


def _error_after(run, stall: tuple[int, int] | None) -> float:
    """The largest distance of the nacelle from its setpoint outside the stall (m)."""
    res, i0 = run.result, run.start_cycle
    e = np.linalg.norm(res.x_true[:, :3] - res.x_desired[:, :3], axis=1)
    if stall is not None:
        e[i0 + stall[0] : i0 + stall[0] + stall[1]] = 0.0  # rows repeated, not measured
    return float(e[i0:].max())


@pytest.mark.parametrize("at", [145, 245])  # across at full speed; the approach to a place
def test_the_drive_carries_the_cycle_through_a_controller_stall_of_15_ms(robot, at):
    # The drive runs the law on the 20 planned cycles, the gripper's events with them, and
    # the controller's rate after the gap is the path's: the error stays near its own.
    program = standard_cycle(robot.kin.geometry, count=1)
    alone = _error_after(simulate_program(program, robot=robot, payload_mass=0.1), None)
    stall = (at, 15)
    run = simulate_program(program, robot=robot, payload_mass=0.1, stall=stall)
    assert not run.result.faults
    assert _error_after(run, stall) < alone + 0.2e-3
