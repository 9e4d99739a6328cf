"""Exceptions raised by :mod:`h4_kinematics`.

The hierarchy is small on purpose: callers catch :class:`H4KinematicsError` to handle any
kinematic failure, or one of the three subclasses for a specific one.
"""

from __future__ import annotations

__all__ = [
    "ForwardConvergenceError",
    "GeometryError",
    "H4KinematicsError",
    "SingularPose",
    "UnreachablePose",
]


class H4KinematicsError(Exception):
    """Base class of every error raised by the kinematics package."""


class UnreachablePose(H4KinematicsError):  # noqa: N818 - public API name
    """A nacelle pose that at least one chain cannot reach.

    Attributes:
        chain: number of the first failing chain, 1..4 (0 when no single chain is at fault).
        pose: the requested pose ``[x, y, z, theta]`` (m, m, m, rad).
    """

    def __init__(self, message: str, chain: int, pose: tuple[float, ...]) -> None:
        super().__init__(message)
        self.chain = chain
        self.pose = pose


class SingularPose(H4KinematicsError):  # noqa: N818 - public API name
    """A pose at, or too close to, a singularity.

    Attributes:
        condition: condition number of the scaled Jacobian (dimensionless, ``inf`` when the
            matrix is exactly singular).
        limit: the bound that was crossed (dimensionless).
    """

    def __init__(self, message: str, condition: float, limit: float) -> None:
        super().__init__(message)
        self.condition = condition
        self.limit = limit


class GeometryError(H4KinematicsError, ValueError):
    """An invalid robot design: a missing key, a wrong shape or an out-of-range value."""


class ForwardConvergenceError(H4KinematicsError):
    """The Newton forward model did not converge within its iteration budget.

    Attributes:
        iterations: number of Newton updates made.
        step: size of the last update (max over x, y, z in m and theta in rad).
    """

    def __init__(self, message: str, iterations: int, step: float) -> None:
        super().__init__(message)
        self.iterations = iterations
        self.step = step
