"""Tests of the cascaded PID/PI control law."""

from __future__ import annotations

import math
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from h4_control.control import core_kernels as ck
from h4_control.control.control_law import (
    PARAMETERS,
    CascadeController,
    ControlMode,
    ControlStatus,
    Gains,
    validate_gains,
)
from h4_control.control.trajectory import Setpoint
from h4_control.errors import ParameterError

CPR = 654000
GAIN = 1.5
Z = np.zeros(4)
CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


def _sp(q=Z, qd=Z, tau_ff=Z) -> Setpoint:
    return Setpoint(
        np.asarray(q, float), np.asarray(qd, float), Z, Z, Z, Z, np.asarray(tau_ff, float)
    )


def _ctl(**gains) -> CascadeController:
    ctl = CascadeController(Gains(**gains), amplifier_gain=GAIN, counts_per_rev=CPR)
    ctl.reset(np.zeros(4, dtype=np.int64))
    return ctl


# --------------------------------------------------------------- parameters


def test_parameter_table_defaults_are_valid_and_match_gains():
    defaults = {p.name: p.default for p in PARAMETERS}
    assert validate_gains(defaults) is None
    assert asdict(Gains()) == defaults
    for p in PARAMETERS:
        assert p.description
        if p.type is float:
            assert p.low <= p.default <= p.high


@pytest.mark.parametrize(
    ("values", "match"),
    [
        ({"kp_velocity": -1.0}, r"kp_velocity: is below the minimum 0 \(N m s/rad\), got -1\.0"),
        ({"kp_position": math.inf}, r"kp_position: must be finite \(1/s\), got inf"),
        ({"ki_position": "fast"}, r"ki_position: expected float \(1/s\^2\), got 'fast'"),
        ({"ki_velocity": True}, r"ki_velocity: expected float \(N m/rad\), got True"),
        ({"control_mode": "pid"}, "control_mode: is not one of paper, feedforward, got 'pid'"),
        ({"kq": 1.0}, "kq: is no control parameter; known: control_mode, kp_position"),
        ({"voltage_limit": 12.0}, r"voltage_limit: is above the maximum 10 \(V\), got 12\.0"),
    ],
)
def test_validation_returns_a_sentence(values, match):
    error = validate_gains(values)
    assert error is not None
    assert error.startswith(f"{next(iter(values))}: ")
    with pytest.raises(ParameterError, match=match):
        Gains.from_dict(values)


def test_from_dict_applies_on_a_base():
    g = Gains.from_dict({"kp_position": 10.0}, base=Gains(kp_velocity=3.0))
    assert (g.kp_position, g.kp_velocity) == (10.0, 3.0)
    assert g.mode is ControlMode.FEEDFORWARD


# --------------------------------------------------------------- the step


def test_nan_input_gives_zero_command_and_status_and_keeps_state():
    ctl = _ctl()
    ctl.step(np.array([10, 0, 0, 0]), _sp())
    integral = ctl.rt_integral_velocity.copy()
    assert np.any(ctl.voltage != 0.0)
    for bad in (_sp(q=[np.nan, 0, 0, 0]), _sp(qd=[0, np.inf, 0, 0]), _sp(tau_ff=[0, 0, np.nan, 0])):
        assert ctl.step(np.zeros(4, dtype=np.int64), bad) is ControlStatus.BAD_INPUT
        assert np.all(ctl.voltage == 0.0)
        np.testing.assert_array_equal(ctl.rt_integral_velocity, integral)
    assert ctl.step(np.array([np.nan, 0, 0, 0]), _sp()) is ControlStatus.BAD_INPUT
    assert ctl.step(np.zeros(3), _sp()) is ControlStatus.BAD_INPUT
    assert ctl.step(np.zeros(4), None) is ControlStatus.BAD_INPUT  # type: ignore[arg-type]


def test_output_is_clipped_to_the_voltage_limit():
    ctl = _ctl(voltage_limit=8.0)
    status = ctl.step(np.zeros(4, dtype=np.int64), _sp(q=[1.0, -1.0, 1e-6, 0.0]))
    assert status is ControlStatus.SATURATED
    assert ctl.voltage[0] == pytest.approx(8.0)
    assert ctl.voltage[1] == pytest.approx(-8.0)
    assert ctl.saturated.tolist() == [True, True, False, False]
    assert abs(ctl.voltage[2]) < 8.0


