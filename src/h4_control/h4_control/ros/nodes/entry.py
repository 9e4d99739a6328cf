"""The entry points of the node executables: ``ros2 run h4_control <node>``.

Each takes the stop signals first, then imports its node's module (seconds of imports), so
a Ctrl-C at start-up exits quietly; see ``doc/nodes.md`` (Entry points).
"""

from __future__ import annotations

import importlib

from h4_control.ros.nodes import interrupts

__all__ = ["controller", "drive", "heartbeat", "panel", "player", "recorder"]


def _run(module: str) -> int:
    """Take the stop signals, then import ``h4_control.ros.nodes.<module>`` and run its main."""
    interrupts.install()
    main = importlib.import_module(f"h4_control.ros.nodes.{module}").main
    status: int = main()
    return status


def controller() -> int:
    """``ros2 run h4_control controller``."""
    return _run("controller")


def drive() -> int:
    """``ros2 run h4_control drive``."""
    return _run("drive")


def heartbeat() -> int:
    """``ros2 run h4_control heartbeat``."""
    return _run("heartbeat")


def panel() -> int:
    """``ros2 run h4_control panel``."""
    return _run("panel")


def player() -> int:
    """``ros2 run h4_control player``."""
    return _run("player")


def recorder() -> int:
    """``ros2 run h4_control recorder``."""
    return _run("recorder")
