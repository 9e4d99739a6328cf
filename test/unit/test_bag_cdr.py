"""Bulk CDR decoding against rosbags' own (de)serializer, for every h4 message type."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from h4_control.recording.cdr import decode_fixed, encode_fixed, fixed_layout
from h4_control.recording.typestore import h4_typestore, new_message

# The 1 kHz types: fixed-size, so that a bag's bulk of messages is decoded in bulk.
TYPES = [
    'h4_interfaces/msg/ControllerState',
    'h4_interfaces/msg/EncoderCounts',
    'h4_interfaces/msg/DriveCommand',
]
TS = h4_typestore()


def random_message(msgtype, rng):
    """A message with every field random (within its type's range)."""
    fields = {}
    _consts, defs = TS.fielddefs[msgtype]
    for name, (kind, rest) in defs:
        if kind == 2:  # a nested builtin_interfaces/Time
            fields[name] = new_message(
                TS,
                rest,
                sec=int(rng.integers(-(2**31), 2**31)),
                nanosec=int(rng.integers(0, 10**9)),
            )
        elif kind == 1:
            t = rest[0]
            fields[name] = (
                bool(rng.integers(0, 2))
                if t == 'bool'
                else float(rng.normal())
                if t.startswith('float')
                else int(rng.integers(0, 2**8 if t.endswith('8') else 2**31))
            )
        else:
            (_k, (t, _)), n = rest
            fields[name] = (
                rng.normal(size=n)
                if t.startswith('float')
                else rng.integers(-(2**40), 2**40, size=n).astype(np.int64)
            )
    return new_message(TS, msgtype, **fields)


def flatten(msg, msgtype, prefix=''):
    """{dotted field name: value} of a rosbags message, nested messages expanded."""
    out = {}
    for name, (kind, rest) in TS.fielddefs[msgtype][1]:
        value = getattr(msg, name)
        if kind == 2:
            out.update(flatten(value, rest, f'{prefix}{name}.'))
        else:
            out[f'{prefix}{name}'] = value
    return out


@pytest.mark.parametrize('msgtype', TYPES)
@given(seed=st.integers(0, 2**32 - 1), pad=st.sampled_from([0, 3]))
def test_bulk_decoding_equals_rosbags(msgtype, seed, pad):
    rng = np.random.default_rng(seed)
    msgs = [random_message(msgtype, rng) for _ in range(5)]
    raw = [bytes(TS.serialize_cdr(m, msgtype)) + b'\x00' * pad for m in msgs]
    layout = fixed_layout(TS, msgtype)
    assert layout is not None
    assert layout.itemsize == len(raw[0]) - pad
    records = decode_fixed(np.frombuffer(b''.join(raw), np.uint8).reshape(5, -1), layout)
    for rec, msg in zip(records, msgs, strict=True):
        for name, value in flatten(msg, msgtype).items():
            np.testing.assert_array_equal(rec[name], value, err_msg=name)


@pytest.mark.parametrize('msgtype', TYPES)
def test_bulk_encoding_is_read_back_by_rosbags(msgtype):
    layout = fixed_layout(TS, msgtype)
    names = [k for k in layout.names if k != '_cdr_header']
    rec = np.zeros(3, dtype=[(k, layout.fields[k][0]) for k in names])
    rec['stamp.sec'] = [1, 2, 3]
    rec['stamp.nanosec'] = [7, 8, 9]
    rows = encode_fixed(rec, layout)
    assert rows.shape[1] % 4 == 0
    for k, row in enumerate(rows):
        msg = TS.deserialize_cdr(row.tobytes()[: layout.itemsize], msgtype)
        assert (msg.stamp.sec, msg.stamp.nanosec) == (k + 1, k + 7)


def test_types_of_varying_size_have_no_layout():
    for msgtype in (
        'sensor_msgs/msg/JointState',
        'diagnostic_msgs/msg/DiagnosticArray',
        'std_msgs/msg/String',
    ):
        assert fixed_layout(TS, msgtype) is None
    assert fixed_layout(TS, 'geometry_msgs/msg/Twist').itemsize == 4 + 48


def test_what_is_not_little_endian_cdr_is_left_to_rosbags():
    layout = fixed_layout(TS, 'h4_interfaces/msg/DriveCommand')
    data = np.zeros((2, layout.itemsize), dtype=np.uint8)
    data[:, 1] = 1
    assert decode_fixed(data, layout) is not None
    data[1, 1] = 0  # big endian
    assert decode_fixed(data, layout) is None
    assert decode_fixed(data[:, :20], layout) is None  # too short
