"""Dynamic and motor parameters of the H4, loaded and validated from ``config/h4.yaml``.

The ``dynamics:`` section is the *nominal* model (the machine as designed), used by the
controller's feedforward and by the planner's feasibility checks. The simulated plant uses
the *true* parameters, obtained with :func:`apply_plant_factors` from the nominal ones and
a :class:`PlantFactors` (by default: nacelle mass +10 %, arm inertia +5 %, and viscous and
Coulomb friction that the nominal model does not have), so that a controller cannot rely on
a perfect model.

Validation happens once, here, with the checks of :mod:`h4_control.validation`: every problem
is reported as a :class:`~h4_control.errors.ParameterError` naming the key, the problem and the
value with its unit, e.g. ``dynamics.nacelle_mass: must be > 0 (kg), got -1.0``.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import yaml

from h4_control.errors import ParameterError
from h4_control.validation import fail, finite_float, integer, vector4

if TYPE_CHECKING:
    from collections.abc import Mapping

    from h4_kinematics import H4Kinematics

__all__ = [
    "DynamicParams",
    "MotorParams",
    "PlantFactors",
    "RobotModel",
    "apply_plant_factors",
    "load_robot",
]

Vec4 = tuple[float, float, float, float]
Limits4 = tuple[tuple[float, float], ...]


def _scalar(
    data: Mapping[str, object],
    section: str,
    key: str,
    unit: str,
    *,
    low: float = 0.0,
    strict: bool = True,
    default: float | None = None,
) -> float:
    """Read a bounded scalar ``section.key`` (unit ``unit``) from ``data``."""
    if key not in data:
        if default is not None:
            return default
        fail(f"{section}.{key}", None, "missing", unit)
    return finite_float(f"{section}.{key}", data[key], unit, low=low, strict=strict)


def _per_chain(
    data: Mapping[str, object],
    section: str,
    key: str,
    unit: str,
    *,
    low: float = 0.0,
    strict: bool = True,
    default: float | None = None,
) -> Vec4:
    """Read ``section.key`` as 4 values (a scalar is used for all four chains)."""
    if key not in data:
        if default is not None:
            return (default,) * 4
        fail(f"{section}.{key}", None, "missing (a number or a list of 4)", unit)
    raw = data[key]
    if isinstance(raw, list | tuple):
        return vector4(f"{section}.{key}", raw, unit, low=low, strict=strict)
    value = finite_float(f"{section}.{key}", raw, unit, low=low, strict=strict)
    return (value, value, value, value)


def _reject_unknown_keys(cls: type, data: Mapping[str, object], section: str) -> None:
    """Raise ParameterError naming the keys of ``data`` that are no field of ``cls``."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known)
    if unknown:
        msg = f"{section}: unknown key(s) {unknown}; expected some of {sorted(known)}"
        raise ParameterError(msg)


def _section(data: Mapping[str, object], section: str) -> Mapping[str, object]:
    """Return the mapping ``data[section]`` or raise a ParameterError."""
    value = data.get(section)
    if not isinstance(value, dict):
        msg = f"{section}: missing or not a mapping, got {value!r}"
        raise ParameterError(msg)
    return value


