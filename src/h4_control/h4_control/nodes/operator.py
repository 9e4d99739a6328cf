"""The operator node: the paper's GUI process, as a ROS client of the controller's services.

``ros2 run h4_control operator`` starts ``/h4/operator`` with an interactive shell::

    h4> enable
    h4> typical
    h4> move 25 75 -500 20 --duration 0.15
    h4> state

The same commands work one at a time from the shell as ``h4 <command>`` (see
:mod:`h4_control.cli`). The services replace the paper's mailbox: a command sends an order
(``/h4/move``, ``/h4/stop``, ``/h4/enable``), waits for the response and prints it; ``state``
queries data (``/h4/get_state``). Units on the command line are mm and deg unless ``--si``.
"""

from __future__ import annotations

import math
import os
import shlex
import sys
import time
from typing import TYPE_CHECKING, Any

import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from h4_control import names
from h4_control.operator_commands import CommandError, MoveOrder, build_parser, move_orders
from h4_interfaces.msg import ControllerState
from h4_interfaces.srv import GetState, Move

if TYPE_CHECKING:
    import argparse
    from collections.abc import Sequence

    from rclpy.context import Context

MODE_NAMES = {
    ControllerState.MODE_DISABLED: 'DISABLED',
    ControllerState.MODE_IDLE: 'IDLE',
    ControllerState.MODE_MOVING: 'MOVING',
    ControllerState.MODE_HOLDING: 'HOLDING',
    ControllerState.MODE_FAULT: 'FAULT',
}


class OperatorError(RuntimeError):
    """The controller could not be reached, or refused an order; the message says which."""


class Operator(Node):
    """Client of the controller's services (the mailbox's "send an order, wait, reply")."""

    def __init__(self, timeout: float = 5.0, context: Context | None = None) -> None:
        super().__init__(names.OPERATOR_NODE, namespace=names.NAMESPACE, context=context)
        self.timeout = timeout  # s, for discovery and for each response
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self)
        self._move = self.create_client(Move, names.MOVE)
        self._stop = self.create_client(Trigger, names.STOP)
        self._enable = self.create_client(SetBool, names.ENABLE)
        self._get_state = self.create_client(GetState, names.GET_STATE)

    def _call(self, client: Any, request: Any) -> Any:
        if not client.wait_for_service(timeout_sec=self.timeout):
            msg = (
                f'service {client.srv_name} not available after {self.timeout:g} s: is the'
                f' controller running on ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}?'
            )
            raise OperatorError(msg)
        future = client.call_async(request)
        self._executor.spin_until_future_complete(future, timeout_sec=self.timeout)
        if not future.done():
            msg = f'no response from {client.srv_name} within {self.timeout:g} s'
            raise OperatorError(msg)
        return future.result()

    def enable(self, on: bool) -> str:
        """Enable (True) or disable the controller; return its message."""
        response = self._call(self._enable, SetBool.Request(data=on))
        if not response.success:
            raise OperatorError(response.message)
        return response.message

    def stop(self) -> str:
        """Stop the current move (decelerate to rest); return the controller's message."""
        response = self._call(self._stop, Trigger.Request())
        if not response.success:
            raise OperatorError(response.message)
        return response.message

    def move(self, order: MoveOrder) -> Move.Response:
        """Send a Move order; return the accepted response (OperatorError when refused)."""
        request = Move.Request(target=list(order.target), space=order.space,
                               duration=order.duration)
        response = self._call(self._move, request)
        if not response.accepted:
            raise OperatorError(f'move refused: {response.message}')
        return response

    def state(self) -> GetState.Response:
        """Query the controller's state, faults and loop statistics."""
        return self._call(self._get_state, GetState.Request())

    def wait_until_settled(self, timeout: float) -> GetState.Response:
        """Poll the state until the controller is no longer MOVING (OperatorError on timeout)."""
        deadline = time.monotonic() + timeout
        while True:
            response = self.state()
            if response.state.mode != ControllerState.MODE_MOVING:
                return response
            if time.monotonic() > deadline:
                msg = f'still moving after {timeout:g} s'
                raise OperatorError(msg)
            time.sleep(0.05)


def format_state(response: GetState.Response, si: bool = False) -> str:
    """Render a GetState response for people (mm and deg unless ``si``)."""
    s = response.state
    lin, ang, lu, au = (1.0, 1.0, 'm', 'rad') if si else (1000.0, 180.0 / math.pi, 'mm', 'deg')
    x = [s.x[0] * lin, s.x[1] * lin, s.x[2] * lin, s.x[3] * ang]
    q = [v * ang for v in s.q]
    stats = response.loop_stats
    lines = [
        f'mode      {MODE_NAMES.get(s.mode, s.mode)}   cycle {s.cycle}',
        f'pose      x {x[0]:.3f} {lu}  y {x[1]:.3f} {lu}  z {x[2]:.3f} {lu}'
        f'  theta {x[3]:.3f} {au} (tool {4 * x[3]:.3f} {au})',
        'joints    ' + '  '.join(f'q{i + 1} {v:.4f} {au}' for i, v in enumerate(q)),
        'voltage   ' + '  '.join(f'{v:+.3f}' for v in s.voltage) + ' V',
        f'loop      {stats.cycles} cycles, {stats.overruns} overruns, lateness p99'
        f' {stats.lateness_p99 * 1e6:.1f} us, compute p99 {stats.compute_p99 * 1e6:.1f} us',
        'faults    ' + ('; '.join(response.faults) if response.faults else 'none'),
    ]
    return '\n'.join(lines)


def format_move(response: Move.Response) -> str:
    """Render an accepted Move response."""
    return (
        f'accepted: {response.duration * 1000:.1f} ms, peak speed {response.peak_speed:.3f} m/s,'
        f' peak acceleration {response.peak_acceleration:.2f} m/s^2'
        f' ({response.peak_acceleration / 9.80665:.2f} g)'
    )


def execute(operator: Operator, args: argparse.Namespace) -> str:
    """Carry out one parsed operator command; return what to print."""
    if args.command in ('enable', 'disable'):
        return operator.enable(args.command == 'enable')
    if args.command == 'stop':
        return operator.stop()
    if args.command == 'state':
        return format_state(operator.state(), si=args.si)
    if args.command == 'wait':
        return format_state(operator.wait_until_settled(args.timeout))
    out = []
    orders = move_orders(args)
    for k, order in enumerate(orders):
        if k:  # a sequence (typical): each move starts once the previous one has ended
            operator.wait_until_settled(30.0)
        out.append(format_move(operator.move(order)))
    return '\n'.join(out)


def shell(operator: Operator, stream: Any = sys.stdin) -> int:
    """Read commands from ``stream`` until EOF or ``quit``; return the exit status."""
    parser = build_parser(prog='', exit_on_error=False)
    interactive = stream.isatty()
    while True:
        if interactive:
            print('h4> ', end='', flush=True)
        line = stream.readline()
        if not line or line.strip() in ('quit', 'exit'):
            return 0
        if not line.strip() or line.lstrip().startswith('#'):
            continue
        if line.strip() in ('help', '?'):
            print(parser.format_help())
            continue
        try:
            print(execute(operator, parser.parse_args(shlex.split(line))), flush=True)
        except (CommandError, OperatorError) as err:
            print(f'error: {err}', flush=True)


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_control operator`` (the interactive shell)."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    rclpy.init(args=list(args) if args is not None else sys.argv)
    operator = Operator()
    try:
        return shell(operator)
    except KeyboardInterrupt:
        return 0
    finally:
        operator.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    raise SystemExit(main())
