"""The parameter tables of the two loop nodes: the controller and the drive.

:data:`CONTROLLER_PARAMETERS` with :func:`gain_specs` (the control law's, which may change
while running) are ``/h4/controller``'s, :data:`DRIVE_PARAMETERS` ``/h4/drive``'s; each node
declares its table with :func:`~h4_control.ros.nodes.parameters.declare` and makes its
configuration of the values (:func:`controller_config`, :func:`drive_config`). Every
parameter with its unit and range: ``doc/parameters.md`` (by ``tools/parameters_doc.py``).
"""

from __future__ import annotations

from typing import Any

from h4_control.control.control_law import PARAMETERS as GAIN_PARAMETERS
from h4_control.control.control_law import Gains, validate_gains
from h4_control.control.records import ControllerConfig
from h4_control.model.robot_params import PlantFactors
from h4_control.plant.drive_model import DriveConfig
from h4_control.ros.nodes.node_loop import clock_parameters, rt_parameters
from h4_control.validation import ParameterSpec

__all__ = [
    "CONTROLLER_PARAMETERS",
    "DRIVE_PARAMETERS",
    "GAIN_NAMES",
    "RUNTIME_NAMES",
    "controller_config",
    "drive_config",
    "gain_specs",
    "gains_of",
    "validate_gains_of",
]

_CONFIG = ControllerConfig()

CONTROLLER_PARAMETERS = (
    ParameterSpec(
        'robot_file', '', 'robot design YAML (empty = the installed config/h4.yaml)', read_only=True
    ),
    ParameterSpec('rate', 1000.0, 'control loop rate (Hz)', 100.0, 2000.0, read_only=True),
    ParameterSpec(
        'margin',
        _CONFIG.margin,
        'fraction of the peak joint speed and torque the planner may use',
        0.1,
        1.0,
        read_only=True,
    ),
    ParameterSpec(
        'program_margin',
        _CONFIG.program_margin,
        "fraction of the peak joint speed and torque a program's legs may use (a stop's "
        'ramp: the larger of margin and this)',
        0.1,
        1.0,
        read_only=True,
    ),
    ParameterSpec(
        'following_error_limit',
        _CONFIG.following_error_limit,
        'largest |q_desired - q| on any joint before FAULT (rad)',
        1e-3,
        1.0,
        read_only=True,
    ),
    ParameterSpec(
        'stale_limit',
        _CONFIG.stale_limit,
        'cycles without a new encoder sample before FAULT',
        1,
        10_000,
        read_only=True,
    ),
    ParameterSpec(
        'feedforward_lookahead',
        _CONFIG.feedforward_lookahead,
        'samples ahead the torque feedforward is read, for the graph delay',
        0.0,
        5.0,
        read_only=True,
    ),
    *rt_parameters('control', priority=50, cpu=-1, phase=5e-4, spin=100e-6),
    ParameterSpec(
        'payload_mass',
        0.0,
        'the payload the model of a program carries between a pick and a place (kg)',
        0.0,
        10.0,
    ),
    ParameterSpec(
        'speed_scaling',
        _CONFIG.speed_scaling,
        'speed override of the running move and the next ones (0..1, a time scale)',
        0.0,
        1.0,
    ),
    *clock_parameters(),
)
"""``/h4/controller``'s parameters, the gains aside."""


def gain_specs() -> tuple[ParameterSpec, ...]:
    """The control-law parameters, as the law describes them (they may change while running)."""
    return GAIN_PARAMETERS


GAIN_NAMES = tuple(g.name for g in GAIN_PARAMETERS)
RUNTIME_NAMES = (*GAIN_NAMES, 'speed_scaling', 'payload_mass')
"""The controller's parameters that change while running."""


def gains_of(values: dict[str, Any]) -> Gains:
    """The control law's gains in the controller's parameter ``values``."""
    return Gains.from_dict({k: values[k] for k in GAIN_NAMES})


def validate_gains_of(values: dict[str, Any]) -> str | None:
    """Why the gains in the controller's parameter ``values`` are refused, or None."""
    return validate_gains({k: values[k] for k in GAIN_NAMES})