@dataclass(frozen=True)
class DynamicParams:
    """Lumped dynamic model of the H4 (the ``dynamics:`` section of ``config/h4.yaml``).

    Per-chain quantities are 4-tuples (chains 1..4).

    Attributes:
        arm_inertia: inertia of arm + DD rotor about the motor axis (kg·m²).
        arm_mass: arm mass (kg).
        arm_com: distance from the motor axis to the arm's centre of mass, along the arm (m).
        forearm_mass: forearm (parallelogram) mass per chain (kg); half is lumped at the
            elbow, half at the nacelle point.
        nacelle_mass: translating nacelle mass: lateral parts, bar, gear, tool (kg).
        theta_inertia: inertia about z of the rotating bar and the tool reflected through
            the gear (kg·m²).
        gravity: gravitational acceleration, along -z (m/s²).
        viscous_friction: viscous friction coefficient per joint (N·m·s/rad).
        coulomb_friction: Coulomb friction torque per joint (N·m).
        friction_velocity: velocity scale of the smoothed Coulomb term
            ``coulomb * tanh(qd / friction_velocity)`` (rad/s).
        payload_mass: mass the gripper carries while its vacuum is on, a point mass at the
            nacelle point (kg); 0 = none. :class:`~h4_control.model.dynamics.H4Dynamics`
            adds it only when built ``carrying`` it.
    """

    arm_inertia: Vec4
    arm_mass: Vec4
    arm_com: Vec4
    forearm_mass: Vec4
    nacelle_mass: float
    theta_inertia: float
    gravity: float
    viscous_friction: Vec4
    coulomb_friction: Vec4
    friction_velocity: float = 0.01
    payload_mass: float = 0.0

    def __post_init__(self) -> None:
        """Validate the payload: finite and not negative (kg)."""
        finite_float("dynamics.payload_mass", self.payload_mass, "kg", low=0.0, strict=False)

    @classmethod
    def from_mapping(cls, data: Mapping[str, object], section: str = "dynamics") -> DynamicParams:
        """Build and validate from the ``dynamics:`` mapping.

        Args:
            data: the section's mapping (keys as the attributes; per-chain values may be a
                single number or a list of 4).
            section: section name used in error messages.

        Returns:
            The validated parameters.

        Raises:
            ParameterError: a missing key or a bad value (named with its unit).
        """
        _reject_unknown_keys(cls, data, section)
        s = section
        return cls(
            arm_inertia=_per_chain(data, s, "arm_inertia", "kg m^2"),
            arm_mass=_per_chain(data, s, "arm_mass", "kg", strict=False),
            arm_com=_per_chain(data, s, "arm_com", "m", strict=False),
            forearm_mass=_per_chain(data, s, "forearm_mass", "kg", strict=False),
            nacelle_mass=_scalar(data, s, "nacelle_mass", "kg"),
            theta_inertia=_scalar(data, s, "theta_inertia", "kg m^2"),
            gravity=_scalar(data, s, "gravity", "m/s^2", strict=False),
            viscous_friction=_per_chain(data, s, "viscous_friction", "N m s/rad", strict=False),
            coulomb_friction=_per_chain(data, s, "coulomb_friction", "N m", strict=False),
            friction_velocity=_scalar(data, s, "friction_velocity", "rad/s", default=0.01),
            payload_mass=_scalar(data, s, "payload_mass", "kg", strict=False, default=0.0),
        )


@dataclass(frozen=True)
class MotorParams:
    """DD motors, amplifiers, DAC and encoders (the ``motors:`` section).

    Attributes:
        peak_torque: peak motor torque (N·m), 15 in the paper.
        peak_speed: peak motor speed (rad/s), 2.4 rev/s = 4.8·pi in the paper.
        amplifier_gain: torque-mode amplifier gain (N·m/V).
        encoder_counts_per_rev: encoder resolution (counts per revolution), 654,000.
        joint_limits: over-travel range per joint, 4 pairs ``(low, high)`` (rad).
        voltage_limit: analog command range ``[-voltage_limit, voltage_limit]`` (V).
        dac_bits: resolution of the command DAC over ``2 * voltage_limit`` (bits).
    """

    peak_torque: float
    peak_speed: float
    amplifier_gain: float
    encoder_counts_per_rev: int
    joint_limits: Limits4
    voltage_limit: float = 10.0
    dac_bits: int = 16

    @classmethod
    def from_mapping(cls, data: Mapping[str, object], section: str = "motors") -> MotorParams:
        """Build and validate from the ``motors:`` mapping.

        Args:
            data: the section's mapping.
            section: section name used in error messages.

        Returns:
            The validated parameters.

        Raises:
            ParameterError: a missing key or a bad value (named with its unit).
        """
        _reject_unknown_keys(cls, data, section)
        s = section
        cpr = integer(
            f"{s}.encoder_counts_per_rev",
            _scalar(data, s, "encoder_counts_per_rev", "counts/rev"),
            "counts/rev",
        )
        bits = integer(f"{s}.dac_bits", data.get("dac_bits", 16), "bits", low=2, high=32)
        return cls(
            peak_torque=_scalar(data, s, "peak_torque", "N m"),
            peak_speed=_scalar(data, s, "peak_speed", "rad/s"),
            amplifier_gain=_scalar(data, s, "amplifier_gain", "N m/V"),
            encoder_counts_per_rev=cpr,
            joint_limits=_joint_limits(data, s),
            voltage_limit=_scalar(data, s, "voltage_limit", "V", default=10.0),
            dac_bits=bits,
        )


