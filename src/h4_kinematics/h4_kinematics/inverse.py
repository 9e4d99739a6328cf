"""Inverse geometric model of the H4 (paper section 4, equation (1)).

:func:`inverse_batch` solves ``M_i cos q_i + N_i sin q_i = G_i`` for (N, 4) poses;
:class:`InverseSolver` is the scalar path for single poses (the 1 kHz controller, the forward
model). The two closed forms and the choice of root: ``doc/kinematics.md`` (Inverse model).
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from . import scalar
from .chains import BRANCH, chain_constants, chain_table
from .errors import UnreachablePose
from .geometry import H4Geometry
from .types import BoolArray, FloatArray, JointsBatch, PoseBatch

__all__ = [
    "InverseSolver",
    "attachment_points_batch",
    "elbows_batch",
    "ik_coefficients",
    "inverse_batch",
    "solve_atan2_acos",
    "solve_tan_half",
]

IKForm = Literal["atan2", "tan_half"]
_TWO_PI = 2.0 * math.pi


def _wrap(q: FloatArray) -> FloatArray:
    out = np.mod(q + math.pi, _TWO_PI) - math.pi
    out[out >= math.pi] -= _TWO_PI
    return out


def attachment_points_batch(geometry: H4Geometry, X: PoseBatch) -> FloatArray:
    """Forearm end points ``A_i = D + Rz(theta) DC_j + C_jA_i`` for N poses.

    Args:
        geometry: the robot design.
        X: (N, 4) poses ``[x, y, z, theta]`` (m, rad).

    Returns:
        (N, 4, 3) points A_i in the base frame (m).
    """
    X = np.asarray(X, dtype=np.float64)
    d = geometry.chain_bar_joints
    ct = np.cos(X[:, 3])[:, None]
    st = np.sin(X[:, 3])[:, None]
    A = np.empty((X.shape[0], 4, 3))
    A[:, :, 0] = X[:, 0:1] + ct * d[:, 0] - st * d[:, 1] + geometry.attachments[:, 0]
    A[:, :, 1] = X[:, 1:2] + st * d[:, 0] + ct * d[:, 1] + geometry.attachments[:, 1]
    A[:, :, 2] = X[:, 2:3] + d[:, 2] + geometry.attachments[:, 2]
    return A


def elbows_batch(geometry: H4Geometry, Q: JointsBatch) -> FloatArray:
    """Elbow points ``B_i = P_i + l (cos q_i e_i - sin q_i z)`` for N joint vectors.

    Args:
        geometry: the robot design.
        Q: (N, 4) joint angles (rad).

    Returns:
        (N, 4, 3) elbow centres B_i (m).
    """
    Q = np.asarray(Q, dtype=np.float64)
    c = np.cos(Q)[:, :, None]
    s = np.sin(Q)[:, :, None]
    e = geometry.arm_directions
    down = np.array([0.0, 0.0, -1.0])
    elbows: FloatArray = geometry.motor_points + geometry.arm_length * (c * e + s * down)
    return elbows


def ik_coefficients(
    geometry: H4Geometry, X: PoseBatch
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Coefficients of equation (1), ``M cos q + N sin q = G``, for N poses and 4 chains.

    Args:
        geometry: the robot design.
        X: (N, 4) poses (m, rad).

    Returns:
        M, N, G, each (N, 4) (m^2).
    """
    X = np.asarray(X, dtype=np.float64)
    cc = chain_constants(geometry)
    ell = cc.arm
    d = cc.bar
    h = cc.offsets
    ca = cc.cos_a
    sa = cc.sin_a
    ct = np.cos(X[:, 3])[:, None]
    st = np.sin(X[:, 3])[:, None]
    pax = ct * d[:, 0]
    pax -= st * d[:, 1]
    pax += X[:, 0:1]
    pax += h[:, 0]
    pay = st * d[:, 0]
    pay += ct * d[:, 1]
    pay += X[:, 1:2]
    pay += h[:, 1]
    paz = X[:, 2:3] + h[:, 2]
    M = pax * (-2.0 * ell * ca)
    M -= pay * (2.0 * ell * sa)
    N = paz * (2.0 * ell)
    G = pax * pax
    G += pay * pay
    G += paz * paz
    np.subtract(geometry.forearm_length**2 - ell**2, G, out=G)
    return M, N, G


def solve_atan2_acos(
    M: FloatArray, N: FloatArray, G: FloatArray, branches: np.ndarray
) -> tuple[FloatArray, BoolArray]:
    """Singularity-free form ``q = atan2(N, M) + s acos(G / sqrt(M^2 + N^2))``.

    Args:
        M: (..., 4) coefficient M of equation (1) (m^2).
        N: (..., 4) coefficient N (m^2).
        G: (..., 4) coefficient G (m^2).
        branches: (4,) branch signs s, -1 or +1.

    Returns:
        q (..., 4) in [-pi, pi) (rad, NaN where unreachable) and the reachable mask.
    """
    R = np.hypot(M, N)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = G / R
        q = np.arccos(ratio)
    q *= branches
    q += np.arctan2(N, M)
    q = _wrap(q)
    ok = np.abs(ratio) <= 1.0
    return q, ok


