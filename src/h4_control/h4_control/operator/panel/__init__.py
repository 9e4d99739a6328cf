"""The operator panel's parts that need no ROS: its plot history and its web server.

The node that feeds them from the live graph is :mod:`h4_control.ros.nodes.panel`; the page it
serves (HTML, script and style, no external asset) is in ``static/``.
"""

from __future__ import annotations

from h4_control.operator.panel.history import TrackingHistory
from h4_control.operator.panel.server import PanelBackend, PanelServer

__all__ = ['PanelBackend', 'PanelServer', 'TrackingHistory']
