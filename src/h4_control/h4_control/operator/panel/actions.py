"""The orders of the panel's page: checked, carried out through the node, answered as data.

:meth:`PanelActions.act` takes the body of a ``POST /api/<action>`` (``enable``, ``stop``,
``pause``, ``resume``, ``move``, ``typical``, ``cycle``, ``param``, ``record``), checks it
(:func:`move_order`, :func:`cycle_count`, ...) and has the node carry it out through its
clients (:class:`PanelCalls`); each answer is ``{'ok': bool, 'message': str, ...}``, a
refusal worded as the controller gave it. More: ``doc/operator.md`` (The panel node).
"""

from __future__ import annotations

import argparse
import math
import threading
from typing import TYPE_CHECKING, Any, Protocol

from h4_control.control.cycle import standard_cycle
from h4_control.errors import CommandError, OperatorError
from h4_control.operator.commands import (
    SPACE_CARTESIAN,
    SPACE_JOINT,
    MoveOrder,
    cartesian_to_si,
    check_duration,
    check_finite,
    coerce_value,
    joints_to_si,
    move_orders,
)
from h4_control.operator.formatting import format_move
from h4_control.operator.program_client import program_goal
from h4_control.ros import names

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.operator.commands import ParamValue
    from h4_control.operator.panel.frames import PanelFrames

__all__ = ["PanelActions", "PanelCalls", "cycle_count", "move_order"]

CONTROLLER = names.absolute(names.CONTROLLER_NODE)


class PanelCalls(Protocol):
    """What the page needs of the panel node: its calls to the controller and the recorder.

    Each raises OperatorError when the service is not there or does not answer in time.
    """

    def enable(self, on: bool) -> Any:
        """Call /h4/enable; return the response (``success``, ``message``)."""
        ...

    def trigger(self, service: str) -> Any:
        """Call the controller's Trigger service ``service`` (stop, pause, resume)."""
        ...

    def move(self, order: MoveOrder) -> Any:
        """Send ``order`` to /h4/move; return the Move response."""
        ...

    def wait_until_settled(self, timeout: float) -> object:
        """Query the state until the controller is at rest, ``timeout`` (s) at most."""
        ...

    def runtime_parameters(self) -> list[tuple[str, str]]:
        """The controller's parameters that may change while it runs: name, description."""
        ...

    def parameter_values(self, names_: Sequence[str]) -> list[tuple[ParamValue | None, str | None]]:
        """The controller's values of ``names_`` and their types (None, None: no such one)."""
        ...

    def set_parameter(self, name: str, value: ParamValue) -> Any:
        """Set one controller parameter; return its ``SetParametersResult``."""
        ...

    def recording_unavailable(self) -> str | None:
        """Why the recorder cannot be started or stopped from here, or None."""
        ...

    def record(self, action: str, name: str) -> Any:
        """Call the recorder's service ``action`` (start: a new bag ``name``)."""
        ...

    def program_ready(self) -> bool:
        """Whether the controller's /h4/run_program action is there."""
        ...

    def run_program(self, goal: Any, timeout: float) -> Any:
        """Send a RunProgram goal; return its result, ended within ``timeout`` (s)."""
        ...


def move_order(body: dict[str, Any]) -> MoveOrder:
    """The order of a ``move`` body: ``target`` (mm, deg), ``space``, ``duration``, ...

    ``max_speed`` is m/s at the nacelle for a Cartesian move, deg/s per joint for a joint
    move (0: the motors' limits only).

    Raises:
        CommandError: not four finite numbers in a known space, or a bad duration or speed.
    """
    space = body.get('space', 'cartesian')
    try:
        values = [float(v) for v in body.get('target', [])]
        duration = float(body.get('duration', 0.0) or 0.0)
        max_speed = float(body.get('max_speed', 0.0) or 0.0)
    except (TypeError, ValueError):
        msg = f'target and duration must be numbers, got {body!r}'
        raise CommandError(msg) from None
    if len(values) != 4 or space not in ('cartesian', 'joint'):
        msg = f"a move is 4 values in space 'cartesian' or 'joint', got {body!r}"
        raise CommandError(msg)
    check_finite(values, 'target values')
    check_duration(duration)
    if not (math.isfinite(max_speed) and max_speed >= 0.0):
        msg = f'max speed must be >= 0 (0 = the motors\' limits only), got {max_speed}'
        raise CommandError(msg)
    if space == 'cartesian':  # m/s at the nacelle
        target = cartesian_to_si(values, si=False)
        return MoveOrder(target, SPACE_CARTESIAN, duration, max_speed)
    target = joints_to_si(values, si=False)  # deg/s per joint
    return MoveOrder(target, SPACE_JOINT, duration, math.radians(max_speed))


