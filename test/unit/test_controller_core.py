"""Tests of the controller core: refusals, mode machine, stop, faults, enable, robustness."""

from __future__ import annotations

import math
import re
import threading
import time
from dataclasses import replace

import numpy as np
import pytest

from h4_control.control.control_law import Gains
from h4_control.control.core import (
    FK_STEP_TOLERANCE,
    ControllerConfig,
    ControllerCore,
    DriveOutput,
    RobotTime,
)
from h4_control.control.planner import Limits, plan_move
from h4_control.errors import ParameterError
from h4_control.interfaces import STATE_ROW_NAMES, DriveStatus, Mode, Space
from h4_control.model.robot_params import load_robot
from h4_control.plant.drive_model import DriveConfig, DriveModel
from h4_control.simulation import (
    CONFIG,
    PAPER_START,
    PAPER_TARGET,
    enable,
    gains,
    move,
    pause,
    simulate,
    speed,
    stop,
)

DT = 1e-3


@pytest.fixture(scope="module")
def robot():
    return load_robot(CONFIG)


class Rig:
    """The core and the drive model in lockstep, with the graph's one-sample delay."""

    def __init__(self, robot, config: ControllerConfig | None = None, pose=PAPER_START):
        self.robot = robot
        self.core = ControllerCore(robot, config or ControllerConfig())
        self.drive = DriveModel(robot, config=DriveConfig(initial_pose=tuple(pose)))
        self.counts = self.drive.counts()
        self.status = int(self.drive.status)
        self.echo = 0
        self.pending: DriveOutput | None = None
        self.k = 0
        self.outs: list[DriveOutput] = []
        self.snaps = []

    def run(
        self, n: int, *, counts=..., status_or: int = 0, echo=None, send: bool = True
    ) -> DriveOutput:
        out = None
        for _ in range(n):
            c = self.counts if counts is ... else counts
            e = self.echo if echo is None else echo
            out = self.core.step(c, self.status | status_or, e, self.k)
            self.outs.append(out)
            self.snaps.append(self.core.snapshot())
            if send and self.pending is not None:
                self.drive.command(self.pending.voltage, self.pending.enable, self.pending.seq)
            sample = self.drive.step(DT)
            self.counts, self.status, self.echo = (
                sample.counts,
                int(sample.status),
                sample.command_seq,
            )
            self.pending = out
            self.k += 1
        assert out is not None
        return out

    @property
    def snap(self):
        return self.core.snapshot()

    def enabled(self) -> Rig:
        self.run(2)
        ok, msg = self.core.handle_enable(True)
        assert ok, msg
        self.run(10)
        assert self.snap.mode == Mode.IDLE, self.snap.faults
        return self


@pytest.fixture
def rig(robot):
    return Rig(robot).enabled()


def _assert_nothing_moves(rig: Rig) -> None:
    before = rig.snap
    q_true = rig.drive.state()[0]
    rig.run(40)
    after = rig.snap
    assert after.mode == before.mode
    assert after.mode in (Mode.IDLE, Mode.HOLDING)
    np.testing.assert_array_equal(after.q_desired, before.q_desired)
    np.testing.assert_array_equal(after.qd_desired, np.zeros(4))
    np.testing.assert_allclose(rig.drive.state()[0], q_true, atol=2e-4)  # a few counts


# ------------------------------------------------------------------- configuration


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("period", -1e-3, r"controller\.period: must be > 0 \(s\), got -0\.001"),
        ("margin", 1.5, r"controller\.margin: is above the maximum 1, got 1\.5"),
        ("following_error_limit", math.nan, r"controller\.following_error_limit.*rad"),
        ("stale_limit", 0, r"controller\.stale_limit: must be an integer >= 1 \(cycles\)"),
        ("feedforward_lookahead", 20.0, r"controller\.feedforward_lookahead.*samples"),
        ("gains", {"kp_position": 1.0}, r"controller\.gains"),
        ("enable_low_cycles", 0, r"controller\.enable_low_cycles"),
    ],
)
def test_config_is_validated(field, value, match):
    with pytest.raises(ParameterError, match=match):
        ControllerConfig(**{field: value})


def test_snapshot_before_the_first_step(robot):
    core = ControllerCore(robot)
    snap = core.snapshot()
    assert (snap.cycle, snap.mode, snap.faults, snap.sample_age) == (-1, Mode.DISABLED, (), -1)


def test_the_snapshot_is_the_step_s_latest(rig):
    rig.run(3)
    snap = rig.core.snapshot()
    assert snap.cycle == rig.k - 1
    assert snap is rig.snaps[-1]


# ------------------------------------------------------------------- refusals


@pytest.mark.parametrize(
    ("target", "space", "duration", "match"),
    [
        ([math.nan, 0.0, -0.4, 0.0], 0, 0.2, r"target \[nan.*is not finite"),
        ([0.0, math.inf, -0.4, 0.0], 0, 0.2, r"target .*inf.* is not finite"),
        ([0.0, 0.0, -0.4, 0.0], 7, 0.2, r"unknown space 7: expected one of 0 \(CARTESIAN\)"),
        ([0.0, 0.0, -0.4, 0.0], 0, -0.1, r"duration -0\.1 s is negative"),
        ([0.0, 0.0, -0.4, 0.0], 0, math.nan, r"duration nan s is not finite"),
        ([0.30, 0.0, -0.4, 0.0], 0, 0.0, r"target x = 0\.3000 m is outside the workspace cube"),
        ([0.0, 0.0, -0.7, 0.0], 0, 0.0, r"target z = -0\.7000 m is outside the workspace cube"),
        (
            [0.0, 0.0, -0.4, 1.0],
            0,
            0.0,
            r"target theta = 57\.30 deg .* outside the limit "
            r"\+-45\.00 deg",
        ),
        (
            [2.5, 0.3, 0.3, 0.3],
            1,
            0.0,
            r"target needs q1 = 2\.5000 rad, outside its "
            r"over-travel range",
        ),
        ([0.0, 0.0, 0.0], 0, 0.2, r"target must have 4 values"),
    ],
)
def test_bad_requests_are_refused_and_nothing_moves(rig, target, space, duration, match):
    result = rig.core.handle_move(target, space, duration)
    assert not result.accepted
    assert re.search(match, result.message), result.message
    assert result.move_id == 0
    _assert_nothing_moves(rig)


def test_too_fast_is_refused_with_the_minimum_feasible_duration(rig, robot):
    result = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.05)
    assert not result.accepted
    found = re.search(
        r"too fast for the motors.*minimum feasible duration (\d+\.\d+) s", result.message
    )
    assert found, result.message
    # The minimum is the planner's own fastest duration for this path.
    core = rig.core
    fastest = plan_move(
        robot.kin,
        core.dynamics.inverse_dynamics,
        core.limits,
        rig.snap.q_desired,
        PAPER_TARGET,
        Space.CARTESIAN,
        0.0,
        start_x=rig.snap.x_desired,
    )
    assert float(found.group(1)) == pytest.approx(fastest.duration, abs=1e-3)
    assert fastest.duration > 0.05
    _assert_nothing_moves(rig)


