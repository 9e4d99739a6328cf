"""Paths with blended corners, and their timing as fast as the motors allow.

:class:`BlendedPath` joins a leg's waypoints by straight lines and rounds each inner corner
(continuous curvature); :func:`time_optimal` times it within the torque and speed limits by
reachability analysis (TOPP-RA); :func:`smooth_profile` makes the acceleration of that
bang-bang profile continuous. The corner's formula and the timing:
``doc/programs.md`` (Blended paths and their timing).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import NDArray

    FloatArray = NDArray[np.float64]

__all__ = [
    "BlendedPath",
    "PathProfile",
    "TimedProfile",
    "profile_duration",
    "smooth_profile",
    "time_optimal",
    "torque_coefficients",
]

_EPS = 1e-12


BLEND_TOLERANCE = 1e-4
"""A blend this much wider than half a segment (m) is narrowed to the half, not refused."""
RAMP = 0.1
"""Fraction of a corner zone over which its curvature ramps up (and down) (dimensionless).

The peak curvature is ``1 / (1 - RAMP)`` times the mean: a short ramp makes the corner nearly
an arc, and faster, its curvature (so the acceleration) still continuous."""


def _ramp(sigma: FloatArray, r: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``h``, ``h'`` and ``H`` on the first ramp, ``sigma`` in [0, r]."""
    p = 1.0 / (1.0 - r)
    return p * sigma**2 / (2.0 * r), p * sigma / r, p * sigma**3 / (6.0 * r)


def _smooth_step(sigma: FloatArray, r: float = RAMP) -> tuple[FloatArray, FloatArray, FloatArray]:
    """A smooth step ``h`` from 0 to 1 whose slope ``h'`` is a trapezoid, and ``H = int h``.

    ``h'`` ramps linearly from 0 to ``p = 1 / (1 - r)`` over ``[0, r]``, stays at ``p`` and
    ramps back to 0 over ``[1 - r, 1]``; ``h(1) = 1`` and ``H(1) = 1/2``.

    >>> [round(float(v[0]), 12) for v in _smooth_step(np.array([1.0]))]
    [1.0, 0.0, 0.5]
    """
    sigma = np.clip(sigma, 0.0, 1.0)
    p = 1.0 / (1.0 - r)
    h1r, _, big1r = _ramp(np.asarray(r), r)
    first = sigma <= r
    last = sigma >= 1.0 - r
    m = sigma - r
    h = np.where(first, 0.0, h1r + p * m)
    dh = np.full_like(sigma, p)
    big = np.where(first, 0.0, big1r + h1r * m + p * m * m / 2.0)
    a, da, ba = _ramp(np.minimum(sigma, r), r)
    h = np.where(first, a, h)
    dh = np.where(first, da, dh)
    big = np.where(first, ba, big)
    mirror = np.clip(1.0 - sigma, 0.0, r)
    c, dc, bc = _ramp(mirror, r)
    h = np.where(last, 1.0 - c, h)
    dh = np.where(last, dc, dh)
    big = np.where(last, sigma - 0.5 + bc, big)
    return h, dh, big


