"""The constants of the four chains: the one place they are derived from the design.

:func:`chain_constants` (arrays, for numpy code) and :func:`chain_table` (one float64 row per
chain, for :mod:`h4_kinematics.scalar` and the kernels) are what every model reads. The
derivation of ``h_i`` and ``P_iA_i``: ``doc/kinematics.md`` (The chains' constants).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .geometry import H4Geometry
from .types import FloatArray

__all__ = [
    "ARM",
    "BRANCH",
    "COS_A",
    "D_X",
    "D_Y",
    "FOREARM_SQ",
    "H_X",
    "H_Y",
    "H_Z",
    "IK_K",
    "N_CHAIN_COLUMNS",
    "SIN_A",
    "U_X",
    "U_Y",
    "U_Z",
    "ChainConstants",
    "chain_constants",
    "chain_table",
]


class ChainConstants(NamedTuple):
    """Constant geometry of the four chains, one row per chain (SI units).

    Attributes:
        motor_points: motor points P_i, (4, 3) (m).
        motor_axes: unit motor axes u_i, (4, 3).
        cos_a: cos of the arm azimuths alpha_i, (4,).
        sin_a: sin of the arm azimuths, (4,).
        branches: branch signs s_i of the inverse model, -1.0 or +1.0, (4,).
        bar: bar joint offset DC_j of each chain at theta = 0, (4, 3) (m).
        attach: attachment offsets C_jA_i, (4, 3) (m).
        offsets: the pose-independent part h_i of P_iA_i, (4, 3) (m).
        arm: arm length l (m).
        forearm: forearm length L (m).
    """

    motor_points: FloatArray
    motor_axes: FloatArray
    cos_a: FloatArray
    sin_a: FloatArray
    branches: FloatArray
    bar: FloatArray
    attach: FloatArray
    offsets: FloatArray
    arm: float
    forearm: float


def chain_constants(geometry: H4Geometry) -> ChainConstants:
    """The per-chain constants of a design, as fresh arrays.

    Args:
        geometry: the robot design.

    Returns:
        The constants (see :class:`ChainConstants`).
    """
    azimuths = np.asarray(geometry.azimuths, dtype=np.float64)
    return ChainConstants(
        motor_points=np.array(geometry.motor_points, dtype=np.float64),
        motor_axes=np.array(geometry.motor_axes, dtype=np.float64),
        cos_a=np.array([math.cos(float(a)) for a in azimuths]),
        sin_a=np.array([math.sin(float(a)) for a in azimuths]),
        branches=np.array(geometry.branches, dtype=np.float64),
        bar=np.array(geometry.chain_bar_joints, dtype=np.float64),
        attach=np.array(geometry.attachments, dtype=np.float64),
        offsets=np.array(geometry.chain_offsets, dtype=np.float64),
        arm=float(geometry.arm_length),
        forearm=float(geometry.forearm_length),
    )


# Columns of :func:`chain_table`, one row per chain.
D_X, D_Y = 0, 1  # bar joint offset DC_j at theta = 0, horizontal part (m)
H_X, H_Y, H_Z = 2, 3, 4  # pose-independent offset h_i (m)
COS_A, SIN_A = 5, 6  # cos and sin of the arm azimuth
BRANCH = 7  # branch sign s_i, -1.0 or +1.0
U_X, U_Y, U_Z = 8, 9, 10  # motor axis u_i
ARM = 11  # arm length l (m)
IK_K = 12  # L² - l², the constant of G_i in equation (1) (m²)
FOREARM_SQ = 13  # L² (m²)
N_CHAIN_COLUMNS = 14


def chain_table(geometry: H4Geometry) -> FloatArray:
    """The per-chain constants as one (4, :data:`N_CHAIN_COLUMNS`) float64 table.

    The layout of the scalar statements (:mod:`h4_kinematics.scalar`): columns ``D_X`` ...
    ``FOREARM_SQ`` (module constants). Python callers pass ``chain_table(g).tolist()``
    (plain floats index fastest); compiled kernels pass the array.

    Args:
        geometry: the robot design.

    Returns:
        The table (m, m², dimensionless).
    """
    cc = chain_constants(geometry)
    table = np.zeros((4, N_CHAIN_COLUMNS))
    table[:, D_X] = cc.bar[:, 0]
    table[:, D_Y] = cc.bar[:, 1]
    table[:, H_X : H_Z + 1] = cc.offsets
    table[:, COS_A] = cc.cos_a
    table[:, SIN_A] = cc.sin_a
    table[:, BRANCH] = cc.branches
    table[:, U_X : U_Z + 1] = cc.motor_axes
    table[:, ARM] = cc.arm
    table[:, IK_K] = cc.forearm**2 - cc.arm**2
    table[:, FOREARM_SQ] = cc.forearm**2
    return table
