"""Graph-test harness: real h4 nodes as OS processes over real DDS, on a domain of their own.

``launch_testing`` is not installable here, so this module does its job for pytest. The
processes themselves are managed by :mod:`h4_bringup.processes` (the launcher's code):
:class:`Graph` owns the processes of one test plus an in-process rclpy node on the same
domain, waits for topics and services to become discoverable (naming what never appeared),
and stops every process by PID at teardown: SIGINT, then SIGTERM, then SIGKILL.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from h4_bringup.processes import NodeProcess, node_argv, ros_environment, stop_all

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

CONFIG = Path(__file__).resolve().parents[2] / 'config'


class GraphError(AssertionError):
    """Something the test waited for never appeared; the message names it."""


class Graph:
    """The node processes of one test and an in-process rclpy node on their domain."""

    def __init__(self, domain_id: int, log_dir: Path) -> None:
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.processes: list[NodeProcess] = []
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain_id)
        self.node = Node('h4_test', namespace='test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    # --- processes -----------------------------------------------------------------------
    def start(
        self,
        package: str,
        name: str,
        *,
        parameters: dict[str, Any] | None = None,
        ros_args: Sequence[str] = (),
        label: str | None = None,
        expected_status: int = 0,
        params_file: str | None = None,
    ) -> NodeProcess:
        """Start ``ros2 run package name`` with ``parameters`` as ``-p key:=value``.

        ``params_file`` names a file of the workspace's ``config/`` (as the launcher passes
        it); ``expected_status`` is the exit status the test expects (teardown checks it).
        """
        files = [CONFIG / params_file] if params_file else []
        argv = node_argv(package, name, parameters, files, ros_args=ros_args)
        label = label or name
        proc = NodeProcess(
            name=label,
            argv=argv,
            log_path=self.log_dir / f'{label}.log',
            env=ros_environment(self.domain_id),
            expected_status=expected_status,
        ).start()
        self.processes.append(proc)
        return proc

    def logs(self) -> str:
        """Every process's output, each under a header naming it."""
        return '\n'.join(f'----- {p.name} (pid {p.pid}) -----\n{p.log()}' for p in self.processes)

    # --- waiting ---------------------------------------------------------------------------
    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin the test node until ``done()`` is true; raise GraphError naming ``what``."""
        deadline = time.monotonic() + timeout
        while not done():
            dead = [
                f'{p.name} exited with status {p.popen.returncode}'
                for p in self.processes
                if p.popen is not None and p.popen.poll() is not None and not p.stopped
            ]
            if dead:
                msg = f'{what}: gave up waiting because {"; ".join(dead)}'
                raise GraphError(msg)
            if time.monotonic() > deadline:
                msg = f'{what} did not happen within {timeout:g} s'
                raise GraphError(msg)
            self.executor.spin_once(timeout_sec=0.02)

    def wait_for_topics(self, topics: Sequence[str], timeout: float = 20.0) -> None:
        """Wait until every topic of ``topics`` has a publisher in the graph."""

        def missing() -> list[str]:
            return [t for t in topics if not self.node.get_publishers_info_by_topic(t)]

        try:
            self.spin_until(lambda: not missing(), timeout, 'topic discovery')
        except GraphError as err:
            msg = f'never discovered a publisher of: {", ".join(missing())} ({err})'
            raise GraphError(msg) from None

    def wait_for_services(
        self, services: Sequence[tuple[str, type]], timeout: float = 20.0
    ) -> None:
        """Wait until every ``(name, srv_type)`` of ``services`` is available."""
        clients = {name: self.node.create_client(srv, name) for name, srv in services}
        try:
            self.spin_until(
                lambda: all(c.service_is_ready() for c in clients.values()),
                timeout,
                'service discovery',
            )
        except GraphError as err:
            absent = [n for n, c in clients.items() if not c.service_is_ready()]
            msg = f'never discovered the service(s): {", ".join(absent)} ({err})'
            raise GraphError(msg) from None
        finally:
            for client in clients.values():
                self.node.destroy_client(client)

    def call(
        self,
        srv_type: type,
        name: str,
        request: Any,
        timeout: float = 10.0,
        resend: float | None = None,
    ) -> Any:
        """Call service ``name`` and return its response (GraphError on timeout).

        ``resend`` (s), for queries only: send the request again when no response came in
        that long (a request sent just as the client matched the server can be lost).
        """
        client = self.node.create_client(srv_type, name)
        try:
            self.spin_until(client.service_is_ready, timeout, f'service {name} ready')
            deadline = time.monotonic() + timeout
            while True:
                future = client.call_async(request)
                wait = timeout if resend is None else min(resend, deadline - time.monotonic())
                try:
                    self.spin_until(future.done, max(wait, 0.0), f'response from {name}')
                    return future.result()
                except GraphError:
                    if resend is None or time.monotonic() >= deadline:
                        raise
                    client.remove_pending_request(future)
        finally:
            self.node.destroy_client(client)

    def collect(self, msg_type: type, topic: str, qos: int = 100) -> list[Any]:
        """Subscribe to ``topic``; return the list that received messages are appended to."""
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    # --- teardown --------------------------------------------------------------------------
    def stop_all(self) -> list[str]:
        """Stop every process (last started first); return the problems seen."""
        return stop_all(self.processes)

    def close(self) -> None:
        """Destroy the test node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
