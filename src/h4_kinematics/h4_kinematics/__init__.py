"""Geometric and velocity models of the H4 parallel robot (Pierrot et al., 2001, section 4).

Pure Python + numpy. Start from :class:`H4Kinematics`::

    kin = H4Kinematics(H4Geometry.from_yaml("config/h4.yaml"))
    q = kin.inverse([0.0, 0.0, -0.4, 0.0])
"""

from __future__ import annotations

from .chains import ChainConstants, chain_constants, chain_table
from .errors import (
    ForwardConvergenceError,
    GeometryError,
    H4KinematicsError,
    SingularPose,
    UnreachablePose,
)
from .forward import ForwardResult
from .geometry import H4Geometry
from .jacobian import condition_batch, jacobians_batch
from .kinematics import H4Kinematics
from .rates import (
    acceleration_bias,
    cartesian_accelerations,
    cartesian_rates,
    jacobian_rates,
    joint_accelerations,
    joint_rates,
)
from .time_law import QUINTIC_PEAK_ACCELERATION, QUINTIC_PEAK_VELOCITY, quintic
from .tool import nacelle_to_tool, tool_to_nacelle

__all__ = [
    "QUINTIC_PEAK_ACCELERATION",
    "QUINTIC_PEAK_VELOCITY",
    "ChainConstants",
    "ForwardConvergenceError",
    "ForwardResult",
    "GeometryError",
    "H4Geometry",
    "H4Kinematics",
    "H4KinematicsError",
    "SingularPose",
    "UnreachablePose",
    "acceleration_bias",
    "cartesian_accelerations",
    "cartesian_rates",
    "chain_constants",
    "chain_table",
    "condition_batch",
    "jacobian_rates",
    "jacobians_batch",
    "joint_accelerations",
    "joint_rates",
    "nacelle_to_tool",
    "quintic",
    "tool_to_nacelle",
]
