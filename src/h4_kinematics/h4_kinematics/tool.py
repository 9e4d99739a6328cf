"""The nacelle's 4:1 gear: nacelle angle theta <-> tool angle (paper section 3, Figure 8).

:func:`nacelle_to_tool` and :func:`tool_to_nacelle`; the nacelle's +-45 deg give the tool
+-180 deg.
"""

from __future__ import annotations

from typing import TypeVar

import numpy as np

from .types import FloatArray

__all__ = ["GEAR_RATIO", "nacelle_to_tool", "tool_to_nacelle"]

GEAR_RATIO = 4.0
"""Gear ratio of the H4 nacelle (tool angle / nacelle angle)."""

AngleT = TypeVar("AngleT", float, FloatArray)


def _check_ratio(ratio: float) -> None:
    if not ratio > 0.0 or not np.isfinite(ratio):
        msg = f"gear ratio must be positive and finite, got {ratio}"
        raise ValueError(msg)


def nacelle_to_tool(theta: AngleT, ratio: float = GEAR_RATIO) -> AngleT:
    """Tool angle for a nacelle angle.

    Args:
        theta: nacelle angle before the gear (rad), a float or an array.
        ratio: gear ratio (dimensionless), 4 for the H4.

    Returns:
        Tool angle ``ratio * theta`` (rad), same type as theta.

    Raises:
        ValueError: the ratio is not positive.

    >>> import math
    >>> round(math.degrees(nacelle_to_tool(math.radians(20.0))), 9)
    80.0
    """
    _check_ratio(ratio)
    return theta * ratio


def tool_to_nacelle(angle: AngleT, ratio: float = GEAR_RATIO) -> AngleT:
    """Nacelle angle for a tool angle.

    Args:
        angle: tool angle after the gear (rad), a float or an array.
        ratio: gear ratio (dimensionless), 4 for the H4.

    Returns:
        Nacelle angle ``angle / ratio`` (rad), same type as angle.

    Raises:
        ValueError: the ratio is not positive.

    >>> import math
    >>> round(math.degrees(tool_to_nacelle(math.pi)), 9)
    45.0
    """
    _check_ratio(ratio)
    return angle / ratio
