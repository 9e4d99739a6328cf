"""The paper's reference figures (Pierrot et al., 2001): its typical move and what it measured.

The one home of these numbers: the design report, the offline simulation, the demo and the
analysis of recorded moves read them from here. SI units (m, rad, s); the paper's own units
are given beside each.
"""

from __future__ import annotations

import math

__all__ = [
    "MAX_POSITION_ERROR",
    "MAX_THETA_ERROR",
    "PEAK_ACCELERATION",
    "PEAK_SPEED",
    "STANDARD_GRAVITY",
    "TOOL_ANGLE",
    "TYPICAL_DURATION",
    "TYPICAL_START",
    "TYPICAL_TARGET",
]

STANDARD_GRAVITY = 9.80665
"""The g of the paper's accelerations (m/s²)."""

TYPICAL_START = (0.0, 0.0, -0.300, 0.0)
"""Start point of the typical displacement, section 6: [0 mm, 0 mm, -300 mm, 0 deg] (m, rad)."""

TYPICAL_TARGET = (0.025, 0.075, -0.500, math.radians(20.0))
"""End point of the typical displacement, section 6: [25 mm, 75 mm, -500 mm, 20 deg] (m, rad).

The angle is the nacelle's, before the 4:1 gear (the paper's footnote 5).
"""

TYPICAL_DURATION = 0.150
"""Duration of the typical displacement, section 6: 150 ms (s)."""

TOOL_ANGLE = math.radians(80.0)
"""The tool's rotation in the typical displacement, section 6, footnote 5: 80 deg (rad)."""

MAX_POSITION_ERROR = 0.015
"""Largest tracking error of the nacelle's position, section 6 and Figure 15: 15 mm (m)."""

MAX_THETA_ERROR = math.radians(3.0)
"""Bound on the tracking error of the nacelle's angle, section 6 and Figure 15: 3 deg (rad)."""

PEAK_SPEED = 3.0
"""The nacelle's largest speed, section 6 and Figure 16: close to 3 m/s (m/s)."""

PEAK_ACCELERATION = 5.0 * STANDARD_GRAVITY
"""The nacelle's largest acceleration, section 6 and Figure 16: 5 g (m/s²)."""
