"""Tests of h4_control.plant.drive_model: amplifier, DAC, encoder, faults and the plant."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from h4_control.errors import ParameterError
from h4_control.interfaces import DriveStatus, PlannedCommands
from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import PlantFactors, RobotModel, load_robot
from h4_control.plant import drive_model_kernels
from h4_control.plant.drive_model import DriveConfig, DriveModel

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"
DT = 1e-3
S = DriveStatus


@pytest.fixture(scope="module")
def robot() -> RobotModel:
    return load_robot(CONFIG)


@pytest.fixture
def drive(robot: RobotModel) -> DriveModel:
    return DriveModel(robot)


def frictionless(robot: RobotModel) -> RobotModel:
    dyn = replace(robot.dynamics, viscous_friction=(0.0,) * 4, coulomb_friction=(0.0,) * 4)
    return robot._replace(dynamics=dyn)


def hold_voltages(model: DriveModel) -> np.ndarray:
    """Voltages whose torques balance gravity at the model's current pose (true model)."""
    q, _, x, _ = model.state()
    return model.dynamics.gravity_torque(q, x) / model.robot.motors.amplifier_gain


def energy(model: DriveModel) -> float:
    q, qd, x, _ = model.state()
    return float(model.dynamics.kinetic_energy(q, qd, x) + model.dynamics.potential_energy(q, x))


# --- the plant at rest -------------------------------------------------------------------


def test_starts_at_rest_at_the_initial_pose(robot: RobotModel, drive: DriveModel) -> None:
    q, qd, x, xd = drive.state()
    np.testing.assert_allclose(x, DriveConfig().initial_pose, atol=1e-12)
    np.testing.assert_allclose(q, robot.kin.inverse(x), atol=1e-12)
    assert np.all(qd == 0.0)
    assert np.all(xd == 0.0)
    assert drive.status == S(0)
    assert drive.t == 0.0


def test_holds_under_gravity_torques_only_when_commanded(drive: DriveModel) -> None:
    q0 = drive.state()[0]
    volts = hold_voltages(drive)
    for k in range(100):
        drive.command(volts, enable=True, seq=k)
        sample = drive.step(DT)
        assert sample.status == S.ENABLED
    assert np.abs(sample.q - q0).max() < 1e-4
    # Torque off without brakes: it falls (the nacelle goes down, away from the start).
    unbraked = DriveModel(drive.robot, drive.factors, DriveConfig(brake=False))
    unbraked.command(volts, enable=False, seq=100)
    for _ in range(50):
        sample = unbraked.step(DT)
    assert sample.status == S(0)
    assert sample.x[2] < drive.config.initial_pose[2] - 0.005
    np.testing.assert_array_equal(sample.torque, 0.0)


def test_brakes_hold_the_joints_while_torque_is_off(drive: DriveModel) -> None:
    volts = hold_voltages(drive)
    for k in range(50):  # move a little, then switch the torque off while moving
        drive.command([v * 1.3 for v in volts], enable=True, seq=k)
        drive.step(DT)
    assert np.abs(drive.state()[1]).max() > 0.01
    drive.command(volts, enable=False, seq=50)
    held = drive.step(DT)
    for _ in range(100):
        sample = drive.step(DT)
    np.testing.assert_array_equal(sample.q, held.q)
    np.testing.assert_array_equal(sample.qd, 0.0)
    np.testing.assert_array_equal(sample.torque, 0.0)
    assert sample.status == S(0)


def test_torque_off_fall_ends_on_the_stops(robot: RobotModel) -> None:
    drive = DriveModel(robot, config=DriveConfig(brake=False))
    for _ in range(1500):
        sample = drive.step(DT)
    assert np.all(np.isfinite(sample.q))
    margin = drive.config.stop_margin + 0.1
    for i, (lo, hi) in enumerate(robot.motors.joint_limits):
        assert lo - margin <= sample.q[i] <= hi + margin
    assert np.abs(sample.qd).max() < 1.0  # comes to rest


