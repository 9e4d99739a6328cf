"""The robot as the panel's page draws it: the skeleton's segments, in metres, for one state.

The page projects the same 3-D points (:func:`h4_kinematics.skeleton.skeleton`, the points of
``/h4/robot_markers`` too) onto its top view (x-y) and side view (x-z): the robot from the
measured q and the controller's x, the desired pose as a ghost, the workspace cube and the
target of the last Cartesian move the panel sent.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np

from h4_kinematics.skeleton import segments, skeleton

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_kinematics import H4Geometry

__all__ = ["VIEWS", "robot_drawing", "view_boxes"]

VIEWS = {'top': (0, 1), 'side': (0, 2)}  # view -> the base axes drawn across and up
_DIGITS = 5  # m: points rounded to 10 µm, far below a pixel


def _known(values: Sequence[float | None] | None) -> list[float] | None:
    """The values as floats, or None when one is unknown (None or not finite)."""
    if values is None or any(v is None or not math.isfinite(v) for v in values):
        return None
    return [float(v) for v in values if v is not None]


def _groups(geometry: H4Geometry, q: Sequence[float], x: Sequence[float]) -> dict[str, Any]:
    """Each group of segments as rows ``[x1, y1, z1, x2, y2, z2]`` (m)."""
    return {
        name: np.round(segs.reshape(-1, 6), _DIGITS).tolist()
        for name, segs in segments(skeleton(geometry, q, x)).items()
    }


def view_boxes(geometry: H4Geometry, margin: float = 0.05) -> dict[str, list[float]]:
    """Each view's extent ``[u_min, v_min, u_max, v_max]`` (m): every reach of the arms, the cube.

    >>> from pathlib import Path
    >>> from h4_kinematics import H4Geometry
    >>> g = H4Geometry.from_yaml(Path(__file__).resolve().parents[5] / 'config' / 'h4.yaml')
    >>> view_boxes(g)['side']
    [-0.5, -0.83, 0.5, 0.05]
    """
    p = np.asarray(geometry.motor_points)
    reach = geometry.arm_length
    c, h = np.asarray(geometry.center), geometry.cube_half_size
    lo = np.minimum(p.min(axis=0) - reach, c - h) - margin
    hi = np.maximum(p.max(axis=0) + reach, c + h) + margin
    lo[2] = -(geometry.arm_length + geometry.forearm_length) - margin
    hi[2] = margin
    return {
        name: [round(float(v), 3) for v in (lo[i], lo[j], hi[i], hi[j])]
        for name, (i, j) in VIEWS.items()
    }


def robot_drawing(
    geometry: H4Geometry,
    state: dict[str, Any] | None,
    target: Sequence[float] | None = None,
) -> dict[str, Any]:
    """What the page draws for one state record (``q``, ``x``, ``q_desired``, ``x_desired``).

    Args:
        geometry: the robot design.
        state: the state record (SI; unknown values None), or None without a state.
        target: the target pose of the last Cartesian move (m, rad), or None.

    Returns:
        ``robot`` and ``ghost`` (groups of segments, or None when unknown), ``nacelle`` and
        ``goal`` (the measured and desired poses), ``target`` and ``cube`` (centre and half
        edge, m).
    """
    drawing: dict[str, Any] = {
        'robot': None,
        'ghost': None,
        'nacelle': None,
        'goal': None,
        'target': [round(float(v), _DIGITS) for v in target] if target is not None else None,
        'cube': {
            'center': [float(v) for v in geometry.center],
            'half': float(geometry.cube_half_size),
        },
    }
    if state is None:
        return drawing
    q, x = _known(state.get('q')), _known(state.get('x'))
    if q is not None and x is not None:
        drawing['robot'] = _groups(geometry, q, x)
        drawing['nacelle'] = [round(v, _DIGITS) for v in x]
    qd, xd = _known(state.get('q_desired')), _known(state.get('x_desired'))
    if qd is not None and xd is not None:
        drawing['ghost'] = _groups(geometry, qd, xd)
        drawing['goal'] = [round(v, _DIGITS) for v in xd]
    return drawing
