"""Analysis of h4 runs: rosbag2 (MCAP) bags in, the paper's figures out (no rclpy).

:mod:`.bag_series` (a bag as numpy arrays), :mod:`.moves`, :mod:`.figures`, :mod:`.report` and the
``h4 analyze`` / ``h4 bag`` / ``h4 play`` front ends; the bag writer is in
:mod:`h4_control.recording`. See ``doc/analysis.md``.
"""

from __future__ import annotations

from h4_control.errors import (
    AnalysisError,
    BagError,
    BagExistsError,
    MissingTopicError,
    RecordingError,
    UnknownTypeError,
)

__all__ = [
    "AnalysisError",
    "BagError",
    "BagExistsError",
    "MissingTopicError",
    "RecordingError",
    "UnknownTypeError",
]
