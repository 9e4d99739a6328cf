"""Graph-test harness: real h4 nodes as OS processes over real DDS, on a domain of their own.

``launch_testing`` is not installable here, so this module does its job for pytest:

- :func:`allocate_domain` reserves a ROS_DOMAIN_ID no other test on this machine is using
  (an flock on ``/tmp/h4-ros-domain-<id>.lock``, held for the test's lifetime);
- :class:`NodeProcess` starts one installed entry point (``install/<pkg>/lib/<pkg>/<exe>``,
  what ``ros2 run`` starts) with LOCALHOST discovery and that domain, its output in a log file;
- :class:`Graph` owns the processes of one test plus an in-process rclpy node on the same
  domain, waits for topics and services to become discoverable (naming what never appeared),
  and stops every process by PID at teardown: SIGINT, then SIGTERM, then SIGKILL.
"""

from __future__ import annotations

import fcntl
import os
import signal
import subprocess
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence
    from typing import IO

ROOT = Path(__file__).resolve().parents[2]
INSTALL = ROOT / 'install'
DOMAIN_RANGE = range(20, 100)  # Fast DDS maps domains 0..232 to ports; keep well inside
SIGINT_GRACE = 10.0  # s, time a node gets to exit after SIGINT
SIGTERM_GRACE = 3.0  # s


@dataclass
class DomainLease:
    """A ROS domain id reserved for one test; released by :meth:`release`."""

    domain_id: int
    _lock: IO[str]

    def release(self) -> None:
        """Give the domain id back."""
        fcntl.flock(self._lock, fcntl.LOCK_UN)
        self._lock.close()


def allocate_domain() -> DomainLease:
    """Reserve a ROS_DOMAIN_ID that no other h4 test process on this machine holds.

    Returns:
        The lease; the id stays reserved until ``release()``.

    Raises:
        RuntimeError: when every id of ``DOMAIN_RANGE`` is taken.
    """
    start = os.getpid() % len(DOMAIN_RANGE)
    for k in range(len(DOMAIN_RANGE)):
        domain_id = DOMAIN_RANGE[(start + k) % len(DOMAIN_RANGE)]
        lock = open(f'/tmp/h4-ros-domain-{domain_id}.lock', 'w')  # noqa: SIM115 (held open)
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        return DomainLease(domain_id, lock)
    msg = f'every ROS domain id in {DOMAIN_RANGE} is in use by another test'
    raise RuntimeError(msg)


