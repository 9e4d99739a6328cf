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
from rosbags.interfaces import Nodetype

if TYPE_CHECKING:
    from types import MappingProxyType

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
    (12, 20, 2060)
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
        for fname, desc in fields:
            name = f'{prefix}{fname}'
            if desc[0] == Nodetype.BASE:
                basename = desc[1][0]
                if basename not in _BASE:
                    raise _NotFixedError
                place(name, _BASE[basename], None)
            elif desc[0] == Nodetype.NAME:
                walk(desc[1], f'{name}.')
            elif desc[0] == Nodetype.ARRAY:
                sub, length = desc[1]
                if sub[0] == Nodetype.BASE and sub[1][0] in _BASE:
                    place(name, _BASE[sub[1][0]], int(length))
                elif sub[0] == Nodetype.NAME:
                    for k in range(int(length)):
                        walk(sub[1], f'{name}.{k}.')
                else:
                    raise _NotFixedError
            else:  # sequences: the size varies
                raise _NotFixedError

    try:
        walk(msgtype, '')
    except _NotFixedError:
        return None
    layout: np.dtype[np.void] = np.dtype(
        {'names': names, 'formats': formats, 'offsets': offsets, 'itemsize': CDR_HEADER + pos}
    )
    return layout


def _structure(layout: np.dtype[Any]) -> tuple[tuple[str, ...], MappingProxyType[str, Any]]:
    """The field names and fields of a structured dtype (ValueError if it has none)."""
    names, fields = layout.names, layout.fields
    if names is None or fields is None:
        msg = f'{layout} is not a record layout'
        raise ValueError(msg)
    return names, fields


def _padded(layout: np.dtype[Any], width: int) -> np.dtype[np.void]:
    """``layout`` with its item size widened to ``width`` bytes (the writer's padding)."""
    names, fields = _structure(layout)
    padded: np.dtype[np.void] = np.dtype(
        {
            'names': list(names),
            'formats': [fields[k][0] for k in names],
            'offsets': [fields[k][1] for k in names],
            'itemsize': width,
        }
    )
    return padded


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
    records: np.ndarray = np.ascontiguousarray(data).view(_padded(layout, width)).reshape(n)
    return records.copy()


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
    view = out.view(_padded(layout, width)).reshape(n)
    for name in _structure(layout)[0]:
        if name == '_cdr_header':
            view[name] = (0, 1, 0, 0)
        elif records.dtype.names and name in records.dtype.names:
            view[name] = records[name]
    return out
