"""Declare a node's ROS parameters from a table, and refuse bad values with a reason.

Each parameter is a :class:`ParamSpec` (name, default, unit and description, range, whether it
may change at run time). :func:`declare` declares them with a full ``ParameterDescriptor``
(``ros2 param describe`` shows the unit and range) and installs one on-set callback that:

- refuses a change of a read-only parameter, naming it;
- refuses a value outside the range, or of the wrong type, naming it with its unit;
- runs the node's own ``validate(values) -> str | None`` on the would-be set of values and
  refuses with that sentence, so that nothing changes when any value is bad;
- otherwise accepts, and calls ``apply(values)`` with the complete new set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter of a node.

    Attributes:
        name: parameter name.
        default: default value (its Python type fixes the parameter type).
        description: meaning, with the unit.
        low: smallest allowed value (numbers), None = unbounded.
        high: largest allowed value (numbers), None = unbounded.
        read_only: True if it may only be set at start-up.
        choices: the allowed values of a string parameter; empty = any string.
    """

    name: str
    default: Any
    description: str
    low: float | None = None
    high: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()

    def descriptor(self) -> ParameterDescriptor:
        """The ROS descriptor: description, read-only flag and the range where it applies."""
        d = ParameterDescriptor(description=self.description, read_only=self.read_only)
        bounded = self.low is not None and self.high is not None
        if bounded and isinstance(self.default, bool):
            pass
        elif bounded and isinstance(self.default, int):
            d.integer_range = [IntegerRange(from_value=int(self.low), to_value=int(self.high))]
        elif bounded and isinstance(self.default, float):
            d.floating_point_range = [
                FloatingPointRange(from_value=float(self.low), to_value=float(self.high))
            ]
        return d

    def check(self, value: Any) -> str | None:
        """Return why ``value`` is not acceptable, or None."""
        if isinstance(self.default, tuple | list):
            if not isinstance(value, tuple | list) or len(value) != len(self.default):
                return f'{self.name}: expected {len(self.default)} values, got {value!r}'
            items = list(value)
        else:
            if isinstance(self.default, float) and _is_int(value):
                value = float(value)
            if type(value) is not type(self.default):
                return (
                    f'{self.name}: expected {type(self.default).__name__}, got'
                    f' {type(value).__name__} ({value!r})'
                )
            items = [value]
        if self.choices and value not in self.choices:
            return f'{self.name}: {value!r} is not one of {", ".join(self.choices)}'
        for v in items:
            if isinstance(v, bool) or not isinstance(v, int | float):
                continue
            if not math.isfinite(v):
                return f'{self.name}: {v!r} is not finite'
            if self.low is not None and v < self.low:
                return f'{self.name}: {v!r} is below the minimum {self.low!r} ({self.description})'
            if self.high is not None and v > self.high:
                return f'{self.name}: {v!r} is above the maximum {self.high!r} ({self.description})'
        return None


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _normalise(spec: ParamSpec, value: Any) -> Any:
    """Bring a ROS parameter value to the type of the spec's default (tuple/array -> list)."""
    if hasattr(value, 'tolist'):
        value = value.tolist()
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(spec.default, float) and _is_int(value):
        value = float(value)
    if isinstance(spec.default, tuple | list) and isinstance(value, list):
        value = [float(v) if _is_int(v) else v for v in value]
    return value


def declare(
    node: Node,
    specs: Sequence[ParamSpec],
    validate: Callable[[dict[str, Any]], str | None] | None = None,
    apply: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Declare ``specs`` on ``node`` and guard later changes.

    Args:
        node: the node.
        specs: the parameter table.
        validate: checks a complete set of values; returns a reason to refuse, or None.
        apply: called with the complete new set after an accepted change.

    Returns:
        The start-up values (after overrides from the command line or a params file).

    Raises:
        ValueError: a start-up value is out of range or refused by ``validate``.
    """
    by_name = {s.name: s for s in specs}
    values: dict[str, Any] = {}
    for spec in specs:
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        declared = node.declare_parameter(spec.name, default, spec.descriptor())
        value = _normalise(spec, declared.value)
        reason = spec.check(value)
        if reason is not None:
            raise ValueError(reason)
        values[spec.name] = value
    if validate is not None:
        reason = validate(dict(values))
        if reason is not None:
            raise ValueError(reason)

    def on_set(params: list[Parameter]) -> SetParametersResult:
        proposed = dict(values)
        for p in params:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            if spec.read_only:
                return SetParametersResult(
                    successful=False, reason=f'{p.name} is read-only: set it at start-up'
                )
            value = _normalise(spec, p.value)
            reason = spec.check(value)
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
            proposed[p.name] = value
        if validate is not None:
            reason = validate(dict(proposed))
            if reason is not None:
                return SetParametersResult(successful=False, reason=reason)
        values.update(proposed)
        if apply is not None:
            apply(dict(values))
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)
    return dict(values)