def test_acceleration_matches_the_dynamics_model(drive: DriveModel) -> None:
    """The constraint-form solve (S1)-(S2) equals the joint-space model (D1)-(D5)."""
    q0 = drive.state()[0]
    drive.reset(q0 + np.array([0.05, -0.03, 0.02, 0.04]), np.array([1.0, -2.0, 0.5, 3.0]))
    q, qd, x, xd = drive.state()
    drive.command([1.0, -2.0, 3.0, 0.5], enable=True, seq=1)
    qdd, xdd, tau = drive.accelerations()
    np.testing.assert_allclose(tau, 1.5 * np.array([1.0, -2.0, 3.0, 0.5]), atol=1e-3)
    expected = drive.dynamics.forward_dynamics(q, qd, tau, x)
    np.testing.assert_allclose(qdd, expected, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(
        xdd, drive.dynamics.cartesian_rates(q, qd, qdd, x)[1], rtol=1e-8, atol=1e-8
    )
    np.testing.assert_allclose(xd, drive.dynamics.cartesian_rates(q, qd, qdd, x)[0], atol=1e-12)


def test_accelerations_match_the_dynamics_model_over_random_states(drive: DriveModel) -> None:
    """(S1)-(S2) against (D1)-(D5) over 50 states: moving, off-centre, any torque.

    Tolerance 1e-9 of the largest component: both are the same model in float64, through
    different 4x4 solves (S against M and Jx) whose condition numbers give about 1e-11 of
    rounding, and the Baumgarte terms of (S1), which vanish on the constraints up to
    rounding (|phi| ~ 1e-17 m² times omega²/2 = 5e5/s²).
    """
    rng = np.random.default_rng(7)
    q_ref = drive.state()[0]
    for k in range(50):
        drive.reset(q_ref + rng.uniform(-0.15, 0.15, 4), rng.uniform(-6.0, 6.0, 4))
        drive.command(rng.uniform(-5.0, 5.0, 4), enable=True, seq=k)
        q, qd, x, _ = drive.state()
        qdd, xdd, tau = drive.accelerations()
        expected = drive.dynamics.forward_dynamics(q, qd, tau, x)
        expected_x = drive.dynamics.cartesian_rates(q, qd, expected, x)[1]
        np.testing.assert_allclose(qdd, expected, rtol=0.0, atol=1e-9 * np.abs(expected).max())
        np.testing.assert_allclose(xdd, expected_x, rtol=0.0, atol=1e-9 * np.abs(expected_x).max())


# --- energy and integrator accuracy ------------------------------------------------------


def energy_drift(robot: RobotModel, rate: float) -> tuple[float, float]:
    """Free motion (torque off, no friction, no stops) for 150 ms from a moving start.

    Returns the largest energy error and the largest kinetic energy (J).
    """
    config = DriveConfig(stop_stiffness=0.0, substep_rate=rate, brake=False)
    model = DriveModel(frictionless(robot), PlantFactors.identity(), config)
    model.reset(model.state()[0], np.array([2.0, -1.5, 1.0, 2.5]))
    e0 = energy(model)
    drift = kinetic = 0.0
    for _ in range(150):
        model.step(DT)
        drift = max(drift, abs(energy(model) - e0))
        q, qd, x, _ = model.state()
        kinetic = max(kinetic, float(model.dynamics.kinetic_energy(q, qd, x)))
    return drift, kinetic


def test_energy_is_conserved_without_friction(robot: RobotModel) -> None:
    drift, kinetic = energy_drift(robot, 10_000.0)
    assert kinetic > 1.0  # it fell and picked up speed (J)
    assert drift < 1e-3 * kinetic
    # The velocity-Verlet scheme is second order: twice the rate, about a quarter the drift.
    finer, _ = energy_drift(robot, 20_000.0)
    assert finer < 0.35 * drift


def run_open_loop(robot: RobotModel, config: DriveConfig, ticks: int = 150) -> np.ndarray:
    """A smooth voltage pattern around the holding voltages; returns the joint history."""
    model = DriveModel(robot, PlantFactors(), config)
    hold = hold_voltages(model)
    out = np.empty((ticks, 4))
    for k in range(ticks):
        t = k * DT
        volts = hold + 2.0 * np.sin(2 * np.pi * 8.0 * t + np.arange(4))
        model.command(volts, enable=True, seq=k)
        out[k] = model.step(DT).q
    return out


def test_integrator_converges_to_a_fine_step_reference(robot: RobotModel) -> None:
    reference = run_open_loop(robot, DriveConfig(substep_rate=200_000.0))
    errors = {}
    for rate in (10_000.0, 20_000.0, 40_000.0):
        errors[rate] = np.abs(
            run_open_loop(robot, DriveConfig(substep_rate=rate)) - reference
        ).max()
    assert np.abs(reference - reference[0]).max() > 0.05  # a real motion, not a hold
    assert errors[10_000.0] < 5e-5  # rad, after 150 ms
    # Second order: each doubling of the rate divides the error by about four.
    assert errors[20_000.0] < 0.35 * errors[10_000.0]
    assert errors[40_000.0] < 0.35 * errors[20_000.0]


def test_geometry_refresh_costs_little_accuracy(robot: RobotModel) -> None:
    exact = run_open_loop(robot, DriveConfig(geometry_refresh=1))
    frozen = run_open_loop(robot, DriveConfig(geometry_refresh=5))
    assert 0.0 < np.abs(frozen - exact).max() < 1e-3


def typical_move(robot: RobotModel, dyn: H4Dynamics, n: int) -> dict[str, np.ndarray]:
    """The paper's move (150 ms quintic Cartesian line) and its inverse-dynamics torques."""
    start = np.array([0.0, 0.0, -0.300, 0.0])
    delta = np.array([0.025, 0.075, -0.500, np.radians(20.0)]) - start
    s = np.linspace(0.0, 1.0, n)
    x = start + (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None] * delta
    xd = ((30 * s**2 - 60 * s**3 + 30 * s**4) / 0.150)[:, None] * delta
    xdd = ((60 * s - 180 * s**2 + 120 * s**3) / 0.150**2)[:, None] * delta
    q, ok = robot.kin.inverse_batch(x)
    assert np.all(ok)
    qd, qdd = dyn.joint_rates(q, x, xd, xdd)
    return {"x": x, "tau": dyn.inverse_dynamics(q, qd, qdd, x)}


def feedforward_run(robot: RobotModel, dyn: H4Dynamics) -> float:
    """Open-loop torques of the typical move from ``dyn``, on the true plant.

    Returns the largest nacelle position deviation from the planned path (m).
    """
    move = typical_move(robot, dyn, 301)  # torques at the middle of each 1 ms interval
    model = DriveModel(robot)
    gain = robot.motors.amplifier_gain
    deviation = 0.0
    for k in range(150):
        model.command(move["tau"][2 * k + 1] / gain, enable=True, seq=k)
        sample = model.step(DT)
        deviation = max(deviation, float(np.abs(sample.x[:3] - move["x"][2 * k + 2, :3]).max()))
    return deviation


def test_true_model_feedforward_tracks_the_plan_open_loop(robot: RobotModel) -> None:
    """The plant integrates the same model as the inverse dynamics (true parameters)."""
    model = DriveModel(robot)
    true_dev = feedforward_run(robot, model.dynamics)
    nominal_dev = feedforward_run(robot, H4Dynamics(robot.kin, robot.dynamics))
    assert true_dev < 1e-4  # m, over a 200 mm move, with DAC quantisation and ZOH
    assert nominal_dev > 10 * true_dev  # the nominal model is not the plant


# --- amplifier, DAC, encoder -------------------------------------------------------------


def test_dac_quantisation_and_gain(drive: DriveModel, robot: RobotModel) -> None:
    motors = robot.motors
    lsb = 2 * motors.voltage_limit / 2**motors.dac_bits
    for v in (1.234567891, -3.3333333, 0.0001, 7.77777):
        drive.command([v, -v, v / 2, 0.0], enable=True, seq=1)
        tau = drive.step(DT).torque
        volts = tau / motors.amplifier_gain
        codes = volts / lsb
        np.testing.assert_allclose(codes, np.round(codes), atol=1e-6)
        np.testing.assert_allclose(volts, [v, -v, v / 2, 0.0], atol=lsb / 2 + 1e-12)
    drive.command([10.0, -10.0, 0.0, 0.0], enable=True, seq=2)
    tau = drive.step(DT).torque
    assert tau[0] == pytest.approx(motors.amplifier_gain * (2**15 - 1) * lsb)
    assert tau[1] == pytest.approx(-motors.amplifier_gain * 10.0)
    assert abs(tau[0]) <= motors.peak_torque


def test_torque_saturates_at_the_peak(robot: RobotModel) -> None:
    motors = replace(robot.motors, peak_torque=5.0)
    model = DriveModel(robot._replace(motors=motors))
    model.command([8.0, -8.0, 2.0, 0.0], enable=True, seq=1)
    tau = model.step(DT).torque
    np.testing.assert_allclose(tau[:2], [5.0, -5.0])
    assert tau[2] == pytest.approx(2.0 * robot.motors.amplifier_gain, abs=1e-3)


def test_overspeed_folds_back_the_motoring_torque(robot: RobotModel, drive: DriveModel) -> None:
    peak = robot.motors.peak_speed
    q0 = drive.state()[0]
    band = drive.config.foldback_band
    full = robot.motors.amplifier_gain * 4.0
    drive.reset(q0, np.array([peak * (1 + band / 2), -peak * (1 + band / 2), 0.0, 0.0]))
    drive.command([4.0, 4.0, 4.0, 0.0], enable=True, seq=1)  # joint 1 motoring, joint 2 braking
    tau = drive.accelerations()[2]
    assert tau[0] == pytest.approx(full * 0.5, rel=1e-3)
    assert tau[1] == pytest.approx(full, rel=1e-3)
    assert tau[2] == pytest.approx(full, rel=1e-3)
    sample = drive.step(DT)
    assert sample.status == S.ENABLED | S.OVERSPEED
    # Beyond the band: no motoring torque at all.
    drive.reset(q0, np.array([peak * (1 + 2 * band), 0.0, 0.0, 0.0]))
    drive.command([4.0, 0.0, 0.0, 0.0], enable=True, seq=2)
    assert drive.accelerations()[2][0] == 0.0
    # Below the peak speed: full torque and no flag.
    drive.reset(q0, np.array([0.9 * peak, 0.0, 0.0, 0.0]))
    drive.command([4.0, 0.0, 0.0, 0.0], enable=True, seq=3)
    assert drive.accelerations()[2][0] == pytest.approx(full, rel=1e-3)
    assert drive.step(DT).status == S.ENABLED


def test_encoder_counts_are_floored_integers(robot: RobotModel, drive: DriveModel) -> None:
    cpr = robot.motors.encoder_counts_per_rev
    q_ref = drive.state()[0]
    rng = np.random.default_rng(3)
    for _ in range(20):
        q0 = q_ref + rng.uniform(-1e-3, 1e-3, 4)
        drive.reset(q0)
        counts = drive.counts()
        assert counts.dtype == np.int64
        q = drive.state()[0]
        expected = np.floor(q * cpr / (2 * math.pi)).astype(np.int64)
        np.testing.assert_array_equal(counts, expected)
        resolution = 2 * math.pi / cpr
        assert np.all((q - counts * resolution >= 0.0) & (q - counts * resolution < resolution))
    sample = drive.step(DT)
    np.testing.assert_array_equal(sample.counts, np.floor(sample.q * cpr / (2 * math.pi)))


# --- faults ------------------------------------------------------------------------------


def test_status_bits_match_the_message_constants() -> None:
    assert [int(b) for b in (S.ENABLED, S.WATCHDOG, S.OVERTRAVEL, S.OVERSPEED, S.BAD_COMMAND)] == [
        1,
        2,
        4,
        8,
        16,
    ]


@pytest.mark.parametrize("timeout", [0.020, 0.005])
def test_watchdog_latches_after_the_timeout(robot: RobotModel, timeout: float) -> None:
    model = DriveModel(robot, config=DriveConfig(watchdog_timeout=timeout))
    model.command(hold_voltages(model), enable=True, seq=7)
    ticks = round(timeout / DT)
    for _ in range(ticks):
        sample = model.step(DT)
        assert sample.status == S.ENABLED
        assert sample.torque.any()
    sample = model.step(DT)  # now more than `timeout` since the last command
    assert sample.status == S.WATCHDOG
    assert sample.command_seq == 7
    sample = model.step(DT)
    np.testing.assert_array_equal(sample.torque, 0.0)


def test_watchdog_is_not_armed_while_disabled(drive: DriveModel) -> None:
    drive.command([0.0] * 4, enable=False, seq=1)
    for _ in range(40):
        sample = drive.step(DT)
    assert sample.status == S(0)


def test_zero_order_hold_and_command_time(drive: DriveModel) -> None:
    drive.command([1.0, 0.0, 0.0, 0.0], enable=True, seq=3)
    first = drive.step(DT)
    second = drive.step(DT)
    assert first.command_seq == second.command_seq == 3
    assert first.torque[0] == second.torque[0] == pytest.approx(1.5, abs=1e-3)
    # A command time-stamped earlier counts from its stamp for the watchdog.
    drive.command([0.0] * 4, enable=True, seq=4, t=drive.t - 0.0195)
    assert drive.step(DT).status & S.WATCHDOG


def _plan(
    volts: list[list[float]],
    *,
    position: list[list[float]] | None = None,
    stiffness: float = 0.0,
    vacuum: int = 0,
) -> PlannedCommands:
    """Planned cycles of these voltages (V); no correction unless a stiffness is given."""
    v = np.asarray(volts, dtype=float)
    p = np.zeros_like(v) if position is None else np.asarray(position, dtype=float)
    return PlannedCommands(v, p, np.zeros_like(v), np.full(4, stiffness), np.zeros(4), vacuum)


def test_ticks_without_a_command_apply_the_commands_planned_ahead(drive: DriveModel) -> None:
    gain = drive.robot.motors.amplifier_gain
    ahead = _plan([[2.0, 0.0, 0.0, 0.0], [3.0, 0.0, 0.0, 0.0]])
    drive.command([1.0, 0.0, 0.0, 0.0], enable=True, seq=5, ahead=ahead)
    torques = [drive.step(DT).torque[0] / gain for _ in range(4)]
    # This command, then its plan a cycle each, then the last planned cycle held.
    np.testing.assert_allclose(torques, [1.0, 2.0, 3.0, 3.0], atol=1e-3)
    # A command every tick: its own voltage, the plan never used (the zero-order hold).
    for seq, v in ((6, 4.0), (7, 5.0)):
        drive.command([v, 0.0, 0.0, 0.0], enable=True, seq=seq, ahead=ahead)
        assert drive.step(DT).torque[0] / gain == pytest.approx(v, abs=1e-3)


def test_a_planned_cycle_corrects_for_where_the_encoders_are(drive: DriveModel) -> None:
    # The law's proportional part on the sample the controller would have read: a tick old.
    gain = drive.robot.motors.amplifier_gain
    drive.command([0.0] * 4, enable=True, seq=1)
    drive.step(DT)
    q_read = drive.counts() * 2 * math.pi / drive.robot.motors.encoder_counts_per_rev
    expected = q_read + 1e-3  # the plan expected the joints 1 mrad further on
    plan = _plan([[0.5] * 4] * 2, position=[list(expected)] * 2, stiffness=400.0)
    drive.command([0.0] * 4, enable=True, seq=2, ahead=plan)
    drive.step(DT)
    sample = drive.step(DT)  # the first planned cycle
    np.testing.assert_allclose(sample.torque / gain, 0.5 + 400.0 * 1e-3, atol=0.05)
    # A correction beyond the amplifier's range is clipped to it, not a bad command.
    plan = _plan([[9.5] * 4] * 2, position=[list(expected + 0.01)] * 2, stiffness=400.0)
    drive.command([0.0] * 4, enable=True, seq=3, ahead=plan)
    drive.step(DT)
    sample = drive.step(DT)
    assert sample.status == S.ENABLED
    np.testing.assert_allclose(sample.torque / gain, 10.0, atol=1e-3)


def test_a_late_command_is_read_at_its_age(drive: DriveModel) -> None:
    # Two ticks late: its own voltage and its first planned cycle have had their time; the
    # next tick applies its second planned cycle, then the rest in turn, the last held.
    gain = drive.robot.motors.amplifier_gain
    ahead = _plan([[2.0, 0, 0, 0], [3.0, 0, 0, 0], [4.0, 0, 0, 0]])
    drive.command([1.0, 0.0, 0.0, 0.0], enable=True, seq=5, ahead=ahead, late=2)
    torques = [drive.step(DT).torque[0] / gain for _ in range(3)]
    np.testing.assert_allclose(torques, [3.0, 4.0, 4.0], atol=1e-3)
    # Later than its plan is long: its last planned cycle. Without a plan: its voltage.
    drive.command([1.0, 0.0, 0.0, 0.0], enable=True, seq=6, ahead=ahead, late=9)
    assert drive.step(DT).torque[0] / gain == pytest.approx(4.0, abs=1e-3)
    drive.command([1.5, 0.0, 0.0, 0.0], enable=True, seq=7, late=3)
    assert drive.step(DT).torque[0] / gain == pytest.approx(1.5, abs=1e-3)
    # Later than the watchdog allows (a sender whose sample_seq does not count): new.
    drive.command([2.5, 0.0, 0.0, 0.0], enable=True, seq=8, ahead=ahead, late=10**6)
    assert drive.step(DT).torque[0] / gain == pytest.approx(2.5, abs=1e-3)


def test_the_planned_cycles_carry_the_vacuum(drive: DriveModel) -> None:
    drive.command([0.0] * 4, enable=True, seq=1, ahead=_plan([[0.0] * 4] * 3, vacuum=0b110))
    vacuum = [drive.step(DT).vacuum for _ in range(4)]
    assert vacuum == [False, False, True, True]  # the command's, then bits 0, 1, 2


def test_a_repeat_goes_on_with_the_plan_and_refreshes_the_watchdog(drive: DriveModel) -> None:
    gain = drive.robot.motors.amplifier_gain
    plan = _plan([[2.0, 0, 0, 0], [3.0, 0, 0, 0]])
    drive.command([1.0, 0.0, 0.0, 0.0], enable=True, seq=5, ahead=plan)
    assert drive.step(DT).torque[0] / gain == pytest.approx(1.0, abs=1e-3)
    for seq, planned in ((6, 2.0), (7, 3.0)):
        drive.command([1.0, 0.0, 0.0, 0.0], enable=True, seq=seq, repeat=True)
        sample = drive.step(DT)
        assert sample.torque[0] / gain == pytest.approx(planned, abs=1e-3)
        assert sample.command_seq == seq
    for seq in range(8, 40):  # 32 ms of repeats: the watchdog is fed
        drive.command([1.0, 0.0, 0.0, 0.0], enable=True, seq=seq, repeat=True)
        assert drive.step(DT).status == S.ENABLED
    # A repeat without a plan is a command like any other.
    drive.command([4.0, 0.0, 0.0, 0.0], enable=True, seq=40)
    drive.command([4.5, 0.0, 0.0, 0.0], enable=True, seq=41, repeat=True)
    assert drive.step(DT).torque[0] / gain == pytest.approx(4.5, abs=1e-3)


def test_a_bad_planned_cycle_is_a_bad_command_when_applied(drive: DriveModel) -> None:
    drive.command([1.0, 0.0, 0.0, 0.0], enable=True, seq=1, ahead=_plan([[math.nan, 0, 0, 0]]))
    assert drive.step(DT).status == S.ENABLED
    sample = drive.step(DT)
    assert sample.status == S.BAD_COMMAND
    np.testing.assert_array_equal(sample.torque, 0.0)


def test_disable_turns_the_torque_off_without_a_fault(drive: DriveModel) -> None:
    drive.command([2.0] * 4, enable=True, seq=1)
    assert drive.step(DT).torque.any()
    drive.command([2.0] * 4, enable=False, seq=2)
    sample = drive.step(DT)
    assert sample.status == S(0)
    np.testing.assert_array_equal(sample.torque, 0.0)


@pytest.mark.parametrize(
    "volts",
    [
        [float("nan"), 0.0, 0.0, 0.0],
        [0.0, float("inf"), 0.0, 0.0],
        [0.0, 0.0, -math.inf, 0.0],
        [0.0, 0.0, 0.0, 10.001],
        [-12.0, 0.0, 0.0, 0.0],
        [1.0, 2.0, 3.0],
        ["a", 0.0, 0.0, 0.0],
    ],
)
def test_bad_command_is_applied_as_zero_and_latched(drive: DriveModel, volts: list) -> None:
    drive.command([1.0] * 4, enable=True, seq=1)
    assert drive.step(DT).status == S.ENABLED
    drive.command(volts, enable=True, seq=2)
    sample = drive.step(DT)
    assert sample.status == S.BAD_COMMAND
    assert sample.command_seq == 2
    np.testing.assert_array_equal(sample.torque, 0.0)


def test_over_travel_latches_when_a_joint_leaves_its_range(robot: RobotModel) -> None:
    start = DriveModel(robot).state()[0]
    limits = tuple((float(qi) - 0.02, float(qi) + 0.02) for qi in start)
    model = DriveModel(robot._replace(motors=replace(robot.motors, joint_limits=limits)))
    hold = hold_voltages(model)
    push = hold + np.array([2.0, 0.0, 0.0, 0.0])
    for k in range(200):
        model.command(push, enable=True, seq=k)
        sample = model.step(DT)
        if sample.status & S.OVERTRAVEL:
            break
    assert sample.status == S.OVERTRAVEL
    assert not limits[0][0] <= sample.q[0] <= limits[0][1]
    model.command(push, enable=True, seq=1000)
    np.testing.assert_array_equal(model.step(DT).torque, 0.0)


def test_latched_fault_clears_only_after_disable_then_enable(drive: DriveModel) -> None:
    drive.command([float("nan")] * 4, enable=True, seq=1)
    assert drive.step(DT).status == S.BAD_COMMAND
    drive.command([0.5] * 4, enable=True, seq=2)  # enable again without a disable: still latched
    assert drive.step(DT).status == S.BAD_COMMAND
    drive.command([0.5] * 4, enable=False, seq=3)
    assert drive.step(DT).status == S.BAD_COMMAND
    drive.command([0.5] * 4, enable=True, seq=4)
    sample = drive.step(DT)
    assert sample.status == S.ENABLED
    assert sample.torque[0] == pytest.approx(0.75, abs=1e-3)


def test_watchdog_clears_with_the_sequence(drive: DriveModel) -> None:
    drive.command([0.0] * 4, enable=True, seq=1)
    for _ in range(25):
        sample = drive.step(DT)
    assert sample.status == S.WATCHDOG
    drive.command([0.0] * 4, enable=False, seq=2)
    drive.command([0.0] * 4, enable=True, seq=3)
    assert drive.step(DT).status == S.ENABLED


def test_bad_step_and_config_are_refused(drive: DriveModel) -> None:
    for dt in (0.0, -1e-3, float("nan")):
        with pytest.raises(ParameterError, match="dt must be a finite positive time"):
            drive.step(dt)
    with pytest.raises(ParameterError, match=r"drive\.substep_rate"):
        DriveConfig(substep_rate=1000.0)
    with pytest.raises(ParameterError, match=r"drive\.geometry_refresh"):
        DriveConfig(geometry_refresh=0)
    with pytest.raises(ParameterError, match=r"drive\.initial_pose"):
        DriveConfig(initial_pose=(0.0, 0.0, float("nan"), 0.0))


# --- determinism -------------------------------------------------------------------------


def scripted_run(robot: RobotModel, model: DriveModel | None = None) -> list:
    model = DriveModel(robot) if model is None else model
    rng = np.random.default_rng(42)
    hold = hold_voltages(model)
    out = []
    for k in range(120):
        if k % 3 != 2:  # some ticks without a command (zero-order hold)
            model.command(hold + rng.normal(0.0, 1.0, 4), enable=k < 100, seq=k)
        s = model.step(DT)
        out.append(
            (
                s.t,
                s.counts.tobytes(),
                s.command_seq,
                int(s.status),
                s.q.tobytes(),
                s.qd.tobytes(),
                s.x.tobytes(),
            )
        )
    return out


def test_bit_for_bit_reproducible(robot: RobotModel) -> None:
    first = scripted_run(robot)
    assert first == scripted_run(robot)
    model = DriveModel(robot)
    scripted_run(robot, model)
    model.reset()
    assert scripted_run(robot, model) == first


def test_true_plant_differs_from_nominal(robot: RobotModel) -> None:
    model = DriveModel(robot)
    nominal = H4Dynamics(robot.kin, robot.dynamics)
    q, _, x, _ = model.state()
    assert model.dynamics.nacelle_mass > nominal.nacelle_mass
    assert not np.allclose(model.dynamics.mass_matrix(q, x), nominal.mass_matrix(q, x))


def test_a_long_step_turns_the_torque_off_when_the_watchdog_expires(drive: DriveModel) -> None:
    volts = [3.0, 3.0, 3.0, 3.0]  # accelerating, so torque on versus off shows in the motion
    drive.command(volts, enable=True, seq=1)
    drive.step(DT)
    drive.command(volts, enable=True, seq=2)  # last command at t = 1 ms
    long_step = drive.step(0.030)  # a stalled caller: the watchdog expires 20 ms into it
    assert long_step.status & S.WATCHDOG
    other = DriveModel(drive.robot)
    other.command(volts, enable=True, seq=1)
    other.step(DT)
    other.command(volts, enable=True, seq=2)
    part = other.step(0.020)  # until the expiry, torque still on
    assert not part.status & S.WATCHDOG
    rest = other.step(0.010)
    np.testing.assert_allclose(rest.q, long_step.q, atol=1e-9)


# --- the compiled kernels -------------------------------------------------------------------


def as_python(monkeypatch: pytest.MonkeyPatch) -> None:
    """Make every kernel of drive_model_kernels call the others as plain Python (their py_func)."""
    for name in dir(drive_model_kernels):
        fn = getattr(drive_model_kernels, name)
        if hasattr(fn, "py_func"):
            monkeypatch.setattr(drive_model_kernels, name, fn.py_func)


def assert_agree(compiled: np.ndarray, python: np.ndarray) -> None:
    """Agreement to 1e-12 of the largest magnitude (relative)."""
    compiled, python = np.asarray(compiled), np.asarray(python)
    scale = max(float(np.abs(python).max()), 1e-300)
    assert np.all(np.isfinite(compiled))
    assert np.abs(compiled - python).max() <= 1e-12 * scale


def kernel_case(model: DriveModel) -> tuple:
    """The geometry refresh interval and copies of the model's arrays, in ``substeps`` order."""
    return (
        model._refresh,
        model._state.copy(),
        model._torque_cmd.copy(),
        model._chains,
        model._consts,
        model._geo.copy(),
        model._system.copy(),
        model._stale.copy(),
        model._out.copy(),
        model._work.copy(),
    )


def run_kernels(case: tuple, volts: np.ndarray) -> tuple:
    """One 1 ms tick of substeps, the sensors and the DAC on copies of ``case``'s arrays."""
    refresh, *arrays = case
    arrays = [a.copy() for a in arrays]
    flag = drive_model_kernels.substeps(10, 1e-4, refresh, *arrays)
    state, _, chains, consts = arrays[:4]
    counts = np.zeros(4, dtype=np.int64)
    inside = drive_model_kernels.sensors(state[0], chains, consts, counts)
    tau = np.full(4, np.nan)
    valid = drive_model_kernels.dac(*map(float, volts), consts, tau)
    return bool(flag), int(inside), counts, bool(valid), tau, arrays


def test_kernels_agree_with_their_python_statement(
    robot: RobotModel,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The compiled kernels equal the same functions run as Python (numba's py_func).

    Over states that exercise every branch: moving, above the peak speed (fold-back), on the
    stops, mid-run with the geometry refreshed every substep or every 3 substeps; the DAC
    over valid and out-of-range voltages. Agreement to 1e-12 (relative): no fastmath, so
    the compiled arithmetic is the IEEE arithmetic in the order written (and the same libm).
    """
    if not hasattr(drive_model_kernels.substeps, "py_func"):
        pytest.skip("NUMBA_DISABLE_JIT: the kernels are Python already")
    rng = np.random.default_rng(11)
    peak = robot.motors.peak_speed
    stop = robot.motors.joint_limits[0][0] - DriveConfig().stop_margin
    cases = []
    for refresh in (1, 3):
        model = DriveModel(robot, config=DriveConfig(geometry_refresh=refresh))
        q_ref = model.state()[0]
        for k in range(6):
            q0 = q_ref + rng.uniform(-0.1, 0.1, 4)
            qd0 = rng.uniform(-6.0, 6.0, 4)
            if k == 1:
                qd0[:2] = [1.05 * peak, -1.05 * peak]  # in the fold-back band
            if k == 2:
                q0[0], qd0[0] = stop - 0.01, -1.0  # on a stop
            model.reset(q0, qd0)
            model.command(rng.uniform(-6.0, 6.0, 4), enable=True, seq=k)
            for _ in range(k - 2):  # mid-run: stale configuration terms when refresh > 1
                model.step(DT)
            cases.append((kernel_case(model), rng.uniform(-10.5, 10.5, 4)))
    compiled = [run_kernels(case, volts) for case, volts in cases]
    as_python(monkeypatch)
    python = [run_kernels(case, volts) for case, volts in cases]
    for c, p in zip(compiled, python, strict=True):
        assert c[:2] == p[:2]  # overspeed flag, joints inside their range
        np.testing.assert_array_equal(c[2], p[2])  # counts
        assert c[3] == p[3]  # DAC input valid
        np.testing.assert_array_equal(c[4], p[4])  # torque commanded
        for compiled_array, python_array in zip(c[5], p[5], strict=True):
            assert_agree(compiled_array, python_array)
    assert any(c[0] for c in compiled)  # the fold-back branch ran
    assert {c[3] for c in compiled} == {True, False}  # valid and invalid commands


def test_tick_is_step_without_the_sample(robot: RobotModel) -> None:
    """The node's tick() advances exactly as step(), leaving the counts in counts_out."""
    stepped = DriveModel(robot)
    ticked = DriveModel(robot)
    counts_out = ticked.counts_out
    np.testing.assert_array_equal(counts_out, ticked.counts())  # valid from the start
    rng = np.random.default_rng(5)
    hold = hold_voltages(stepped)
    for k in range(60):
        volts = hold + rng.normal(0.0, 1.0, 4)
        if k % 4 != 3:
            stepped.command(volts, enable=k < 50, seq=k)
            ticked.command(volts, enable=k < 50, seq=k)
        sample = stepped.step(DT)
        status = ticked.tick(DT)
        assert type(status) is int
        assert status == int(sample.status)
        assert ticked.command_seq == sample.command_seq
        assert ticked.counts_out is counts_out
        np.testing.assert_array_equal(counts_out, sample.counts)
        for a, b in zip(ticked.state(), stepped.state(), strict=True):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ParameterError, match="dt must be a finite positive time"):
        ticked.tick(0.0)


def test_warm_up_compiles_everything_and_leaves_the_state(robot: RobotModel) -> None:
    """After warm_up() no call of the hot path compiles, and the plant has not moved."""
    model = DriveModel(robot, config=DriveConfig(brake=False))
    before = model.state()
    seconds, compiled = model.warm_up()
    assert seconds >= 0.0
    assert isinstance(compiled, bool)
    for a, b in zip(model.state(), before, strict=True):
        np.testing.assert_array_equal(a, b)
    assert model.t == 0.0
    signatures = [list(getattr(fn, "signatures", [])) for fn in drive_model_kernels.KERNELS]
    model.command(np.array(hold_voltages(model)), True, 1)  # numpy floats
    model.tick(DT)
    model.command([0, 1, 0, 0], True, 2)  # ints
    model.tick(0.0025)
    model.accelerations()
    model.counts()
    model.command([0.0] * 4, False, 3)  # torque off: the falling robot, then the brakes
    model.tick(DT)
    braked = DriveModel(robot)
    braked.tick(DT)
    braked.command([1.0] * 4, True, 4, t=0.0)
    braked.tick(0.030)  # split where the watchdog expires
    assert [list(getattr(fn, "signatures", [])) for fn in drive_model_kernels.KERNELS] == signatures