def test_badly_conditioned_path_is_refused(robot):
    # A condition limit between the start's (1.9) and the target's (5.1).
    limits = Limits.from_motors(robot.motors, condition_limit=3.0)
    rig = Rig(robot, ControllerConfig(limits=limits)).enabled()
    result = rig.core.handle_move([0.15, -0.15, -0.25, 0.78], Space.CARTESIAN, 0.0)
    assert not result.accepted
    assert re.search(
        r"path crosses a badly conditioned region at s = \d\.\d+ .*scaled "
        r"condition number .* > limit 3",
        result.message,
    ), result.message
    _assert_nothing_moves(rig)


def test_move_refused_while_disabled(robot):
    rig = Rig(robot)
    rig.run(5)
    result = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.2)
    assert not result.accepted
    assert result.message.startswith("disabled")
    out = rig.run(30)
    assert rig.snap.mode == Mode.DISABLED
    assert not out.enable
    np.testing.assert_array_equal(out.voltage, np.zeros(4))


def test_move_refused_while_faulted_names_the_fault(rig):
    rig.run(1, status_or=int(DriveStatus.OVERTRAVEL))
    assert rig.snap.mode == Mode.FAULT
    result = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.2)
    assert not result.accepted
    assert re.match(
        r"faulted: drive fault: OVERTRAVEL .*; clear with enable true", result.message
    ), result.message
    out = rig.run(20)
    assert rig.snap.mode == Mode.FAULT
    assert not out.enable


def test_move_refused_while_moving_is_busy(rig):
    first = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.2)
    assert first.accepted, first.message
    # Before the loop has taken the first order ...
    early = rig.core.handle_move(PAPER_START, Space.CARTESIAN, 0.2)
    assert not early.accepted
    assert early.message.startswith("busy: the previous order has not been taken")
    # ... and while it runs.
    rig.run(5)
    assert rig.snap.mode == Mode.MOVING
    busy = rig.core.handle_move(PAPER_START, Space.CARTESIAN, 0.2)
    assert not busy.accepted
    assert re.match(
        r"busy: a move is in progress \(ends in 0\.19\d s at speed scale 1", busy.message
    )
    assert rig.snap.trajectory_id == first.move_id


# ------------------------------------------------------------------- mode machine


def test_mode_machine_and_the_move_starts_at_the_hold_setpoint(robot):
    rig = Rig(robot)
    rig.run(3)
    assert rig.snap.mode == Mode.DISABLED
    ok, _ = rig.core.handle_enable(True)
    assert ok
    rig.run(5)
    assert rig.snap.mode == Mode.IDLE
    hold = rig.snap.q_desired.copy()
    np.testing.assert_allclose(hold, rig.snap.q, atol=2e-5)  # the measured pose (2 counts)
    result = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.2)
    assert result.accepted
    assert result.duration == pytest.approx(0.2)
    assert result.peak_speed > 1.0
    assert result.peak_acceleration > 10.0
    rig.run(1)
    first = rig.snap
    assert first.mode == Mode.MOVING
    np.testing.assert_allclose(first.q_desired, hold, atol=1e-12)  # row 0: the hold setpoint
    assert first.trajectory_start == first.cycle
    assert first.trajectory_end == first.cycle + 200
    rig.run(199)
    assert rig.snap.mode == Mode.MOVING
    rig.run(1)
    assert rig.snap.mode == Mode.HOLDING
    np.testing.assert_allclose(rig.snap.x_desired, PAPER_TARGET, atol=1e-9)
    rig.run(60)
    assert rig.snap.mode == Mode.HOLDING
    np.testing.assert_allclose(rig.snap.x[:3], PAPER_TARGET[:3], atol=1e-4)
    # Disable: zero voltage, enable false; enable again holds the measured pose.
    ok, msg = rig.core.handle_enable(False)
    assert ok
    assert msg.startswith("disabled")
    out = rig.run(3)
    assert rig.snap.mode == Mode.DISABLED
    assert not out.enable
    np.testing.assert_array_equal(out.voltage, np.zeros(4))
    assert rig.core.handle_enable(True)[0]
    rig.run(3)
    assert rig.snap.mode == Mode.IDLE


def test_hold_uses_gravity_feedforward_in_feedforward_mode(rig):
    rig.run(50)
    v = rig.snap.voltage
    tau = rig.core.gravity(rig.snap.q_desired, np.zeros(4), np.zeros(4), rig.snap.x_desired)
    # Holding at rest: the command is about the nominal gravity torque.
    np.testing.assert_allclose(v * rig.robot.motors.amplifier_gain, tau, atol=0.5)
    assert np.max(np.abs(tau)) > 0.5


# ------------------------------------------------------------------- enable


def test_enable_needs_a_fresh_encoder_sample(robot):
    rig = Rig(robot)
    ok, msg = rig.core.handle_enable(True)  # no step yet: no sample at all
    assert not ok
    assert msg == "cannot enable: no fresh encoder sample (none received; limit 5 cycles)"
    rig.run(1)
    rig.run(6, counts=None)
    ok, msg = rig.core.handle_enable(True)
    assert not ok
    assert "the last one is 6 cycles old" in msg
    rig.run(5, counts=None)
    assert rig.snap.mode == Mode.DISABLED


def test_enable_sends_false_then_true_and_clears_a_latched_drive_fault(rig):
    # A real watchdog fault: the drive gets no command for 25 ms.
    rig.run(25, send=False)
    assert rig.status & DriveStatus.WATCHDOG
    assert rig.snap.mode == Mode.FAULT
    assert any("WATCHDOG" in f for f in rig.snap.faults)
    ok, msg = rig.core.handle_enable(True)
    assert ok
    assert "cleared faults: drive fault: WATCHDOG" in msg
    start = len(rig.outs)
    rig.run(10)
    flags = [o.enable for o in rig.outs[start:]]
    assert flags[0] is False  # at least one cycle of enable = false ...
    first_true = flags.index(True)
    assert first_true >= 1
    assert all(flags[first_true:])
    assert rig.snap.mode == Mode.IDLE
    assert rig.snap.faults == ()
    assert not rig.status & DriveStatus.WATCHDOG
    assert rig.status & DriveStatus.ENABLED


# ------------------------------------------------------------------- faults


def _assert_faulted(rig: Rig, out: DriveOutput, pattern: str) -> None:
    assert rig.snap.mode == Mode.FAULT
    assert not out.enable
    np.testing.assert_array_equal(out.voltage, np.zeros(4))
    assert any(re.search(pattern, f) for f in rig.snap.faults), rig.snap.faults


