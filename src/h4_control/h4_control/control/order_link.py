"""The orders from the mailbox process to the loop's process, over their socket.

An order is pickled with its numpy arrays out of band (pickle protocol 5): the arrays' bytes
cross the socket as they are and are read straight into their new buffers by
``socket.recv_into``, which releases the GIL. A program's table (25 MB for 100 standard
cycles) then never holds the loop's GIL for the copy or the unpickling (11 ms, more with
the page faults of fresh memory, when it was one pickle), which would stall the 1 kHz step.
Entry points: :func:`send_order`, :func:`recv_order`. See ``doc/motion.md``.
"""

from __future__ import annotations

import pickle
import struct
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import socket

__all__ = ["recv_order", "send_order"]

_HEAD = struct.Struct("<QI")  # bytes of the pickle, number of out-of-band buffers
_SIZE = struct.Struct("<Q")  # bytes of one buffer


def send_order(sock: socket.socket, order: object) -> None:
    """Send ``order`` (any picklable object; its contiguous arrays out of band)."""
    buffers: list[pickle.PickleBuffer] = []
    head = pickle.dumps(order, protocol=5, buffer_callback=buffers.append)
    raws = [b.raw() for b in buffers]
    sizes = b"".join(_SIZE.pack(r.nbytes) for r in raws)
    sock.sendall(_HEAD.pack(len(head), len(raws)) + sizes + head)
    for raw in raws:
        sock.sendall(raw)


def recv_order(sock: socket.socket) -> Any:
    """The next order sent by :func:`send_order` (EOFError when the socket closed)."""
    n_head, n_buffers = _HEAD.unpack(_recv_exactly(sock, _HEAD.size))
    sizes = _recv_exactly(sock, _SIZE.size * n_buffers)
    head = _recv_exactly(sock, n_head)
    buffers = []
    for (n,) in _SIZE.iter_unpack(sizes):
        buffer = bytearray(n)
        _recv_into(sock, memoryview(buffer))
        buffers.append(buffer)
    return pickle.loads(head, buffers=buffers)


def _recv_exactly(sock: socket.socket, n: int) -> bytearray:
    buffer = bytearray(n)
    _recv_into(sock, memoryview(buffer))
    return buffer


def _recv_into(sock: socket.socket, view: memoryview) -> None:
    while view.nbytes:
        n = sock.recv_into(view)
        if n == 0:
            msg = "the mailbox socket closed"
            raise EOFError(msg)
        view = view[n:]