def test_feedforward_torque_only_in_feedforward_mode():
    tau = np.array([1.5, -3.0, 0.0, 0.3])
    ff = _ctl()
    ff.step(np.zeros(4, dtype=np.int64), _sp(tau_ff=tau))
    np.testing.assert_allclose(ff.voltage, tau / GAIN, atol=1e-12)
    paper = _ctl(control_mode="paper")
    paper.step(np.zeros(4, dtype=np.int64), _sp(tau_ff=tau))
    np.testing.assert_allclose(paper.voltage, 0.0)


def test_velocity_estimate_from_counts():
    ctl = _ctl(velocity_cutoff=2000.0)
    rate = 2.0  # rad/s
    for k in range(1, 200):
        counts = np.full(4, math.floor(rate * k * 1e-3 * CPR / (2 * math.pi)))
        ctl.step(counts, _sp(q=counts * 2 * math.pi / CPR))
    assert ctl.qd == pytest.approx(np.full(4, rate), abs=0.02)


def test_after_missed_samples_the_rate_is_the_rate_now_not_the_mean_over_the_gap():
    accel = 200.0  # rad/s^2, the rate 2.0 rad/s at 10 ms
    period = 1e-3

    def counts_at(t: float) -> np.ndarray:
        return np.full(4, round(0.5 * accel * t * t * CPR / (2 * math.pi)), dtype=np.int64)

    def estimate(gap: int, period: float) -> float:
        state = np.zeros((ck.LAW_STATE_ROWS, 4))
        for k in range(11):  # every millisecond to 10 ms: the filter follows the ramp
            ck.velocity_estimate(counts_at(k * 1e-3), 1e-3, 2 * math.pi / CPR, 500.0, period, state)
        t = (10 + gap) * 1e-3  # then nothing for gap - 1 samples
        ck.velocity_estimate(counts_at(t), gap * 1e-3, 2 * math.pi / CPR, 500.0, period, state)
        return float(state[1, 0])

    now = accel * 18e-3  # 3.6 rad/s at the sample 8 ms after the last
    # Within the lag of the estimate it starts from (half a period of finite difference and
    # the filter's, about 0.8 ms: 0.16 rad/s at this acceleration).
    assert estimate(8, period) == pytest.approx(now, abs=0.16)
    # Read as one long sample interval (a period of 8 ms): the mean rate over the gap, which
    # lags by half of it (0.8 rad/s here), as the estimate did before.
    assert estimate(8, 8e-3) < now - 0.5


def test_anti_windup_limits_the_integrators_while_saturated():
    ctl = _ctl()
    free = _ctl(antiwindup_time=10.0)
    for _ in range(2000):  # 2 s against a locked rotor, 0.5 rad of error
        ctl.step(np.zeros(4, dtype=np.int64), _sp(q=np.full(4, 0.5)))
        free.step(np.zeros(4, dtype=np.int64), _sp(q=np.full(4, 0.5)))
    assert np.all(ctl.saturated)
    tau_max = GAIN * 10.0
    assert np.all(np.abs(ctl.rt_integral_velocity) <= tau_max)
    # Conditional integration: the position integrator never grew (saturated from the start;
    # without it, it would hold ki * 2 s * 0.5 rad = 200 rad/s).
    np.testing.assert_array_equal(ctl.rt_integral_position, 0.0)
    # Back-calculation pulls the velocity integrator back; a slow one lets it wind up.
    assert np.all(ctl.rt_integral_velocity < free.rt_integral_velocity)
    np.testing.assert_allclose(free.rt_integral_velocity, tau_max)
    # After the error reverses, the command leaves saturation at once.
    ctl.step(np.zeros(4, dtype=np.int64), _sp(q=np.full(4, -0.01)))
    assert np.all(ctl.voltage < 10.0)


class _Plant:
    """4 independent joints: inertia, gravity and viscous friction, encoder counts."""

    def __init__(self) -> None:
        self.inertia = np.array([0.04, 0.045, 0.035, 0.05])  # kg m^2
        self.gravity = np.array([1.5, 1.0, 2.0, 0.5])  # N m at q = 0
        self.q = np.zeros(4)
        self.qd = np.zeros(4)

    def step(self, voltage: np.ndarray, dt: float) -> np.ndarray:
        tau = GAIN * np.clip(voltage, -10.0, 10.0)
        h = dt / 10
        for _ in range(10):
            qdd = (tau - self.gravity * np.cos(self.q) - 0.05 * self.qd) / self.inertia
            self.qd += h * qdd
            self.q += h * self.qd
        return np.floor(self.q * CPR / (2 * math.pi)).astype(np.int64)


