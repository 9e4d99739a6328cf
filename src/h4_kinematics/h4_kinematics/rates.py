"""Rate mappings of the H4: joint <-> nacelle velocities and accelerations (paper eq. (2)).

:func:`joint_rates`, :func:`joint_accelerations`, :func:`cartesian_rates` and
:func:`cartesian_accelerations` map one sample or a stack; where a mapping has no value the
result is NaN or infinite, not an error. The four formulas and the velocity-product term
``c`` (:func:`acceleration_bias`): ``doc/kinematics.md`` (Rates and accelerations).
"""

from __future__ import annotations

import numpy as np

from .geometry import H4Geometry
from .inverse import attachment_points_batch, elbows_batch
from .types import FloatArray, JointsBatch, Mat4Batch, PoseBatch

__all__ = [
    "acceleration_bias",
    "cartesian_accelerations",
    "cartesian_rates",
    "jacobian_rates",
    "joint_accelerations",
    "joint_rates",
]


def _matvec(M: FloatArray, v: FloatArray) -> FloatArray:
    """Stacked products ``M v``, (..., 4, 4) by (..., 4)."""
    out: FloatArray = np.einsum("...ij,...j->...i", M, v)
    return out


def _solve(M: FloatArray, b: FloatArray) -> FloatArray:
    """Solve ``M y = b`` for (..., 4, 4) and (..., 4); singular or non-finite rows give NaN."""
    batch = np.broadcast_shapes(M.shape[:-2], b.shape[:-1])
    Ms = np.broadcast_to(M, (*batch, 4, 4)).reshape(-1, 4, 4)
    bs = np.broadcast_to(b, (*batch, 4)).reshape(-1, 4)
    out = np.full(bs.shape, np.nan)
    good = np.all(np.isfinite(Ms), axis=(1, 2)) & np.all(np.isfinite(bs), axis=1)
    if np.any(good):
        try:
            out[good] = np.linalg.solve(Ms[good], bs[good][..., None])[..., 0]
        except np.linalg.LinAlgError:
            for k in np.flatnonzero(good):
                try:
                    out[k] = np.linalg.solve(Ms[k], bs[k])
                except np.linalg.LinAlgError:
                    out[k] = np.nan
    return out.reshape(*batch, 4)


def jacobian_rates(
    geometry: H4Geometry, X: PoseBatch, Q: JointsBatch, Xd: FloatArray, Qd: FloatArray
) -> tuple[Mat4Batch, FloatArray]:
    """Time derivatives of Jx and of the diagonal of Jq (paper eq. (2)) along a motion.

    With ``AB = B - A``, ``B = P + l (cos q e - sin q z)`` (so ``B' = -l qd (sin q e +
    cos q z)``), ``A = D + Rz(theta) d + c`` (so ``A' = D' + theta' z x Rz(theta) d``):
    row i of ``Jx'`` is ``[AB', (DC' x AB + DC x AB') . z]`` and
    ``Jq_i' = (PB' x AB + PB x AB') . u_i``.

    Args:
        geometry: the robot design.
        X: (N, 4) poses (m, rad).
        Q: (N, 4) joints of those poses (rad).
        Xd: (N, 4) nacelle velocities (m/s, rad/s).
        Qd: (N, 4) joint velocities (rad/s), ``Jx Xd = Jq Qd``.

    Returns:
        ``Jx'`` (N, 4, 4) (m/s; last column m²/s) and ``diag(Jq)'`` (N, 4) (m²/s).
    """
    X = np.asarray(X, dtype=np.float64)
    Q = np.asarray(Q, dtype=np.float64)
    Xd = np.asarray(Xd, dtype=np.float64)
    Qd = np.asarray(Qd, dtype=np.float64)
    d = geometry.chain_bar_joints
    ct = np.cos(X[:, 3])[:, None]
    st = np.sin(X[:, 3])[:, None]
    dcx = ct * d[:, 0] - st * d[:, 1]
    dcy = st * d[:, 0] + ct * d[:, 1]
    thd = Xd[:, 3:4]
    dcx_d = -thd * dcy
    dcy_d = thd * dcx
    A = attachment_points_batch(geometry, X)
    A_d = np.empty_like(A)
    A_d[:, :, 0] = Xd[:, 0:1] + dcx_d
    A_d[:, :, 1] = Xd[:, 1:2] + dcy_d
    A_d[:, :, 2] = Xd[:, 2:3]
    B = elbows_batch(geometry, Q)
    e = geometry.arm_directions
    sq = np.sin(Q)
    cq = np.cos(Q)
    ell = geometry.arm_length
    B_d = np.empty_like(B)
    B_d[:, :, 0] = -ell * Qd * sq * e[:, 0]
    B_d[:, :, 1] = -ell * Qd * sq * e[:, 1]
    B_d[:, :, 2] = -ell * Qd * cq
    AB = B - A
    AB_d = B_d - A_d
    Jx_d = np.empty((X.shape[0], 4, 4))
    Jx_d[:, :, :3] = AB_d
    Jx_d[:, :, 3] = (
        dcx_d * AB[:, :, 1] + dcx * AB_d[:, :, 1] - dcy_d * AB[:, :, 0] - dcy * AB_d[:, :, 0]
    )
    PB = B - geometry.motor_points
    cross_d = np.cross(B_d, AB) + np.cross(PB, AB_d)
    jq_d = np.einsum("nij,ij->ni", cross_d, geometry.motor_axes)
    return Jx_d, jq_d


