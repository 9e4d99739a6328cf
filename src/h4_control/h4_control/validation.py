"""Checks of configuration values, in one place: each names the key, the value and the reason.

A failure is a :class:`~h4_control.errors.ParameterError` reading
``<key>: <reason> (<unit>), got <value>`` (e.g. :func:`finite_float`); :class:`ParameterSpec`
describes one node parameter or gain. See ``doc/conventions.md`` (Validation).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NoReturn, TypeAlias

from h4_control.errors import ParameterError

if TYPE_CHECKING:
    from collections.abc import Iterable

__all__ = [
    "ParameterSpec",
    "ParameterValue",
    "choice",
    "describe",
    "fail",
    "finite_float",
    "integer",
    "number_reason",
    "positive_float",
    "vector4",
]

ParameterValue: TypeAlias = bool | int | float | str | tuple[float, ...]
"""What a parameter may hold: a flag, a count, a quantity, a word or a vector of quantities."""

Vec4: TypeAlias = tuple[float, float, float, float]


def describe(key: str, value: object, reason: str, unit: str = '') -> str:
    """The one message format: ``key: reason (unit), got value``.

    >>> describe('drive.rate', -1.0, 'must be > 0', 'Hz')
    'drive.rate: must be > 0 (Hz), got -1.0'
    """
    where = f' ({unit})' if unit and unit != '-' else ''
    return f'{key}: {reason}{where}, got {value!r}'


def fail(key: str, value: object, reason: str, unit: str = '') -> NoReturn:
    """Raise the :class:`~h4_control.errors.ParameterError` of :func:`describe`."""
    raise ParameterError(describe(key, value, reason, unit), key=key, value=value, reason=reason)


def _number(value: object) -> float | None:
    """``value`` as a float when it is an int or a float (a bool is not a number), else None."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def number_reason(
    value: object,
    *,
    low: float | None = None,
    high: float | None = None,
    strict: bool = False,
) -> str | None:
    """Why ``value`` is not a finite number in ``[low, high]``, or None when it is.

    Args:
        value: the candidate (a bool is not a number).
        low: smallest allowed value, None = unbounded (same unit as ``value``).
        high: largest allowed value, None = unbounded.
        strict: the lower bound itself is excluded (``> low`` instead of ``>= low``).
    """
    v = _number(value)
    if v is None:
        return 'must be a number'
    if not math.isfinite(v):
        return 'must be finite'
    if low is not None and strict and not v > low:
        return f'must be > {low:g}'
    if low is not None and high is not None and not low <= v <= high:
        return f'is below the minimum {low:g}' if v < low else f'is above the maximum {high:g}'
    if low is not None and not v >= low:
        return f'must be >= {low:g}'
    if high is not None and not v <= high:
        return f'must be <= {high:g}'
    return None


def finite_float(
    key: str,
    value: object,
    unit: str = '',
    *,
    low: float | None = None,
    high: float | None = None,
    strict: bool = False,
) -> float:
    """``value`` as a finite float in ``[low, high]`` (``> low`` when ``strict``).

    Raises:
        ParameterError: not a number, not finite or out of range (key, value, reason, unit).

    >>> finite_float('motors.peak_speed', 30, 'rad/s', low=0.0, strict=True)
    30.0
    >>> finite_float('motors.peak_speed', -3.0, 'rad/s', low=0.0, strict=True)
    Traceback (most recent call last):
    ...
    h4_control.errors.ParameterError: motors.peak_speed: must be > 0 (rad/s), got -3.0
    """
    reason = number_reason(value, low=low, high=high, strict=strict)
    v = _number(value)
    if reason is not None or v is None:
        fail(key, value, reason or 'must be a number', unit)
    return v


def positive_float(key: str, value: object, unit: str = '') -> float:
    """``value`` as a finite float > 0 (ParameterError otherwise)."""
    return finite_float(key, value, unit, low=0.0, strict=True)


