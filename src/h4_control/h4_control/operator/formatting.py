"""What the operator's commands print: the controller's responses as text or plain data.

:func:`format_state` (``h4 state``), :func:`format_watch_line` (``h4 watch``),
:func:`format_move` and :func:`format_parameters` render for people (mm and deg unless
``si``); :func:`state_record`, :func:`controller_state_record` and :func:`loop_stats_record`
give plain data in SI units (``h4 state --json``, the panel's frames). No ROS needed: the
messages are read by their fields. More: ``doc/operator.md`` (The operator node).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

from h4_control.interfaces import LOOP_STATS_FIGURES, STATE_ROW_NAMES, Mode

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.operator.commands import ParamValue
    from h4_control.ros.client import ParamInfo
    from h4_interfaces.msg import ControllerState, LoopStats
    from h4_interfaces.srv import GetState, Move

__all__ = [
    "MODE_NAMES",
    "TOOL_GEAR",
    "controller_state_record",
    "format_move",
    "format_parameters",
    "format_state",
    "format_watch_line",
    "loop_stats_record",
    "show_value",
    "state_record",
]

MODE_NAMES = {int(mode): mode.name for mode in Mode}
"""The controller's modes by number (``ControllerState.MODE_*``): 'DISABLED', 'IDLE', ..."""

TOOL_GEAR = 4.0  # tool angle = 4 x theta (h4_kinematics.tool.GEAR_RATIO; not imported here,
#                  the kinematics package would cost the command line half a second)


def format_state(response: GetState.Response, si: bool = False) -> str:
    """Render a GetState response for people (mm and deg unless ``si``)."""
    s = response.state
    lin, ang, lu, au = (1.0, 1.0, 'm', 'rad') if si else (1000.0, 180.0 / math.pi, 'mm', 'deg')
    x = [s.x[0] * lin, s.x[1] * lin, s.x[2] * lin, s.x[3] * ang]
    q = [v * ang for v in s.q]
    stats = response.loop_stats
    lines = [
        f'mode      {MODE_NAMES.get(s.mode, s.mode)}   cycle {s.cycle}'
        f'   speed scale {s.speed_scale * 100.0:.0f} %',
        f'pose      x {x[0]:.3f} {lu}  y {x[1]:.3f} {lu}  z {x[2]:.3f} {lu}'
        f'  theta {x[3]:.3f} {au} (tool {TOOL_GEAR * x[3]:.3f} {au})',
        'joints    ' + '  '.join(f'q{i + 1} {v:.4f} {au}' for i, v in enumerate(q)),
        'voltage   ' + '  '.join(f'{v:+.3f}' for v in s.voltage) + ' V',
        f'loop      {stats.cycles} cycles, {stats.overruns} overruns, lateness p99'
        f' {stats.lateness_p99 * 1e6:.1f} us, compute p99 {stats.compute_p99 * 1e6:.1f} us',
        f'clock     {stats.clock or "realtime"}, real-time factor {stats.real_time_factor:.3f}'
        if math.isfinite(stats.real_time_factor)
        else f'clock     {stats.clock or "realtime"}, real-time factor not measured yet',
        'faults    ' + ('; '.join(response.faults) if response.faults else 'none'),
    ]
    return '\n'.join(lines)


def format_move(response: Move.Response) -> str:
    """Render an accepted Move response."""
    return (
        f'accepted: {response.duration * 1000:.1f} ms, peak speed {response.peak_speed:.3f} m/s,'
        f' peak acceleration {response.peak_acceleration:.2f} m/s^2'
        f' ({response.peak_acceleration / 9.80665:.2f} g)'
    )


def show_value(value: ParamValue | None) -> str:
    """A parameter value as ``ros2 param get`` would show it (repr of strings)."""
    if value is None:
        return '(not set)'
    if isinstance(value, str):
        return repr(value)
    return f'{value:g}' if isinstance(value, float) else str(value)


def format_parameters(params: Sequence[ParamInfo]) -> str:
    """Render the controller's run-time parameters, one per line: name, value, description."""
    width = max((len(p.name) for p in params), default=0)
    return '\n'.join(
        f'{p.name:<{width}}  {show_value(p.value):<12}  {p.description}' for p in params
    )


def _number(value: float) -> float | None:
    """A float for JSON: None where it is not finite (JSON has no NaN)."""
    v = float(value)
    return v if math.isfinite(v) else None


def controller_state_record(s: ControllerState) -> dict[str, Any]:
    """A ``ControllerState`` as plain data, SI units (m, rad, s, V), None where unknown.

    The keys are the message's fields, plus ``mode`` by name, ``mode_code`` (the number)
    and ``tool_angle`` (rad, 4 x theta after the gear).
    """
    record: dict[str, Any] = {
        'stamp': s.stamp.sec + s.stamp.nanosec * 1e-9,
        'cycle': int(s.cycle),
        'mode': MODE_NAMES.get(s.mode, str(s.mode)),
        'mode_code': int(s.mode),
    }
    for field in STATE_ROW_NAMES:
        record[field] = [_number(v) for v in getattr(s, field)]
    theta = record['x'][3]
    record['tool_angle'] = None if theta is None else TOOL_GEAR * theta
    record['lateness'] = _number(s.lateness)
    record['compute_time'] = _number(s.compute_time)
    record['speed_scale'] = _number(s.speed_scale)
    return record


def loop_stats_record(stats: LoopStats) -> dict[str, Any]:
    """A ``LoopStats`` as plain data (s; counts), None where unknown."""
    return {
        'cycles': int(stats.cycles),
        'overruns': int(stats.overruns),
        **{k: _number(getattr(stats, k)) for k in LOOP_STATS_FIGURES},
    }


def state_record(response: GetState.Response) -> dict[str, Any]:
    """A GetState response as plain data (``h4 state --json``), SI units, None where unknown.

    The keys of :func:`controller_state_record`, plus ``loop_stats`` and ``faults``.
    """
    record = controller_state_record(response.state)
    record['loop_stats'] = loop_stats_record(response.loop_stats)
    record['faults'] = list(response.faults)
    return record


def format_watch_line(response: GetState.Response, si: bool = False) -> str:
    """One line of ``h4 watch``: mode, pose, tracking error, voltages, loop lateness, faults."""
    s = response.state
    lin, ang, lu, au = (1.0, 1.0, 'm', 'rad') if si else (1000.0, 180.0 / math.pi, 'mm', 'deg')
    x = [s.x[0] * lin, s.x[1] * lin, s.x[2] * lin, s.x[3] * ang]
    error = math.dist(s.x[:3], s.x_desired[:3]) * lin
    theta_error = abs(s.x[3] - s.x_desired[3]) * ang
    stats = response.loop_stats
    faults = '; '.join(response.faults) if response.faults else 'none'
    return (
        f'{MODE_NAMES.get(s.mode, str(s.mode)):<8} x {x[0]:8.3f} y {x[1]:8.3f} z {x[2]:8.3f}'
        f' {lu}  theta {x[3]:7.3f} {au} (tool {TOOL_GEAR * x[3]:7.3f})'
        f'  err {error:.3f} {lu} {theta_error:.3f} {au}'
        f'  V '
        + ' '.join(f'{v:+.2f}' for v in s.voltage)
        + f'  p99 {stats.lateness_p99 * 1e6:.0f} us  faults: {faults}'
    )
