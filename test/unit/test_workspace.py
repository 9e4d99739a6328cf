"""Tests of the workspace maps and of the shipped design's requirements (a), (b), (c)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from h4_kinematics import H4Geometry
from h4_kinematics.design_report import LumpedDynamics, typical_move
from h4_kinematics.workspace import cube_grid, cube_report, main, pose_map, slice_map

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


@pytest.fixture(scope="module")
def geometry() -> H4Geometry:
    return H4Geometry.from_yaml(CONFIG)


@pytest.fixture(scope="module")
def report(geometry):
    return cube_report(geometry, n=9, n_theta=7)


def test_cube_grid_covers_the_cube_and_theta_range(geometry):
    X = cube_grid(geometry, 3, 3)
    assert X.shape == (27 * 3, 4)
    h = geometry.cube_half_size
    assert np.allclose(X[:, :3].min(axis=0), geometry.center - h)
    assert np.allclose(X[:, :3].max(axis=0), geometry.center + h)
    assert np.allclose([X[:, 3].min(), X[:, 3].max()], [-math.pi / 4, math.pi / 4])


def test_requirement_a_cube_reachable_with_margin(report):
    assert report.reachable
    assert report.margin > 0.02  # at least 20 mm on every side


def test_requirement_b_conditioning_bounded_over_the_cube(geometry, report):
    assert 1.0 < report.worst_condition <= geometry.condition_limit


def test_margin_is_where_reachability_ends(geometry, report):
    from h4_kinematics.inverse import inverse_batch

    _, ok_in = inverse_batch(geometry, cube_grid(geometry, 9, 7, report.margin))
    _, ok_out = inverse_batch(geometry, cube_grid(geometry, 9, 7, report.margin + 2e-3))
    assert ok_in.all()
    assert not ok_out.all()


def test_joint_limits_contain_the_cube_range_with_margin(report):
    motors = yaml.safe_load(CONFIG.read_text())["motors"]
    limits = np.array(motors["joint_limits"])
    margin = math.radians(10.0)
    assert np.all(limits[:, 0] < report.joint_min - margin)
    assert np.all(limits[:, 1] > report.joint_max + margin)


def test_requirement_c_typical_move_within_motor_limits(geometry):
    data = yaml.safe_load(CONFIG.read_text())
    r = typical_move(geometry, LumpedDynamics.from_mapping(data["dynamics"]))
    motors = data["motors"]
    assert r.worst_condition_is_finite
    assert r.peak_speed < 0.8 * motors["peak_speed"]
    assert r.peak_torque < 0.7 * motors["peak_torque"]
    assert 2.0 < r.peak_cartesian_speed < 3.5  # the paper: "close to 3 m/s"
    assert 40.0 < r.peak_cartesian_acceleration < 60.0  # the paper: about 5 g


def test_lumped_dynamics_validation():
    with pytest.raises(ValueError, match=r"'dynamics\.arm_mass' is missing"):
        LumpedDynamics.from_mapping({"arm_inertia": 0.01})


def test_slice_map_shapes_and_content(geometry):
    s = slice_map(geometry, "xz", theta=0.0, half_extent=0.6, n=41)
    assert s.reachable.shape == (41, 41) == s.condition.shape
    assert s.reachable[20, 20]  # the centre
    assert not s.reachable.all()  # the grid extends past the workspace
    assert np.isnan(s.condition[~s.reachable]).all()
    assert np.all(s.condition[s.reachable] >= 1.0)
    assert s.offset == geometry.center[1]


@pytest.mark.parametrize("plane", ["xy", "xz", "yz"])
def test_slices_agree_with_pose_map(geometry, plane):
    s = slice_map(geometry, plane, theta=math.pi / 4, half_extent=0.3, n=5)
    ok, cond = pose_map(geometry, np.array([[*geometry.center, math.pi / 4]]))
    assert s.reachable[2, 2] == ok[0]
    assert np.isclose(s.condition[2, 2], cond[0])


def test_main_writes_figures(tmp_path, monkeypatch, capsys):
    import h4_kinematics.workspace as ws

    monkeypatch.setattr(ws, "cube_report", lambda g: cube_report(g, n=5, n_theta=3))
    original = ws.slice_map
    monkeypatch.setattr(ws, "slice_map", lambda g, p, t: original(g, p, t, n=31))
    assert main([str(CONFIG), str(tmp_path)]) == 0
    names = sorted(p.name for p in tmp_path.glob("*.png"))
    assert names == ["workspace_theta_0.png", "workspace_theta_m45.png", "workspace_theta_p45.png"]
    assert (tmp_path / "workspace_theta_0.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "cube reachable: True" in capsys.readouterr().out
