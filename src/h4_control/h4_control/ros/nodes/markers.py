"""The markers node: the robot drawn on ``/h4/robot_markers`` for RViz, Foxglove and the bags.

``ros2 run h4_control markers`` starts ``/h4/markers``, which publishes a
``visualization_msgs/MarkerArray`` (frame ``h4_base``, metres, z up) ``rate`` times a second
(30 Hz): the robot from the measured q, the desired pose as a faint ghost, the workspace cube
and the path of the current move (:mod:`h4_control.ros.robot_markers`). Each array carries
the stamp of the ``/h4/state`` sample it draws.

It stays off the real-time path: it reads ``/h4/state_100hz`` (every 10th ``/h4/state``
message, the same bytes), so the controller's loop delivers to it 100 times a second, not
1000; the samples are never dispatched to an executor callback: a thread of its own takes
the newest one from a keep-last-1 subscription at each frame
(:func:`~h4_control.ros.nodes.polled.take_latest`) and drops the rest. No new sample (the
controller gone, or a lockstep graph at rest): nothing is published.
"""

from __future__ import annotations

import threading
import time
from typing import TYPE_CHECKING

from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from h4_control.model.robot_params import default_robot_file
from h4_control.ros import names
from h4_control.ros.nodes.parameters import declare
from h4_control.ros.nodes.polled import PolledGroup, never_called, take_latest
from h4_control.ros.nodes.runner import run_node
from h4_control.ros.robot_markers import BASE_FRAME, RobotMarkers
from h4_control.validation import ParameterSpec
from h4_interfaces.msg import ControllerState
from h4_kinematics import H4Geometry, H4Kinematics

if TYPE_CHECKING:
    from collections.abc import Sequence

PARAMETERS = (
    ParameterSpec('rate', 30.0, 'marker arrays published per second (Hz)', 1.0, 100.0, True),
    ParameterSpec('frame_id', BASE_FRAME, 'frame of every marker', read_only=True),
    ParameterSpec(
        'robot_file', '', 'robot design YAML (empty = the installed config/h4.yaml)', read_only=True
    ),
)

STATE_QOS = QoSProfile(
    depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT
)
"""The newest state only: the reader keeps one sample, :func:`take_latest` takes it."""


class Markers(Node):
    """Publishes the robot's markers from the newest /h4/state_100hz, off the real-time path."""

    def __init__(self) -> None:
        super().__init__(names.MARKERS_NODE, namespace=names.NAMESPACE)
        p = declare(self, PARAMETERS)
        self.rate = float(p['rate'])
        path = str(p['robot_file']) or default_robot_file()
        kin = H4Kinematics(H4Geometry.from_yaml(path))
        self._builder = RobotMarkers(kin, str(p['frame_id']))
        self._pub = self.create_publisher(MarkerArray, names.ROBOT_MARKERS, 10)
        self._sub = self.create_subscription(
            ControllerState,
            names.absolute(names.STATE_100HZ),
            never_called,
            STATE_QOS,
            callback_group=PolledGroup(),
        )
        self.published = 0
        self._closing = threading.Event()
        self._thread = threading.Thread(target=self._loop, name='markers', daemon=True)
        self._thread.start()
        self.get_logger().info(
            f'publishing {self._pub.topic_name} at {self.rate:g} Hz from'
            f' {names.absolute(names.STATE_100HZ)}, frame {self._builder.frame_id}'
        )

    def _loop(self) -> None:
        period = 1.0 / self.rate
        next_at = time.monotonic()
        while not self._closing.is_set():
            try:
                self._frame()
            except Exception as err:  # keep drawing; say what went wrong
                if not self.context.ok():
                    return
                self.get_logger().error(
                    f'markers: {type(err).__name__}: {err}', throttle_duration_sec=5.0
                )
            next_at += period
            delay = next_at - time.monotonic()
            if delay < -period:  # fell behind (a stall): no burst to catch up
                next_at = time.monotonic()
                delay = 0.0
            self._closing.wait(max(delay, 0.0))

    def _frame(self) -> None:
        taken = take_latest(self._sub)
        if taken is None or not self._builder.drawable(taken[0]):
            return  # no new sample, or none measured yet: nothing to draw
        failures = self._builder.forward_failures
        self._pub.publish(self._builder.encode(taken[0]))  # CDR bytes: no message objects
        self.published += 1
        if self._builder.forward_failures != failures:
            self.get_logger().warning(
                'forward model of the measured q failed: the nacelle drawn at the controller\'s x',
                throttle_duration_sec=5.0,
            )

    def close(self) -> None:
        """Stop the frame thread (called by the runner before destruction)."""
        self._closing.set()
        self._thread.join(timeout=2.0)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control markers``."""
    return run_node(Markers, args)


if __name__ == '__main__':
    raise SystemExit(main())