def test_stale_encoder_sample_faults_after_more_than_five_cycles(rig):
    rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.2)
    rig.run(20)
    out = rig.run(5, counts=None)
    assert rig.snap.mode == Mode.MOVING
    assert out.enable
    out = rig.run(1, counts=None)
    _assert_faulted(rig, out, r"encoder sample stale: no new sample for 6 cycles \(limit 5\)")
    out = rig.run(10)
    _assert_faulted(rig, out, "stale")  # still faulted once samples come back


def test_a_pause_of_the_whole_loop_is_not_a_stale_sample(rig):
    # The machine stalls drive and controller alike for 30 ms: the loop's cycle number jumps,
    # the robot did not move meanwhile, and the next cycle has a new sample.
    rig.run(5)
    rig.k += 30
    out = rig.run(5)
    assert rig.snap.mode in (Mode.IDLE, Mode.HOLDING), rig.snap.faults
    assert out.enable
    assert rig.snap.sample_age == 0


def test_stale_counts_the_cycles_the_loop_ran_without_a_sample(rig):
    rig.run(3, counts=None)
    rig.k += 30  # a stall of the loop in the middle counts as one cycle
    out = rig.run(2, counts=None)
    assert rig.snap.mode in (Mode.IDLE, Mode.HOLDING)
    assert out.enable
    assert rig.snap.sample_age == 5
    out = rig.run(1, counts=None)
    _assert_faulted(rig, out, r"encoder sample stale: no new sample for 6 cycles \(limit 5\)")


def test_following_error_faults(robot):
    rig = Rig(robot, ControllerConfig(following_error_limit=0.05)).enabled()
    offset = round(0.06 / (2 * math.pi / 654000))  # 0.06 rad on joint 2
    counts = rig.counts + np.array([0, offset, 0, 0], dtype=np.int64)
    out = rig.run(1, counts=counts)
    _assert_faulted(rig, out, r"following error on joint 2: 0\.06\d+ rad > limit 0\.0500 rad")


@pytest.mark.parametrize(
    "bit",
    [DriveStatus.WATCHDOG, DriveStatus.OVERTRAVEL, DriveStatus.BAD_COMMAND, DriveStatus.OVERSPEED],
)
def test_drive_fault_bits_fault(rig, bit):
    out = rig.run(1, status_or=int(bit))
    _assert_faulted(rig, out, rf"drive fault: {bit.name} \(status 0x")


def test_overspeed_can_be_ignored(robot):
    rig = Rig(robot, ControllerConfig(overspeed_fault=False)).enabled()
    out = rig.run(3, status_or=int(DriveStatus.OVERSPEED))
    assert rig.snap.mode == Mode.IDLE
    assert out.enable


def test_drive_that_never_applies_the_enable_faults(robot):
    rig = Rig(robot)
    rig.run(2)
    rig.core.handle_enable(True)
    out = rig.run(60, echo=0)
    _assert_faulted(rig, out, r"drive has not applied the enable command within 50 cycles")


def test_drive_reporting_torque_off_faults(rig):
    out = rig.run(1, status_or=0)
    assert out.enable
    rig.status = 0  # the drive silently dropped the enable
    out = rig.run(1)
    _assert_faulted(rig, out, r"drive reports the torque off")


# ------------------------------------------------------------------- never raises


@pytest.mark.parametrize(
    ("counts", "status", "echo", "cycle"),
    [
        ("garbage", 1, 0, 100),
        ([1, 2, 3], 1, 0, 100),
        (np.full(4, np.nan), 1, 0, 100),
        (np.full(4, 1e30), 1, 0, 100),
        (object(), 1, 0, 100),
        (np.zeros((2, 2), dtype=np.int64), 1, 0, 100),
        ([0.5, 0, 0, 0], 1, 0, 100),
        (None, "status", None, "cycle"),
        (None, None, math.nan, math.nan),
        (None, -3, 2**70, -10),
    ],
)
def test_step_never_raises_on_garbage(rig, counts, status, echo, cycle):
    out = rig.core.step(counts, status, echo, cycle)
    assert isinstance(out, DriveOutput)
    assert out.voltage.shape == (4,)
    assert np.all(np.isfinite(out.voltage))
    assert np.all(np.abs(out.voltage) <= 10.0)
    _assert_faulted(rig, out, r"invalid")


def test_internal_error_becomes_a_fault(rig, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("law exploded")

    monkeypatch.setattr(rig.core.law, "step", boom)
    out = rig.run(1)
    _assert_faulted(rig, out, r"internal error in the control step: RuntimeError: law exploded")


# ------------------------------------------------------------------- stop, pause, speed


@pytest.fixture(scope="module")
def stopped_run(robot):
    """A 0.6 s joint move from the centre, stopped at 0.2 s, next to the same move unstopped."""
    center = tuple(float(v) for v in robot.kin.geometry.center_pose)
    q_target = robot.kin.inverse([0.1, -0.1, -0.45, 0.5])
    script = [enable(0.002), move(0.010, q_target, Space.JOINT, 0.6)]
    drive = DriveConfig(initial_pose=center)
    free = simulate(script, 0.75, robot=robot, drive_config=drive)
    stopped = simulate([*script, stop(0.2)], 0.75, robot=robot, drive_config=drive)
    return free, stopped


def _path_length(x):
    return float(np.sum(np.linalg.norm(np.diff(x[:, :3], axis=0), axis=1)))


def test_stop_ramps_the_time_scale_to_rest_on_the_path(stopped_run):
    free, run = stopped_run
    reply = run.replies[-1]
    assert (reply.kind, reply.accepted) == ("stop", True)
    found = re.match(
        r"stopping from the next cycle: at rest in (\d\.\d+) s after (\d+\.\d+) mm", reply.message
    )
    assert found, reply.message
    k0 = reply.cycle  # the cycle that takes the order: the first STOPPING state
    rest = round(float(found.group(1)) / DT)
    # Identical to the unstopped move up to the stop, STOPPING from the next cycle on.
    np.testing.assert_array_equal(run.q_desired[:k0], free.q_desired[:k0])
    assert run.mode[k0 - 1] == Mode.MOVING
    assert run.mode[k0] == Mode.STOPPING
    k1 = k0 + int(np.argmax(run.mode[k0:] != Mode.STOPPING))
    assert run.mode[k1] == Mode.HOLDING
    assert k1 - k0 + 1 <= rest  # at rest within the predicted time (from the order)
    # On the planned path: each setpoint of the stop is a point of the free move's path
    # (a joint-space line), and the nacelle covers the predicted distance.
    q0, q1 = free.q_desired[20], free.q_desired[-1]
    u = (q1 - q0) / np.linalg.norm(q1 - q0)
    d = run.q_desired[k0 : k1 + 1] - q0
    np.testing.assert_allclose(d - np.outer(d @ u, u), 0.0, atol=1e-9)
    assert _path_length(run.x_desired[k0 - 1 : k1 + 1]) == pytest.approx(
        float(found.group(2)) * 1e-3, rel=1e-3, abs=1e-5
    )
    # No step: the velocity setpoint changes by a fraction of the speed at the stop per
    # cycle, the command stays inside the clip; then at rest and holding, no fault.
    peak = run.qd_desired[k0]
    assert np.max(np.abs(peak)) > 1.0  # the stop happens at speed
    dqd = np.abs(np.diff(run.qd_desired[k0 - 5 : k1 + 5], axis=0))
    assert np.all(dqd <= 0.2 * np.abs(peak) + 1e-9)
    assert np.max(np.abs(run.voltage[k0 : k1 + 20])) < 10.0
    assert run.faults == ()
    np.testing.assert_array_equal(run.qd_desired[k1:], 0.0)
    np.testing.assert_allclose(run.q_true[-1], run.q_desired[-1], atol=2e-4)
    assert np.max(np.abs(np.diff(run.q_true[-20:], axis=0))) < 1e-5  # < 10 mrad/s


def test_stop_when_not_moving_or_stopping_already(rig):
    assert rig.core.handle_stop() == (True, "not moving: already at rest")
    result = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15)
    assert result.accepted
    rig.run(100)
    ok, msg = rig.core.handle_stop()
    assert ok, msg
    rig.run(1)
    assert rig.snap.mode == Mode.STOPPING
    again = rig.core.handle_stop()
    assert again[0], again
    assert again[1].startswith("already stopping: at rest in"), again
    busy = rig.core.handle_move(PAPER_START, Space.CARTESIAN, 0.2)
    assert not busy.accepted
    assert busy.message.startswith("busy: a stop is in progress")
    rig.run(80)
    assert rig.snap.mode == Mode.HOLDING
    disabled = Rig(rig.robot)
    disabled.run(2)
    assert disabled.core.handle_stop() == (True, "not moving: disabled")