def _joint_limits(data: Mapping[str, object], section: str) -> Limits4:
    """Read ``section.joint_limits`` as 4 ``(low, high)`` pairs with low < high (rad)."""
    raw = data.get("joint_limits")
    key = f"{section}.joint_limits"
    if not isinstance(raw, list | tuple) or len(raw) != 4:
        fail(key, raw, "must be 4 pairs [low, high]", "rad")
    pairs = []
    for i, pair in enumerate(raw):
        if not isinstance(pair, list | tuple) or len(pair) != 2:
            fail(f"{key}[{i}]", pair, "must be a pair [low, high]", "rad")
        low = finite_float(f"{key}[{i}][0]", pair[0], "rad")
        high = finite_float(f"{key}[{i}][1]", pair[1], "rad")
        if not low < high:
            fail(f"{key}[{i}]", [low, high], "low must be < high", "rad")
        pairs.append((low, high))
    return tuple(pairs)


@dataclass(frozen=True)
class PlantFactors:
    """How the true plant differs from the nominal model.

    Attributes:
        nacelle_mass: factor on ``nacelle_mass`` (dimensionless), default 1.10.
        arm_inertia: factor on ``arm_inertia`` (dimensionless), default 1.05.
        theta_inertia: factor on ``theta_inertia`` (dimensionless), default 1.0.
        forearm_mass: factor on ``forearm_mass`` (dimensionless), default 1.0.
        extra_viscous: viscous friction added to every joint (N·m·s/rad), default 0.02.
        extra_coulomb: Coulomb friction added to every joint (N·m), default 0.10.
    """

    nacelle_mass: float = 1.10
    arm_inertia: float = 1.05
    theta_inertia: float = 1.0
    forearm_mass: float = 1.0
    extra_viscous: float = 0.02
    extra_coulomb: float = 0.10

    def __post_init__(self) -> None:
        """Validate: mass and inertia factors > 0, extra friction >= 0."""
        for f in fields(self):
            extra = f.name.startswith("extra_")
            unit = "N m s/rad" if f.name == "extra_viscous" else "N m" if extra else ""
            key = f"plant_factors.{f.name}"
            finite_float(key, getattr(self, f.name), unit, low=0.0, strict=not extra)

    @classmethod
    def identity(cls) -> PlantFactors:
        """Return factors that make the plant equal to the nominal model."""
        return cls(1.0, 1.0, 1.0, 1.0, 0.0, 0.0)

    @classmethod
    def from_mapping(cls, data: Mapping[str, object]) -> PlantFactors:
        """Build from a mapping with some of the attribute names (others keep their default).

        Raises:
            ParameterError: an unknown key or a bad value.
        """
        _reject_unknown_keys(cls, data, "plant_factors")
        values = {k: finite_float(f"plant_factors.{k}", v) for k, v in data.items()}
        return cls(**values)


def _scaled(values: Vec4, factor: float) -> Vec4:
    return (values[0] * factor, values[1] * factor, values[2] * factor, values[3] * factor)


def _added(values: Vec4, extra: float) -> Vec4:
    return (values[0] + extra, values[1] + extra, values[2] + extra, values[3] + extra)


