"""The parameter files of config/ name only declared parameters, with values they accept."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import yaml

from h4_control.ros.nodes.loop_parameters import (
    CONTROLLER_PARAMETERS,
    DRIVE_PARAMETERS,
    gain_specs,
)

CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.mark.parametrize(
    ('file', 'node', 'specs'),
    [
        ('drive.yaml', '/h4/drive', DRIVE_PARAMETERS),
        ('controller.yaml', '/h4/controller', CONTROLLER_PARAMETERS + gain_specs()),
    ],
)
def test_parameter_file_matches_the_node(file, node, specs):
    values = yaml.safe_load((CONFIG / file).read_text())[node]['ros__parameters']
    by_name = {s.name: s for s in specs}
    unknown = sorted(set(values) - set(by_name))
    assert not unknown, f'{file} sets undeclared parameters {unknown}'
    for name, value in values.items():
        reason = by_name[name].check(value)
        assert reason is None, f'{file}: {reason}'
    missing = sorted(set(by_name) - set(values))
    assert not missing, f'{file} leaves out {missing}'


def test_parameter_reference_is_generated_from_the_tables():
    """doc/parameters.md is what tools/parameters_doc.py makes of the nodes' tables."""
    import importlib.util

    path = CONFIG.parent / 'tools' / 'parameters_doc.py'
    spec = importlib.util.spec_from_file_location('parameters_doc', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.DOC.read_text() == module.render(), 'run python tools/parameters_doc.py'


# --------------------------------------------------------------------------- robot design
ROBOT_FILE = CONFIG / 'h4.yaml'
DELETE = object()
"""Marker: remove the key instead of setting it."""


def _edited(tmp_path: Path, path: str, value: object) -> Path:
    """config/h4.yaml with ``path`` (``section.key``) set to ``value`` (or deleted)."""
    data = yaml.safe_load(ROBOT_FILE.read_text())
    *parents, key = path.split('.')
    node = data
    for name in parents:
        node = node[name]
    if value is DELETE:
        del node[key]
    else:
        node[key] = value
    out = tmp_path / 'h4.yaml'
    out.write_text(yaml.safe_dump(data))
    return out


def _refusal(path: Path) -> str:
    """The message of the error ``load_robot`` raises for ``path``."""
    from h4_control.errors import ParameterError
    from h4_control.model.robot_params import load_robot
    from h4_kinematics import GeometryError

    with pytest.raises((ParameterError, GeometryError)) as info:
        load_robot(path)
    assert isinstance(info.value, ValueError)  # a node reports it in one line
    return str(info.value)


@pytest.mark.parametrize(
    ('path', 'value', 'reason'),
    [
        ('dynamics.nacelle_mass', -1.0, '> 0'),
        ('dynamics.nacelle_mass', 0.0, '> 0'),
        ('dynamics.nacelle_mass', 'heavy', 'number'),
        ('dynamics.nacelle_mass', True, 'number'),
        ('dynamics.nacelle_mass', math.nan, 'finite'),
        ('dynamics.nacelle_mass', math.inf, 'finite'),
        ('dynamics.gravity', -9.81, '>= 0'),
        ('dynamics.viscous_friction', [0.02, 0.02, 0.02], '4 values'),
        ('dynamics.viscous_friction', [0.02, -1.0, 0.02, 0.02], '>= 0'),
        ('dynamics.arm_inertia', [0.01, 0.01, 0.0, 0.01], '> 0'),
        ('motors.peak_torque', 0.0, '> 0'),
        ('motors.peak_speed', -15.0, '> 0'),
        ('motors.amplifier_gain', '1.5', 'number'),
        ('motors.voltage_limit', 0.0, '> 0'),
        ('motors.encoder_counts_per_rev', 1.5, 'integer'),
        ('motors.encoder_counts_per_rev', 0, '> 0'),
        ('motors.dac_bits', 64, 'integer in [2, 32]'),
        ('motors.joint_limits', [[1.0, -1.0]] * 4, 'low must be < high'),
        ('motors.joint_limits', [[-1.0, 1.0]] * 3, '4 pairs'),
        ('geometry.arm_length', -0.3, 'positive'),
        ('geometry.arm_length', 'long', 'numbers'),
        ('geometry.gear_ratio', 0.0, 'positive'),
        ('geometry.motor_points', [[0.0, 0.0, 0.0]] * 3, 'shape'),
        ('geometry.motor_axes', [[0.0, 0.0, 0.0]] * 4, 'unit vector'),
        ('geometry.branches', [1, 1, 1, 2], '-1 or +1'),
        ('geometry.chain_bar', [0, 1, 1, 3], '0 or 1'),
        ('workspace.cube_half_size', 0.0, 'positive'),
        ('workspace.theta_limit', 4.0, 'below pi'),
        ('workspace.condition_limit', 0.5, '>= 1'),
        ('workspace.center', [0.0, 0.0], 'shape'),
    ],
)
def test_a_bad_robot_value_is_refused_with_key_value_and_reason(tmp_path, path, value, reason):
    message = _refusal(_edited(tmp_path, path, value))
    key = path.split('.')[-1]
    assert path.split('.')[0] in message, message
    assert key in message, message
    shown = repr(value) if not isinstance(value, list) else None
    if shown is not None:
        assert shown in message or str(float(value)) in message, message
    assert reason in message, message


@pytest.mark.parametrize(
    'path', ['dynamics.nacelle_mass', 'motors.peak_torque', 'geometry.arm_length', 'dynamics']
)
def test_a_missing_robot_key_is_named(tmp_path, path):
    message = _refusal(_edited(tmp_path, path, DELETE))
    assert path.split('.')[-1] in message, message
    assert 'missing' in message, message


@pytest.mark.parametrize('path', ['dynamics.nacelle_mas', 'motors.peak_torq'])
def test_an_unknown_robot_key_is_named(tmp_path, path):
    """A misspelt key is not silently ignored (the default would be used instead)."""
    message = _refusal(_edited(tmp_path, path, 1.0))
    assert 'unknown key' in message, message
    assert path.split('.')[-1] in message, message


@pytest.mark.xfail(strict=True, reason='keys of geometry:, workspace: and the top level unchecked')
@pytest.mark.parametrize('path', ['workspace.cube_half_sise', 'geometry.arm_lenght', 'motorz'])
def test_an_unknown_geometry_key_is_named(tmp_path, path):
    message = _refusal(_edited(tmp_path, path, 1.0))
    assert path.split('.')[-1] in message, message


@pytest.mark.xfail(strict=True, reason='the workspace is not checked against the reach')
@pytest.mark.parametrize(
    ('path', 'value'),
    [('workspace.center', [0.0, 0.0, 0.5]), ('workspace.cube_half_size', 1.0)],
)
def test_an_unreachable_workspace_is_refused(tmp_path, path, value):
    message = _refusal(_edited(tmp_path, path, value))
    assert path.split('.')[-1] in message, message


@pytest.mark.parametrize(
    ('text', 'reason'),
    [('[1, 2', 'cannot read'), ('just a string', 'mapping'), ('', 'mapping')],
)
def test_a_malformed_robot_file_is_refused(tmp_path, text, reason):
    path = tmp_path / 'h4.yaml'
    path.write_text(text)
    message = _refusal(path)
    assert reason in message, message
    assert str(path) in message, message


def test_a_missing_robot_file_is_named(tmp_path):
    message = _refusal(tmp_path / 'absent.yaml')
    assert 'absent.yaml' in message, message


# --------------------------------------------------------------------------- node parameter files
def _file_values(text: str, node: str, tmp_path: Path) -> dict[str, object]:
    """The values a node gets from a parameter file, as ROS parses it (name -> value)."""
    from rclpy.parameter import Parameter, parameter_dict_from_yaml_file

    path = tmp_path / 'params.yaml'
    path.write_text(text)
    parsed = parameter_dict_from_yaml_file(str(path), target_nodes=[node])
    return {name: Parameter.from_parameter_msg(msg).value for name, msg in parsed.items()}


def _problems(values: dict[str, object], specs, validate=None) -> list[str]:
    """Why the node would refuse ``values``: undeclared names, then each spec's reason."""
    by_name = {s.name: s for s in specs}
    problems = [f'{n}: not a parameter of this node' for n in sorted(set(values) - set(by_name))]
    for name, value in values.items():
        spec = by_name.get(name)
        if spec is not None:
            value = value.tolist() if hasattr(value, 'tolist') else value
            value = list(value) if isinstance(value, tuple | list) else value
            reason = spec.check(value)
            if reason is not None:
                problems.append(reason)
    if validate is not None and not problems:
        reason = validate(values)
        if reason is not None:
            problems.append(reason)
    return problems


def _with(file: str, node: str, key: str, value: str) -> str:
    """The text of ``config/<file>`` with the line of ``key`` set to ``value`` (YAML)."""
    lines = (CONFIG / file).read_text().splitlines()
    prefix = f'    {key}:'
    hits = [i for i, line in enumerate(lines) if line.startswith(prefix)]
    if hits:
        lines[hits[0]] = f'{prefix} {value}'
    else:
        lines.append(f'{prefix} {value}')
    return '\n'.join(lines) + '\n'


def _controller_gains(values):
    from h4_control.control.control_law import validate_gains
    from h4_control.ros.nodes.loop_parameters import GAIN_NAMES

    return validate_gains({k: v for k, v in values.items() if k in GAIN_NAMES})


NODE_FILES = {
    'drive.yaml': ('/h4/drive', DRIVE_PARAMETERS, None),
    'controller.yaml': ('/h4/controller', CONTROLLER_PARAMETERS + gain_specs(), _controller_gains),
}


@pytest.mark.parametrize(
    ('file', 'key', 'value', 'shown', 'reason'),
    [
        ('drive.yaml', 'rate', '-1000.0', '-1000.0', 'below the minimum'),
        ('drive.yaml', 'rate', '"fast"', 'fast', 'expected float'),
        ('drive.yaml', 'watchdog_timeout', '0.0', '0.0', 'below the minimum'),
        ('drive.yaml', 'watchdog_timeout', '.nan', 'nan', 'expected float'),  # ROS: a string
        ('drive.yaml', 'initial_pose', '[0.0, 0.0, -0.3]', '-0.3', 'expected 4 values'),
        ('drive.yaml', 'brake', '2', '2', 'expected bool'),
        ('drive.yaml', 'rt_priority', '2.5', '2.5', 'expected int'),
        ('drive.yaml', 'clock', '"wallclock"', 'wallclock', 'not one of'),
        ('drive.yaml', 'nacelle_mass_factor', '5.0', '5.0', 'above the maximum'),
        ('drive.yaml', 'watchdog_timeut', '0.02', 'watchdog_timeut', 'not a parameter'),
        ('controller.yaml', 'stale_limit', '0', '0', 'below the minimum'),
        ('controller.yaml', 'stale_limit', '2.5', '2.5', 'expected int'),
        ('controller.yaml', 'margin', '1.5', '1.5', 'above the maximum'),
        ('controller.yaml', 'program_margin', '0.0', '0.0', 'below the minimum'),
        ('controller.yaml', 'following_error_limit', '.inf', 'inf', 'expected float'),
        ('controller.yaml', 'kp_velocity', '-1.0', '-1', 'below the minimum'),
        ('controller.yaml', 'control_mode', '"pid"', 'pid', 'not one of'),
        ('controller.yaml', 'voltage_limit', '"10 V"', '10 V', 'expected float'),
        ('controller.yaml', 'stale_limt', '3', 'stale_limt', 'not a parameter'),
    ],
)
def test_a_bad_node_parameter_file_is_refused_with_key_value_and_reason(
    tmp_path, file, key, value, shown, reason
):
    node, specs, validate = NODE_FILES[file]
    values = _file_values(_with(file, node, key, value), node, tmp_path)
    problems = _problems(values, specs, validate)
    assert len(problems) == 1, problems
    assert key in problems[0], problems
    assert shown in problems[0], problems
    assert reason in problems[0], problems


def test_the_controller_config_is_the_files_values(tmp_path):
    """Each start-up value of controller.yaml reaches the core's configuration."""
    from h4_control.ros.nodes.loop_parameters import controller_config

    node, specs, _ = NODE_FILES['controller.yaml']
    values = {s.name: s.default for s in specs}
    values.update(_file_values((CONFIG / 'controller.yaml').read_text(), node, tmp_path))
    config = controller_config(values)
    assert config.margin == values['margin'] == 0.8
    assert config.program_margin == values['program_margin'] == 0.83


def test_gains_are_validated_together(tmp_path):
    """Each gain in its range, the set checked as a whole by the law's own validation."""
    node, specs, validate = NODE_FILES['controller.yaml']
    values = _file_values((CONFIG / 'controller.yaml').read_text(), node, tmp_path)
    assert _problems(values, specs, validate) == []
    values['control_mode'] = 'paper'
    assert _problems(values, specs, validate) == []
    values['kp_velocity'] = 1e9
    (problem,) = _problems(values, specs, validate)
    assert 'kp_velocity' in problem, problem
