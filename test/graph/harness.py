"""Graph-test harness: real h4 nodes as OS processes over real DDS, on a domain of their own.

``launch_testing`` is not installable here, so this module does its job for pytest. The
processes themselves are managed by :mod:`h4_bringup.processes` (the launcher's code):
:class:`Graph` owns the processes of one test plus an in-process rclpy node on the same
domain, waits for topics and services to become discoverable (naming what never appeared),
and stops every process by PID at teardown: SIGINT, then SIGTERM, then SIGKILL.

A test never joins nodes it did not start: :func:`allocate_quiet_domain` takes a domain id
that no other h4 test holds (its lock file) *and* on which a short discovery sees nobody
else (a user's graph started without a lock), else the next one.
"""

from __future__ import annotations

import contextlib
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import pytest
import rclpy
from machine import STALL_S, StallWatch
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.experimental.events_executor import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from h4_bringup.processes import (
    DomainLease,
    NodeProcess,
    domain_order,
    lease_domain,
    node_argv,
    ros_environment,
    stop_all,
)
from h4_control.errors import OperatorError
from h4_control.ros import client as operator_client

if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator, Sequence

    from rclpy.subscription import Subscription

CONFIG = Path(__file__).resolve().parents[2] / 'config'
PROBE_WINDOW = 1.0
"""How long (s) a domain is listened to before it counts as empty. On this machine's
loopback discovery answers in tens of ms (a participant answers a new one at once)."""
PROBE_NODE = 'h4_domain_probe'


class SkippedDomain(NamedTuple):
    """A domain id passed over by :func:`allocate_quiet_domain`, and what was on it."""

    domain_id: int
    occupants: list[str]


def domain_occupants(domain_id: int, window: float = PROBE_WINDOW) -> list[str]:
    """Listen on ``domain_id`` for up to ``window`` s; return the nodes and topics of others.

    A node of this process's own (``PROBE_NODE``, no rosout, no parameter services) joins
    the domain with this process's discovery settings (LOCALHOST for the graph tests, which
    also hears a graph started with the default SUBNET range on this machine). It returns
    as soon as it sees another node, or a topic with an endpoint of another node; an empty
    list after the whole window means nobody is there.
    """
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    try:
        node = Node(
            PROBE_NODE, context=context, enable_rosout=False, start_parameter_services=False
        )
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        try:
            deadline = time.monotonic() + window
            while True:
                seen = _others(node)
                if seen or time.monotonic() >= deadline:
                    return seen
                executor.spin_once(timeout_sec=0.01)
        finally:
            executor.shutdown()
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def _others(node: Node) -> list[str]:
    """The nodes and topics of other participants that ``node`` has discovered."""
    nodes = [
        f'node {ns.rstrip("/")}/{name}'
        for name, ns in node.get_node_names_and_namespaces()
        if name != PROBE_NODE
    ]
    topics = [
        f'topic {topic}'
        for topic, _types in node.get_topic_names_and_types()
        if any(
            info.node_name != PROBE_NODE
            for info in node.get_publishers_info_by_topic(topic)
            + node.get_subscriptions_info_by_topic(topic)
        )
    ]
    return nodes + topics


