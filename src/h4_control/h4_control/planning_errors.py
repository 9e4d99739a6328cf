"""Exceptions raised by the motion planner (:mod:`h4_control.planner`).

Every refusal of a move is a :class:`PlanningError` whose message is the reason, ready to be
returned to the operator (``Move`` response ``message``); nothing moves when one is raised.

* :class:`InvalidMoveError` — the request itself is malformed: NaN or infinite values, a
  wrong number of values, an unknown space, a negative duration, a bad margin.
* :class:`OutOfWorkspaceError` — the target is outside the configured cube or theta range,
  unreachable, or beyond a joint's over-travel range.
* :class:`IllConditionedPathError` — the path leaves the reachable set, the cube or a joint
  range, or crosses a badly conditioned region, somewhere between start and target.
* :class:`InfeasibleMoveError` — the move is too fast for the motors (joint speed or torque
  over the margin), or the path cannot be held against gravity at all.
"""

from __future__ import annotations

from h4_control.errors import H4ControlError

__all__ = [
    "IllConditionedPathError",
    "InfeasibleMoveError",
    "InvalidMoveError",
    "OutOfWorkspaceError",
    "PlanningError",
]


class PlanningError(H4ControlError):
    """Base class of every refusal of the planner."""


class InvalidMoveError(PlanningError, ValueError):
    """A malformed request (non-finite values, unknown space, negative duration, ...)."""


class OutOfWorkspaceError(PlanningError):
    """A target outside the cube, the theta range, the reachable set or a joint range."""


class IllConditionedPathError(PlanningError):
    """A path that is unreachable, leaves the limits, or is badly conditioned on the way.

    Attributes:
        s: path parameter of the first bad sample, 0 at the start and 1 at the target
            (dimensionless).
    """

    def __init__(self, message: str, s: float) -> None:
        super().__init__(message)
        self.s = s


class InfeasibleMoveError(PlanningError):
    """A move that the motors cannot perform within the margin.

    Attributes:
        duration: the requested duration (s); 0 for "as fast as possible".
        min_duration: the shortest feasible duration (s); ``inf`` when no duration is
            feasible (the torque needed to hold the path against gravity is over the limit).
    """

    def __init__(self, message: str, duration: float, min_duration: float) -> None:
        super().__init__(message)
        self.duration = duration
        self.min_duration = min_duration
