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


class _Writer:
    """CDR output: alignment counted from the end of the encapsulation header."""

    def __init__(self) -> None:
        self.buf = bytearray(_HEADER)

    def align(self, n: int) -> None:
        pad = -(len(self.buf) - 4) % n
        if pad:
            self.buf += b'\x00' * pad

    def pack(self, fmt: str, *values: object, alignment: int) -> None:
        self.align(alignment)
        self.buf += struct.pack(fmt, *values)

    def string(self, text: str) -> None:
        if not text:
            self.align(4)
            self.buf += _EMPTY_STRING
            return
        data = text.encode()
        self.pack('<I', len(data) + 1, alignment=4)
        self.buf += data + b'\x00'


def encode_markers(markers: list[MarkerSpec], sec: int, nanosec: int, frame_id: str) -> bytes:
    """The CDR bytes of a MarkerArray of ``markers``, each stamped (sec, nanosec) in frame_id.

    Args:
        markers: the markers, in order.
        sec: stamp, seconds.
        nanosec: stamp, nanoseconds.
        frame_id: the frame of every marker.

    Returns:
        The serialized message, as ``serialize_message`` gives it.
    """
    w = _Writer()
    w.pack('<I', len(markers), alignment=4)
    for m in markers:
        w.pack('<iI', sec, nanosec, alignment=4)  # header.stamp
        w.string(frame_id)
        w.string(m.ns)
        w.pack('<iii', m.id, m.type, m.action, alignment=4)
        w.pack('<7d', *m.pose, alignment=8)
        w.pack('<3d', *m.scale, alignment=8)
        w.pack('<4f', *m.color, alignment=4)
        w.pack('<iI', 0, 0, alignment=4)  # lifetime: forever
        w.buf += b'\x00'  # frame_locked false
        points = np.ascontiguousarray(m.points, dtype='<f8').reshape(-1, 3)
        w.pack('<I', len(points), alignment=4)
        if len(points):
            w.align(8)
            w.buf += points.tobytes()
        w.pack('<I', 0, alignment=4)  # colors
        w.string('')  # texture_resource
        w.pack('<iI', 0, 0, alignment=4)  # texture.header.stamp
        w.string('')  # texture.header.frame_id
        w.string('')  # texture.format
        w.pack('<I', 0, alignment=4)  # texture.data
        w.pack('<I', 0, alignment=4)  # uv_coordinates
        w.string('')  # text
        w.string('')  # mesh_resource
        w.string('')  # mesh_file.filename
        w.pack('<I', 0, alignment=4)  # mesh_file.data
        w.buf += b'\x00'  # mesh_use_embedded_materials false
    return bytes(w.buf)
