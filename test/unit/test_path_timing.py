"""Blended paths and their time-optimal timing."""

from __future__ import annotations

import numpy as np
import pytest

from h4_control.control.path_timing import (
    BlendedPath,
    PathProfile,
    smooth_profile,
    time_optimal,
)

CORNER = np.array([[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.1, 0.0], [0.2, 0.0, 0.1, 0.0]])


def test_blended_path_is_c2_and_tangent_to_its_lines():
    path = BlendedPath(CORNER, np.array([0.0, 0.04, 0.0]), 0.1)
    assert path.length == pytest.approx(0.3)
    s = np.linspace(0.0, path.length, 30001)
    X, X1, X2 = path.evaluate(s)
    h = s[1] - s[0]
    # Derivatives against finite differences, and continuity (no jumps between samples).
    np.testing.assert_allclose(np.gradient(X, h, axis=0)[1:-1], X1[1:-1], atol=1e-6)
    np.testing.assert_allclose(np.gradient(X1, h, axis=0)[2:-2], X2[2:-2], atol=2e-2)
    assert np.max(np.abs(np.diff(X2, axis=0))) < 0.05 * np.max(np.abs(X2))
    # Straight lines outside the zone, through its ends; inside the triangle of the corner.
    np.testing.assert_allclose(path.evaluate(np.array([0.05]))[0][0], [0, 0, 0.05, 0])
    np.testing.assert_allclose(path.evaluate(np.array([0.15]))[0][0], [0.05, 0, 0.1, 0])
    zone = X[(s > 0.06) & (s < 0.14)]
    assert np.all(zone[:, 0] >= -1e-12)
    assert np.all(zone[:, 2] <= 0.1 + 1e-12)
    assert np.all(zone[:, 0] + (0.1 - zone[:, 2]) <= 0.04 + 1e-12)


def test_a_blend_wider_than_half_a_segment_is_refused():
    with pytest.raises(ValueError, match="wider than half"):
        BlendedPath(CORNER, np.array([0.0, 0.051, 0.0]), 0.1)
    with pytest.raises(ValueError, match="zero length"):
        BlendedPath(np.vstack([CORNER[:1], CORNER]), np.zeros(4), 0.1)


def _double_integrator(n=400, length=0.2, accel=10.0, vmax=1e3):
    """One joint, tau = sddot (a = 1, b = c = 0): the bang-bang of a double integrator."""
    s = np.linspace(0.0, length, n + 1)
    a = np.ones((n + 1, 4))
    z = np.zeros((n + 1, 4))
    return time_optimal(s, a, z, z, z, z, z, accel, np.full(n + 1, vmax))


def test_time_optimal_matches_the_double_integrator():
    p = _double_integrator()
    # Rest to rest over 0.2 m at 10 m/s^2: T = 2 sqrt(0.2 / 10).
    assert p.t[-1] == pytest.approx(2.0 * np.sqrt(0.02), rel=2e-3)
    assert np.max(np.abs(p.u)) <= 10.0 + 1e-9
    assert p.x[0] == 0.0
    assert p.x[-1] == 0.0


def test_time_optimal_respects_the_speed_limit():
    p = _double_integrator(vmax=0.5**2)
    assert np.max(np.sqrt(p.x)) <= 0.5 + 1e-9
    # Accelerate, cruise at 0.5 m/s, brake: T = L / v + v / a.
    assert p.t[-1] == pytest.approx(0.2 / 0.5 + 0.5 / 10.0, rel=2e-3)


def test_time_optimal_refuses_an_impossible_hold():
    n = 50
    s = np.linspace(0.0, 0.1, n + 1)
    a = np.ones((n + 1, 4))
    z = np.zeros((n + 1, 4))
    c = np.full((n + 1, 4), 20.0)
    with pytest.raises(ValueError, match="cannot be followed"):
        time_optimal(s, a, z, c, c, z, z, 10.0, np.full(n + 1, 1.0))


def test_smoothing_makes_the_acceleration_continuous_and_ends_at_rest():
    p = _double_integrator()
    raw = smooth_profile(p, 0.0, 1e-3)
    smooth = smooth_profile(p, 0.004, 1e-3)
    assert smooth.duration == pytest.approx(round(p.t[-1] + 0.004, 3), abs=1.5e-3)
    t = np.linspace(0.0, smooth.duration, 20001)
    s, sd, sdd = smooth.sample(t)
    assert s[0] == 0.0
    assert s[-1] == pytest.approx(0.2, abs=1e-12)
    assert sd[-1] == pytest.approx(0.0, abs=1e-12)
    assert sdd[0] == pytest.approx(0.0, abs=1e-9)
    assert sdd[-1] == pytest.approx(0.0, abs=1e-9)
    # Continuous: its rate is at most the jump of the raw profile (20 m/s^2) over the
    # window, whereas the raw profile jumps by 10 and 20 m/s^2 between two samples.
    h = t[1] - t[0]
    assert np.max(np.abs(np.diff(sdd))) <= 20.0 / 0.004 * h * 1.001
    _, _, raw_sdd = raw.sample(t)
    assert np.max(np.abs(np.diff(raw_sdd))) > 19.0
    # Consistent: sdot is the derivative of s, sddot of sdot.
    np.testing.assert_allclose(np.gradient(s, h)[1:-1], sd[1:-1], atol=1e-4)
    np.testing.assert_allclose(np.gradient(sd, h)[2:-2], sdd[2:-2], atol=2e-2)
    assert np.max(np.abs(sdd)) <= 10.0 + 1e-9


def test_profile_record_fields():
    p = _double_integrator(n=10)
    assert isinstance(p, PathProfile)
    assert p.s.shape == p.x.shape == p.t.shape == (11,)
    assert p.u.shape == (10,)
