"""The H4 controller, its simulated plant, their nodes and the recording and analysis tools.

The pure sub-packages (``model``, ``control``, ``plant``, ``realtime``, ``recording``,
``analysis``) import no rclpy; the nodes live in :mod:`h4_control.ros`. The module map:
``doc/architecture.md``.
"""

from __future__ import annotations
