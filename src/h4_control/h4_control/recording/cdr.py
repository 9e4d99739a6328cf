"""Decoding fixed-size CDR messages in bulk: a numpy record layout per message type.

A ROS 2 message whose fields are all numbers, booleans, fixed-size arrays of them and nested
messages of the same kind (every h4 message: ``ControllerState``, ``EncoderCounts``,
``DriveCommand``, ``LoopStats``) serializes to the same bytes layout every time: the 4-byte
encapsulation header (``00 01``: CDR, little endian, then 2 option bytes), then each field at
the next offset that is a multiple of its own size (up to 8), counted from the end of the
header (XCDR1, as Fast DDS and rosbags write it). :func:`fixed_layout` derives that layout from
the message definition in a typestore (the bag's own), as a numpy structured dtype;
:func:`decode_fixed` then reads N messages of L bytes, an (N, L) byte array, as N records in one
step, and :func:`encode_fixed` writes N records as N messages (synthetic bags, benchmarks).
Nested fields are named with dots (``stamp.sec``). Types with strings or sequences have no
fixed layout (``None``): their messages are decoded one by one by rosbags, as before. The
layout is tested against rosbags' own deserializer for every h4 type.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from rosbags.typesys.base import Nodetype

if TYPE_CHECKING:
    from rosbags.typesys.store import Typestore

__all__ = ["CDR_HEADER", "decode_fixed", "encode_fixed", "fixed_layout"]

CDR_HEADER = 4  # bytes of the encapsulation header
_BASE: dict[str, str] = {
    'bool': '?',
    'byte': 'u1',
    'char': 'u1',
    'octet': 'u1',
    'uint8': 'u1',
    'int8': 'i1',
    'int16': '<i2',
    'uint16': '<u2',
    'int32': '<i4',
    'uint32': '<u4',
    'int64': '<i8',
    'uint64': '<u8',
    'float32': '<f4',
    'float64': '<f8',
}


class _NotFixedError(Exception):
    """The type has a string or a sequence somewhere: no fixed layout."""


def fixed_layout(typestore: Typestore, msgtype: str) -> np.dtype[Any] | None:
    """The numpy record layout of ``msgtype``'s CDR bytes, or None if its size varies.

    The dtype covers the encapsulation header (field ``_cdr_header``, 4 bytes) and every
    field; its ``itemsize`` is the unpadded size (a writer may pad messages to a multiple of
    4 bytes, see :func:`decode_fixed`).

    Raises:
        KeyError: ``msgtype`` (or a type it uses) is not in the typestore.

    >>> from h4_control.recording.typestore import h4_typestore
    >>> dt = fixed_layout(h4_typestore(), 'h4_interfaces/msg/DriveCommand')
    >>> dt.fields['seq'][1], dt.fields['voltage'][1], dt.itemsize   # offsets in bytes
    (12, 20, 53)
    >>> fixed_layout(h4_typestore(), 'sensor_msgs/msg/JointState') is None
    True
    """
    names: list[str] = ['_cdr_header']
    formats: list[Any] = [('u1', (CDR_HEADER,))]
    offsets: list[int] = [0]
    pos = 0  # from the end of the header

    def place(name: str, fmt: str, count: int | None) -> None:
        nonlocal pos
        size = np.dtype(fmt).itemsize
        pos = (pos + size - 1) // size * size
        names.append(name)
        formats.append(fmt if count is None else (fmt, (count,)))
        offsets.append(CDR_HEADER + pos)
        pos += size * (count or 1)

    def walk(typename: str, prefix: str) -> None:
        _consts, fields = typestore.fielddefs[typename]
        for fname, (kind, rest) in fields:
            name = f'{prefix}{fname}'
            if kind == Nodetype.BASE:
                if rest[0] not in _BASE:
                    raise _NotFixedError
                place(name, _BASE[rest[0]], None)
            elif kind == Nodetype.NAME:
                walk(rest, f'{name}.')
            elif kind == Nodetype.ARRAY:
                (sub_kind, sub_rest), length = rest
                if sub_kind == Nodetype.BASE and sub_rest[0] in _BASE:
                    place(name, _BASE[sub_rest[0]], int(length))
                elif sub_kind == Nodetype.NAME:
                    for k in range(int(length)):
                        walk(sub_rest, f'{name}.{k}.')
                else:
                    raise _NotFixedError
            else:  # sequences: the size varies
                raise _NotFixedError

    try:
        walk(msgtype, '')
    except _NotFixedError:
        return None
    return np.dtype(
        {'names': names, 'formats': formats, 'offsets': offsets, 'itemsize': CDR_HEADER + pos}
    )


def decode_fixed(data: np.ndarray, layout: np.dtype[Any]) -> np.ndarray | None:
    """Decode N serialized messages of one fixed-size type at once.

    Args:
        data: (N, L) uint8, one message per row, L >= ``layout.itemsize`` (the bytes past
            the layout are the writer's end padding).
        layout: from :func:`fixed_layout`.

    Returns:
        The (N,) structured array (a copy), or None when a message is not little-endian CDR
        or too short for the layout (decode those one by one).
    """
    if data.ndim != 2:
        return None
    n, width = data.shape
    if width < layout.itemsize:
        return None
    if n and not (np.all(data[:, 0] == 0) and np.all(data[:, 1] == 1)):
        return None  # big endian, XCDR2 or parameter lists: not this layout
    padded = np.dtype(
        {
            'names': list(layout.names),
            'formats': [layout.fields[k][0] for k in layout.names],
            'offsets': [layout.fields[k][1] for k in layout.names],
            'itemsize': width,
        }
    )
    return np.ascontiguousarray(data).view(padded).reshape(n).copy()


def encode_fixed(records: np.ndarray, layout: np.dtype[Any], pad_to: int = 4) -> np.ndarray:
    """Serialize N records of a fixed-size type: the inverse of :func:`decode_fixed`.

    Args:
        records: (N,) array whose fields are those of ``layout`` (the header excluded); any
            field it lacks is zero.
        layout: from :func:`fixed_layout`.
        pad_to: round each message up to a multiple of this many bytes, with zeros (Fast
            DDS pads to 4; 1 = no padding, as rosbags serializes).

    Returns:
        (N, L) uint8, one little-endian CDR message per row.
    """
    n = records.shape[0]
    width = -(-layout.itemsize // pad_to) * pad_to
    out = np.zeros((n, width), dtype=np.uint8)
    padded = np.dtype(
        {
            'names': list(layout.names),
            'formats': [layout.fields[k][0] for k in layout.names],
            'offsets': [layout.fields[k][1] for k in layout.names],
            'itemsize': width,
        }
    )
    view = out.view(padded).reshape(n)
    for name in layout.names:
        if name == '_cdr_header':
            view[name] = (0, 1, 0, 0)
        elif records.dtype.names and name in records.dtype.names:
            view[name] = records[name]
    return out