def test_a_stop_while_paused_ends_the_move_where_it_waits(rig):
    assert rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    rig.run(60)
    ok, msg = rig.core.handle_pause(True)
    assert ok, msg
    assert msg.startswith("pausing on the path: at rest in"), msg
    rig.run(80)
    waiting = rig.snap
    assert (waiting.mode, waiting.paused, waiting.speed_scale) == (Mode.MOVING, True, 0.0)
    assert rig.core.handle_stop()[0]
    rig.run(3)
    assert rig.snap.mode == Mode.HOLDING
    np.testing.assert_array_equal(rig.snap.x_desired, waiting.x_desired)


def test_pause_and_resume_end_on_the_target(robot):
    center = tuple(float(v) for v in robot.kin.geometry.center_pose)
    script = [
        enable(0.002),
        move(0.010, PAPER_START, duration=0.2),
        move(0.26, PAPER_TARGET, duration=0.15),
        pause(0.30),
        pause(0.45, on=False),
    ]
    run = simulate(script, 0.8, robot=robot, drive_config=DriveConfig(initial_pose=center))
    replies = {r.kind: r for r in run.replies}
    assert replies["pause"].accepted, run.replies
    assert replies["resume"].accepted, run.replies
    k = round(0.44 / DT)  # paused: at rest on the path
    assert run.mode[k] == Mode.MOVING
    np.testing.assert_array_equal(run.qd_desired[k], 0.0)
    assert run.mode[-1] == Mode.HOLDING
    np.testing.assert_allclose(run.x_desired[-1], PAPER_TARGET, atol=1e-9)
    np.testing.assert_allclose(run.x_true[-1, :3], PAPER_TARGET[:3], atol=1e-4)
    assert run.faults == ()


def test_pause_and_resume_refusals(rig):
    assert rig.core.handle_pause(True) == (
        False,
        "cannot pause: no move is running (mode IDLE)",
    )
    assert rig.core.handle_pause(False)[0] is False
    assert rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    rig.run(20)
    assert rig.core.handle_pause(False) == (False, "cannot resume: the move is not paused")
    assert rig.core.handle_pause(True)[0]
    rig.run(2)
    assert rig.core.handle_pause(True) == (False, "cannot pause: the move is already paused")
    refused = rig.core.handle_move(PAPER_START, Space.CARTESIAN, 0.2)
    assert not refused.accepted
    assert refused.message == "paused: a move is paused; resume or stop it first"


def test_half_speed_override_halves_the_nacelle_speed_on_the_same_path(robot):
    center = tuple(float(v) for v in robot.kin.geometry.center_pose)
    drive = DriveConfig(initial_pose=center)
    script = [
        enable(0.002),
        move(0.010, PAPER_START, duration=0.2),
        move(0.26, PAPER_TARGET, duration=0.15),
    ]
    free = simulate(script, 0.6, robot=robot, drive_config=drive)
    half = simulate([*script, speed(0.29, 0.5)], 0.8, robot=robot, drive_config=drive)
    assert half.faults == ()
    v_free = np.linalg.norm(np.diff(free.x_desired[:, :3], axis=0), axis=1) / DT
    v_half = np.linalg.norm(np.diff(half.x_desired[:, :3], axis=0), axis=1) / DT
    # Where both are at the same place on the line (50 mm along it), half the speed.
    a = np.asarray(PAPER_START[:3])
    u = np.asarray(PAPER_TARGET[:3]) - a
    u /= np.linalg.norm(u)
    s_free = (free.x_desired[:, :3] - a) @ u
    s_half = (half.x_desired[:, :3] - a) @ u
    i = int(np.argmax(s_free[260:] > 0.05)) + 260
    j = int(np.argmax(s_half[260:] > 0.05)) + 260
    assert v_half[j] == pytest.approx(0.5 * v_free[i], rel=0.05)
    assert half.mode[-1] == Mode.HOLDING
    np.testing.assert_allclose(half.x_desired[-1], PAPER_TARGET, atol=1e-9)
    error = np.linalg.norm(half.x[260:, :3] - half.x_desired[260:, :3], axis=1)
    assert np.max(error) < 1e-3  # m, feedforward
    assert half.metrics.max_position_error < 1e-3


@pytest.mark.parametrize("value", [-1.0, math.nan, 2.0, "fast", None])
def test_a_bad_speed_scaling_is_refused_and_changes_nothing(rig, value):
    with pytest.raises(ParameterError, match="speed_scaling"):
        rig.core.set_speed_scaling(value)
    assert rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    rig.run(10)
    assert rig.snap.speed_scale == 1.0


def test_speed_scaling_zero_refuses_moves_until_raised(rig):
    rig.core.set_speed_scaling(0.0)
    rig.run(1)
    refused = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15)
    assert not refused.accepted
    assert refused.message.startswith("speed_scaling is 0")
    rig.core.set_speed_scaling(0.25)
    rig.run(1)
    assert rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    rig.run(5)
    assert rig.snap.speed_scale == 0.25


