"""Geometric and velocity models of the H4 parallel robot (Pierrot et al., 2001, section 4).

Pure Python + numpy. Start from :class:`H4Kinematics`::

    kin = H4Kinematics(H4Geometry.from_yaml("config/h4.yaml"))
    q = kin.inverse([0.0, 0.0, -0.4, 0.0])
"""

from __future__ import annotations

from .errors import (
    ForwardConvergenceError,
    GeometryError,
    H4KinematicsError,
    SingularPose,
    UnreachablePose,
)
from .forward import ForwardResult
from .geometry import H4Geometry
from .kinematics import H4Kinematics
from .tool import nacelle_to_tool, tool_to_nacelle

__all__ = [
    "ForwardConvergenceError",
    "ForwardResult",
    "GeometryError",
    "H4Geometry",
    "H4Kinematics",
    "H4KinematicsError",
    "SingularPose",
    "UnreachablePose",
    "nacelle_to_tool",
    "tool_to_nacelle",
]
