"""Tests of h4_control.model.robot_params: loading, validation and plant factors."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import pytest
import yaml

from h4_control.errors import H4ControlError, ParameterError
from h4_control.model.robot_params import (
    DynamicParams,
    MotorParams,
    PlantFactors,
    apply_plant_factors,
    load_robot,
)

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


@pytest.fixture(scope="module")
def design() -> dict:
    return yaml.safe_load(CONFIG.read_text(encoding="utf-8"))


def _dynamics(**changes: object) -> dict:
    base = {
        "arm_inertia": 0.02,
        "arm_mass": 0.5,
        "arm_com": 0.1,
        "forearm_mass": 0.1,
        "nacelle_mass": 0.6,
        "theta_inertia": 0.002,
        "gravity": 9.81,
        "viscous_friction": [0.0, 0.0, 0.0, 0.0],
        "coulomb_friction": 0.0,
    }
    base.update(changes)
    return {k: v for k, v in base.items() if v is not None}


def _motors(**changes: object) -> dict:
    base = {
        "peak_torque": 15.0,
        "peak_speed": 4.8 * math.pi,
        "amplifier_gain": 1.5,
        "encoder_counts_per_rev": 654000,
        "joint_limits": [[-1.0, 1.5]] * 4,
    }
    base.update(changes)
    return {k: v for k, v in base.items() if v is not None}


def test_load_robot_reads_the_design(design: dict) -> None:
    robot = load_robot(CONFIG)
    assert robot.dynamics == DynamicParams.from_mapping(design["dynamics"])
    assert robot.motors == MotorParams.from_mapping(design["motors"])
    assert robot.motors.peak_torque == pytest.approx(15.0)
    assert robot.motors.encoder_counts_per_rev == 654000
    assert robot.motors.peak_speed == pytest.approx(2.4 * 2.0 * math.pi)
    assert robot.kin.geometry.arm_length > 0.0


def test_per_chain_scalar_is_broadcast() -> None:
    params = DynamicParams.from_mapping(_dynamics(arm_mass=0.7))
    assert params.arm_mass == (0.7, 0.7, 0.7, 0.7)
    params = DynamicParams.from_mapping(_dynamics(arm_mass=[0.1, 0.2, 0.3, 0.4]))
    assert params.arm_mass == (0.1, 0.2, 0.3, 0.4)
    assert params.friction_velocity == pytest.approx(0.01)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"nacelle_mass": None}, r"dynamics\.nacelle_mass: missing"),
        ({"nacelle_mass": -1.0}, r"dynamics\.nacelle_mass: must be > 0 \(kg\), got -1\.0"),
        ({"theta_inertia": 0.0}, r"dynamics\.theta_inertia: must be > 0 \(kg m\^2\)"),
        ({"gravity": float("nan")}, r"dynamics\.gravity: must be finite"),
        ({"arm_mass": "heavy"}, r"dynamics\.arm_mass: must be a number \(kg\), got 'heavy'"),
        ({"arm_inertia": True}, r"dynamics\.arm_inertia: must be a number"),
        ({"viscous_friction": [0.0, 0.1]}, r"dynamics\.viscous_friction: must have 4 values"),
        (
            {"coulomb_friction": [0.0, 0.0, -0.1, 0.0]},
            r"dynamics\.coulomb_friction\[2\]: must be >= 0 \(N m\), got -0\.1",
        ),
        ({"mystery": 1.0}, r"dynamics: unknown key\(s\) \['mystery'\]"),
        ({"friction_velocity": 0.0}, r"dynamics\.friction_velocity: must be > 0 \(rad/s\)"),
    ],
)
def test_bad_dynamics_are_named(changes: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        DynamicParams.from_mapping(_dynamics(**changes))


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"peak_torque": 0.0}, r"motors\.peak_torque: must be > 0 \(N m\)"),
        ({"amplifier_gain": None}, r"motors\.amplifier_gain: missing"),
        ({"encoder_counts_per_rev": 1000.5}, r"motors\.encoder_counts_per_rev: must be an integer"),
        ({"joint_limits": [[0.0, 1.0]] * 3}, r"motors\.joint_limits: must be 4 pairs"),
        (
            {"joint_limits": [[0.0, 1.0]] * 3 + [[1.0, 0.5]]},
            r"motors\.joint_limits\[3\]: low must be < high \(rad\), got \[1\.0, 0\.5\]",
        ),
        (
            {"joint_limits": [[0.0, 1.0]] * 3 + [[0.0]]},
            r"motors\.joint_limits\[3\]: must be a pair",
        ),
        ({"dac_bits": 12.5}, r"motors\.dac_bits: must be an integer"),
        ({"voltage_limit": -10.0}, r"motors\.voltage_limit: must be > 0 \(V\)"),
    ],
)
def test_bad_motors_are_named(changes: dict, match: str) -> None:
    with pytest.raises(ParameterError, match=match):
        MotorParams.from_mapping(_motors(**changes))


def test_load_robot_names_the_bad_key(tmp_path: Path, design: dict) -> None:
    bad = dict(design)
    bad["motors"] = dict(design["motors"], peak_speed=-3.0)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(bad), encoding="utf-8")
    match = r"motors\.peak_speed: must be > 0 \(rad/s\), got -3\.0"
    with pytest.raises(ParameterError, match=match):
        load_robot(path)
    del bad["dynamics"]
    path.write_text(yaml.safe_dump(bad), encoding="utf-8")
    with pytest.raises(ParameterError, match=r"dynamics: missing or not a mapping"):
        load_robot(path)


def test_load_robot_unreadable_file(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match="cannot read robot design"):
        load_robot(tmp_path / "absent.yaml")
    path = tmp_path / "list.yaml"
    path.write_text("- 1\n- 2\n", encoding="utf-8")
    with pytest.raises(H4ControlError, match="top level must be a mapping"):
        load_robot(path)


def test_plant_factors_defaults_make_the_plant_differ() -> None:
    nominal = DynamicParams.from_mapping(_dynamics(coulomb_friction=0.05))
    true = apply_plant_factors(nominal, PlantFactors())
    assert true.nacelle_mass == pytest.approx(nominal.nacelle_mass * 1.10)
    assert true.arm_inertia == pytest.approx([v * 1.05 for v in nominal.arm_inertia])
    assert true.theta_inertia == pytest.approx(nominal.theta_inertia)
    assert all(t > n for t, n in zip(true.viscous_friction, nominal.viscous_friction, strict=True))
    assert all(t > n for t, n in zip(true.coulomb_friction, nominal.coulomb_friction, strict=True))
    assert true.arm_mass == nominal.arm_mass


def test_identity_factors_leave_the_model_unchanged() -> None:
    nominal = DynamicParams.from_mapping(_dynamics())
    assert apply_plant_factors(nominal, PlantFactors.identity()) == nominal


def test_plant_factors_are_configurable_and_validated() -> None:
    factors = PlantFactors.from_mapping({"nacelle_mass": 1.2, "extra_coulomb": 0.0})
    assert factors == replace(PlantFactors(), nacelle_mass=1.2, extra_coulomb=0.0)
    with pytest.raises(ParameterError, match=r"plant_factors\.nacelle_mass: must be > 0"):
        PlantFactors(nacelle_mass=0.0)
    match = r"plant_factors\.extra_viscous: must be >= 0 \(N m s/rad\)"
    with pytest.raises(ParameterError, match=match):
        PlantFactors(extra_viscous=-0.1)
    with pytest.raises(ParameterError, match=r"unknown key\(s\) \['mass'\]"):
        PlantFactors.from_mapping({"mass": 1.0})
