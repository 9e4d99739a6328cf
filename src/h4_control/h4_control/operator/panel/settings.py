"""The panel node's ROS parameters: where the page is served, how often, and from what.

:data:`PARAMETERS` is the table the node declares (all read-only: set at start), and
:func:`validate` refuses a combination it cannot run. The parameters and what each costs the
controller: ``doc/operator.md`` (The panel node).
"""

from __future__ import annotations

from typing import Any

from h4_control.operator.commands import PANEL_ADDRESS, PANEL_PORT
from h4_control.validation import ParameterSpec

__all__ = ["PARAMETERS", "STATE_SOURCES", "validate"]

STATE_SOURCES = ('polled', 'service')
"""Where the panel takes the state from: every /h4/state sample, or /h4/get_state."""

PARAMETERS = (
    ParameterSpec(
        'port', PANEL_PORT, 'TCP port of the page (0 = any free port)', 0, 65535, read_only=True
    ),
    ParameterSpec(
        'address',
        PANEL_ADDRESS,
        'address the page listens on: 127.0.0.1 = this machine only; another address'
        ' (0.0.0.0: every interface) opens the robot to that network, on purpose only',
        read_only=True,
    ),
    ParameterSpec(
        'rate', 20.0, 'frames per second sent to each open page (Hz)', 1.0, 60.0, read_only=True
    ),
    ParameterSpec('window', 10.0, 'length of the plotted history (s)', 1.0, 60.0, read_only=True),
    ParameterSpec(
        'state_source',
        'polled',
        "'polled': take every /h4/state sample (1 kHz) at each frame, no executor"
        " callback; 'service': query /h4/get_state at the frame rate only",
        read_only=True,
    ),
    ParameterSpec(
        'fault_query_period',
        2.0,
        'with state_source polled: /h4/get_state is asked for the faults at each change'
        ' of mode, and this often while a page is open (s)',
        0.2,
        60.0,
        read_only=True,
    ),
    ParameterSpec(
        'controller_timeout',
        1.0,
        'time without news from the controller before the page says it is gone (s)',
        0.1,
        10.0,
        read_only=True,
    ),
)
"""The panel's parameters (``ros2 param describe /h4/panel ...``)."""


def validate(values: dict[str, Any]) -> str | None:
    """Why the parameter ``values`` (by name) cannot be run, or None when they can."""
    if values['state_source'] not in STATE_SOURCES:
        return (
            f"state_source = {values['state_source']!r} is not one of"
            f" {', '.join(repr(s) for s in STATE_SOURCES)}"
        )
    return None