def solve_tan_half(
    M: FloatArray, N: FloatArray, G: FloatArray, branches: np.ndarray
) -> tuple[FloatArray, BoolArray]:
    """Tan-half-angle form ``q = 2 atan((-b + s sqrt(b^2 - 4 a c)) / (2 a))``.

    With ``t = tan(q / 2)`` equation (1) becomes ``a t^2 + b t + c = 0``, ``a = G + M``,
    ``b = -2 N``, ``c = G - M``. Where ``|a|`` is small compared with the other denominator
    the root is evaluated as ``2 c / (-b - s sqrt(...))`` (product of roots ``c / a``).

    Args:
        M: (..., 4) coefficient M of equation (1) (m^2).
        N: (..., 4) coefficient N (m^2).
        G: (..., 4) coefficient G (m^2).
        branches: (4,) branch signs s, -1 or +1.

    Returns:
        q (..., 4) in [-pi, pi) (rad, NaN where unreachable) and the reachable mask.
    """
    a = G + M
    b = -2.0 * N
    c = G - M
    disc = b * b - 4.0 * a * c
    ok = disc >= 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(disc) * branches
        den_direct = 2.0 * a
        den_product = -b - root
        use_direct = np.abs(den_direct) >= np.abs(den_product)
        t = np.where(use_direct, (-b + root) / den_direct, 2.0 * c / den_product)
        q = 2.0 * np.arctan(t)
    q = _wrap(q)
    q[~ok] = np.nan
    return q, ok


def inverse_batch(
    geometry: H4Geometry, X: PoseBatch, form: IKForm = "atan2"
) -> tuple[JointsBatch, BoolArray]:
    """Inverse model for N poses, vectorised over poses and chains.

    Args:
        geometry: the robot design.
        X: (N, 4) poses ``[x, y, z, theta]`` (m, rad).
        form: ``"atan2"`` (singularity-free form, default) or ``"tan_half"``.

    Returns:
        Q (N, 4) joint angles (rad), whole rows NaN where a pose is unreachable, and the
        (N,) mask of reachable poses.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 2 or X.shape[1] != 4:
        msg = f"poses must have shape (N, 4), got {X.shape}"
        raise ValueError(msg)
    M, N, G = ik_coefficients(geometry, X)
    solver = solve_atan2_acos if form == "atan2" else solve_tan_half
    Q, ok_chain = solver(M, N, G, geometry.branches)
    ok = np.all(ok_chain, axis=1)
    Q[~ok] = np.nan
    return Q, ok


class InverseSolver:
    """Scalar inverse model for one pose, on the chain table (:mod:`h4_kinematics.scalar`).

    Plain ``math`` on Python floats: about ten times faster than numpy for a single pose.
    """

    def __init__(self, geometry: H4Geometry) -> None:
        self.geometry = geometry
        self._table = chain_table(geometry).tolist()

    def coefficients(
        self, x: float, y: float, z: float, theta: float
    ) -> list[tuple[float, float, float]]:
        """Coefficients (M_i, N_i, G_i) of equation (1) for one pose.

        Args:
            x: nacelle x (m).
            y: nacelle y (m).
            z: nacelle z (m).
            theta: nacelle angle (rad).

        Returns:
            Four tuples (M, N, G) (m^2).
        """
        ct = math.cos(theta)
        st = math.sin(theta)
        out = []
        for c in self._table:
            _, _, px, py, pz = scalar.chain_point(c, x, y, z, ct, st)
            out.append(scalar.ik_coefficients(c, px, py, pz))
        return out

    def solve(self, x: float, y: float, z: float, theta: float) -> list[float]:
        """Joint angles for one pose, singularity-free form.

        Args:
            x: nacelle x (m).
            y: nacelle y (m).
            z: nacelle z (m).
            theta: nacelle angle (rad).

        Returns:
            ``[q1, q2, q3, q4]`` in [-pi, pi) (rad).

        Raises:
            UnreachablePose: a chain cannot reach; the message names it.
        """
        ct = math.cos(theta)
        st = math.sin(theta)
        q = []
        for i, c in enumerate(self._table):
            _, _, px, py, pz = scalar.chain_point(c, x, y, z, ct, st)
            M, N, G = scalar.ik_coefficients(c, px, py, pz)
            R = math.sqrt(M * M + N * N)
            if not abs(G) <= R:
                raise _unreachable(i, (x, y, z, theta), G, R)
            qi = math.atan2(N, M) + c[BRANCH] * math.acos(G / R)
            if qi >= math.pi:
                qi -= _TWO_PI
            elif qi < -math.pi:
                qi += _TWO_PI
            q.append(qi)
        return q


def _unreachable(
    i: int, pose: tuple[float, float, float, float], G: float, R: float
) -> UnreachablePose:
    x, y, z, theta = pose
    where = "too far from" if G < 0.0 else "too close to"
    msg = (
        f"pose [{x:.6f} m, {y:.6f} m, {z:.6f} m, {theta:.6f} rad] is unreachable: "
        f"chain {i + 1} nacelle joint is {where} its motor (|G/sqrt(M^2+N^2)| = "
        f"{abs(G) / R if R > 0 else math.inf:.6f} > 1)"
    )
    return UnreachablePose(msg, i + 1, pose)
