"""Tests of H4Geometry: the shipped design and the validation of bad design files."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from h4_kinematics import GeometryError, H4Geometry

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


@pytest.fixture(scope="module")
def data() -> dict:
    return yaml.safe_load(CONFIG.read_text())


def write(tmp_path: Path, data: dict) -> Path:
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_shipped_design_loads_with_the_documented_shapes():
    g = H4Geometry.from_yaml(CONFIG)
    assert g.motor_points.shape == (4, 3)
    assert g.motor_axes.shape == (4, 3)
    assert g.azimuths.shape == (4,)
    assert g.bar_joints.shape == (2, 3)
    assert g.attachments.shape == (4, 3)
    assert g.chain_bar.tolist() == [0, 1, 1, 0]
    assert set(g.branches.tolist()) <= {-1, 1}
    assert g.gear_ratio == 4.0
    assert g.arm_length > 0
    assert g.forearm_length > g.arm_length
    assert np.allclose(np.linalg.norm(g.motor_axes, axis=1), 1.0)
    assert math.isclose(g.theta_limit, math.pi / 4)
    assert math.isclose(g.cube_half_size, 0.15)


def test_paper_azimuths_and_axes():
    g = H4Geometry.from_yaml(CONFIG)
    assert np.allclose(g.azimuths, [0, math.pi, 1.5 * math.pi, 1.5 * math.pi])
    assert np.allclose(g.motor_axes, [[0, 1, 0], [0, -1, 0], [1, 0, 0], [1, 0, 0]])


def test_arrays_are_read_only():
    g = H4Geometry.from_yaml(CONFIG)
    with pytest.raises(ValueError, match="read-only"):
        g.motor_points[0, 0] = 1.0


def test_from_yaml_round_trip_through_mapping(data):
    a = H4Geometry.from_yaml(CONFIG)
    b = H4Geometry.from_mapping(data)
    assert np.array_equal(a.attachments, b.attachments)
    assert a.forearm_length == b.forearm_length


@pytest.mark.parametrize(
    ("section", "key", "value", "match"),
    [
        ("geometry", "arm_length", None, r"missing key 'geometry.arm_length'"),
        ("workspace", "center", None, r"missing key 'workspace.center'"),
        (
            "geometry",
            "motor_points",
            [[0, 0, 0]] * 3,
            r"'geometry.motor_points' has shape \(3, 3\)",
        ),
        ("geometry", "azimuths", [0, 1, 2], r"'geometry.azimuths' has shape \(3,\)"),
        ("geometry", "arm_length", [0.3], r"'geometry.arm_length' has shape \(1,\)"),
        ("geometry", "arm_length", -0.3, r"'geometry.arm_length' must be positive, got -0.3 m"),
        ("geometry", "forearm_length", 0.0, r"'geometry.forearm_length' must be positive"),
        ("workspace", "characteristic_length", 0.0, r"characteristic_length' must be positive"),
        ("geometry", "forearm_length", "long", r"'geometry.forearm_length' must be numbers"),
        ("geometry", "forearm_length", float("nan"), r"'geometry.forearm_length' contains a NaN"),
        ("geometry", "branches", [1, 1, 0, 1], r"'geometry.branches' must hold -1 or \+1"),
        ("geometry", "chain_bar", [0, 1, 2, 0], r"'geometry.chain_bar' must hold 0 or 1"),
        ("geometry", "chain_bar", [0, 0, 0, 1], r"exactly two chains"),
        ("geometry", "bar_joints", [[0.1, 0, 0], [0.1, 0, 0.05]], r"must differ horizontally"),
        ("workspace", "condition_limit", 0.5, r"'workspace.condition_limit' must be >= 1"),
        ("workspace", "theta_limit", 4.0, r"'workspace.theta_limit' must be below pi"),
    ],
)
def test_bad_values_name_the_key_and_the_problem(tmp_path, data, section, key, value, match):
    bad = copy.deepcopy(data)
    if value is None:
        del bad[section][key]
    else:
        bad[section][key] = value
    with pytest.raises(GeometryError, match=match):
        H4Geometry.from_yaml(write(tmp_path, bad))


def test_nan_inside_an_array_is_refused(tmp_path, data):
    bad = copy.deepcopy(data)
    bad["geometry"]["motor_points"][2][1] = float("nan")
    with pytest.raises(GeometryError, match=r"'geometry.motor_points' contains a NaN"):
        H4Geometry.from_yaml(write(tmp_path, bad))


def test_non_unit_axis_is_refused(tmp_path, data):
    bad = copy.deepcopy(data)
    bad["geometry"]["motor_axes"][1] = [0.0, -1.1, 0.0]
    with pytest.raises(GeometryError, match=r"'geometry.motor_axes\[1\]'.*not a unit vector"):
        H4Geometry.from_yaml(write(tmp_path, bad))


def test_axis_inconsistent_with_azimuth_is_refused(tmp_path, data):
    bad = copy.deepcopy(data)
    bad["geometry"]["motor_axes"][2] = [-1.0, 0.0, 0.0]
    with pytest.raises(GeometryError, match=r"motor_axes\[2\].*not consistent with"):
        H4Geometry.from_yaml(write(tmp_path, bad))


def test_missing_section_and_bad_files(tmp_path, data):
    bad = copy.deepcopy(data)
    del bad["workspace"]
    with pytest.raises(GeometryError, match="missing section 'workspace'"):
        H4Geometry.from_yaml(write(tmp_path, bad))
    bad = copy.deepcopy(data)
    bad["geometry"] = [1, 2, 3]
    with pytest.raises(GeometryError, match="section 'geometry' must be a mapping"):
        H4Geometry.from_yaml(write(tmp_path, bad))
    with pytest.raises(GeometryError, match="cannot read design file"):
        H4Geometry.from_yaml(tmp_path / "absent.yaml")
    path = tmp_path / "broken.yaml"
    path.write_text("geometry: [unclosed\n")
    with pytest.raises(GeometryError, match="not valid YAML"):
        H4Geometry.from_yaml(path)
    path.write_text("- just a list\n")
    with pytest.raises(GeometryError, match="must hold a mapping"):
        H4Geometry.from_yaml(path)


def test_geometry_error_is_a_value_error():
    assert issubclass(GeometryError, ValueError)