def acceleration_bias(
    geometry: H4Geometry, X: PoseBatch, Q: JointsBatch, Xd: FloatArray, Qd: FloatArray
) -> FloatArray:
    """The velocity-product term ``c = Jq' qd - Jx' xd`` of ``Jx xdd = Jq qdd + c``.

    Args:
        geometry: the robot design.
        X: (N, 4) poses (m, rad).
        Q: (N, 4) joints of those poses (rad).
        Xd: (N, 4) nacelle velocities (m/s, rad/s).
        Qd: (N, 4) joint velocities (rad/s), ``Jx Xd = Jq Qd``.

    Returns:
        (N, 4) ``c`` (m²/s²).
    """
    Jx_d, jq_d = jacobian_rates(geometry, X, Q, Xd, Qd)
    return jq_d * np.asarray(Qd, dtype=np.float64) - _matvec(Jx_d, np.asarray(Xd, np.float64))


def joint_rates(Jx: FloatArray, jq: FloatArray, xd: FloatArray) -> FloatArray:
    """Joint velocities of a nacelle velocity, ``qd = Jq^-1 Jx xd`` (no inversion of Jx).

    Args:
        Jx: (..., 4, 4) Jx (m; last column m²).
        jq: (..., 4) diagonal of Jq (m²).
        xd: (..., 4) nacelle velocity (m/s, rad/s).

    Returns:
        (..., 4) joint velocities (rad/s); NaN or infinite where an entry of ``jq`` is zero
        (a serial singularity).

    >>> joint_rates(np.eye(4), np.full(4, 2.0), np.array([1.0, 0.0, -2.0, 0.5])).tolist()
    [0.5, 0.0, -1.0, 0.25]
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return _matvec(np.asarray(Jx, np.float64), np.asarray(xd, np.float64)) / jq


def joint_accelerations(
    Jx: FloatArray, jq: FloatArray, xdd: FloatArray, c: FloatArray
) -> FloatArray:
    """Joint accelerations of a nacelle acceleration, ``qdd = Jq^-1 (Jx xdd - c)``.

    Args:
        Jx: (..., 4, 4) Jx (m; last column m²).
        jq: (..., 4) diagonal of Jq (m²).
        xdd: (..., 4) nacelle acceleration (m/s², rad/s²).
        c: (..., 4) velocity-product term (m²/s²), :func:`acceleration_bias`.

    Returns:
        (..., 4) joint accelerations (rad/s²); NaN or infinite where an entry of ``jq`` is
        zero.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return (_matvec(np.asarray(Jx, np.float64), np.asarray(xdd, np.float64)) - c) / jq


def cartesian_rates(Jx: FloatArray, jq: FloatArray, qd: FloatArray) -> FloatArray:
    """Nacelle velocity of joint velocities, ``xd = Jx^-1 Jq qd`` (paper eq. (2)).

    Args:
        Jx: (..., 4, 4) Jx (m; last column m²).
        jq: (..., 4) diagonal of Jq (m²).
        qd: (..., 4) joint velocities (rad/s).

    Returns:
        (..., 4) nacelle velocity (m/s, rad/s); NaN where Jx is singular or an input is
        not finite.

    >>> cartesian_rates(np.eye(4), np.full(4, 2.0), np.array([0.5, 0.0, -1.0, 0.25])).tolist()
    [1.0, 0.0, -2.0, 0.5]
    """
    return _solve(np.asarray(Jx, np.float64), np.asarray(jq * np.asarray(qd), np.float64))


def cartesian_accelerations(
    Jx: FloatArray, jq: FloatArray, qdd: FloatArray, c: FloatArray
) -> FloatArray:
    """Nacelle acceleration of joint accelerations, ``xdd = Jx^-1 (Jq qdd + c)``.

    Args:
        Jx: (..., 4, 4) Jx (m; last column m²).
        jq: (..., 4) diagonal of Jq (m²).
        qdd: (..., 4) joint accelerations (rad/s²).
        c: (..., 4) velocity-product term (m²/s²), :func:`acceleration_bias`.

    Returns:
        (..., 4) nacelle acceleration (m/s², rad/s²); NaN where Jx is singular or an input
        is not finite.
    """
    rhs = np.asarray(jq * np.asarray(qdd) + c, np.float64)
    return _solve(np.asarray(Jx, np.float64), rhs)
