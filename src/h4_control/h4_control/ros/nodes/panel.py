"""The panel node: the paper's GUI process as a local web page on the live graph.

``ros2 run h4_control panel`` (or ``h4 panel``) starts ``/h4/panel`` (:class:`Panel`) and
serves a page on http://127.0.0.1:8044 (parameters ``port`` and ``address``) that shows the
state, plots the tracking errors and gives the orders, through the same ROS API as the ``h4``
command line; the 1 kHz ``/h4/state`` is polled by the frame thread, never dispatched by the
executor. The parts the node wires together are in :mod:`h4_control.operator.panel`. More:
``doc/operator.md`` (The panel node).
"""

from __future__ import annotations

import math
import threading
import time
from typing import TYPE_CHECKING, Any

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from h4_control.model.robot_params import default_robot_file
from h4_control.operator.formatting import loop_stats_record
from h4_control.operator.panel.actions import PanelActions
from h4_control.operator.panel.client import CALL_TIMEOUT, PanelClient
from h4_control.operator.panel.frames import STATE_VIEW, PanelFrames
from h4_control.operator.panel.refresh import PanelRefresh
from h4_control.operator.panel.server import PanelServer
from h4_control.operator.panel.settings import PARAMETERS, validate
from h4_control.ros import names
from h4_control.ros.nodes.parameters import declare
from h4_control.ros.nodes.polled import PolledGroup, never_called
from h4_control.ros.nodes.runner import run_node
from h4_interfaces.msg import ControllerState, LoopStats
from h4_interfaces.srv import GetState
from h4_kinematics import H4Geometry

if TYPE_CHECKING:
    from collections.abc import Sequence

PANEL_NODE = 'panel'


