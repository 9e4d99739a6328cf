"""Exceptions raised by :mod:`h4_control`.

Callers catch :class:`H4ControlError` for any failure of the package, or a subclass for a
specific one. Messages name the offending key or quantity and its value with its unit.
"""

from __future__ import annotations

__all__ = ["DynamicsError", "H4ControlError", "ParameterError"]


class H4ControlError(Exception):
    """Base class of every error raised by the control package."""


class ParameterError(H4ControlError, ValueError):
    """A missing, malformed or out-of-range parameter (robot design, plant factors, drive)."""


class DynamicsError(H4ControlError):
    """A dynamic model that cannot be evaluated (singular mass matrix, non-finite state)."""