def integer(
    key: str,
    value: object,
    unit: str = '',
    *,
    low: int | None = None,
    high: int | None = None,
    exact: bool = False,
) -> int:
    """``value`` as an int in ``[low, high]``.

    An integral float (``654000.0``, as YAML may give it) is accepted unless ``exact``.

    Raises:
        ParameterError: not an integer or out of range.
    """
    v = _number(value)
    if v is None or not v.is_integer() or (exact and not isinstance(value, int)):
        fail(key, value, 'must be an integer', unit)
    n = int(v)
    if low is not None and high is not None and not low <= n <= high:
        fail(key, value, f'must be an integer in [{low}, {high}]', unit)
    if low is not None and n < low:
        fail(key, value, f'must be an integer >= {low}', unit)
    if high is not None and n > high:
        fail(key, value, f'must be an integer <= {high}', unit)
    return n


def choice(key: str, value: object, choices: Iterable[str]) -> str:
    """``value`` when it is one of ``choices`` (ParameterError otherwise)."""
    allowed = tuple(choices)
    if not isinstance(value, str) or value not in allowed:
        fail(key, value, f'is not one of {", ".join(allowed)}')
    return value


def vector4(
    key: str,
    value: object,
    unit: str = '',
    *,
    low: float | None = None,
    high: float | None = None,
    strict: bool = False,
) -> Vec4:
    """``value`` (4 numbers: a list, a tuple or a (4,) array) as a 4-tuple of finite floats.

    Each item is checked like :func:`finite_float` and named ``key[i]``.

    Raises:
        ParameterError: not 4 items, or an item that is not a finite number in range.
    """
    items = value.tolist() if hasattr(value, 'tolist') else value
    if not isinstance(items, list | tuple) or len(items) != 4:
        fail(key, value, 'must have 4 values', unit)
    v = [
        finite_float(f'{key}[{i}]', item, unit, low=low, high=high, strict=strict)
        for i, item in enumerate(items)
    ]
    return (v[0], v[1], v[2], v[3])


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter: its default, meaning, unit, range and whether it may change while running.

    The Python type of ``default`` is the parameter's type (bool, int, float, str, or a tuple
    of floats for a vector); an int given for a float parameter is accepted as a float.

    Attributes:
        name: parameter name.
        default: default value.
        description: meaning (with the unit, as ``ros2 param describe`` shows it).
        low: smallest allowed value (numbers, each item of a vector), None = unbounded.
        high: largest allowed value, None = unbounded.
        read_only: True if it may only be set at start-up.
        choices: the allowed values of a string parameter; empty = any string.
        unit: unit of the value, "" when dimensionless or a word.
    """

    name: str
    default: ParameterValue
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    unit: str = ''

    @property
    def type(self) -> type:
        """The parameter's Python type (that of its default)."""
        return type(self.default)

    def check(self, value: object) -> str | None:
        """Return why ``value`` is not acceptable (key, value and reason), or None.

        >>> spec = ParameterSpec('rate', 1000.0, 'loop rate (Hz)', 100.0, 2000.0, unit='Hz')
        >>> spec.check(500) is None
        True
        >>> spec.check(-1.0)
        'rate: is below the minimum 100 (Hz), got -1.0'
        >>> spec.check('fast')
        "rate: expected float (Hz), got 'fast'"
        """
        problem = self._problem(value)
        return None if problem is None else describe(*problem, self.unit)

    def require(self, value: object) -> object:
        """Return ``value`` when :meth:`check` accepts it; raise ParameterError otherwise."""
        problem = self._problem(value)
        if problem is not None:
            fail(*problem, self.unit)
        return value

    def _problem(self, value: object) -> tuple[str, object, str] | None:
        """The (key, value, reason) of what is wrong with ``value``, or None."""
        if isinstance(self.default, tuple):
            if not isinstance(value, tuple | list) or len(value) != len(self.default):
                return self.name, value, f'expected {len(self.default)} values'
            items = list(value)
        else:
            number = _number(value)
            if isinstance(self.default, float) and number is not None:
                value = number
            if type(value) is not type(self.default):
                return self.name, value, f'expected {type(self.default).__name__}'
            items = [value]
        if self.choices and value not in self.choices:
            return self.name, value, f'is not one of {", ".join(self.choices)}'
        for i, item in enumerate(items):
            if _number(item) is None:
                continue
            reason = number_reason(item, low=self.low, high=self.high)
            if reason is not None:
                key = f'{self.name}[{i}]' if isinstance(self.default, tuple) else self.name
                return key, item, reason
        return None