def test_a_mode_change_leaves_no_offset_for_the_next_move(robot):
    """After paper-mode moves, the typical move in feedforward tracks as from a fresh start."""
    center = tuple(float(v) for v in robot.kin.geometry.center_pose)
    drive = DriveConfig(initial_pose=center)
    ff = Gains()
    plain = replace(ff, control_mode="paper")
    there_and_back = [
        move(0.01, PAPER_START, duration=0.2),
        move(0.26, PAPER_TARGET, duration=0.15),
        move(0.62, PAPER_START, duration=0.3),
        move(2.0, PAPER_TARGET, duration=0.15),
    ]
    window = (2.0, 2.25)
    fresh = simulate(
        [enable(0.002), *there_and_back], 2.3, robot=robot, drive_config=drive, window=window
    )
    switched = simulate(
        [
            enable(0.002),
            gains(0.005, plain),
            *there_and_back[:2],
            gains(0.6, ff),
            *there_and_back[2:],
        ],
        2.3,
        robot=robot,
        drive_config=drive,
        window=window,
    )
    assert switched.faults == ()
    assert switched.metrics.max_position_error == pytest.approx(
        fresh.metrics.max_position_error, rel=0.05
    )


# ------------------------------------------------------------------- gains


def test_set_gains_at_run_time(rig):
    rig.run(20)
    before = rig.snap.voltage.copy()
    new = Gains(kp_position=100.0, ki_velocity=200.0)
    rig.core.set_gains(new)
    rig.run(1)
    assert rig.core.law.gains == new
    np.testing.assert_allclose(rig.snap.voltage, before, atol=0.05)  # bumpless
    with pytest.raises(ParameterError, match=r"must be a control_law\.Gains"):
        rig.core.set_gains({"kp_position": 1.0})  # type: ignore[arg-type]


# ------------------------------------------------------------------- threads


def test_executor_and_real_time_threads(robot):
    """The handlers, waiting for the loop, against a step running in its own thread."""
    rig = Rig(robot, replace(ControllerConfig(), order_timeout=2.0))
    done = threading.Event()
    errors: list[BaseException] = []

    def loop() -> None:
        try:
            while not done.is_set():
                rig.run(1)
                time.sleep(2e-4)
        except BaseException as err:
            errors.append(err)

    thread = threading.Thread(target=loop)
    thread.start()
    try:
        while rig.core.snapshot().cycle < 3:
            time.sleep(1e-3)
        ok, msg = rig.core.handle_enable(True)
        assert ok, msg
        assert re.match(r"enabled: holding \[-?0\.0 mm, -?0\.0 mm, -300\.0 mm", msg), msg
        result = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.2)
        assert result.accepted, result.message
        deadline = time.monotonic() + 10.0
        while rig.core.snapshot().mode != Mode.HOLDING and time.monotonic() < deadline:
            time.sleep(1e-3)
        assert rig.core.snapshot().mode == Mode.HOLDING
    finally:
        done.set()
        thread.join()
    assert not errors


def test_one_step_forward_recurrence_is_exact_enough_along_the_typical_move():
    """The loop's FK (one recurrence step from the extrapolated pose) against a tight solve."""
    from h4_control.control.trajectory import CartesianTrajectory
    from h4_control.model.robot_params import load_robot

    robot = load_robot(CONFIG)
    kin = robot.kin
    start = np.array([0.0, 0.0, -0.3, 0.0])
    end = np.array([0.025, 0.075, -0.5, np.radians(20.0)])
    path = CartesianTrajectory(kin, start, end, 0.15)
    prev = x = start.copy()
    worst = 0.0
    for t in np.arange(0.0, 0.15, 1e-3):
        q = path.sample(t).q
        guess = 2.0 * x - prev
        prev = x
        x = kin.forward(q, guess, tol=FK_STEP_TOLERANCE)
        exact = kin.forward(q, x, tol=1e-14)
        worst = max(worst, float(np.abs(x - exact).max()))
    assert worst < 1e-7  # m or rad: far below the encoder's ~3e-6 m


# ------------------------------------------------------------------- compiled fast path


def test_forward_model_failure_faults_with_the_reference_message(rig):
    """The kernel's status becomes the sentence h4_kinematics' own solver would raise."""
    from h4_kinematics.errors import H4KinematicsError

    rpc = 2 * math.pi / 654000
    counts = np.round(np.array([2.0, 2.0, 2.0, 2.0]) / rpc).astype(np.int64)  # cannot close
    q = counts * rpc
    guess = rig.core._sample.fk[0:4].copy()  # the loop's next start
    with pytest.raises(H4KinematicsError) as raised:
        rig.robot.kin.forward(q, guess, tol=FK_STEP_TOLERANCE)
    out = rig.run(1, counts=counts)
    expected = (
        f"forward model fails at the measured joints {np.round(q, 4).tolist()} rad: {raised.value}"
    )
    _assert_faulted(rig, out, re.escape(expected))
    assert expected in rig.snap.faults
    assert np.all(np.isnan(rig.snap.x))


def test_snapshots_never_change_once_written(rig):
    result = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15)
    assert result.accepted
    rig.run(20)
    held = [(s, s.block.copy()) for s in rig.snaps[-20:]]
    rig.run(30)
    for snap, block in held:
        np.testing.assert_array_equal(snap.block, block)
    # The command is the snapshot's voltage; the rows are the snapshot's vectors.
    last = rig.snaps[-1]
    np.testing.assert_array_equal(rig.outs[-1].voltage, last.voltage)
    for i, name in enumerate(STATE_ROW_NAMES):
        np.testing.assert_array_equal(getattr(last, name), last.block[i])
    assert last.mode == Mode.MOVING
    assert np.any(last.qd_desired != 0.0)
    # Every field in its place (the step builds the tuple positionally).
    assert len(last) == len(type(last)._fields)
    assert (last.cycle, last.sample_age, last.trajectory_id, last.order_ack) == (
        rig.k - 1,
        0,
        result.move_id,
        result.move_id,
    )
    assert (last.paused, last.enable, last.control_status, last.faults) == (False, True, 0, ())
    assert (last.speed_scale, last.scale_rate) == (1.0, 0.0)
    assert last.last_fault == (0, "", -1)
    assert isinstance(last.lateness, float)
    assert 0.0 < last.compute_time < 1.0
    assert last.trajectory_end - last.trajectory_start == 150


def test_warm_up_compiles_without_touching_the_state(rig):
    core = rig.core
    before = core.snapshot()

    def state():
        return (
            core._block,
            core._sample.fk,
            core.law.state,
            core._sample.counts,
            core._hold.rows,
        )

    copies = [a.copy() for a in state()]
    seconds = core.warm_up()
    assert 0.0 < seconds < 120.0
    assert core.snapshot() is before
    for a, b in zip(copies, state(), strict=True):
        np.testing.assert_array_equal(a, b)
    rig.run(5)
    assert rig.snap.mode == Mode.IDLE