def cycle_count(body: dict[str, Any]) -> int:
    """The runs of a ``cycle`` body (``count``, 1..1000; CommandError otherwise)."""
    try:
        count = int(body.get('count', 1))
    except (TypeError, ValueError):
        count = -1
    if not 1 <= count <= 1000:
        msg = f'a cycle count is a whole number in 1..1000, got {body.get("count")!r}'
        raise CommandError(msg)
    return count


class PanelActions:
    """The page's orders, carried out through ``calls`` (the node), noted in ``frames``."""

    def __init__(self, calls: PanelCalls, frames: PanelFrames) -> None:
        self._calls = calls
        self._frames = frames
        self._busy = threading.Lock()  # one typical move at a time

    def act(self, action: str, body: dict[str, Any]) -> dict[str, Any]:
        """Carry out one order of the page (KeyError: no such order)."""
        handler = {
            'enable': self._enable,
            'stop': self._stop,
            'pause': self._pause,
            'resume': self._resume,
            'move': self._move,
            'typical': self._typical,
            'cycle': self._cycle,
            'param': self._param,
            'record': self._record,
        }[action]
        try:
            return handler(body)
        except (OperatorError, CommandError) as err:
            return {'ok': False, 'message': str(err)}

    def _enable(self, body: dict[str, Any]) -> dict[str, Any]:
        response = self._calls.enable(bool(body.get('on', True)))
        return {'ok': bool(response.success), 'message': response.message}

    def _trigger(self, service: str) -> dict[str, Any]:
        response = self._calls.trigger(service)
        return {'ok': bool(response.success), 'message': response.message}

    def _stop(self, _body: dict[str, Any]) -> dict[str, Any]:
        return self._trigger(names.STOP)

    def _pause(self, _body: dict[str, Any]) -> dict[str, Any]:
        return self._trigger(names.PAUSE)

    def _resume(self, _body: dict[str, Any]) -> dict[str, Any]:
        return self._trigger(names.RESUME)

    def _send_move(self, order: MoveOrder) -> dict[str, Any]:
        response = self._calls.move(order)
        if response.accepted and order.space == SPACE_CARTESIAN:
            self._frames.target = list(order.target)
        if not response.accepted:
            return {
                'ok': False,
                'message': f'move refused: {response.message}',
                'refusal': response.message,
            }
        return {
            'ok': True,
            'message': format_move(response),
            'duration': response.duration,
            'peak_speed': response.peak_speed,
            'peak_acceleration': response.peak_acceleration,
        }

    def _move(self, body: dict[str, Any]) -> dict[str, Any]:
        return self._send_move(move_order(body))

    def _typical(self, _body: dict[str, Any]) -> dict[str, Any]:
        if not self._busy.acquire(blocking=False):
            return {'ok': False, 'message': 'a typical move is already under way'}
        try:
            first, second = move_orders(argparse.Namespace(command='typical', duration=0.0))
            to_start = self._send_move(first)
            if not to_start['ok']:
                return to_start
            self._calls.wait_until_settled(30.0)
            typical = self._send_move(second)
            typical['message'] = f'to the start: {to_start["message"]}\n{typical["message"]}'
            return typical
        finally:
            self._busy.release()

    def _cycle(self, body: dict[str, Any]) -> dict[str, Any]:
        """The standard pick-and-place cycle ``count`` times (the /h4/run_program action)."""
        count = cycle_count(body)
        if not self._calls.program_ready():
            msg = f'action {names.absolute(names.RUN_PROGRAM)} not available: is {CONTROLLER} up?'
            raise OperatorError(msg)
        goal = program_goal(standard_cycle(self._frames.geometry))
        goal.loop = count
        result = self._calls.run_program(goal, 30.0 + 2.0 * count)
        return {
            'ok': bool(result.success),
            'message': result.message,
            'cycle_time': float(result.cycle_time_mean),
            'cycles': int(result.cycles),
        }

    def _param(self, body: dict[str, Any]) -> dict[str, Any]:
        name = str(body.get('name', ''))
        text = str(body.get('value', '')).strip()
        if not name or not text:
            msg = f'a parameter change needs a name and a value, got {body!r}'
            raise CommandError(msg)
        ((_current, kind),) = self._calls.parameter_values([name])
        value = coerce_value(text, kind)
        result = self._calls.set_parameter(name, value)
        self._frames.params_at = -math.inf  # read them again at the next refresh
        if not result.successful:
            return {'ok': False, 'message': result.reason, 'refusal': result.reason}
        return {'ok': True, 'message': f'set {name} = {value!r}'}

    def _record(self, body: dict[str, Any]) -> dict[str, Any]:
        action = body.get('action')
        if action not in ('start', 'stop'):
            msg = f"record takes action 'start' or 'stop', got {action!r}"
            raise CommandError(msg)
        reason = self._calls.recording_unavailable()
        if reason is not None:
            return {'ok': False, 'message': reason}
        response = self._calls.record(action, str(body.get('name') or ''))
        return {'ok': bool(response.success), 'message': response.message}
