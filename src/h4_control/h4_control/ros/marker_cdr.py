"""``visualization_msgs/MarkerArray`` as CDR bytes, written from numpy arrays in one pass.

A MarkerArray of the robot holds some 300 points: as Python message objects they cost
milliseconds to build and as long again to convert when published. :func:`encode_markers`
writes the same bytes as ``rclpy.serialization.serialize_message`` (little-endian CDR with its
4-byte encapsulation header; the test compares them byte for byte) straight from the arrays,
for ``Publisher.publish(bytes)``. Only the fields the h4 markers use carry values; the
texture, UV, text and mesh fields are left empty.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

import numpy as np

__all__ = ["MarkerSpec", "encode_markers"]

_HEADER = b'\x00\x01\x00\x00'  # CDR, little-endian
_EMPTY_STRING = struct.pack('<I', 1) + b'\x00'


class MarkerSpec(NamedTuple):
    """One marker (SI units, base frame), as :func:`encode_markers` writes it.

    Attributes:
        ns: namespace.
        id: id within the namespace.
        type: ``Marker.LINE_LIST``, ``SPHERE`` ... (int).
        action: ``Marker.ADD`` or ``Marker.DELETE``.
        pose: (7,) position x, y, z (m) and orientation quaternion x, y, z, w.
        scale: (3,) scale x, y, z (m).
        color: (4,) r, g, b, a in [0, 1].
        points: (N, 3) points (m).
    """

    ns: str
    id: int
    type: int
    action: int
    pose: tuple[float, ...]
    scale: tuple[float, float, float]
    color: tuple[float, float, float, float]
    points: np.ndarray


def _string(text: str) -> bytes:
    """A CDR string (length with the NUL, the bytes, the NUL), starting 4-aligned."""
    data = text.encode()
    return struct.pack('<I', len(data) + 1) + data + b'\x00'


def _padded(data: bytes) -> bytes:
    """``data`` followed by the padding that brings its length to a multiple of 4."""
    return data + b'\x00' * (-len(data) % 4)


# Everything of a Marker after its points is empty and only 4-aligned: one constant, written
# from a 4-aligned offset (colors, texture_resource, texture, uv_coordinates, text,
# mesh_resource, mesh_file, mesh_use_embedded_materials).
_TAIL = (
    struct.pack('<I', 0)
    + _padded(_EMPTY_STRING)
    + struct.pack('<iI', 0, 0)
    + _padded(_EMPTY_STRING)
    + _padded(_EMPTY_STRING)
    + struct.pack('<II', 0, 0)
    + _padded(_EMPTY_STRING)
    + _padded(_EMPTY_STRING)
    + _padded(_EMPTY_STRING)
    + struct.pack('<I', 0)
    + b'\x00'
)
_ENUMS = struct.Struct('<iii')  # id, type, action
_POSE_SCALE = struct.Struct('<10d')  # pose (position, orientation), scale
_COLOR_LIFE = struct.Struct('<4fiIx')  # color, lifetime (0: forever), frame_locked false
_COUNT = struct.Struct('<I')


def encode_markers(markers: list[MarkerSpec], sec: int, nanosec: int, frame_id: str) -> bytes:
    """The CDR bytes of a MarkerArray of ``markers``, each stamped (sec, nanosec) in frame_id.

    Args:
        markers: the markers, in order.
        sec: stamp, seconds.
        nanosec: stamp, nanoseconds.
        frame_id: the frame of every marker.

    Returns:
        The serialized message, as ``serialize_message`` lays it out.
    """
    buf = bytearray(_HEADER)
    buf += _COUNT.pack(len(markers))
    header = _padded(struct.pack('<iI', sec, nanosec) + _string(frame_id))
    names: dict[str, bytes] = {}
    for m in markers:
        buf += b'\x00' * (-len(buf) % 4)  # the offset from the data: len(buf) - 4
        ns = names.get(m.ns)
        if ns is None:
            ns = names[m.ns] = _padded(_string(m.ns))
        buf += header
        buf += ns
        buf += _ENUMS.pack(m.id, m.type, m.action)
        buf += b'\x00' * (-(len(buf) - 4) % 8)
        buf += _POSE_SCALE.pack(*m.pose, *m.scale)
        buf += _COLOR_LIFE.pack(*m.color, 0, 0)
        buf += b'\x00' * (-len(buf) % 4)
        points = np.ascontiguousarray(m.points, dtype='<f8').reshape(-1, 3)
        buf += _COUNT.pack(len(points))
        if len(points):
            buf += b'\x00' * (-(len(buf) - 4) % 8)
            buf += points.tobytes()
        buf += _TAIL
    return bytes(buf)