def apply_plant_factors(nominal: DynamicParams, factors: PlantFactors) -> DynamicParams:
    """Return the true plant parameters: ``nominal`` scaled and extended by ``factors``.

    Args:
        nominal: the nominal parameters (the config's ``dynamics:``).
        factors: mass and inertia factors (dimensionless) and extra friction (N·m·s/rad, N·m).

    Returns:
        The true parameters.

    >>> p = DynamicParams((0.1,) * 4, (1.0,) * 4, (0.1,) * 4, (0.2,) * 4, 1.0, 0.01, 9.81,
    ...                   (0.0,) * 4, (0.0,) * 4)
    >>> t = apply_plant_factors(p, PlantFactors())
    >>> round(t.nacelle_mass, 6), round(t.arm_inertia[0], 6), t.coulomb_friction[0]
    (1.1, 0.105, 0.1)
    """
    return replace(
        nominal,
        nacelle_mass=nominal.nacelle_mass * factors.nacelle_mass,
        arm_inertia=_scaled(nominal.arm_inertia, factors.arm_inertia),
        theta_inertia=nominal.theta_inertia * factors.theta_inertia,
        forearm_mass=_scaled(nominal.forearm_mass, factors.forearm_mass),
        viscous_friction=_added(nominal.viscous_friction, factors.extra_viscous),
        coulomb_friction=_added(nominal.coulomb_friction, factors.extra_coulomb),
    )


class RobotModel(NamedTuple):
    """Everything the model of the robot needs, from one ``config/h4.yaml``.

    Attributes:
        kin: the kinematics (geometry, IK, FK, Jacobians).
        dynamics: nominal dynamic parameters.
        motors: motor, amplifier and encoder parameters.
    """

    kin: H4Kinematics
    dynamics: DynamicParams
    motors: MotorParams


def default_robot_file() -> Path:
    """The robot design to use when none is named: ``config/h4.yaml``.

    The installed copy (``share/h4_control/config/h4.yaml``, found through the ament index)
    when the package is installed, else the one of the source tree this module sits in.

    Raises:
        ParameterError: when neither exists.
    """
    candidates = [Path(__file__).resolve().parents[3] / "config" / "h4.yaml"]
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:  # outside a ROS environment: the source tree only
        pass
    else:
        try:
            share = Path(get_package_share_directory("h4_control"))
            candidates.insert(0, share / "config" / "h4.yaml")
        except (PackageNotFoundError, OSError):  # OSError: no AMENT_PREFIX_PATH at all
            pass
    for path in candidates:
        if path.is_file():
            return path
    msg = f"no robot design found (looked for {', '.join(map(str, candidates))})"
    raise ParameterError(msg)


def load_robot(path: str | Path) -> RobotModel:
    """Load and validate the robot design from a YAML file such as ``config/h4.yaml``.

    Args:
        path: the YAML file.

    Returns:
        The kinematics, the nominal dynamic parameters and the motor parameters.

    Raises:
        ParameterError: the file is unreadable, or a key of ``dynamics:`` or ``motors:`` is
            missing or bad (the message names the key and the problem).
        h4_kinematics.GeometryError: a bad ``geometry:`` or ``workspace:`` section.
    """
    from h4_kinematics import H4Geometry, H4Kinematics

    try:
        text = Path(path).read_text(encoding="utf-8")
        data = yaml.safe_load(text)
    except (OSError, yaml.YAMLError) as err:
        msg = f"cannot read robot design {str(path)!r}: {err}"
        raise ParameterError(msg) from None
    if not isinstance(data, dict):
        msg = f"robot design {str(path)!r}: top level must be a mapping, got {type(data).__name__}"
        raise ParameterError(msg)
    dynamics = DynamicParams.from_mapping(_section(data, "dynamics"))
    motors = MotorParams.from_mapping(_section(data, "motors"))
    kin = H4Kinematics(H4Geometry.from_yaml(path))
    return RobotModel(kin=kin, dynamics=dynamics, motors=motors)
