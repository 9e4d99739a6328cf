"""Declare a node's ROS parameters from a table, and refuse bad values with a reason.

:func:`declare` declares each :class:`~h4_control.validation.ParameterSpec` with its unit
and range and guards every later change (read-only, range, type, the node's own
``validate``); see ``doc/nodes.md`` (Parameters).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.parameter import Parameter

from h4_control.errors import ParameterError

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from rclpy.node import Node

    from h4_control.validation import ParameterSpec


def descriptor(spec: ParameterSpec) -> ParameterDescriptor:
    """The ROS descriptor of ``spec``: description, read-only flag, range or choices."""
    d = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    low, high = spec.low, spec.high
    if spec.choices:
        d.additional_constraints = f'one of: {", ".join(spec.choices)}'
    if low is None or high is None or isinstance(spec.default, bool):
        return d
    if isinstance(spec.default, int):
        d.integer_range = [IntegerRange(from_value=int(low), to_value=int(high))]
    elif isinstance(spec.default, float):
        d.floating_point_range = [FloatingPointRange(from_value=float(low), to_value=float(high))]
    return d


def _normalise(spec: ParameterSpec, value: object) -> object:
    """Bring a ROS parameter value to the type of the spec's default (tuple/array -> list)."""
    if hasattr(value, 'tolist'):
        value = value.tolist()
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if isinstance(spec.default, tuple) and isinstance(value, list):
        value = [float(v) if isinstance(v, int) and not isinstance(v, bool) else v for v in value]
    return value


def declare(
    node: Node,
    specs: Sequence[ParameterSpec],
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
        ParameterError: a start-up value is out of range or refused by ``validate`` (a
            ValueError).
    """
    by_name = {s.name: s for s in specs}
    values: dict[str, Any] = {}
    for spec in specs:
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        declared = node.declare_parameter(spec.name, default, descriptor(spec))
        value = _normalise(spec, declared.value)
        reason = spec.check(value)
        if reason is not None:
            raise ParameterError(reason)
        values[spec.name] = value
    if validate is not None:
        reason = validate(dict(values))
        if reason is not None:
            raise ParameterError(reason)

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