def test_the_snapshot_block_encodes_as_controller_state(rig):
    """The node sends the block's bytes as they are: the same message as row by row."""
    from h4_control.ros import wire

    rig.run(3)
    snap = rig.core.snapshot()
    stamp = 1_797_000_123_456_789_012
    rows = tuple(getattr(snap, name) for name in STATE_ROW_NAMES)
    assert wire.encode_controller_state(
        stamp, snap.cycle, snap.mode, snap.block, snap.lateness, snap.compute_time
    ) == wire.encode_controller_state(
        stamp, snap.cycle, int(snap.mode), rows, snap.lateness, snap.compute_time
    )


def test_the_node_feedback_messages_are_patched_templates():
    """/joint_states and /h4/nacelle_pose: rclpy reads back what the loop wrote."""
    pytest.importorskip("rclpy")
    from geometry_msgs.msg import PoseStamped
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from h4_control.ros.raw_messages import joint_state_message, pose_message

    stamp = 1_797_000_123_456_789_012
    joints = joint_state_message()
    for q, qd, effort in (
        ([0.1, -0.2, 0.3, 1e-9], [1.0, 2.0, -3.0, math.nan], [0.5, 0.0, -1.0, 2.0]),
        ([0.0, 0.5, -0.5, 2.0], [0.0, 0.0, 0.25, -0.25], [0.0, 0.0, 0.0, 0.0]),
    ):
        msg = deserialize_message(joints.encode(stamp, q, qd, effort), JointState)
        assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == divmod(stamp, 10**9)
        assert list(msg.name) == ["q1", "q2", "q3", "q4"]
        np.testing.assert_array_equal(msg.position, q)
        np.testing.assert_array_equal(msg.velocity, qd)
        np.testing.assert_array_equal(msg.effort, effort)
    pose = pose_message()
    msg = deserialize_message(
        pose.encode(stamp + 1, [0.01, 0.02, -0.5], [math.sin(0.1), math.cos(0.1)]), PoseStamped
    )
    assert msg.header.frame_id == "h4_base"
    assert msg.header.stamp.nanosec == 456789013
    p, o = msg.pose.position, msg.pose.orientation
    assert (p.x, p.y, p.z) == (0.01, 0.02, -0.5)
    assert (o.x, o.y, o.z, o.w) == (0.0, 0.0, math.sin(0.1), math.cos(0.1))


# ------------------------------------------------------------------- honest state


def _assert_measured(rig: Rig, snap) -> None:
    """q, x and voltage of a DISABLED or FAULT snapshot are the measurement and the command."""
    np.testing.assert_array_equal(snap.voltage, np.zeros(4))
    np.testing.assert_array_equal(snap.q_desired, snap.q)
    np.testing.assert_array_equal(snap.qd_desired, np.zeros(4))
    exact = rig.robot.kin.forward(snap.q, snap.x, tol=1e-12)
    np.testing.assert_allclose(snap.x, exact, atol=1e-7)
    np.testing.assert_array_equal(snap.x_desired, snap.x)


def _moving_fast(rig: Rig) -> None:
    result = rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.2)
    assert result.accepted, result.message
    rig.run(100)  # mid-move: at speed
    assert rig.snap.mode == Mode.MOVING
    assert np.max(np.abs(rig.snap.qd)) > 1.0


def test_in_fault_the_state_is_what_is_measured_now(robot):
    """A fault mid-move: the brakes stop the robot, qd follows the encoders to zero."""
    rig = Rig(robot).enabled()
    _moving_fast(rig)
    rig.run(1, status_or=int(DriveStatus.OVERTRAVEL))
    assert rig.snap.mode == Mode.FAULT
    rig.run(30)
    snap = rig.snap
    assert snap.mode == Mode.FAULT
    np.testing.assert_allclose(snap.qd, 0.0, atol=1e-9)  # at rest on the brakes
    _assert_measured(rig, snap)
    assert not rig.outs[-1].enable


def test_in_fault_without_brakes_qd_is_the_measured_fall(robot):
    """Torque off without brakes: the robot falls and qd is its rate, not the fault's."""
    rig = Rig(robot)
    rig.drive = DriveModel(robot, config=DriveConfig(initial_pose=tuple(PAPER_START), brake=False))
    rig.counts = rig.drive.counts()
    rig.enabled()
    _moving_fast(rig)
    at_fault = rig.snap.qd.copy()
    rig.run(1, status_or=int(DriveStatus.OVERTRAVEL))
    rig.run(40)
    snaps = rig.snaps[-20:]
    assert all(s.mode == Mode.FAULT for s in snaps)
    # The estimate is the rate of the measured joints (a finite difference of q) ...
    q = np.array([s.q for s in snaps])
    rate = np.diff(q, axis=0) / DT
    qd = np.array([s.qd for s in snaps[1:]])
    np.testing.assert_allclose(qd[-5:], rate[-5:], atol=0.5)
    # ... and no longer the rate at the fault instant.
    assert np.max(np.abs(qd[-1] - at_fault)) > 0.5
    _assert_measured(rig, snaps[-1])


def test_in_fault_without_samples_qd_is_unknown_and_returns_with_them(rig):
    _moving_fast(rig)
    rig.run(10, counts=None)  # the drive fell silent
    snap = rig.snap
    assert snap.mode == Mode.FAULT
    assert np.all(np.isnan(snap.qd))  # no fresh sample: the rate is not known
    np.testing.assert_array_equal(snap.voltage, np.zeros(4))
    rig.run(20)  # samples again (the robot on its brakes)
    assert rig.snap.mode == Mode.FAULT
    np.testing.assert_allclose(rig.snap.qd, 0.0, atol=1e-9)
    _assert_measured(rig, rig.snap)


def test_disabled_the_state_is_what_is_measured_now(rig):
    _moving_fast(rig)
    ok, _ = rig.core.handle_enable(False)
    assert ok
    rig.run(30)
    snap = rig.snap
    assert snap.mode == Mode.DISABLED
    np.testing.assert_allclose(snap.qd, 0.0, atol=1e-9)
    _assert_measured(rig, snap)


def test_before_any_enable_the_state_is_measured(robot):
    rig = Rig(robot)
    rig.run(10)
    snap = rig.snap
    assert snap.mode == Mode.DISABLED
    np.testing.assert_allclose(snap.qd, 0.0, atol=1e-12)
    _assert_measured(rig, snap)


# ------------------------------------------------------------------- fault events