class BlendedPath:
    """Straight lines through poses, each inner corner rounded over ``blend`` on either side.

    Args:
        points: (M, 4) poses x, y, z (m), theta (rad), M >= 2; consecutive ones distinct.
        blends: (M,) corner zone of each point (m of path length); the ends' are ignored,
            each inner one at most half of either adjacent segment.
        theta_length: length that weighs theta in the path length (m/rad).

    Attributes:
        length: the path length S (m).
        corners: path length at each point (m), the middle of its corner zone.

    Raises:
        ValueError: fewer than 2 points, a zero-length segment or a blend too wide (by more
            than :data:`BLEND_TOLERANCE`).
    """

    def __init__(self, points: FloatArray, blends: FloatArray, theta_length: float) -> None:
        P = np.asarray(points, dtype=np.float64)
        if P.ndim != 2 or P.shape[1] != 4 or P.shape[0] < 2:
            msg = f"a path needs at least 2 poses of 4 values, got shape {P.shape}"
            raise ValueError(msg)
        self.points = P
        self.weights = np.array([1.0, 1.0, 1.0, float(theta_length)])
        delta = np.diff(P, axis=0)
        lengths = np.linalg.norm(delta * self.weights, axis=1)
        if np.any(lengths <= 1e-9):
            k = int(np.argmin(lengths))
            msg = f"segment {k} of the path has zero length"
            raise ValueError(msg)
        d = np.zeros(P.shape[0])
        d[1:-1] = np.asarray(blends, dtype=np.float64)[1:-1]
        for k in range(1, P.shape[0] - 1):
            half = 0.5 * min(lengths[k - 1], lengths[k])
            if d[k] < 0.0 or d[k] > half + BLEND_TOLERANCE:
                msg = f"blend {d[k]:g} m at point {k} is wider than half an adjacent segment"
                raise ValueError(msg)
            d[k] = min(d[k], half)
        self.blends = d
        self.directions = delta / lengths[:, None]
        self.segment_lengths = lengths
        self.corners = np.concatenate([[0.0], np.cumsum(lengths)])
        self.length = float(self.corners[-1])

    def evaluate(self, s: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The path and its first two derivatives at path lengths ``s`` (m).

        Args:
            s: (N,) path lengths (m), clipped to [0, S].

        Returns:
            ``(X, X1, X2)``: poses (m, rad), ``dx/ds`` (dimensionless, rad/m), ``d²x/ds²``
            (1/m, rad/m²), (N, 4) each.
        """
        s = np.clip(np.asarray(s, dtype=np.float64), 0.0, self.length)
        n = s.shape[0]
        X = np.empty((n, 4))
        X1 = np.empty((n, 4))
        X2 = np.zeros((n, 4))
        seg = np.clip(
            np.searchsorted(self.corners, s, side="right") - 1, 0, len(self.directions) - 1
        )
        u = self.directions[seg]
        X[:] = self.points[seg] + u * (s - self.corners[seg])[:, None]
        X1[:] = u
        for k in range(1, self.points.shape[0] - 1):
            d = self.blends[k]
            if d <= 0.0:
                continue
            c = self.corners[k]
            sel = np.flatnonzero(np.abs(s - c) < d)
            if sel.size == 0:
                continue
            u1 = self.directions[k - 1]
            u2 = self.directions[k]
            sigma = (s[sel] - (c - d)) / (2.0 * d)
            h, h1, big_h = _smooth_step(sigma)
            start = self.points[k] - d * u1
            X[sel] = start + d * (
                u1 * (2.0 * sigma - 2.0 * big_h)[:, None] + u2 * (2.0 * big_h)[:, None]
            )
            X1[sel] = u1 * (1.0 - h)[:, None] + u2 * h[:, None]
            X2[sel] = (u2 - u1) * (h1 / (2.0 * d))[:, None]
        return X, X1, X2


def torque_coefficients(
    inverse_dynamics: object,
    Q: FloatArray,
    Q1: FloatArray,
    Q2: FloatArray,
    X: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The rigid-body torques along a path as ``tau = a sddot + b sdot² + c`` (N·m).

    With ``qd = q' sdot`` and ``qdd = q' sddot + q'' sdot²`` the rigid-body torques (no
    friction) are ``M q' sddot + (M q'' + h(q, q')) sdot² + g(q)``.

    Args:
        inverse_dynamics: ``tau = f(q, qd, qdd, x, with_friction=False)`` on (N, 4) arrays
            (:meth:`h4_control.model.dynamics.H4Dynamics.inverse_dynamics`).
        Q: joints along the path (rad), (N, 4).
        Q1: ``dq/ds`` (rad/m), (N, 4).
        Q2: ``d²q/ds²`` (rad/m²), (N, 4).
        X: the poses (m, rad), (N, 4).

    Returns:
        ``(a, b, c)`` (N·m·s²/m, N·m·s²/m², N·m), (N, 4) each.
    """
    f = inverse_dynamics
    zero = np.zeros_like(Q)
    c = np.asarray(f(Q, zero, zero, X, with_friction=False), dtype=np.float64)  # type: ignore[operator]
    a = np.asarray(f(Q, zero, Q1, X, with_friction=False), dtype=np.float64) - c  # type: ignore[operator]
    b = np.asarray(f(Q, Q1, Q2, X, with_friction=False), dtype=np.float64) - c  # type: ignore[operator]
    return a, b, c


class PathProfile(NamedTuple):
    """A path's time law on a grid: ``sdot²`` at each point, ``sddot`` on each interval.

    Attributes:
        s: grid of path lengths (m), (N + 1,).
        x: ``sdot²`` at the grid points (m²/s²), (N + 1,), 0 at both ends.
        u: ``sddot`` on each interval (m/s²), (N,).
        t: time at each grid point (s), (N + 1,).
    """

    s: FloatArray
    x: FloatArray
    u: FloatArray
    t: FloatArray


def _lp_max_x(A: FloatArray, B: FloatArray, C: FloatArray) -> float:
    """Largest ``x`` of ``A u + B x <= C`` (a 2-variable LP, by its vertices); -inf if empty."""
    m = A.shape[0]
    i, j = np.triu_indices(m, 1)
    det = A[i] * B[j] - A[j] * B[i]
    ok = np.abs(det) > _EPS
    i, j, det = i[ok], j[ok], det[ok]
    u = (C[i] * B[j] - C[j] * B[i]) / det
    x = (A[i] * C[j] - A[j] * C[i]) / det
    slack = A[:, None] * u[None, :] + B[:, None] * x[None, :] - C[:, None]
    scale = 1e-9 * (1.0 + np.abs(C))[:, None]
    feasible = np.all(slack <= scale, axis=0)
    if not np.any(feasible):
        return -math.inf
    return float(np.max(x[feasible]))


def time_optimal(
    s: FloatArray,
    a: FloatArray,
    b: FloatArray,
    c_high: FloatArray,
    c_low: FloatArray,
    b_high: FloatArray,
    b_low: FloatArray,
    torque_limit: float | FloatArray,
    x_max: FloatArray,
) -> PathProfile:
    """The time-optimal rest-to-rest time law on a grid, by reachability analysis.

    Constraints at each grid point, per joint, with ``x = sdot²`` and ``u = sddot``:
    ``a u + (b + b_high) x + c_high <= torque_limit`` and ``a u + (b + b_low) x + c_low >=
    -torque_limit`` (the friction's bounds are in ``b_high``, ``c_high``, ``b_low``,
    ``c_low``), and ``0 <= x <= x_max``.

    Args:
        s: grid of path lengths (m), increasing, (N + 1,).
        a: (N + 1, 4) torque per path acceleration (N·m·s²/m).
        b: (N + 1, 4) torque per ``sdot²`` (N·m·s²/m²).
        c_high: (N + 1, 4) constant torque of the upper bound (N·m).
        c_low: (N + 1, 4) constant torque of the lower bound (N·m).
        b_high: (N + 1, 4) extra ``sdot²`` term of the upper bound (N·m·s²/m²).
        b_low: (N + 1, 4) extra ``sdot²`` term of the lower bound (N·m·s²/m²).
        torque_limit: largest |tau| (N·m), or one per grid point, (N + 1, 1).
        x_max: (N + 1,) largest ``sdot²`` from the speed limit (m²/s²).

    Returns:
        The :class:`PathProfile`.

    Raises:
        ValueError: the path cannot be followed within the limits (holding it is already
            beyond them somewhere).
    """
    n = s.shape[0] - 1
    ds = np.diff(s)
    # Each interval's constraints in (u_i, x_i): the torques at its start, and at its end
    # with x_(i+1) = x_i + 2 ds u_i (linear in both, so they hold all along the interval).
    A0 = np.concatenate([a, -a], axis=1)
    B0 = np.concatenate([b + b_high, -(b + b_low)], axis=1)
    C0 = np.concatenate([torque_limit - c_high, torque_limit + c_low], axis=1)
    two = 2.0 * ds[:, None]
    A = np.concatenate([A0[:-1], A0[1:] + two * B0[1:]], axis=1)
    B = np.concatenate([B0[:-1], B0[1:]], axis=1)
    C = np.concatenate([C0[:-1], C0[1:]], axis=1)
    k_max = np.zeros(n + 1)
    for i in range(n - 1, -1, -1):
        t2 = 2.0 * ds[i]
        k_max[i] = _lp_max_x(
            np.concatenate([A[i], [0.0, 0.0, t2, -t2]]),
            np.concatenate([B[i], [1.0, -1.0, 1.0, -1.0]]),
            np.concatenate([C[i], [x_max[i], 0.0, k_max[i + 1], 0.0]]),
        )
        if not k_max[i] >= 0.0:
            msg = f"the path cannot be followed within the limits at s = {s[i]:.4f} m"
            raise ValueError(msg)
    x = np.zeros(n + 1)
    u = np.zeros(n)
    for i in range(n):
        xi = x[i]
        hi = (k_max[i + 1] - xi) / (2.0 * ds[i])
        lo = -xi / (2.0 * ds[i])
        room = C[i] - B[i] * xi
        aa = A[i]
        pos = aa > _EPS
        neg = aa < -_EPS
        if np.any(pos):
            hi = min(hi, float(np.min(room[pos] / aa[pos])))
        if np.any(neg):
            lo = max(lo, float(np.max(room[neg] / aa[neg])))
        if hi < lo - 1e-6 * (1.0 + abs(lo)):
            msg = f"the path cannot be followed within the limits at s = {s[i]:.4f} m"
            raise ValueError(msg)
        ui = max(hi, lo)
        u[i] = ui
        x[i + 1] = max(0.0, xi + 2.0 * ds[i] * ui)
    x[-1] = 0.0
    v = np.sqrt(x)
    dt = 2.0 * ds / np.maximum(v[:-1] + v[1:], _EPS)
    t = np.concatenate([[0.0], np.cumsum(dt)])
    u = (v[1:] - v[:-1]) / np.maximum(dt, _EPS)
    return PathProfile(s=s, x=x, u=u, t=t)


def profile_duration(profile: PathProfile) -> float:
    """Duration of a profile (s)."""
    return float(profile.t[-1])


class TimedProfile:
    """A profile averaged over a window of ``w`` seconds and stretched to ``duration``.

    ``s_f(t) = (1/w) integral of s over [t' - w, t']`` with ``t' = t / k`` (``k`` the
    stretch, >= 1): a moving average, so ``sddot_f = (sdot(t') - sdot(t' - w)) / (w k²)`` is
    continuous and zero at both ends.

    Args:
        profile: the bang-bang profile.
        window: the averaging window w (s), >= 0 (0 = the profile itself).
        duration: the duration wanted (s), at least ``T + w``.
    """

    def __init__(self, profile: PathProfile, window: float, duration: float) -> None:
        self.profile = profile
        self.window = float(window)
        self.raw_duration = profile_duration(profile)
        self.duration = float(duration)
        self.stretch = self.duration / (self.raw_duration + self.window)
        p = profile
        v = np.sqrt(p.x)
        dt = np.diff(p.t)
        # Integral of s from 0 to each grid time (m·s): s is quadratic on each interval.
        seg = p.s[:-1] * dt + v[:-1] * dt**2 / 2.0 + p.u * dt**3 / 6.0
        self._int = np.concatenate([[0.0], np.cumsum(seg)])
        self._v = v

    def _raw(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``s``, ``sdot`` and the integral of ``s`` of the raw profile at times ``t`` (s)."""
        p = self.profile
        T = self.raw_duration
        tc = np.clip(t, 0.0, T)
        k = np.clip(np.searchsorted(p.t, tc, side="right") - 1, 0, p.u.shape[0] - 1)
        tau = tc - p.t[k]
        v0 = self._v[k]
        u = p.u[k]
        s = p.s[k] + v0 * tau + u * tau**2 / 2.0
        sd = v0 + u * tau
        integral = self._int[k] + p.s[k] * tau + v0 * tau**2 / 2.0 + u * tau**3 / 6.0
        after = np.maximum(t - T, 0.0)
        integral = np.where(t < 0.0, 0.0, integral + p.s[-1] * after)
        s = np.where(t < 0.0, 0.0, s)
        sd = np.where((t < 0.0) | (t > T), 0.0, sd)
        return s, sd, integral

    def sample(self, t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Path length, speed and acceleration at times ``t`` (s) from the leg's start.

        Returns:
            ``(s, sdot, sddot)`` (m, m/s, m/s²), (N,) each.
        """
        k = self.stretch
        tr = np.asarray(t, dtype=np.float64) / k
        w = self.window
        if w <= 0.0:
            s, sd, _ = self._raw(tr)
            p = self.profile
            idx = np.clip(np.searchsorted(p.t, tr, side="right") - 1, 0, p.u.shape[0] - 1)
            sdd = np.where((tr < 0.0) | (tr >= self.raw_duration), 0.0, p.u[idx])
            return s, sd / k, sdd / (k * k)
        s1, sd1, i1 = self._raw(tr)
        s0, sd0, i0 = self._raw(tr - w)
        return (i1 - i0) / w, (s1 - s0) / (w * k), (sd1 - sd0) / (w * k * k)


def smooth_profile(profile: PathProfile, window: float, dt: float) -> TimedProfile:
    """``profile`` averaged over ``window`` (s) and stretched to a whole number of ``dt`` (s)."""
    raw = profile_duration(profile) + window
    n = max(1, math.ceil(raw / dt - 1e-9))
    return TimedProfile(profile, window, round(n * dt, 9))