@pytest.mark.parametrize("mode", [*ControlMode])
def test_step_response_of_a_simple_plant_converges(mode):
    plant = _Plant()
    ctl = _ctl(control_mode=mode.value)
    target = np.array([0.05, -0.03, 0.02, 0.01])
    counts = np.zeros(4, dtype=np.int64)
    pending = np.zeros(4)  # one sample of delay between measurement and command
    errors = []
    for _ in range(4000):
        ctl.step(counts, _sp(q=target))
        errors.append(np.max(np.abs(plant.q - target)))
        counts = plant.step(pending, 1e-3)
        pending = ctl.voltage.copy()
    assert max(errors[3000:]) < 0.01 * max(errors)  # settled, no sustained oscillation
    np.testing.assert_allclose(plant.q, target, atol=3e-5)  # a few encoder counts
    np.testing.assert_allclose(plant.qd, 0.0, atol=5e-3)


def test_set_gains_is_bumpless():
    ctl = _ctl()
    for _ in range(50):
        ctl.step(np.full(4, 100, dtype=np.int64), _sp())
    before = ctl.voltage.copy()
    ctl.set_gains(Gains(ki_velocity=1000.0, ki_position=1000.0))
    ctl.step(np.full(4, 100, dtype=np.int64), _sp())
    np.testing.assert_allclose(ctl.voltage, before, rtol=0.2)


# --------------------------------------------------- closed loop with the true plant


@pytest.fixture(scope="module")
def typical_move():
    from h4_control.control.planner import Limits, plan_move
    from h4_control.interfaces import Space
    from h4_control.model.dynamics import H4Dynamics
    from h4_control.model.robot_params import load_robot
    from h4_control.plant.drive_model import DriveModel

    robot = load_robot(CONFIG)
    kin = robot.kin
    x0 = np.array([0.0, 0.0, -0.3, 0.0])
    x1 = np.array([0.025, 0.075, -0.5, math.radians(20.0)])
    q0 = kin.inverse(x0)
    dyn = H4Dynamics(kin, robot.dynamics)
    plan = plan_move(
        kin,
        dyn.inverse_dynamics,
        Limits.from_motors(robot.motors),
        q0,
        x1,
        Space.CARTESIAN,
        0.15,
        start_x=x0,
    )

    def run(mode: str) -> tuple[float, float]:
        drive = DriveModel(robot)
        drive.reset(q0)
        ctl = CascadeController(
            Gains(control_mode=mode),
            amplifier_gain=robot.motors.amplifier_gain,
            counts_per_rev=robot.motors.encoder_counts_per_rev,
        )
        counts = drive.counts()
        ctl.reset(counts)
        pending = np.zeros(4)
        table = plan.table
        x = x0.copy()
        err_xyz = err_theta = 0.0
        for k in range(-100, table.n + 100):
            ctl.step(counts, table.sample_index(k))
            drive.command(pending, True, k + 100)
            counts = drive.step(1e-3).counts
            pending = ctl.voltage.copy()
            if k >= 0:
                x = kin.forward(counts * ctl.rad_per_count, x)
                e = x - table.sample_index(k + 1).x
                err_xyz = max(err_xyz, float(np.linalg.norm(e[:3])))
                err_theta = max(err_theta, abs(float(e[3])))
        return err_xyz, err_theta

    return run


def test_typical_move_tracking_feedforward(typical_move):
    err_xyz, err_theta = typical_move("feedforward")
    assert err_xyz <= 1e-3  # goal 1 mm (paper: 15 mm)
    assert err_theta <= math.radians(0.2)  # goal 0.2 deg (paper: 3 deg)


def test_typical_move_tracking_paper_mode_is_near_the_paper(typical_move):
    err_xyz, err_theta = typical_move("paper")
    assert err_xyz <= 30e-3  # paper: 15 mm
    assert err_theta <= math.radians(3.0)  # paper: 3 deg
