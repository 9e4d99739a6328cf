"""A minimal h4 node for checking the graph: publishes EncoderCounts and serves GetState.

``ros2 run h4_control heartbeat`` starts ``/h4/heartbeat``, which publishes an
``h4_interfaces/msg/EncoderCounts`` on ``/h4/heartbeat/encoders`` (all counts zero, ``seq``
counting up) at ``rate`` Hz and answers ``/h4/heartbeat/get_state`` with the number of samples
sent so far as ``state.cycle``. It moves nothing; it shows that the interfaces, the DDS
transport and the discovery settings of a machine work.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node

from h4_control.ros import names
from h4_control.ros.nodes.runner import run_node
from h4_interfaces.msg import ControllerState, EncoderCounts
from h4_interfaces.srv import GetState

if TYPE_CHECKING:
    from collections.abc import Sequence


class Heartbeat(Node):
    """Publishes a zero encoder sample at a fixed rate and serves the sample count."""

    def __init__(self) -> None:
        super().__init__(names.HEARTBEAT_NODE, namespace=names.NAMESPACE)
        rate = self.declare_parameter(
            'rate',
            10.0,
            ParameterDescriptor(
                description='publish rate (Hz)',
                floating_point_range=[FloatingPointRange(from_value=0.1, to_value=1000.0)],
            ),
        ).value
        self._seq = 0
        self._pub = self.create_publisher(EncoderCounts, '~/encoders', 10)
        self._srv = self.create_service(GetState, '~/get_state', self._get_state_cb)
        self._timer = self.create_timer(1.0 / rate, self._timer_cb)
        self.get_logger().info(f'publishing {self._pub.topic_name} at {rate:g} Hz')

    def _timer_cb(self) -> None:
        msg = EncoderCounts()
        msg.stamp = self.get_clock().now().to_msg()
        msg.seq = self._seq
        self._pub.publish(msg)
        self._seq += 1

    def _get_state_cb(
        self, _request: GetState.Request, response: GetState.Response
    ) -> GetState.Response:
        response.state.stamp = self.get_clock().now().to_msg()
        response.state.cycle = self._seq
        response.state.mode = ControllerState.MODE_DISABLED
        return response


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control heartbeat``."""
    return run_node(Heartbeat, args)


if __name__ == '__main__':
    raise SystemExit(main())
