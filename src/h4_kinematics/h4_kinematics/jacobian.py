"""Velocity model of the H4: the Jacobians Jx and Jq of paper equation (2).

:func:`jacobians_batch` gives ``Jx`` and ``Jq`` of ``Jx xdot = Jq qdot``; the condition
number is taken on ``diag(1, 1, 1, lc) J``. The rows and the scaling:
``doc/kinematics.md`` (Velocity model).
"""

from __future__ import annotations

import math

import numpy as np

from . import scalar
from .chains import chain_table
from .errors import SingularPose
from .geometry import H4Geometry
from .inverse import attachment_points_batch, elbows_batch
from .types import FloatArray, JointsBatch, Mat4, Mat4Batch, PoseBatch

__all__ = [
    "JacobianSolver",
    "check_condition",
    "condition_batch",
    "jacobians_batch",
    "scaled_condition",
    "solve4",
]


def jacobians_batch(
    geometry: H4Geometry, X: PoseBatch, Q: JointsBatch
) -> tuple[Mat4Batch, FloatArray]:
    """Jx and the diagonal of Jq (paper equation 2) for N poses.

    Args:
        geometry: the robot design.
        X: (N, 4) poses (m, rad).
        Q: (N, 4) joint angles of those poses (rad), from the inverse model.

    Returns:
        Jx (N, 4, 4) (m; last column m^2) and diag(Jq) (N, 4) (m^2).
    """
    X = np.asarray(X, dtype=np.float64)
    A = attachment_points_batch(geometry, X)
    B = elbows_batch(geometry, Q)
    AB = B - A
    d = geometry.chain_bar_joints
    ct = np.cos(X[:, 3])[:, None]
    st = np.sin(X[:, 3])[:, None]
    dcx = ct * d[:, 0] - st * d[:, 1]
    dcy = st * d[:, 0] + ct * d[:, 1]
    Jx = np.empty((X.shape[0], 4, 4))
    Jx[:, :, :3] = AB
    Jx[:, :, 3] = dcx * AB[:, :, 1] - dcy * AB[:, :, 0]
    PB = B - geometry.motor_points
    Jq = np.einsum("nij,ij->ni", np.cross(PB, AB), geometry.motor_axes)
    return Jx, Jq


def condition_batch(geometry: H4Geometry, Jx: Mat4Batch, Jq: FloatArray) -> FloatArray:
    """Scaled condition numbers ``cond(S Jx^-1 Jq)`` for N poses.

    Args:
        geometry: the robot design (gives the characteristic length, m).
        Jx: (N, 4, 4) Jx matrices.
        Jq: (N, 4) diagonals of Jq (m^2).

    Returns:
        (N,) condition numbers (dimensionless, ``inf`` at a singularity, NaN where the inputs
        are NaN).
    """
    scale = np.array([1.0, 1.0, 1.0, 1.0 / geometry.characteristic_length])
    with np.errstate(divide="ignore", invalid="ignore"):
        K = Jx * scale / Jq[:, :, None]
    out = np.full(Jx.shape[0], np.nan)
    good = np.all(np.isfinite(K), axis=(1, 2))
    if np.any(good):
        s = np.linalg.svd(K[good], compute_uv=False)
        with np.errstate(divide="ignore"):
            out[good] = s[:, 0] / s[:, -1]
    out[np.any(np.isinf(K), axis=(1, 2))] = np.inf
    return out


def scaled_condition(J: Mat4, characteristic_length: float) -> float:
    """Condition number of ``S J``, ``S = diag(1, 1, 1, characteristic_length)``.

    Args:
        J: (4, 4) Jacobian ``xdot = J qdot``.
        characteristic_length: length that scales theta (m).

    Returns:
        The 2-norm condition number (dimensionless, ``inf`` if singular).
    """
    Js = np.array(J, dtype=np.float64)
    Js[3] *= characteristic_length
    s = np.linalg.svd(Js, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf


def solve4(A: list[list[float]], b: list[float]) -> list[float]:
    """Solve the 4x4 system ``A x = b`` on plain floats (:func:`h4_kinematics.scalar.solve4`).

    Args:
        A: four rows of four coefficients (overwritten).
        b: four right-hand sides.

    Returns:
        The solution x.

    Raises:
        SingularPose: a pivot is exactly zero or not finite.
    """
    x = [0.0, 0.0, 0.0, 0.0]
    column = scalar.solve4(A, b, x)
    if column != 0:
        msg = f"Jx is singular (pivot {x[0]} in column {column})"
        raise SingularPose(msg, math.inf, math.inf)
    return x


class JacobianSolver:
    """Scalar Jx and Jq for one pose (:func:`h4_kinematics.scalar.jacobian_row`)."""

    def __init__(self, geometry: H4Geometry) -> None:
        self.geometry = geometry
        self._table = chain_table(geometry).tolist()

    def matrices(
        self, x: float, y: float, z: float, theta: float, q: list[float]
    ) -> tuple[list[list[float]], list[float]]:
        """Jx rows and the diagonal of Jq (paper equation 2) for one pose.

        Args:
            x: nacelle x (m).
            y: nacelle y (m).
            z: nacelle z (m).
            theta: nacelle angle (rad).
            q: the four joint angles of that pose (rad).

        Returns:
            Jx as four rows of four floats, and the four diagonal terms of Jq (m^2).
        """
        ct = math.cos(theta)
        st = math.sin(theta)
        rows = [[0.0, 0.0, 0.0, 0.0] for _ in range(4)]
        jq = [0.0, 0.0, 0.0, 0.0]
        for i in range(4):
            c = self._table[i]
            dcx, dcy, px, py, pz = scalar.chain_point(c, x, y, z, ct, st)
            qi = q[i]
            jq[i] = scalar.jacobian_row(
                c, dcx, dcy, px, py, pz, math.cos(qi), math.sin(qi), rows[i]
            )
        return rows, jq


def check_condition(condition: float, limit: float, pose: tuple[float, ...]) -> None:
    """Raise :class:`SingularPose` when a condition number is past its bound.

    Args:
        condition: scaled condition number (dimensionless).
        limit: the bound (dimensionless).
        pose: the pose ``[x, y, z, theta]`` (m, rad), for the message.

    Raises:
        SingularPose: ``condition > limit`` or not finite.
    """
    if not condition <= limit:
        x, y, z, theta = pose
        msg = (
            f"pose [{x:.6f} m, {y:.6f} m, {z:.6f} m, {theta:.6f} rad] is too close to a "
            f"singularity: scaled condition number {condition:.4g} > limit {limit:.4g}"
        )
        raise SingularPose(msg, condition, limit)
