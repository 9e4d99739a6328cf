"""Tests of the skeleton: every drawn link has the design's length, the nacelle is the FK's."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from h4_kinematics import H4Geometry, H4Kinematics
from h4_kinematics.inverse import attachment_points_batch
from h4_kinematics.skeleton import (
    ROD_HALF_SPACING,
    TOOL_RADIUS,
    segments,
    skeleton,
    skeleton_of_joints,
)
from h4_kinematics.workspace import cube_grid

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


@pytest.fixture(scope="module")
def kin() -> H4Kinematics:
    return H4Kinematics(H4Geometry.from_yaml(CONFIG))


def poses(kin: H4Kinematics) -> np.ndarray:
    """Poses over the whole specified workspace: the cube's grid at several theta."""
    return cube_grid(kin.geometry, 4, 3)


def test_links_have_the_design_lengths(kin: H4Kinematics) -> None:
    g = kin.geometry
    for x in poses(kin):
        s = skeleton_of_joints(kin, kin.inverse(x), x)
        arms = np.linalg.norm(s.elbows - s.motors, axis=1)
        forearms = np.linalg.norm(s.forearm_ends[:, 1] - s.forearm_ends[:, 0], axis=1)
        rods = np.linalg.norm(s.rods[:, :, 1] - s.rods[:, :, 0], axis=2)
        np.testing.assert_allclose(arms, g.arm_length, atol=1e-6)
        np.testing.assert_allclose(forearms, g.forearm_length, atol=1e-6)
        np.testing.assert_allclose(rods, g.forearm_length, atol=1e-6)
        spacing = np.linalg.norm(s.rods[:, 0, 0] - s.rods[:, 1, 0], axis=1)
        np.testing.assert_allclose(spacing, 2 * ROD_HALF_SPACING, atol=1e-12)
        bar = np.linalg.norm(s.bar[0] - s.bar[1])
        assert bar == pytest.approx(np.linalg.norm(g.bar_joints[0] - g.bar_joints[1]), abs=1e-12)


def test_nacelle_is_the_forward_model(kin: H4Kinematics) -> None:
    for x in poses(kin)[1::3]:
        q = kin.inverse(x)
        s = skeleton_of_joints(kin, q, kin.geometry.center_pose + np.array([0.01, 0.01, 0.01, 0.1]))
        np.testing.assert_allclose(s.nacelle, kin.forward(q, x), atol=1e-9)
        np.testing.assert_allclose(s.nacelle, x, atol=1e-9)
        a = attachment_points_batch(kin.geometry, x[None])[0]
        np.testing.assert_allclose(s.forearm_ends[:, 1], a, atol=1e-9)


def test_tool_turns_four_times_the_nacelle(kin: H4Kinematics) -> None:
    x = np.array([0.05, -0.02, -0.45, math.radians(30.0)])
    s = skeleton(kin.geometry, kin.inverse(x), x)
    assert s.tool_angle == pytest.approx(4 * x[3])
    mark = s.tool_mark[1] - s.tool_mark[0]
    assert math.atan2(mark[1], mark[0]) == pytest.approx(math.radians(120.0))
    assert np.linalg.norm(mark) == pytest.approx(TOOL_RADIUS)
    assert s.tool[0] == pytest.approx(x[:3])


def test_segments_hold_every_link(kin: H4Kinematics) -> None:
    x = kin.geometry.center_pose
    groups = segments(skeleton(kin.geometry, kin.inverse(x), x))
    shapes = {k: v.shape for k, v in groups.items()}
    assert shapes == {
        "base": (4, 2, 3),
        "arms": (4, 2, 3),
        "rods": (8, 2, 3),
        "bar": (1, 2, 3),
        "lateral": (4, 2, 3),
        "tool": (2, 2, 3),
    }
    outline = groups["base"]
    np.testing.assert_allclose(outline[:, 1], np.roll(outline[:, 0], -1, axis=0))
    assert np.all(outline[:, :, 2] == 0.0)  # the motors sit in the plane z = 0
