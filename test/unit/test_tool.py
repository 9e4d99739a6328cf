"""Tests of the 4:1 nacelle-to-tool gear."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from h4_kinematics import H4Geometry, H4Kinematics, nacelle_to_tool, tool_to_nacelle
from h4_kinematics.tool import GEAR_RATIO

CONFIG = Path(__file__).resolve().parents[2] / "config" / "h4.yaml"


def test_plus_minus_45_deg_gives_plus_minus_180_deg():
    assert math.isclose(nacelle_to_tool(math.pi / 4), math.pi)
    assert math.isclose(nacelle_to_tool(-math.pi / 4), -math.pi)
    assert math.isclose(tool_to_nacelle(math.pi), math.pi / 4)


def test_paper_typical_move_tool_angle_is_80_deg():
    assert math.isclose(math.degrees(nacelle_to_tool(math.radians(20.0))), 80.0)


def test_round_trip_on_arrays():
    theta = np.linspace(-math.pi / 4, math.pi / 4, 11)
    tool = nacelle_to_tool(theta)
    assert isinstance(tool, np.ndarray)
    assert np.allclose(tool, 4.0 * theta)
    assert np.allclose(tool_to_nacelle(tool), theta)


def test_other_ratio_and_bad_ratio():
    assert math.isclose(nacelle_to_tool(0.5, ratio=2.0), 1.0)
    with pytest.raises(ValueError, match="gear ratio must be positive"):
        nacelle_to_tool(0.1, ratio=0.0)
    with pytest.raises(ValueError, match="gear ratio must be positive"):
        tool_to_nacelle(0.1, ratio=-4.0)


def test_facade_uses_the_design_ratio():
    kin = H4Kinematics(H4Geometry.from_yaml(CONFIG))
    assert kin.geometry.gear_ratio == GEAR_RATIO
    assert math.isclose(kin.nacelle_to_tool(0.2), 0.8)
    assert math.isclose(kin.tool_to_nacelle(0.8), 0.2)
