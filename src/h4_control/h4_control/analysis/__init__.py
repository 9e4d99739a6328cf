"""Recording and analysis of h4 runs: rosbag2 (MCAP) bags in, the paper's figures out.

Pure (no rclpy): :mod:`.recording` (the queue-fed bag writer of the ``recorder`` node),
:mod:`.typestore` (message definitions), :mod:`.bag` (a bag as numpy arrays), :mod:`.moves`
(moves and their figures of merit), :mod:`.figures` (Figures 14-16, loop timing),
:mod:`.report` (figures + summary.json + summary.md) and :mod:`.cli` (``h4 analyze``).
The modules load rosbags and matplotlib, so import them individually where speed matters.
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
