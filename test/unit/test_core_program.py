"""A program through the controller core: one trajectory, the gripper's events, the stop.

Its legs use the controller's ``program_margin`` of the motors, the ramps of a stop too.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from h4_control.control.core import ControllerCore
from h4_control.control.cycle import standard_cycle
from h4_control.control.records import ControllerConfig
from h4_control.errors import ParameterError
from h4_control.interfaces import Mode
from h4_control.model.robot_params import load_robot
from h4_control.plant.drive_model import DriveConfig, DriveModel
from h4_control.simulation import CONFIG

DT = 1e-3


class Loop:
    """The core against the drive model with the graph's one-sample delay."""

    def __init__(self, robot) -> None:
        start = standard_cycle(robot.kin.geometry).waypoints[0].target
        self.core = ControllerCore(robot)
        self.drive = DriveModel(robot, config=DriveConfig(initial_pose=tuple(start)))
        self.k = 0
        self.pending = None
        self.vacuum: list[bool] = []
        self.echo: list[bool] = []
        self.sample = self.drive.step(DT)

    def run(self, n: int) -> None:
        for _ in range(n):
            s = self.sample
            out = self.core.step(s.counts, int(s.status), s.command_seq, self.k)
            self.vacuum.append(out.vacuum)
            if self.pending is not None:
                p = self.pending
                self.drive.command(p.voltage, p.enable, p.seq, vacuum=p.vacuum)
            self.sample = self.drive.step(DT)
            self.echo.append(bool(self.sample.vacuum))
            self.pending = out
            self.k += 1


@pytest.fixture
def loop():
    robot = load_robot(CONFIG)
    rig = Loop(robot)
    rig.run(2)
    assert rig.core.handle_enable(True)[0]
    rig.run(20)
    return rig


def test_a_program_runs_as_one_trajectory_with_its_gripper(loop):
    program = standard_cycle(loop.core.robot.kin.geometry)
    answer, plan = loop.core.handle_program(list(program.waypoints), 2)
    assert answer.accepted, answer.message
    assert plan is not None
    loop.run(plan.table.n + 100)
    snap = loop.core.snapshot()
    assert snap.mode == Mode.HOLDING, snap.faults
    np.testing.assert_allclose(snap.x_desired, plan.table.table.x[-1], atol=1e-12)
    assert snap.tracking_error_max < 1e-3  # m, feedforward
    vacuum = np.array(loop.vacuum)
    # On at each pick, off at each place, in the order of the plan's events.
    switches = np.flatnonzero(np.diff(vacuum.astype(int)))
    assert len(switches) == len(plan.events) == 4
    assert [bool(vacuum[k + 1]) for k in switches] == [on for _, on in plan.events]
    assert any(loop.echo)  # the drive applied it


def test_a_program_refused_names_the_waypoint_and_moves_nothing(loop):
    program = standard_cycle(loop.core.robot.kin.geometry)
    waypoints = list(program.waypoints)
    far = (
        waypoints[3]._replace(target=(5.0, 0.0, -0.5, 0.0))
        if hasattr(waypoints[3], "_replace")
        else type(waypoints[3])(
            target=(5.0, 0.0, -0.5, 0.0),
            space=waypoints[3].space,
            blend=waypoints[3].blend,
            dwell=waypoints[3].dwell,
            gripper=waypoints[3].gripper,
        )
    )
    waypoints[3] = far
    answer, plan = loop.core.handle_program(waypoints, 1)
    assert not answer.accepted
    assert plan is None
    assert "waypoint 3" in answer.message
    loop.run(10)
    assert loop.core.snapshot().mode == Mode.IDLE


def test_a_stop_ends_a_program_on_its_path(loop):
    program = standard_cycle(loop.core.robot.kin.geometry)
    answer, _plan = loop.core.handle_program(list(program.waypoints), 5)
    assert answer.accepted, answer.message
    loop.run(300)
    ok, msg = loop.core.handle_stop()
    assert ok, msg
    loop.run(1)
    assert loop.core.snapshot().mode == Mode.STOPPING
    loop.run(200)
    snap = loop.core.snapshot()
    assert snap.mode == Mode.HOLDING, snap.faults
    assert snap.path_position == 0.0  # a hold: no trajectory
    assert len(loop.vacuum) == loop.k


def test_a_program_uses_the_program_margin_of_the_motors(loop):
    cfg = loop.core.config
    assert cfg.program_margin > cfg.margin
    program = standard_cycle(loop.core.robot.kin.geometry)
    answer, plan = loop.core.handle_program(list(program.waypoints), 1)
    assert answer.accepted, answer.message
    peak = loop.core.limits.peak_torque
    assert plan.torque_limit == pytest.approx(cfg.program_margin * peak)
    assert cfg.margin * peak < plan.peak_torque <= plan.torque_limit + 1e-9


@pytest.mark.parametrize("cycles", [290, 310])
def test_a_stop_brakes_at_once_where_a_program_uses_more_than_the_margin(loop, cycles):
    """The ramps keep the torque within the program's margin, not the single moves'.

    Within the single moves' margin, a stop on this stretch of the return leg (its model
    torque above it) would have to wait tens of milliseconds before braking.
    """
    program = standard_cycle(loop.core.robot.kin.geometry)
    answer, _plan = loop.core.handle_program(list(program.waypoints), 3)
    assert answer.accepted, answer.message
    loop.run(cycles)
    ok, msg = loop.core.handle_stop()
    assert ok, msg
    loop.run(2)
    snap = loop.core.snapshot()
    assert snap.mode == Mode.STOPPING
    assert snap.scale_rate < 0.0
    loop.run(100)  # about 85 ms from there, the torque of the ramp within the margin
    assert loop.core.snapshot().mode == Mode.HOLDING


@pytest.mark.parametrize("value", [0.0, 1.5, math.nan])
def test_the_program_margin_is_validated(value):
    with pytest.raises(ParameterError, match=r"controller\.program_margin"):
        ControllerConfig(program_margin=value)
