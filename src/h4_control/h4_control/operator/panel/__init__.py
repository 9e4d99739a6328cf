"""The operator panel's parts: what the page shows, what it orders, and its web server.

``frames`` (the state gathered, the frames made of it), ``history`` (the plot's rows),
``drawing`` (the robot drawn), ``actions`` (the orders checked), ``refresh`` (the recorder's
status, the controller's parameters), ``settings`` (the node's parameters) and ``server``
need no rclpy; ``client`` makes their calls. The node that wires them to the live graph is
:mod:`h4_control.ros.nodes.panel`; the page it serves (HTML, script and style, no external
asset) is in ``static/``. More: ``doc/operator.md`` (The panel node).
"""

from __future__ import annotations

from h4_control.operator.panel.history import TrackingHistory
from h4_control.operator.panel.server import PanelBackend, PanelServer

__all__ = ['PanelBackend', 'PanelServer', 'TrackingHistory']
