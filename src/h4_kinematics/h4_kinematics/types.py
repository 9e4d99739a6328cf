"""Array shape aliases used in the type hints of :mod:`h4_kinematics`.

All arrays hold ``float64`` values in SI units (m, rad) unless the name says otherwise.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "BoolArray",
    "FloatArray",
    "Joints",
    "JointsBatch",
    "Mat4",
    "Mat4Batch",
    "Pose",
    "PoseBatch",
    "Vec3",
    "Vec3x4",
]

FloatArray: TypeAlias = NDArray[np.float64]
"""Any float64 array."""
BoolArray: TypeAlias = NDArray[np.bool_]
"""Any boolean array (masks)."""
Pose: TypeAlias = NDArray[np.float64]
"""Shape (4,): nacelle pose ``[x, y, z, theta]`` (m, m, m, rad)."""
PoseBatch: TypeAlias = NDArray[np.float64]
"""Shape (N, 4): N nacelle poses."""
Joints: TypeAlias = NDArray[np.float64]
"""Shape (4,): joint angles ``[q1, q2, q3, q4]`` (rad)."""
JointsBatch: TypeAlias = NDArray[np.float64]
"""Shape (N, 4): N joint vectors (rad)."""
Vec3: TypeAlias = NDArray[np.float64]
"""Shape (3,): a point or a vector of the base frame (m)."""
Vec3x4: TypeAlias = NDArray[np.float64]
"""Shape (4, 3): one point or vector per chain (m)."""
Mat4: TypeAlias = NDArray[np.float64]
"""Shape (4, 4): a Jacobian."""
Mat4Batch: TypeAlias = NDArray[np.float64]
"""Shape (N, 4, 4): N Jacobians."""