def test_each_entry_into_fault_is_counted_once_with_its_reason(rig):
    assert tuple(rig.snap.last_fault) == (0, "", -1)
    rig.run(1, status_or=int(DriveStatus.OVERTRAVEL))
    first = rig.snap
    assert first.mode == Mode.FAULT
    assert first.last_fault.number == 1
    assert first.last_fault.cycle == first.cycle
    assert first.last_fault.reason.startswith("drive fault: OVERTRAVEL")
    assert first.last_fault.reason in first.faults
    rig.run(10)
    assert rig.snap.last_fault[:2] == (1, first.last_fault.reason)
    rig.core._fault("a second reason")  # another reason while still in FAULT: no new entry
    rig.run(1)
    assert "a second reason" in rig.snap.faults
    assert rig.snap.last_fault[:2] == (1, first.last_fault.reason)
    rig.run(3)
    ok, msg = rig.core.handle_enable(True)
    assert ok, msg
    rig.run(10)
    assert rig.snap.mode == Mode.IDLE
    assert rig.snap.last_fault.number == 1  # cleared faults, the count stays
    rig.run(1, status_or=int(DriveStatus.WATCHDOG))
    assert rig.snap.last_fault.number == 2
    assert rig.snap.last_fault.reason.startswith("drive fault: WATCHDOG")