def controller_config(p: dict[str, Any]) -> ControllerConfig:
    """The core's configuration from the controller's start-up parameter values ``p``."""
    return ControllerConfig(
        period=1.0 / p['rate'],
        gains=gains_of(p),
        margin=p['margin'],
        program_margin=p['program_margin'],
        following_error_limit=p['following_error_limit'],
        stale_limit=p['stale_limit'],
        feedforward_lookahead=p['feedforward_lookahead'],
        order_timeout=0.5,
        speed_scaling=p['speed_scaling'],
        robot_clock=p['clock'] == 'realtime',
    )


_DEFAULTS = DriveConfig()
_FACTORS = PlantFactors()

DRIVE_PARAMETERS = (
    ParameterSpec(
        'robot_file', '', 'robot design YAML (empty = the installed config/h4.yaml)', read_only=True
    ),
    ParameterSpec(
        'rate', 1000.0, 'encoder sample and physics rate (Hz)', 100.0, 5000.0, read_only=True
    ),
    ParameterSpec(
        'substep_rate',
        _DEFAULTS.substep_rate,
        'internal integration rate (Hz)',
        10_000.0,
        100_000.0,
        read_only=True,
    ),
    ParameterSpec(
        'watchdog_timeout',
        _DEFAULTS.watchdog_timeout,
        'longest silence between commands while enabled before torque off (s)',
        0.002,
        1.0,
        read_only=True,
    ),
    ParameterSpec(
        'initial_pose',
        tuple(_DEFAULTS.initial_pose),
        'pose x, y, z (m), theta (rad) the robot starts from, at rest',
        read_only=True,
    ),
    ParameterSpec(
        'nacelle_mass_factor',
        _FACTORS.nacelle_mass,
        'true / nominal nacelle mass (dimensionless)',
        0.5,
        2.0,
        read_only=True,
    ),
    ParameterSpec(
        'arm_inertia_factor',
        _FACTORS.arm_inertia,
        'true / nominal arm inertia (dimensionless)',
        0.5,
        2.0,
        read_only=True,
    ),
    ParameterSpec(
        'extra_viscous_friction',
        _FACTORS.extra_viscous,
        'viscous friction the nominal model lacks, per joint (N m s/rad)',
        0.0,
        1.0,
        read_only=True,
    ),
    ParameterSpec(
        'extra_coulomb_friction',
        _FACTORS.extra_coulomb,
        'Coulomb friction the nominal model lacks, per joint (N m)',
        0.0,
        5.0,
        read_only=True,
    ),
    ParameterSpec(
        'brake',
        True,
        'holding brakes engaged while the torque is off (false: it falls)',
        read_only=True,
    ),
    ParameterSpec(
        'payload_mass',
        _DEFAULTS.payload_mass,
        'mass the gripper holds while the command vacuum is on (kg)',
        0.0,
        10.0,
    ),
    *rt_parameters('physics', priority=60, cpu=0, phase=0.0, spin=50e-6),
    *clock_parameters(),
    ParameterSpec(
        'real_time_factor',
        1.0,
        'lockstep: simulated seconds per wall second the drive paces itself to'
        ' (0 = as fast as the controller answers)',
        0.0,
        1000.0,
        read_only=True,
    ),
)
"""``/h4/drive``'s parameters."""


def drive_config(p: dict[str, Any]) -> tuple[PlantFactors, DriveConfig]:
    """The true plant's factors and the model's configuration from the drive's values ``p``."""
    factors = PlantFactors(
        nacelle_mass=p['nacelle_mass_factor'],
        arm_inertia=p['arm_inertia_factor'],
        extra_viscous=p['extra_viscous_friction'],
        extra_coulomb=p['extra_coulomb_friction'],
    )
    config = DriveConfig(
        substep_rate=p['substep_rate'],
        watchdog_timeout=p['watchdog_timeout'],
        initial_pose=tuple(p['initial_pose']),
        brake=p['brake'],
        payload_mass=p['payload_mass'],
    )
    return factors, config
