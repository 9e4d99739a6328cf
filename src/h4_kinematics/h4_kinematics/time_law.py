"""The paper's 5th-order time law: ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``.

Its peaks (``ds/dtau = 15/8``, ``|d2s/dtau2| = 10 / sqrt(3)``) bound the speed and the
acceleration of a move of duration T; see ``doc/kinematics.md`` (The time law).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from numpy.typing import ArrayLike, NDArray

__all__ = ["QUINTIC_PEAK_ACCELERATION", "QUINTIC_PEAK_VELOCITY", "quintic"]

QUINTIC_PEAK_VELOCITY = 15.0 / 8.0
"""Peak of ``ds/dtau`` of :func:`quintic` (at tau = 1/2), dimensionless."""
QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)
"""Peak of ``|d2s/dtau2|`` of :func:`quintic` (at tau = 1/2 -+ sqrt(3)/6), dimensionless."""


def quintic(
    tau: ArrayLike,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The 5th-order time law and its derivatives, clipped to ``[0, 1]``.

    ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``, ``ds/dtau = 30 tau^2 (1 - tau)^2``,
    ``d2s/dtau2 = 60 tau (1 - tau) (1 - 2 tau)``; ``s(0) = 0``, ``s(1) = 1``.

    Args:
        tau: normalised time ``t / T`` (dimensionless); values outside [0, 1] hold the ends
            (``s`` at 0 or 1, zero derivatives).

    Returns:
        ``(s, ds/dtau, d2s/dtau2)`` (dimensionless), arrays of the shape of ``tau``; for a
        duration T (s), ``ds/dt = (ds/dtau) / T`` (1/s) and ``d2s/dt2 = (d2s/dtau2) / T^2``
        (1/s²).

    >>> s, s1, s2 = quintic([0.0, 0.5, 1.0, 2.0])
    >>> s.tolist(), s1.tolist(), (s2 == 0.0).tolist()
    ([0.0, 0.5, 1.0, 1.0], [0.0, 1.875, 0.0, 0.0], [True, True, True, True])
    """
    t = np.clip(np.asarray(tau, dtype=np.float64), 0.0, 1.0)
    t2 = t * t
    u = 1.0 - t
    s = t2 * t * (10.0 - 15.0 * t + 6.0 * t2)
    s1 = 30.0 * t2 * u * u
    s2 = 60.0 * t * u * (1.0 - 2.0 * t)
    return s, s1, s2