def test_an_internal_error_is_an_entry_into_fault(rig, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("law exploded")

    monkeypatch.setattr(rig.core.law, "step", boom)
    rig.run(3)
    assert rig.snap.last_fault.number == 1
    assert "law exploded" in rig.snap.last_fault.reason


def test_the_snapshot_rows_are_the_state_rows():
    """CoreSnapshot and SimulationResult derive their rows from interfaces.STATE_ROWS."""
    from h4_control.control.records import CoreSnapshot
    from h4_control.simulation import SimulationResult

    block = np.arange(28.0).reshape(7, 4)
    snap = CoreSnapshot(0, Mode.IDLE, block, 0.0, 0.0, ())
    for i, name in enumerate(STATE_ROW_NAMES):
        np.testing.assert_array_equal(getattr(snap, name), block[i])
    fields = SimulationResult._fields
    first = fields.index(STATE_ROW_NAMES[0])
    assert fields[first : first + len(STATE_ROW_NAMES)] == STATE_ROW_NAMES


# ------------------------------------------------------------------- sampling times


def _rt_step(rig: Rig, drive_dt: float, sample_time: float | None) -> DriveOutput:
    """One controller cycle ``rig.k`` on the drive's current sample, then ``drive_dt`` (s) of
    the drive under the command it holds (the new one reaches it with this cycle's output)."""
    out = rig.core.step(rig.counts, rig.status, rig.echo, rig.k, 0.0, sample_time)
    rig.snaps.append(rig.core.snapshot())
    if rig.pending is not None:
        rig.drive.command(rig.pending.voltage, rig.pending.enable, rig.pending.seq)
    sample = rig.drive.step(drive_dt)
    rig.counts, rig.status, rig.echo = sample.counts, int(sample.status), sample.command_seq
    rig.pending = out
    return out


def _stalled_mid_move(robot, timed: bool) -> tuple[Rig, np.ndarray]:
    """Both loops stall in the typical move, as seen live: the controller's cycle k0 + 1 to
    k0 + 3 never run, and the drive, after its sample A (at k0 + 0.5), takes its next sample B
    4 ms later, its robot having moved on under the command it holds (what a stall of the
    controller alone does, its samples carrying the robot's time). The controller's cycle
    k0 + 4 takes A (3.5 cycles old), its cycle k0 + 5 B (at k0 + 4.5).

    Returns the rig and the true joint rates at B (rad/s)."""
    rig = Rig(robot, ControllerConfig(robot_clock=timed)).enabled()
    assert rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    for _ in range(70):  # to mid-move, the nacelle at about 1.5 m/s
        _rt_step(rig, DT, rig.k - 0.5 if timed else None)
        rig.k += 1
    assert rig.snap.mode == Mode.MOVING
    k0 = rig.k
    _rt_step(rig, DT, k0 - 0.5 if timed else None)  # then the drive samples A
    a = (rig.counts, rig.status, rig.echo)
    b = rig.drive.step(4 * DT)  # 4 ms under the command it held
    qd_at_b = rig.drive.state()[1]
    rig.k = k0 + 4
    rig.counts, rig.status, rig.echo = a
    _rt_step(rig, DT, k0 + 0.5 if timed else None)  # takes A
    rig.k = k0 + 5
    rig.counts, rig.status, rig.echo = b.counts, int(b.status), b.command_seq
    _rt_step(rig, DT, k0 + 4.5 if timed else None)  # takes B
    return rig, qd_at_b


def _error(snap) -> float:
    return float(np.linalg.norm(snap.x[:3] - snap.x_desired[:3]))


def test_with_the_robot_s_time_a_stall_reads_neither_an_error_nor_a_wrong_rate(robot):
    rig, qd_at_b = _stalled_mid_move(robot, timed=True)
    before, at_a, at_b = rig.snaps[-3], rig.snaps[-2], rig.snaps[-1]
    # Each sample is set against the setpoint of its own time: A (3.5 cycles old) against
    # k0 + 1's, B against k0 + 5's; the errors stay those of the move.
    assert at_a.path_position == pytest.approx(before.path_position + 1)
    assert at_b.path_position == pytest.approx(before.path_position + 5)
    assert max(_error(at_a), _error(at_b)) < _error(before) + 0.2e-3
    # B's rate: its 4 ms of travel over the 4 ms between A and B (low-passed, so within the
    # change of the rate over those 4 ms).
    np.testing.assert_allclose(at_b.qd, qd_at_b, rtol=0.05)


def test_without_sampling_times_a_stall_misleads_the_estimate(robot):
    # The same stall, each sample taken as if sampled at its cycle: A's 1 ms of travel is
    # divided by 4 ms, B's 4 ms by 1 ms, and A is set against k0 + 4's setpoint.
    rig, qd_at_b = _stalled_mid_move(robot, timed=False)
    assert np.max(np.abs(rig.snaps[-1].qd - qd_at_b)) > 0.5 * np.max(np.abs(qd_at_b))
    assert _error(rig.snaps[-2]) > 3.0e-3  # A's age (3.5 ms) times the speed


def _controller_stall(robot, cycles: int, planned: bool, at: int = 60) -> float:
    """The typical move; the controller's cycles ``at`` to ``at + cycles - 1`` never run while
    the drive runs on, with the commands planned ahead (``planned``) or holding the last one.

    Returns the largest tracking error the controller reads after it (m)."""
    rig = Rig(robot, ControllerConfig(robot_clock=True)).enabled()
    core, drive = rig.core, rig.drive
    assert core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    pending, sent, errors = rig.pending, False, []
    for i in range(190):
        runs = not at <= i < at + cycles
        if runs:
            out = core.step(rig.counts, rig.status, rig.echo, rig.k, 0.0, rig.k - 0.5)
            if i > at and core.snapshot().mode == Mode.MOVING:
                errors.append(_error(core.snapshot()))
        if pending is not None and not sent:  # the last command reaches the drive
            ahead = pending.ahead if planned else None
            drive.command(pending.voltage, pending.enable, pending.seq, ahead=ahead)
            sent = True
        if runs:
            pending, sent = out, False
        sample = drive.step(DT)
        rig.counts, rig.status, rig.echo = sample.counts, int(sample.status), sample.command_seq
        rig.k += 1
    return max(errors)


def test_the_commands_planned_ahead_carry_the_robot_through_a_controller_stall(robot):
    alone = _controller_stall(robot, 0, planned=True)
    # 8 ms without the controller at 1.5 m/s: the drive plays the planned commands.
    assert _controller_stall(robot, 8, planned=True) < alone + 0.03e-3
    # Holding the last command instead, the robot drifts off the path meanwhile.
    assert _controller_stall(robot, 8, planned=False) > alone + 0.1e-3


def test_cycles_without_a_current_sample_leave_the_tracking_error_alone(robot):
    rig = Rig(robot).enabled()
    assert rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    for _ in range(70):
        _rt_step(rig, DT, rig.k - 0.5)
        rig.k += 1
    before = rig.snap.tracking_error_max
    apparent = []
    for _ in range(3):  # no new sample: the controller's q stays, the setpoint goes on
        rig.core.step(None, rig.status, rig.echo, rig.k, 0.0, None)
        snap = rig.core.snapshot()
        apparent.append(_error(snap))
        assert snap.tracking_error_max == before
        rig.drive.step(DT)
        rig.k += 1
    assert max(apparent) > before  # what they would have counted: the setpoint's travel


def _late_link(
    robot, delay_from: int | None, robot_clock: bool = True, cycles: int = 60
) -> tuple[list, list]:
    """The typical move, each sample taken half a cycle after the drive took it; from cycle
    ``delay_from`` on (None: never) the link delays every sample by a cycle more: that cycle
    has none, and each later one takes the sample before the newest (1.5 cycles old).

    Returns the commands and the snapshots of every cycle."""
    rig = Rig(robot, ControllerConfig(robot_clock=robot_clock)).enabled()
    assert rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    k0 = rig.k
    samples = [(rig.counts, rig.status, rig.echo)]  # [j]: the one cycle k0 + j takes on time
    outs, snaps = [], []
    for j in range(cycles):
        counts, status, echo = samples[j]
        t = k0 + j - 0.5
        if delay_from is not None and j >= delay_from:
            counts, status, echo = samples[j - 1] if j > delay_from else (None, status, echo)
            t -= 1.0
        out = rig.core.step(counts, status, echo, k0 + j, 0.0, t if counts is not None else None)
        outs.append(out)
        snaps.append(rig.core.snapshot())
        if rig.pending is not None:
            rig.drive.command(rig.pending.voltage, rig.pending.enable, rig.pending.seq)
        sample = rig.drive.step(DT)
        samples.append((sample.counts, int(sample.status), sample.command_seq))
        rig.pending = out
    return outs, snaps


def test_samples_that_keep_coming_late_are_set_against_the_setpoints_of_their_time(robot):
    # A link that delays every sample by a cycle more than usual: each late sample drives a
    # command, set against the setpoint of its own time, so the error is the robot's, not
    # the sample's age; read at the cycle's own setpoint it is the age times the speed.
    on_time = _late_link(robot, None)[1]
    outs, snaps = _late_link(robot, 40)
    late = range(41, 51)
    assert len({tuple(outs[j].voltage) for j in late}) == 10
    assert all(snaps[j].mode == Mode.MOVING for j in late)
    assert max(_error(snaps[j]) for j in late) < max(_error(on_time[j]) for j in late) + 0.2e-3
    cycle_clock = _late_link(robot, 40, robot_clock=False)[1]
    assert max(_error(cycle_clock[j]) for j in late) > 1.0e-3


def _drive_pause(robot, robot_clock: bool) -> tuple[object, object]:
    """The drive's thread stalls mid-move for 4 cycles and its robot pauses with it: the
    controller runs those cycles without a sample, then takes the drive's next one, whose
    time is one cycle after the last (``RobotTime``: one period a drive cycle).

    Returns the snapshots of the cycle before the stall and of the one after it."""
    rig = Rig(robot, ControllerConfig(robot_clock=robot_clock)).enabled()
    assert rig.core.handle_move(PAPER_TARGET, Space.CARTESIAN, 0.15).accepted
    robot_k = rig.k  # the robot's time, in cycles: it stops while the drive stalls
    for _ in range(70):
        _rt_step(rig, DT, robot_k - 0.5)
        rig.k += 1
        robot_k += 1
    before = rig.snap
    held = (rig.counts, rig.status, rig.echo)
    for _ in range(4):  # no sample: the drive stalls, its robot does not move
        rig.core.step(None, rig.status, rig.echo, rig.k, 0.0, None)
        rig.k += 1
    rig.counts, rig.status, rig.echo = held
    _rt_step(rig, DT, robot_k - 0.5)
    return before, rig.snap


def test_a_pause_of_the_drive_s_robot_pauses_the_trajectory(robot):
    before, after = _drive_pause(robot, robot_clock=True)
    assert after.mode == Mode.MOVING
    assert after.path_position == pytest.approx(before.path_position + 1)
    assert _error(after) < _error(before) + 0.2e-3
    # The state says where the trajectory was read: 4 cycles behind the deadlines now.
    assert after.cycle - before.cycle == 5
    assert after.trajectory_cycle - before.trajectory_cycle == 1
    # On the cycle clock the trajectory went on 5 cycles while the robot moved 1.
    before_cc, cycle_clock = _drive_pause(robot, robot_clock=False)
    assert _error(cycle_clock) > 3.0e-3
    assert cycle_clock.trajectory_cycle - before_cc.trajectory_cycle == 5
    assert cycle_clock.trajectory_cycle == cycle_clock.cycle


def test_the_robot_s_time_of_a_sample_counts_the_drive_s_cycles():
    rt = RobotTime()
    assert rt.of(10, 99.5) == 99.5  # the first sample sets it
    assert rt.of(11, 100.5) == 100.5
    assert rt.of(12, 101.8) == 101.5  # stamped late (the drive woke late): on the grid
    assert rt.of(13, 105.5) == 102.5  # the drive skipped 3 deadlines: its robot is behind
    assert rt.of(14, 106.5) == 103.5
    assert rt.of(20, 112.5) == 109.5  # samples lost on the way: the counter says
    assert rt.of(0, 200.5) == 200.5  # a new drive: counted again
    assert rt.of(1, 201.5) == 201.5
    assert rt.of(2, math.nan) == 202.5  # a stamp that is not a number changes nothing