def allocate_quiet_domain(
    order: Iterable[int] | None = None,
    window: float = PROBE_WINDOW,
    lease: Callable[[int], DomainLease | None] = lease_domain,
) -> tuple[DomainLease, list[SkippedDomain]]:
    """Reserve a domain id no h4 test holds and on which nobody else is seen.

    Args:
        order: the ids to try, in order (default: :func:`h4_bringup.processes.domain_order`).
        window: how long each candidate is listened to (s).
        lease: reserves one id, or returns None when another h4 process holds it.

    Returns:
        The lease and the ids passed over because something was on them (ids held by another
        h4 test are passed over silently).

    Raises:
        RuntimeError: when no id of ``order`` is both free and quiet.
    """
    skipped: list[SkippedDomain] = []
    for domain_id in domain_order() if order is None else order:
        held = lease(domain_id)
        if held is None:
            continue  # another h4 test's
        occupants = domain_occupants(domain_id, window)
        if not occupants:
            return held, skipped
        held.release()
        skipped.append(SkippedDomain(domain_id, occupants))
    busy = '; '.join(f'{s.domain_id}: {", ".join(s.occupants[:3])}' for s in skipped)
    msg = f'no free and quiet ROS domain id (busy: {busy or "none"}; the rest held by h4 tests)'
    raise RuntimeError(msg)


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
        # The events executor, not the single-threaded one: a test takes up to three 1 kHz
        # topics (3,000 messages a second). The single-threaded executor builds a wait set in
        # Python for each message of each topic; on this machine it handled 750 to 1,900 a
        # second (361 to 892 us a message, against 94 to 113 us for the events executor). The
        # test fell further behind the graph each second, and its service responses waited
        # behind the backlog.
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        # A node no executor spins, for the subscriptions a test reads itself (the events
        # executor takes from every subscription of its nodes, whatever their callback group).
        self._unspun = Node('h4_test_polled', namespace='test', context=self.context)
        self._clients: dict[tuple[type, str], Any] = {}
        self._watch: StallWatch | None = None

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

    # --- the machine -----------------------------------------------------------------------
    def watch_machine(self) -> StallWatch:
        """Watch the machine's own stalls from now until the test ends (see :mod:`machine`)."""
        if self._watch is None:
            self._watch = StallWatch(self.log_dir).start()
        return self._watch

    @contextlib.contextmanager
    def unless_the_machine_stalled(self, what: str) -> Iterator[int]:
        """Inside: a failed assertion fails the test, unless the machine stalled since the
        block began long enough to explain it (:meth:`skip_if_the_machine_stalled`, the
        failure and ``what`` in the reason). Yields when the block began (CLOCK_MONOTONIC ns)."""
        since = time.monotonic_ns()
        try:
            yield since
        except AssertionError as err:
            self.skip_if_the_machine_stalled(since, f'{what}: {err}')
            raise

    def skip_if_the_machine_stalled(self, since_ns: int, what: str) -> None:
        """Skip the test when the machine stalled a CPU since ``since_ns`` (CLOCK_MONOTONIC
        ns) long enough to explain ``what`` (a fault before anything was injected): the graph
        then did what its rules say, and this run has nothing left to measure. Otherwise
        return, and the caller fails the test."""
        stall = None if self._watch is None else self._watch.longest(since_ns)
        if stall is not None and stall.seconds >= STALL_S:
            pytest.skip(f'{what}: {stall.describe()}; nothing to measure in this run')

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
        One client per service is kept for the test's lifetime: a client made per call
        would announce new endpoints to every node of the graph each time.
        """
        client = self.client(srv_type, name)
        self.spin_until(client.service_is_ready, timeout, f'service {name} ready')
        try:
            return operator_client.call(
                client,
                request,
                timeout=timeout,
                wait=self._wait_response,
                resend=resend is not None,
                resend_after=operator_client.RESEND_AFTER if resend is None else resend,
            )
        except OperatorError as err:
            raise GraphError(str(err)) from None

    def _wait_response(self, future: Any, seconds: float) -> bool:
        """Spin the test node until ``future`` is done or ``seconds`` passed; return done.

        GraphError when a node of the graph exited meanwhile (waiting longer is pointless).
        """
        end = time.monotonic() + seconds
        self.spin_until(
            lambda: future.done() or time.monotonic() >= end, seconds + 5.0, 'a response'
        )
        return bool(future.done())

    def client(self, srv_type: type, name: str) -> Any:
        """The test node's client of service ``name`` (made at the first use, then kept)."""
        key = (srv_type, name)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, name)
        return self._clients[key]

    def collect(self, msg_type: type, topic: str, qos: int = 100, raw: bool = False) -> list[Any]:
        """Subscribe to ``topic``; return the list that received messages are appended to.

        ``raw``: append the serialized bytes instead (no decoding in the callback, for the
        1 kHz topics; decode later with ``rclpy.serialization.deserialize_message``).
        """
        received: list[Any] = []
        self.node.create_subscription(msg_type, topic, received.append, qos, raw=raw)
        return received

    def polled(self, msg_type: type, topic: str, depth: int) -> Subscription:
        """A reliable subscription of ``depth`` that nothing takes from but the test.

        Its messages wait in the reader's queue until the test takes them with
        ``sub.handle.take_message(sub.msg_type, False)`` (the 1 kHz samples, read after the
        fact, cost the executor nothing).
        """
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        return self._unspun.create_subscription(msg_type, topic, _never_called, qos)

    # --- teardown --------------------------------------------------------------------------
    def stop_all(self) -> list[str]:
        """Stop every process (last started first); return the problems seen."""
        return stop_all(self.processes)

    def close(self) -> None:
        """Stop the machine watch, destroy the test node and shut its context down."""
        if self._watch is not None:
            self._watch.stop()
        self.executor.shutdown()
        self._unspun.destroy_node()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def _never_called(_msg: object) -> None:
    """The callback of a :meth:`Graph.polled` subscription, which no executor runs."""
