"""The payload: the nominal model's option and the drive's vacuum, which carries it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from h4_control.errors import ParameterError
from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import DynamicParams, default_robot_file, load_robot
from h4_control.plant.drive_model import DriveConfig, DriveModel

G = 9.81


@pytest.fixture(scope="module")
def robot():
    return load_robot(default_robot_file())


def test_payload_is_a_validated_parameter(robot):
    assert robot.dynamics.payload_mass == 0.0
    assert replace(robot.dynamics, payload_mass=1.0).payload_mass == 1.0
    with pytest.raises(ParameterError, match="payload_mass"):
        replace(robot.dynamics, payload_mass=-0.1)
    import yaml

    data = yaml.safe_load(default_robot_file().read_text(encoding="utf-8"))["dynamics"]
    assert DynamicParams.from_mapping({**data, "payload_mass": 0.5}).payload_mass == 0.5
    with pytest.raises(ParameterError, match=r"dynamics\.payload_mass"):
        DynamicParams.from_mapping({**data, "payload_mass": -0.5})


def test_carrying_adds_the_payload_at_the_nacelle(robot):
    kin = robot.kin
    params = replace(robot.dynamics, payload_mass=1.0)
    empty = H4Dynamics(kin, params)
    loaded = empty.with_payload()
    assert empty.with_payload(False) is empty
    assert loaded.nacelle_mass == pytest.approx(empty.nacelle_mass + 1.0)
    x = np.array([0.05, -0.03, -0.45, 0.1])
    q = kin.inverse(x)
    j = empty.jacobian(q, x)
    # The payload's weight m g along -z, mapped to the joints: J^T [0, 0, m g, 0].
    extra = loaded.gravity_torque(q, x) - empty.gravity_torque(q, x)
    np.testing.assert_allclose(extra, j[2, :] * 1.0 * G, rtol=1e-12)


def test_drive_echoes_the_vacuum_and_carries_the_payload_while_on(robot):
    drive = DriveModel(
        robot, config=DriveConfig(initial_pose=(0.0, 0.0, -0.45, 0.0), payload_mass=1.0)
    )
    q, qd, x, _ = drive.state()
    empty = drive.dynamics
    loaded = H4Dynamics(robot.kin, replace(drive.true_params, payload_mass=1.0), carrying=True)
    hold = empty.gravity_torque(q, x)
    volts = hold / robot.motors.amplifier_gain
    drive.command(volts, enable=True, seq=1)
    qdd, _, tau = drive.accelerations()
    np.testing.assert_allclose(qdd, 0.0, atol=0.05)  # holds itself (DAC steps aside)
    assert drive.step(1e-3).vacuum is False
    drive.command(volts, enable=True, seq=2, vacuum=True)
    assert drive.vacuum
    qdd, _, tau = drive.accelerations()
    np.testing.assert_allclose(qdd, loaded.forward_dynamics(q, qd, tau, x), rtol=1e-4)
    assert np.max(np.abs(qdd)) > 10.0  # the payload pulls the nacelle down
    sample = drive.step(1e-3)
    assert sample.vacuum is True
    assert sample.x[2] < x[2]
    # The payload can change while running; off again, the plant is empty-handed.
    drive.set_payload_mass(0.0)
    qdd, _, _ = drive.accelerations()
    assert np.max(np.abs(qdd)) < 10.0
    drive.set_payload_mass(1.0)
    drive.command(volts, enable=True, seq=3, vacuum=False)
    assert not drive.vacuum
    with pytest.raises(ParameterError, match="payload_mass"):
        DriveConfig(payload_mass=-1.0)
