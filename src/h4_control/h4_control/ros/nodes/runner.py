"""The ``main()`` shared by every h4 node: init, spin, and a clean exit on SIGINT/SIGTERM.

Follows the Jazzy pattern of the ``demo_nodes_py`` talker. Discovery defaults to
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` when the variable is unset (set it to ``SUBNET`` to
reach other machines on purpose). A node exits with status 0 on one
SIGINT, and also on two in quick succession: once shutdown has begun, further SIGINTs are
ignored so that destroying the node is never interrupted half way.
"""

from __future__ import annotations

import os
import signal
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.publisher import Publisher

# Errors of configuration: reported in one line, without a traceback. (The h4 core's own
# errors derive from ValueError where they are about bad input.)
STARTUP_ERRORS = (ParameterException, ValueError, FileNotFoundError)


def rt_publish(node: Node, publisher: Publisher, msg: object) -> bool:
    """Publish from a real-time thread; return False once the node's context has shut down.

    On SIGINT rclpy shuts the context down before the node can stop its real-time thread, so
    a cycle may still run in between: its publish fails, and is then dropped quietly.
    """
    try:
        publisher.publish(msg)
    except Exception:
        if node.context.ok():
            raise
        return False
    return True


def _ignore_signal(_signum: int, _frame: object) -> None:
    """The Python-level SIGINT handler behind rclpy's: nothing left to do."""


def _report(err: Exception) -> int:
    """Say why the node stopped, in one line for a configuration error; return the status."""
    if isinstance(err, STARTUP_ERRORS):  # a bad parameter or file: one line that says why
        print(f'[FATAL] {err}', file=sys.stderr)
    else:  # anything else: say why, then show where
        print(f'[FATAL] {type(err).__name__}: {err}', file=sys.stderr)
        traceback.print_exc()
    return 1


def run_node(
    factory: Callable[[], Node],
    args: Sequence[str] | None = None,
    *,
    threads: int = 2,
) -> int:
    """Create the node made by ``factory`` and spin it until shutdown.

    Args:
        factory: builds the node (called after ``rclpy.init``).
        args: command-line arguments (ROS arguments included); default ``sys.argv``.
        threads: executor threads; services and timers run in separate callback groups.

    Returns:
        The process exit status: 0 on a normal shutdown, 1 if the node failed to start.
    """
    # DDS discovery stays on this machine unless the user asked for more.
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    # rclpy's own handler shuts the context down on SIGINT/SIGTERM and then calls the Python
    # handler that was installed before it: make that one do nothing, so that a second SIGINT
    # can never raise KeyboardInterrupt in the middle of the shutdown.
    signal.signal(signal.SIGINT, _ignore_signal)
    rclpy.init(args=list(args) if args is not None else sys.argv)
    node: Node | None = None
    status = 0
    try:
        # The executor first: once the node is visible, a SIGINT can no longer catch the
        # executor half built.
        executor = MultiThreadedExecutor(num_threads=threads)
        node = factory()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:
        if not rclpy.ok():
            pass  # start-up or the executor tripped over the shutdown a signal began
        else:
            status = _report(err)
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return status
