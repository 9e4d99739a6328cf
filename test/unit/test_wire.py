"""The hand-written CDR codecs against rclpy's own serialization.

Padding bytes are not compared (Fast CDR leaves whatever its buffer held there): the sizes
are, and every field both ways.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from h4_control.interfaces import STATE_ROW_NAMES, PlannedCommands
from h4_control.ros import wire
from h4_interfaces.msg import ControllerState, DriveCommand, EncoderCounts

STAMP = 1_797_000_123_456_789_012  # ns


def test_drive_command_matches_rclpy():
    data = wire.encode_drive_command(STAMP, 12345678901, [1.5, -9.99, 0.0, 10.0], True)
    assert len(data) == wire.DRIVE_COMMAND_SIZE
    msg = deserialize_message(data, DriveCommand)
    assert (msg.stamp.sec, msg.stamp.nanosec) == divmod(STAMP, 10**9)
    assert msg.seq == 12345678901
    assert list(msg.voltage) == [1.5, -9.99, 0.0, 10.0]
    assert msg.enable is True
    assert len(serialize_message(msg)) == len(data)
    back = wire.decode_drive_command(serialize_message(msg))
    assert back == (STAMP, 12345678901, (1.5, -9.99, 0.0, 10.0), True, False, False, None, 0)


def _plan(n: int) -> PlannedCommands:
    rows = np.arange(12.0 * n).reshape(3, n, 4) - 5.5
    return PlannedCommands(
        rows[0], rows[1] / 7, rows[2] * 3, np.full(4, 21.5), np.full(4, 0.75), 0b101
    )


def test_the_commands_planned_ahead_cross_as_rclpy_reads_them():
    plan = _plan(3)
    data = wire.encode_drive_command(
        STAMP, 9, [1.0, 2.0, 3.0, 4.0], True, False, True, plan, sample_seq=2**40 + 3
    )
    msg = deserialize_message(data, DriveCommand)
    assert (msg.repeat, msg.ahead_count, msg.vacuum_ahead) == (True, 3, 0b101)
    assert msg.sample_seq == 2**40 + 3
    for name, rows in zip(('voltage', 'position', 'velocity'), plan[:3], strict=True):
        field = getattr(msg, f'{name}_ahead')
        assert list(field[:12]) == rows.reshape(-1).tolist()
        assert not any(field[12:])
    assert list(msg.ahead_stiffness) == [21.5] * 4
    assert list(msg.ahead_damping) == [0.75] * 4
    back = wire.decode_drive_command(serialize_message(msg))
    assert back.repeat is True
    assert back.ahead is not None
    for got, sent in zip(back.ahead[:5], plan[:5], strict=True):
        assert np.array_equal(got, sent)
    assert back.ahead.vacuum == 0b101
    assert back.sample_seq == 2**40 + 3


def test_more_cycles_ahead_than_the_message_holds_are_refused():
    with pytest.raises(ValueError, match='at most 20 cycles'):
        wire.encode_drive_command(STAMP, 9, [0.0] * 4, True, ahead=_plan(21))


@pytest.mark.parametrize('vacuum', [False, True])
def test_the_vacuum_output_crosses_both_messages(vacuum):
    data = wire.encode_drive_command(STAMP, 3, [0.0] * 4, True, vacuum)
    assert deserialize_message(data, DriveCommand).vacuum is vacuum
    assert wire.decode_drive_command(data).vacuum is vacuum
    echo = wire.encode_encoder_counts(STAMP, 4, [0] * 4, 3, STAMP, 1, vacuum)
    assert deserialize_message(echo, EncoderCounts).vacuum is vacuum
    assert wire.decode_encoder_counts(echo).vacuum is vacuum


def test_encoder_counts_matches_rclpy():
    counts = np.array([-34709, 2**40, 46924, -(2**50)], dtype=np.int64)
    data = wire.encode_encoder_counts(STAMP, 77, counts, 76, STAMP - 5000, 1 | 8)
    msg = deserialize_message(data, EncoderCounts)
    assert list(msg.counts) == counts.tolist()
    assert (msg.seq, msg.command_seq, msg.status) == (77, 76, 9)
    assert msg.command_received.sec * 10**9 + msg.command_received.nanosec == STAMP - 5000
    assert len(serialize_message(msg)) == len(data)
    sample = wire.decode_encoder_counts(serialize_message(msg))
    assert sample == (STAMP, 77, tuple(counts.tolist()), 76, 9, False)


def test_controller_state_matches_rclpy():
    rng = np.random.default_rng(1)
    block = rng.normal(size=(len(STATE_ROW_NAMES), 4))
    for given in (block, tuple(block), block.astype(np.float32).astype(np.float64)):
        data = wire.encode_controller_state(
            STAMP, 42, ControllerState.MODE_MOVING, given, 12e-6, 80e-6, 0.25, 39
        )
        assert len(data) == wire.CONTROLLER_STATE_SIZE
        msg = deserialize_message(data, ControllerState)
        assert (msg.cycle, msg.mode) == (42, ControllerState.MODE_MOVING)
        for name, want in zip(STATE_ROW_NAMES, np.asarray(given), strict=True):
            np.testing.assert_array_equal(getattr(msg, name), want)
        assert (msg.lateness, msg.compute_time, msg.speed_scale) == (12e-6, 80e-6, 0.25)
        assert msg.trajectory_cycle == 39
        assert len(serialize_message(msg)) == len(data)
    untold = wire.encode_controller_state(STAMP, 42, 0, block, 0.0, 0.0)
    assert deserialize_message(untold, ControllerState).trajectory_cycle == 42


def test_a_block_of_another_shape_is_refused():
    with pytest.raises(ValueError, match=r'\(7, 4\) numbers, got shape \(6, 4\)'):
        wire.encode_controller_state(STAMP, 0, 0, np.zeros((6, 4)), 0.0, 0.0)
    with pytest.raises(ValueError, match=r'\(7, 4\) numbers'):
        wire.encode_controller_state(STAMP, 0, 0, 'garbage', 0.0, 0.0)


def test_nan_survives_the_state():
    data = wire.encode_controller_state(0, 0, 0, (np.full(4, np.nan),) * 7, 0.0, 0.0)
    assert all(math.isnan(v) for v in deserialize_message(data, ControllerState).q)


@pytest.mark.parametrize('decode', [wire.decode_drive_command, wire.decode_encoder_counts])
def test_wrong_size_is_refused(decode):
    with pytest.raises(ValueError, match='bytes, got 3'):
        decode(b'abc')