def ros_environment(domain_id: int) -> dict[str, str]:
    """Return the environment for a node process: this one's, on ``domain_id``, LOCALHOST only."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    env['RCUTILS_COLORIZED_OUTPUT'] = '0'
    return env


def executable(package: str, name: str) -> Path:
    """Return the installed entry point that ``ros2 run package name`` would start."""
    path = INSTALL / package / 'lib' / package / name
    if not path.is_file():
        msg = f'{path} not found: run `make setup` (colcon build) first'
        raise FileNotFoundError(msg)
    return path


@dataclass
class NodeProcess:
    """One node process: started with :meth:`start`, stopped with :meth:`stop`."""

    name: str
    argv: list[str]
    log_path: Path
    env: dict[str, str]
    expected_status: int = 0
    popen: subprocess.Popen[bytes] | None = None
    signals_needed: list[str] = field(default_factory=list)

    def start(self) -> NodeProcess:
        """Start the process, its stdout and stderr going to ``log_path``."""
        with self.log_path.open('wb') as log:
            self.popen = subprocess.Popen(  # noqa: S603 (our own installed entry point)
                self.argv,
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=self.env,
                start_new_session=True,  # a Ctrl-C at the terminal does not reach it twice
            )
        return self

    @property
    def pid(self) -> int:
        """The process id (the ROS wheels re-exec in place, so it stays the same)."""
        assert self.popen is not None
        return self.popen.pid

    def running(self) -> bool:
        """Whether the process is still alive."""
        return self.popen is not None and self.popen.poll() is None

    def log(self) -> str:
        """The process's output so far."""
        return self.log_path.read_text(errors='replace') if self.log_path.exists() else ''

    def signal(self, sig: signal.Signals) -> None:
        """Send ``sig`` to this process only (by PID)."""
        if self.running():
            os.kill(self.pid, sig)

    def wait(self, timeout: float) -> int | None:
        """Wait up to ``timeout`` s for the exit; return the status, or None if still running."""
        assert self.popen is not None
        try:
            return self.popen.wait(timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self) -> int:
        """Stop the process: SIGINT, then SIGTERM, then SIGKILL; return its exit status.

        Every signal beyond the first SIGINT is recorded in ``signals_needed``.
        """
        assert self.popen is not None
        if self.popen.poll() is not None:
            return self.popen.returncode
        self.signal(signal.SIGINT)
        status = self.wait(SIGINT_GRACE)
        if status is None:
            self.signals_needed.append('SIGTERM')
            self.signal(signal.SIGTERM)
            status = self.wait(SIGTERM_GRACE)
        if status is None:
            self.signals_needed.append('SIGKILL')
            self.signal(signal.SIGKILL)
            status = self.popen.wait()
        return status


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
    ) -> NodeProcess:
        """Start ``ros2 run package name`` with ``parameters`` as ``-p key:=value``.

        ``expected_status`` is the exit status the test expects (teardown checks it).
        """
        argv = [str(executable(package, name)), '--ros-args']
        for key, value in (parameters or {}).items():
            argv += ['-p', f'{key}:={_param_text(value)}']
        argv += list(ros_args)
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
        return '\n'.join(
            f'----- {p.name} (pid {p.pid}) -----\n{p.log()}' for p in self.processes
        )

    # --- waiting ---------------------------------------------------------------------------
    def spin_until(self, done: Callable[[], bool], timeout: float, what: str) -> None:
        """Spin the test node until ``done()`` is true; raise GraphError naming ``what``."""
        deadline = time.monotonic() + timeout
        while not done():
            dead = [f'{p.name} exited with status {p.popen.returncode}' for p in self.processes
                    if p.popen is not None and p.popen.poll() is not None]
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

    def wait_for_services(self, services: Sequence[tuple[str, type]], timeout: float = 20.0) -> None:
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

    def call(self, srv_type: type, name: str, request: Any, timeout: float = 10.0) -> Any:
        """Call service ``name`` and return its response (GraphError on timeout)."""
        client = self.node.create_client(srv_type, name)
        try:
            self.spin_until(client.service_is_ready, timeout, f'service {name} ready')
            future = client.call_async(request)
            self.spin_until(future.done, timeout, f'response from {name}')
            return future.result()
        finally:
            self.node.destroy_client(client)

    def collect(self, msg_type: type, topic: str, qos: int = 100) -> list[Any]:
        """Subscribe to ``topic``; return the list that received messages are appended to."""
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    # --- teardown --------------------------------------------------------------------------
    def stop_all(self) -> list[str]:
        """Stop every process (in reverse start order); return the problems seen.

        A problem is a process that needed more than SIGINT or exited with a non-zero status.
        """
        problems = []
        for proc in reversed(self.processes):
            status = proc.stop()
            if proc.signals_needed:
                problems.append(f'{proc.name} (pid {proc.pid}) needed {", ".join(proc.signals_needed)}')
            elif status != proc.expected_status:
                problems.append(
                    f'{proc.name} (pid {proc.pid}) exited with status {status},'
                    f' expected {proc.expected_status}'
                )
        return problems

    def close(self) -> None:
        """Destroy the test node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _param_text(value: Any) -> str:
    """Render a parameter value the way ``--ros-args -p`` parses it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, list | tuple):
        return '[' + ', '.join(_param_text(v) for v in value) + ']'
    return str(value)