class Panel(Node):
    """The GUI node: a view of the graph and the controller's orders, served as a web page.

    It is the backend of the page's server
    (:class:`~h4_control.operator.panel.server.PanelBackend`): the frames come from
    :class:`~h4_control.operator.panel.frames.PanelFrames`, the orders go to
    :class:`~h4_control.operator.panel.actions.PanelActions`.
    """

    def __init__(self) -> None:
        super().__init__(PANEL_NODE, namespace=names.NAMESPACE)
        p = declare(self, PARAMETERS, validate=validate)
        self.rate = float(p['rate'])
        self.source = str(p['state_source'])
        # Shared with the HTTP threads (each value replaced whole, read without a lock).
        self._frames = PanelFrames(
            H4Geometry.from_yaml(default_robot_file()),
            rate=self.rate,
            source=self.source,
            window=float(p['window']),
            timeout=float(p['controller_timeout']),
            query_every=float(p['fault_query_period']),
        )
        self._client = PanelClient(self)
        self._actions = PanelActions(self._client, self._frames)
        self._refresh = PanelRefresh(self._client, self._frames)

        self._state_sub = None
        if self.source == 'polled':
            qos = QoSProfile(
                depth=max(100, round(2000 / self.rate)),
                history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.BEST_EFFORT,
            )
            self._state_sub = self.create_subscription(
                ControllerState,
                names.absolute(names.STATE),
                never_called,
                qos,
                callback_group=PolledGroup(),
            )
        self.create_subscription(LoopStats, names.absolute(names.LOOP_STATS), self._stats_cb, 10)

        self._query: Any = None  # the pending get_state future
        self._query_sent = -math.inf
        self._closing = threading.Event()
        self._worker = threading.Thread(target=self._worker_loop, name='panel-worker', daemon=True)
        # The frames are made by a thread of their own, not an rclpy timer: the executor
        # then wakes only for the responses and the 1 Hz topic (a timer callback in the
        # multi-threaded executor keeps its spinning thread busy while the callback runs).
        self._framer = threading.Thread(target=self._frame_loop, name='panel-frames', daemon=True)
        try:
            self._server = self.make_server(str(p['address']), int(p['port']))
        except OSError as err:
            msg = f'cannot serve the panel on {p["address"]}:{p["port"]}: {err.strerror or err}'
            raise ValueError(msg) from None
        self._server.start()
        self._worker.start()
        self._framer.start()
        where = '' if self._server.loopback_only else ' (open to the network: on purpose?)'
        self.get_logger().info(
            f'panel on {self._server.url}{where}; state from /h4/state ({self.source}),'
            f' {self.rate:g} frames/s'
        )

    def make_server(self, address: str, port: int) -> PanelServer:
        """The web server of the page (a benchmark may put another one in its place)."""
        return PanelServer(address, port, self, log=self.get_logger().error)

    @property
    def url(self) -> str:
        """The page's address."""
        return self._server.url

    # --- the frames (a thread of their own) -----------------------------------------------
    def _frame_loop(self) -> None:
        period = 1.0 / self.rate
        next_at = time.monotonic()
        while not self._closing.is_set():
            try:
                self._make_frame()
            except Exception as err:  # keep the page alive; say what went wrong
                if not self.context.ok():
                    return
                self.get_logger().error(
                    f'panel frame: {type(err).__name__}: {err}', throttle_duration_sec=5.0
                )
            next_at += period
            delay = next_at - time.monotonic()
            if delay < -period:  # fell behind (a stall): do not catch up in a burst
                next_at = time.monotonic()
                delay = 0.0
            self._closing.wait(max(delay, 0.0))

    def _make_frame(self) -> None:
        now = time.monotonic()
        get_state = self._client.get_state
        if self._state_sub is not None:
            self._take_states(now)
        if self._query is not None and now - self._query_sent > CALL_TIMEOUT:
            get_state.remove_pending_request(self._query)  # lost, or its server gone
            self._query = None
        if self._query is None and self._frames.query_due(now, self._query_sent):
            self._send_query(now)
        enable_ready = self._client.enable_client.service_is_ready
        self._frames.publish(now, enable_ready, get_state.service_is_ready)

    def _take_states(self, now: float) -> None:
        """Take every /h4/state sample that arrived since the last frame, without waiting.

        The samples are taken raw and read together (:meth:`PanelFrames.take`, a numpy view
        of their bytes: no message object per sample, where one costs tens of µs).
        """
        sub = self._state_sub
        assert sub is not None
        raws = []
        with sub.handle:
            while True:
                taken = sub.handle.take_message(sub.msg_type, True)
                if taken is None:
                    break
                if len(taken[0]) == STATE_VIEW.itemsize:
                    raws.append(taken[0])
        self._frames.take(raws, now)

    def _send_query(self, now: float) -> None:
        if not self._client.get_state.service_is_ready():
            return
        self._query_sent = now
        self._query = self._client.get_state.call_async(GetState.Request())
        self._query.add_done_callback(self._query_done)

    def _query_done(self, future: Any) -> None:
        self._query = None
        response = future.result()
        if response is not None:
            self._frames.answered(response, time.monotonic())

    def _stats_cb(self, msg: LoopStats) -> None:
        self._frames.loop_stats = loop_stats_record(msg)

    # --- the slow work (a thread of its own: it waits on responses) ------------------------
    def _worker_loop(self) -> None:
        while not self._closing.wait(0.5):
            try:
                self._refresh.step()
            except Exception as err:  # never let the page lose its updates over one failure
                if not self.context.ok():
                    return  # shutting down
                self.get_logger().warning(
                    f'panel refresh: {type(err).__name__}: {err}', throttle_duration_sec=5.0
                )

    # --- the server's backend (HTTP threads) -----------------------------------------------
    def wait_tick(self, last: int, timeout: float) -> int:
        """Block until a frame newer than ``last`` was made, or ``timeout`` (s) passed."""
        return self._frames.wait_tick(last, timeout)

    def frame(self, cursor: int, params_version: int) -> dict[str, Any]:
        """The newest frame, with the plot rows after ``cursor`` and changed parameters."""
        return self._frames.frame(cursor, params_version)

    def act(self, action: str, body: dict[str, Any]) -> dict[str, Any]:
        """Carry out one order of the page (KeyError: no such order)."""
        return self._actions.act(action, body)

    def close(self) -> None:
        """Stop the web server and the worker (called by the runner before destruction)."""
        self._closing.set()
        self._server.close()
        self._frames.wake()  # wake the event streams: they see the server closing
        self._worker.join(timeout=2.0)
        self._framer.join(timeout=2.0)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control panel``."""
    return run_node(Panel, args)


if __name__ == '__main__':
    raise SystemExit(main())
