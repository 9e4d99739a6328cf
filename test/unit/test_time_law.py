"""Tests of the 5th-order time law (h4_kinematics.time_law)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from h4_kinematics import QUINTIC_PEAK_ACCELERATION, QUINTIC_PEAK_VELOCITY, quintic


def test_quintic_boundary_values_and_peaks():
    s, s1, s2 = quintic(np.array([-1.0, 0.0, 0.5, 1.0, 3.0]))
    assert s.tolist() == [0.0, 0.0, 0.5, 1.0, 1.0]
    assert s1[[0, 1, 3, 4]].tolist() == [0.0] * 4
    assert s2[[0, 1, 3, 4]].tolist() == [0.0] * 4
    tau = np.linspace(0, 1, 100001)
    s, s1, s2 = quintic(tau)
    assert np.max(s1) == pytest.approx(QUINTIC_PEAK_VELOCITY, rel=1e-9)
    assert np.max(np.abs(s2)) == pytest.approx(QUINTIC_PEAK_ACCELERATION, rel=1e-6)
    assert QUINTIC_PEAK_VELOCITY == 15 / 8
    assert math.isclose(QUINTIC_PEAK_ACCELERATION, 10 / math.sqrt(3), rel_tol=1e-15)
    assert np.all(np.diff(s) >= 0.0)


def test_quintic_derivatives_match_finite_differences():
    tau = np.linspace(0.01, 0.99, 97)
    h = 1e-6
    _s, s1, s2 = quintic(tau)
    sp, s1p, _ = quintic(tau + h)
    sm, s1m, _ = quintic(tau - h)
    np.testing.assert_allclose(s1, (sp - sm) / (2 * h), atol=1e-7)
    np.testing.assert_allclose(s2, (s1p - s1m) / (2 * h), atol=1e-6)


def test_quintic_keeps_the_shape_of_its_input():
    s, s1, s2 = quintic(np.full((3, 2), 0.25))
    assert s.shape == s1.shape == s2.shape == (3, 2)
    s, _, _ = quintic(0.5)
    assert s.shape == ()
    assert float(s) == 0.5
