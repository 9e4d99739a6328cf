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
    "EmptyBagError",
    "IncompleteBagError",
    "IncompleteMcapError",
    "McapFormatError",
    "MissingTopicError",
    "PlaybackError",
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
