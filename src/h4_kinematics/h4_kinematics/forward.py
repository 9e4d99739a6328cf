"""Forward geometric model of the H4 (paper section 4).

:class:`NewtonSolver` runs the paper's recurrence ``x(n+1) = x(n) + J (q_d - q(n))`` from the
previous pose (the 1 kHz path); :func:`forward_all` finds every assembly mode through the
paper's 8th degree polynomial. The elimination that leads to it, and why no mode is missed:
``doc/kinematics.md`` (Forward model).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from .chains import chain_table
from .errors import ForwardConvergenceError, H4KinematicsError, SingularPose, UnreachablePose
from .geometry import H4Geometry
from .inverse import elbows_batch
from .scalar import (
    CONVERGED,
    INFO_SIZE,
    NOT_CONVERGED,
    UNREACHABLE,
    WORK_ROWS,
    newton_solve,
    newton_update,
)
from .types import FloatArray, Joints, Pose, PoseBatch

__all__ = ["ForwardResult", "NewtonSolver", "forward_all", "forward_error"]

_TWO_PI = 2.0 * math.pi


class ForwardResult(NamedTuple):
    """Result of the Newton forward model.

    Attributes:
        x: pose ``[x, y, z, theta]`` (m, rad).
        iterations: number of Newton updates made.
        step: size of the last update (max over x, y, z in m and theta in rad).
    """

    x: Pose
    iterations: int
    step: float


class NewtonSolver:
    """The paper's Newton recurrence for the forward model, on plain Python floats.

    A thin wrapper over :func:`h4_kinematics.scalar.newton_solve` (the one statement of the
    recurrence, which the controller's kernel compiles) that raises the exception of a failed
    outcome.
    """

    def __init__(self, geometry: H4Geometry) -> None:
        self.geometry = geometry
        self._table = chain_table(geometry).tolist()
        self._work = [[0.0, 0.0, 0.0, 0.0] for _ in range(WORK_ROWS)]

    def step(self, x: float, y: float, z: float, theta: float, q_d: list[float]) -> list[float]:
        """One update ``J(x, q) (q_d - q)`` of the recurrence, q the inverse model of x.

        Args:
            x: nacelle x (m).
            y: nacelle y (m).
            z: nacelle z (m).
            theta: nacelle angle (rad).
            q_d: the four measured joint angles (rad).

        Returns:
            The update ``[dx, dy, dz, dtheta]`` (m, rad).

        Raises:
            UnreachablePose: the current estimate is outside the workspace.
            SingularPose: Jx is singular at the current estimate.
        """
        d = [0.0, 0.0, 0.0, 0.0]
        info = [0.0] * INFO_SIZE
        status = newton_update(self._table, x, y, z, theta, q_d, d, info, self._work)
        if status != CONVERGED:
            raise forward_error(status, info, math.nan, 1)
        return d

    def solve(
        self, q_d: list[float], x0: list[float], tol: float = 1e-12, max_iter: int = 20
    ) -> tuple[list[float], int, float]:
        """Iterate the recurrence from x0 until the update is below tol.

        See :func:`h4_kinematics.scalar.newton_solve` (damping of updates that leave the
        workspace, count of evaluations).

        Args:
            q_d: the four joint angles (rad).
            x0: starting pose, usually the previous sample (m, rad).
            tol: stop when ``max(|dx|, |dy|, |dz|, |dtheta|) < tol`` (m, rad).
            max_iter: iteration budget.

        Returns:
            The pose (m, rad), the number of iterations and the last update size.

        Raises:
            ForwardConvergenceError: no convergence within ``max_iter`` iterations.
            UnreachablePose: x0 itself is outside the workspace.
            SingularPose: Jx is singular on the way.
        """
        x = [0.0, 0.0, 0.0, 0.0]
        info = [0.0] * INFO_SIZE
        status = newton_solve(self._table, q_d, x0, tol, max_iter, x, info, self._work)
        if status != CONVERGED:
            raise forward_error(status, info, tol, max_iter)
        return x, int(info[0]), info[1]


def forward_error(
    status: int, info: Sequence[float] | FloatArray, tol: float, max_iter: int
) -> H4KinematicsError:
    """The exception of a failed outcome of the recurrence (:mod:`h4_kinematics.scalar`).

    Args:
        status: NOT_CONVERGED, UNREACHABLE or SINGULAR.
        info: the ``info`` buffer of the solve (see :data:`~h4_kinematics.scalar.INFO_SIZE`).
        tol: the tolerance of the solve (m, rad).
        max_iter: its evaluation budget.

    Returns:
        ForwardConvergenceError, UnreachablePose or SingularPose, with its message.
    """
    if status == NOT_CONVERGED:
        size = float(info[1])
        msg = (
            f"forward model did not converge in {max_iter} iterations "
            f"(last update {size:.3g} m or rad, tolerance {tol:.3g})"
        )
        return ForwardConvergenceError(msg, int(info[0]), size)
    x, y, z, theta = (float(v) for v in info[4:8])
    if status == UNREACHABLE:
        msg = (
            f"Newton estimate [{x:.6f} m, {y:.6f} m, {z:.6f} m, {theta:.6f} rad] "
            f"is unreachable by chain {int(info[2])} (|G|/sqrt(M^2+N^2) = "
            f"{float(info[3]):.6f} > 1)"
        )
        return UnreachablePose(msg, int(info[2]), (x, y, z, theta))
    msg = f"Jx is singular (pivot {float(info[3])} in column {int(info[2])})"
    return SingularPose(msg, math.inf, math.inf)


def _circle(
    wa: FloatArray, wb: FloatArray, L: float
) -> tuple[FloatArray, float, FloatArray, FloatArray] | None:
    """Circle where the spheres of radius L about wa and wb meet, or None if they do not."""
    n = wb - wa
    dist = float(np.linalg.norm(n))
    if dist < 1e-12:
        msg = "two forearms of one bar joint end at the same elbow point: infinitely many poses"
        raise SingularPose(msg, math.inf, math.inf)
    if dist >= 2.0 * L:
        return None
    n = n / dist
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e = np.cross(n, helper)
    e /= np.linalg.norm(e)
    f = np.cross(n, e)
    return 0.5 * (wa + wb), math.sqrt(L * L - 0.25 * dist * dist), e, f


def _closure(
    phi1: FloatArray,
    c1: tuple[FloatArray, float, FloatArray, FloatArray],
    c2: tuple[FloatArray, float, FloatArray, FloatArray],
    delta: FloatArray,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """K (n, 2, 2), u (n, 2) of ``K [cos phi_2, sin phi_2]^T = u`` and C_1 (n, 3)."""
    o1, r1, e1, f1 = c1
    o2, r2, e2, f2 = c2
    C1 = o1 + r1 * (np.cos(phi1)[:, None] * e1 + np.sin(phi1)[:, None] * f1)
    g = C1 - o2
    K = np.empty((phi1.size, 2, 2))
    K[:, 0, 0] = r2 * e2[2]
    K[:, 0, 1] = r2 * f2[2]
    K[:, 1, 0] = r2 * (g @ e2)
    K[:, 1, 1] = r2 * (g @ f2)
    u = np.empty((phi1.size, 2))
    u[:, 0] = g[:, 2] - delta[2]
    u[:, 1] = 0.5 * (np.einsum("ij,ij->i", g, g) + r2 * r2 - delta @ delta)
    return K, u, C1


def _polish(geometry: H4Geometry, B: FloatArray, x: FloatArray) -> FloatArray | None:
    """Newton on the closure equations ``|B_i - A_i(x)|^2 = L^2``; None if it does not settle."""
    d = geometry.chain_bar_joints
    c = geometry.attachments
    L2 = geometry.forearm_length**2
    for _ in range(30):
        ct, st = math.cos(x[3]), math.sin(x[3])
        dc = np.stack([ct * d[:, 0] - st * d[:, 1], st * d[:, 0] + ct * d[:, 1], d[:, 2]], 1)
        AB = B - (x[:3] + dc + c)
        f = np.einsum("ij,ij->i", AB, AB) - L2
        Jx = np.column_stack([AB, dc[:, 0] * AB[:, 1] - dc[:, 1] * AB[:, 0]])
        try:
            dx = np.linalg.solve(2.0 * Jx, f)
        except np.linalg.LinAlgError:
            return None
        x = x + dx
        if np.max(np.abs(dx)) < 1e-14:
            break
    ct, st = math.cos(x[3]), math.sin(x[3])
    dc = np.stack([ct * d[:, 0] - st * d[:, 1], st * d[:, 0] + ct * d[:, 1], d[:, 2]], 1)
    AB = B - (x[:3] + dc + c)
    residual = np.abs(np.sqrt(np.einsum("ij,ij->i", AB, AB)) - geometry.forearm_length)
    if np.max(residual) > 1e-9:
        return None
    x[3] = _wrap_angle(float(x[3]))
    return x


def forward_all(geometry: H4Geometry, q: Joints) -> PoseBatch:
    """Every assembly mode (real solution of the forward model) for joint angles q.

    Implements the degree-8 polynomial elimination described in the module docstring.

    Args:
        geometry: the robot design.
        q: (4,) joint angles (rad).

    Returns:
        (M, 4) poses ``[x, y, z, theta]`` (m, rad, theta in [-pi, pi)), M <= 8, sorted by
        distance from the workspace centre (theta weighted by the characteristic length).
        Empty when the forearms cannot close.

    Raises:
        SingularPose: the elimination degenerates (infinitely many modes).
    """
    q = np.asarray(q, dtype=np.float64).reshape(4)
    B = elbows_batch(geometry, q[None])[0]
    W = B - geometry.attachments
    L = geometry.forearm_length
    bar = geometry.chain_bar
    j1 = np.flatnonzero(bar == 0)
    j2 = np.flatnonzero(bar == 1)
    circ1 = _circle(W[j1[0]], W[j1[1]], L)
    circ2 = _circle(W[j2[0]], W[j2[1]], L)
    if circ1 is None or circ2 is None:
        return np.empty((0, 4))
    delta = geometry.bar_joints[0] - geometry.bar_joints[1]

    samples = 16
    phi = _TWO_PI * np.arange(samples) / samples
    K, u, _ = _closure(phi, circ1, circ2, delta)
    det = K[:, 0, 0] * K[:, 1, 1] - K[:, 0, 1] * K[:, 1, 0]
    adj_u = np.stack(
        [K[:, 1, 1] * u[:, 0] - K[:, 0, 1] * u[:, 1], -K[:, 1, 0] * u[:, 0] + K[:, 0, 0] * u[:, 1]],
        1,
    )
    F = np.einsum("ij,ij->i", adj_u, adj_u) - det * det
    coeff = np.fft.fft(F) / samples
    scale = float(np.max(np.abs(coeff)))
    if scale == 0.0 or float(np.max(np.abs(coeff[5:12]))) > 1e-9 * scale:
        msg = "forward elimination degenerated (resultant identically zero or not of degree 8)"
        raise SingularPose(msg, math.inf, math.inf)
    # P(z) = sum_{k=-4..4} c_k z^(k+4); numpy.roots wants the highest power first.
    poly = np.array([coeff[k % samples] for k in range(4, -5, -1)])
    roots = np.roots(poly)
    on_circle = roots[np.abs(np.log(np.abs(roots))) < 1e-3]
    phi1 = np.angle(on_circle)

    candidates: list[FloatArray] = []
    if phi1.size:
        K, u, C1 = _closure(phi1, circ1, circ2, delta)
        o2, r2, e2, f2 = circ2
        for m in range(phi1.size):
            Km, um = K[m], u[m]
            dm = Km[0, 0] * Km[1, 1] - Km[0, 1] * Km[1, 0]
            pairs: list[tuple[float, float]] = []
            if abs(dm) > 1e-9 * max(1e-300, float(np.max(np.abs(Km))) ** 2):
                cs = np.linalg.solve(Km, um)
                pairs.append((float(cs[0]), float(cs[1])))
            else:
                row = int(np.argmax(np.abs(Km).sum(axis=1)))
                a, b, cc = Km[row, 0], Km[row, 1], um[row]
                rr = math.hypot(a, b)
                if rr > 0.0 and abs(cc) <= rr * (1.0 + 1e-9):
                    base = math.atan2(b, a)
                    off = math.acos(max(-1.0, min(1.0, cc / rr)))
                    pairs += [
                        (math.cos(base + off), math.sin(base + off)),
                        (math.cos(base - off), math.sin(base - off)),
                    ]
            for c2, s2 in pairs:
                phi2 = math.atan2(s2, c2)
                C2 = o2 + r2 * (math.cos(phi2) * e2 + math.sin(phi2) * f2)
                v = C1[m] - C2
                theta = math.atan2(v[1], v[0]) - math.atan2(delta[1], delta[0])
                ct, st = math.cos(theta), math.sin(theta)
                d1 = geometry.bar_joints[0]
                D = C1[m] - np.array([ct * d1[0] - st * d1[1], st * d1[0] + ct * d1[1], d1[2]])
                x = _polish(geometry, B, np.array([*D, theta]))
                if x is not None:
                    candidates.append(x)

    modes: list[FloatArray] = []
    for x in candidates:
        if all(np.max(np.abs(_pose_difference(x, y))) > 1e-7 for y in modes):
            modes.append(x)
    if not modes:
        return np.empty((0, 4))
    out = np.array(modes)
    ref = geometry.center_pose
    diff = out - ref
    diff[:, 3] = ((diff[:, 3] + math.pi) % _TWO_PI - math.pi) * geometry.characteristic_length
    return out[np.argsort(np.linalg.norm(diff, axis=1))]


def _wrap_angle(angle: float) -> float:
    """Angle wrapped to [-pi, pi) (rad)."""
    out = (angle + math.pi) % _TWO_PI - math.pi
    return out - _TWO_PI if out >= math.pi else out


def _pose_difference(a: FloatArray, b: FloatArray) -> FloatArray:
    d = a - b
    d[3] = _wrap_angle(float(d[3]))
    return d
