"""The one error tree of :mod:`h4_control`: :class:`H4ControlError` and below.

Messages name the offending key or quantity and its value with its unit; errors about bad
input also derive from :class:`ValueError`. The planner's refusals are :class:`PlanningError`s
(their message is the operator's reason). The whole tree: ``doc/conventions.md`` (Errors).
"""

from __future__ import annotations

__all__ = [
    "AnalysisError",
    "BagError",
    "BagExistsError",
    "CommandError",
    "DynamicsError",
    "EmptyBagError",
    "H4ControlError",
    "IllConditionedPathError",
    "IncompleteBagError",
    "IncompleteMcapError",
    "InfeasibleMoveError",
    "InvalidMoveError",
    "McapFormatError",
    "MissingTopicError",
    "OperatorError",
    "OutOfWorkspaceError",
    "ParameterError",
    "PlanningError",
    "PlaybackError",
    "RecordingError",
    "UnknownTypeError",
    "UsageError",
]


class H4ControlError(Exception):
    """Base class of every error raised by the control package."""


class ParameterError(H4ControlError, ValueError):
    """A missing, malformed or out-of-range parameter (robot design, plant factors, drive).

    Raised by the checks of :mod:`h4_control.validation`, which fill the attributes.

    Attributes:
        key: the parameter's name (``section.key`` in a file), or None.
        value: the offending value as given, or None.
        reason: what is wrong with it (a phrase, without the key), or None.
    """

    def __init__(
        self,
        message: str,
        *,
        key: str | None = None,
        value: object = None,
        reason: str | None = None,
    ) -> None:
        super().__init__(message)
        self.key = key
        self.value = value
        self.reason = reason


class DynamicsError(H4ControlError):
    """A dynamic model that cannot be evaluated (singular mass matrix, non-finite state)."""


# --- the planner's refusals ---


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


# --- the operator side ---


class CommandError(H4ControlError, ValueError):
    """A command line that cannot be turned into an order; the message says why."""


class UsageError(CommandError):
    """A command line that is malformed (exit status 2, like argparse's own usage errors)."""


class OperatorError(H4ControlError, RuntimeError):
    """The controller could not be reached, or refused an order; the message says which."""


# --- recording and analysis ---


class AnalysisError(H4ControlError):
    """Base class of the errors of recording and analysing bags."""


class RecordingError(AnalysisError, ValueError):
    """A bag that cannot be written: bad output path, bad topic selection, a write failure."""


class BagExistsError(RecordingError):
    """The output bag directory exists already; a recording never overwrites one."""


class UnknownTypeError(AnalysisError, LookupError):
    """A message type whose definition cannot be found (no ``.msg`` in the ament index)."""


class BagError(AnalysisError, ValueError):
    """A bag that cannot be read: missing directory, not a rosbag2 bag, corrupt file."""


class MissingTopicError(BagError):
    """The bag lacks a topic the analysis needs (``/h4/state``)."""


class EmptyBagError(BagError):
    """A bag that holds no message at all."""


class IncompleteBagError(BagError):
    """A bag whose recording did not finish: no ``metadata.yaml``, or a file cut short.

    The message names the file and says to run ``h4 bag recover DIR``.
    """


class McapFormatError(BagError):
    """A file that is not a readable MCAP file; the message names the file and the offset."""


class IncompleteMcapError(McapFormatError):
    """An MCAP file that stops before its footer: its complete records can be recovered.

    The writer was killed, the disk filled up or a copy was cut short (``h4 bag recover``).
    """


class PlaybackError(AnalysisError, ValueError):
    """A bag that cannot be played as asked: bad rate, offset or topic selection."""
