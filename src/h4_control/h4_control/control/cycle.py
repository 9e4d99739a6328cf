"""The standard pick-and-place cycle: 25 mm up, 305 mm across, 25 mm down, and back.

The industry's benchmark cycle (as quoted for the Adept Quattro and the ABB IRB 360): an
arch of 25 mm up, 305 mm across and 25 mm down, then back, the tool turning 90 degrees on
the way. Here the 305 mm run along the diagonal of the workspace cube's horizontal face
(its edge is 300 mm), centred on the cube's axis, at a chosen height; the tool angle is 4
theta (the gear), so theta turns 22.5 degrees. The upper corners are rounded (``blend``,
by default half of the 25 mm rise: the largest the program allows), and the nacelle stops
at the pick and the place points, where the gripper's set-up time is a dwell.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from h4_control.control.program import Gripper, Program, Waypoint
from h4_control.interfaces import Space

if TYPE_CHECKING:
    from h4_kinematics import H4Geometry

__all__ = [
    "ACROSS",
    "RISE",
    "TOOL_TURN",
    "cycle_points",
    "standard_cycle",
]

RISE = 0.025
"""Height of the arch (m)."""
ACROSS = 0.305
"""Length of the run across (m)."""
TOOL_TURN = math.pi / 2.0
"""Turn of the tool on the way (rad); theta turns a quarter of it (gear 4:1)."""
DEFAULT_Z = -0.5
"""Height of the pick and place points (m)."""


def cycle_points(
    geometry: H4Geometry, z: float = DEFAULT_Z
) -> tuple[tuple[float, float, float, float], tuple[float, float, float, float]]:
    """The pick and place poses (m, m, m, rad) of the standard cycle at height ``z`` (m).

    >>> from h4_kinematics import H4Geometry
    >>> from h4_control.model.robot_params import default_robot_file
    >>> a, b = cycle_points(H4Geometry.from_yaml(default_robot_file()))
    >>> [round(v, 4) for v in a], [round(v, 4) for v in b]
    ([-0.1078, -0.1078, -0.5, -0.1963], [0.1078, 0.1078, -0.5, 0.1963])
    """
    c = np.asarray(geometry.center, dtype=np.float64)
    half = ACROSS / 2.0 / math.sqrt(2.0)
    theta = TOOL_TURN / geometry.gear_ratio / 2.0
    pick = (float(c[0] - half), float(c[1] - half), float(z), -theta)
    place = (float(c[0] + half), float(c[1] + half), float(z), theta)
    return pick, place


def standard_cycle(
    geometry: H4Geometry,
    z: float = DEFAULT_Z,
    *,
    dwell: float = 0.0,
    blend: float | None = None,
    count: int = 1,
) -> Program:
    """The standard cycle as a program, to start at rest at its pick point.

    Waypoints: pick (vacuum on, ``dwell``), up, across (the tool turning), down to the
    place point (vacuum off, ``dwell``), up, back, down to the pick point.

    Args:
        geometry: the robot design (the cube's centre, the gear ratio).
        z: height of the pick and place points (m).
        dwell: the gripper's set-up time at the pick and at the place (s).
        blend: corner zone at the upper corners (m); None = half the rise.
        count: runs of the cycle.

    Returns:
        The program (7 waypoints).
    """
    d = RISE / 2.0 if blend is None else float(blend)
    pick, place = cycle_points(geometry, z)
    up = float(z) + RISE
    pick_up = (pick[0], pick[1], up, pick[3])
    place_up = (place[0], place[1], up, place[3])
    cart = Space.CARTESIAN
    waypoints = (
        Waypoint(pick, cart, 0.0, dwell, Gripper.PICK),
        Waypoint(pick_up, cart, d),
        Waypoint(place_up, cart, d),
        Waypoint(place, cart, 0.0, dwell, Gripper.PLACE),
        Waypoint(place_up, cart, d),
        Waypoint(pick_up, cart, d),
        Waypoint(pick, cart, 0.0),
    )
    return Program(waypoints, max(1, int(count)))
