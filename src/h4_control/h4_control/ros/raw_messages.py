"""Messages serialized once, whose stamp and floats a real-time cycle patches in place.

:class:`RawMessage` holds rclpy's serialization of a message; :func:`joint_state_message`
and :func:`pose_message` are the controller's ``/joint_states`` and ``/h4/nacelle_pose``
templates. See ``doc/controller.md`` (The node).
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING, Any

from geometry_msgs.msg import PoseStamped
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from h4_control.ros import names

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

__all__ = ["RawMessage", "find_once", "joint_state_message", "pose_message"]

_NS = 1_000_000_000
_STAMP = struct.Struct('<iI')
_SENTINEL_STAMP = (0x1A2B3C4D, 0x3E5F6172)


class RawMessage:
    """A message serialized once, of which a cycle patches the stamp and some float64 fields.

    The template is rclpy's own serialization of ``msg`` with sentinel values in the stamp
    and in the float64 fields named by ``floats`` (each a run of consecutive doubles); their
    byte offsets are found in it, so the layout is the middleware's, not re-derived here.
    :meth:`encode` writes new values at those offsets and returns the bytes to publish
    (``Publisher.publish`` takes serialized bytes as they are).

    Args:
        msg: the message, its constant fields set (names, frame id, sequence lengths).
        stamp: the message's ``builtin_interfaces/Time`` field.
        floats: ``(setter, count)`` per float64 run: ``setter(values)`` puts ``count``
            floats into the message.

    Raises:
        RuntimeError: a sentinel is not found exactly once in the serialized bytes.
    """

    def __init__(
        self, msg: Any, stamp: Any, floats: Sequence[tuple[Callable[[list[float]], None], int]]
    ) -> None:
        stamp.sec, stamp.nanosec = _SENTINEL_STAMP
        runs = []
        base = 1.0e-300
        for setter, count in floats:
            values = [-base * (1.0 + 0.125 * i) for i in range(count)]
            base *= 7.0
            setter(values)
            runs.append((values, count))
        data = serialize_message(msg)
        self._stamp_at = find_once(data, _STAMP.pack(*_SENTINEL_STAMP))
        self._runs = [
            (find_once(data, struct.pack(f'<{n}d', *values)), struct.Struct(f'<{n}d'))
            for values, n in runs
        ]
        self._buffer = bytearray(data)

    def encode(self, stamp_ns: int, *values: Sequence[float]) -> bytes:
        """The message's bytes with this stamp (ns) and these float runs (in order)."""
        buf = self._buffer
        _STAMP.pack_into(buf, self._stamp_at, *divmod(stamp_ns, _NS))
        for (offset, run), v in zip(self._runs, values, strict=True):
            run.pack_into(buf, offset, *v)
        return bytes(buf)


def find_once(data: bytes, pattern: bytes) -> int:
    """The offset of ``pattern`` in ``data`` (RuntimeError unless it occurs exactly once)."""
    at = data.find(pattern)
    if at < 0 or data.find(pattern, at + 1) >= 0:
        msg = f'template field not found exactly once in the serialized message ({pattern!r})'
        raise RuntimeError(msg)
    return at


def joint_state_message() -> RawMessage:
    """``/joint_states``: names, position (rad), velocity (rad/s), effort (commanded N m)."""
    msg = JointState(name=list(names.JOINT_NAMES))

    def position(v: list[float]) -> None:
        msg.position = v

    def velocity(v: list[float]) -> None:
        msg.velocity = v

    def effort(v: list[float]) -> None:
        msg.effort = v

    return RawMessage(msg, msg.header.stamp, ((position, 4), (velocity, 4), (effort, 4)))


def pose_message() -> RawMessage:
    """``/h4/nacelle_pose`` in ``h4_base``: position (m), orientation about z (quaternion)."""
    msg = PoseStamped()
    msg.header.frame_id = 'h4_base'
    pose = msg.pose

    def position(v: list[float]) -> None:
        pose.position.x, pose.position.y, pose.position.z = v

    def rotation(v: list[float]) -> None:
        pose.orientation.z, pose.orientation.w = v

    return RawMessage(msg, msg.header.stamp, ((position, 3), (rotation, 2)))
