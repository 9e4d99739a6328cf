"""Exceptions raised by :mod:`h4_control.analysis` (recording and bag analysis).

They join the package's hierarchy under :class:`~h4_control.errors.H4ControlError`; the ones
about bad input also derive from :class:`ValueError`, so a node reports them in one line.
"""

from __future__ import annotations

from h4_control.errors import H4ControlError

__all__ = [
    "AnalysisError",
    "BagError",
    "BagExistsError",
    "MissingTopicError",
    "RecordingError",
    "UnknownTypeError",
]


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
