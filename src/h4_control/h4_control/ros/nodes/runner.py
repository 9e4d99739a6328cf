"""The ``main()`` shared by every h4 node: init, spin, and a clean exit on SIGINT/SIGTERM.

:func:`run_node` keeps the ROS context valid until the node is destroyed, so its last log
lines still reach ``/rosout``. The order of the shutdown and what a signal does in each
phase: ``doc/nodes.md`` (The runner).
"""

from __future__ import annotations

import os
import signal
import sys
import threading
import traceback
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from h4_control.ros.nodes import interrupts

if TYPE_CHECKING:
    from rclpy.executors import Executor
    from rclpy.node import Node
    from rclpy.publisher import Publisher

# Errors of configuration: reported in one line, without a traceback. (The h4 core's own
# errors derive from ValueError where they are about bad input.)
STARTUP_ERRORS = (ParameterException, ValueError, FileNotFoundError)


def rt_publish(node: Node, publisher: Publisher, msg: object) -> bool:
    """Publish from a real-time thread; return False once the node's context has shut down.

    When the context shuts down before the node has stopped its real-time thread (a shutdown
    from outside the runner), a cycle may still run in between: its publish fails, and is
    then dropped quietly.
    """
    try:
        publisher.publish(msg)
    except Exception:
        if node.context.ok():
            raise
        return False
    return True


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
    """Create the node made by ``factory`` and spin it until a stop signal or shutdown.

    Args:
        factory: builds the node (called after ``rclpy.init``).
        args: command-line arguments (ROS arguments included); default ``sys.argv``.
        threads: executor threads; services and timers run in separate callback groups.

    Returns:
        The process exit status: 0 on a normal shutdown, 1 if the node failed to start.
    """
    # DDS discovery stays on this machine unless the user asked for more.
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    interrupts.install()
    if interrupts.requested():
        return 0  # stopped while the process was importing: nothing was started
    rclpy.init(
        args=list(args) if args is not None else sys.argv,
        signal_handler_options=SignalHandlerOptions.NO,
    )
    node: Node | None = None
    status = 0
    try:
        executor = MultiThreadedExecutor(num_threads=threads)
        node = factory()
        executor.add_node(node)
        reason = spin_until_stopped(executor)
        if reason is not None:
            node.get_logger().info(f'{reason}: stopping')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as err:
        if rclpy.ok():
            status = _report(err)
        # else: the node shut the context down itself, and something tripped over it
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        if node is not None:
            close = getattr(node, 'close', None)
            if callable(close):
                close()
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def spin_until_stopped(executor: Executor) -> str | None:
    """Spin ``executor`` in a thread until a stop signal, or until its context shuts down.

    The main thread only waits meanwhile, so a signal reaches it at once
    (:func:`~h4_control.ros.nodes.interrupts.spinning`). On a signal the executor is shut
    down (callbacks already running finish on their own) and its thread joined.

    Returns:
        The name of the signal that stopped it (``"SIGINT"``), or None when the context was
        shut down (by the node itself).

    Raises:
        Exception: what a callback raised in the executor's thread.
    """
    done = threading.Event()
    stopping = threading.Event()
    failures: list[Exception] = []

    def spin() -> None:
        try:
            executor.spin()
        except ExternalShutdownException:
            pass
        except Exception as err:  # raised again in the main thread
            # Once the main thread shuts the executor down, rclpy's spin may trip over the
            # guard conditions it has just destroyed: that is the stop, not a failure.
            if not stopping.is_set():
                failures.append(err)
        finally:
            done.set()

    thread = threading.Thread(target=spin, name='executor', daemon=True)
    reason = None
    try:
        with interrupts.spinning():
            thread.start()
            done.wait()
    except interrupts.StopRequested as stop:
        reason = str(stop)
    finally:
        stopping.set()
        executor.shutdown()
        if thread.ident is not None:
            thread.join()
    if failures:
        raise failures[0]
    return reason
