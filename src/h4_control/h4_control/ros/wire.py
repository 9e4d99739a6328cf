"""CDR codecs of the three 1 kHz messages, for the real-time threads.

:func:`encode_drive_command`, :func:`decode_drive_command`, :func:`encode_encoder_counts`,
:func:`decode_encoder_counts` and :func:`encode_controller_state` write and read exactly what
rclpy's serializer does (XCDR1, little endian) for ``DriveCommand``, ``EncoderCounts`` and
``ControllerState``, with :mod:`struct`, an order of magnitude faster. Why, and the byte
layouts: ``doc/nodes.md`` (The 1 kHz messages on the wire).
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING, NamedTuple, TypeAlias

import numpy as np

from h4_control.interfaces import AHEAD_CYCLES, STATE_ROWS, PlannedCommands

if TYPE_CHECKING:
    from collections.abc import Sequence

# Four numbers: a tuple, a list or a (4,) numpy array.
Vector4: TypeAlias = 'Sequence[float] | np.ndarray'

HEADER = b'\x00\x01\x00\x00'  # CDR, little endian
_NS = 1_000_000_000

_COMMAND_HEAD = struct.Struct('<4siIQ4d???B4x')  # up to the planned cycles
_AHEAD_VALUES = 3 * 4 * AHEAD_CYCLES + 8  # voltage, position, velocity; stiffness, damping
_COMMAND_TAIL = struct.Struct('<I4xQ')  # vacuum_ahead, sample_seq
_ENCODER_COUNTS = struct.Struct('<4siIQ4qQiIB?2x')
_STATE_HEAD = struct.Struct('<4siIQB7x')  # up to the seven arrays
_STATE_TAIL = struct.Struct('<3dQ')  # lateness, compute_time, speed_scale, trajectory_cycle
_F8 = np.dtype('<f8')
DRIVE_COMMAND_SIZE = _COMMAND_HEAD.size + 8 * _AHEAD_VALUES + _COMMAND_TAIL.size
ENCODER_COUNTS_SIZE = _ENCODER_COUNTS.size
_BLOCK_SHAPE = (len(STATE_ROWS), 4)  # the state block: rows of interfaces.STATE_ROWS
CONTROLLER_STATE_SIZE = _STATE_HEAD.size + 8 * 4 * len(STATE_ROWS) + _STATE_TAIL.size


class EncoderSample(NamedTuple):
    """The fields of an ``EncoderCounts`` message the controller uses."""

    stamp_ns: int  # the drive's sample time (ns, system clock)
    seq: int
    counts: tuple[int, int, int, int]  # 654000 per revolution
    command_seq: int  # seq of the last DriveCommand applied
    status: int  # STATUS_* bits
    vacuum: bool = False  # the vacuum output as applied


class Command(NamedTuple):
    """The fields of a ``DriveCommand`` message."""

    stamp_ns: int  # ns, system clock
    seq: int
    voltage: tuple[float, float, float, float]  # V
    enable: bool
    vacuum: bool = False
    repeat: bool = False  # no new sample: the last command again
    ahead: PlannedCommands | None = None  # the cycles planned after this one (views)
    sample_seq: int = 0  # seq of the encoder sample it answers


def _time(stamp_ns: int) -> tuple[int, int]:
    sec, nanosec = divmod(stamp_ns, _NS)
    return sec, nanosec


def encode_drive_command(
    stamp_ns: int,
    seq: int,
    voltage: Vector4,
    enable: bool,
    vacuum: bool = False,
    repeat: bool = False,
    ahead: PlannedCommands | None = None,
    sample_seq: int = 0,
) -> bytes:
    """Serialize a ``DriveCommand``.

    Args:
        stamp_ns: stamp (ns, system clock).
        seq: command counter.
        voltage: 4 amplifier inputs (V).
        enable: amplifiers on.
        vacuum: the gripper's vacuum output on.
        repeat: the last command again (no new sample this cycle).
        ahead: the next n cycles planned, n <= ``AHEAD_CYCLES``; None: none.
        sample_seq: seq of the encoder sample this command answers.

    Raises:
        ValueError: more cycles than the message holds, or a misshaped plan.
    """
    v0, v1, v2, v3 = voltage
    if ahead is None:
        n, values, bits = 0, _NO_AHEAD, 0
    else:
        n, values, bits = _ahead_values(ahead)
    return b''.join(
        (
            _COMMAND_HEAD.pack(
                HEADER, *_time(stamp_ns), seq, v0, v1, v2, v3, enable, vacuum, repeat, n
            ),
            values,
            _COMMAND_TAIL.pack(bits, sample_seq),
        )
    )


_NO_AHEAD = bytes(8 * _AHEAD_VALUES)


def _ahead_values(ahead: PlannedCommands) -> tuple[int, bytes, int]:
    """The count, the bytes of the five arrays (the rows of n cycles, then zeros) and the bits."""
    n = len(ahead.voltage)
    if n > AHEAD_CYCLES:
        msg = f'at most {AHEAD_CYCLES} cycles ahead, got {n}'
        raise ValueError(msg)
    block = np.zeros(_AHEAD_VALUES, dtype=_F8)
    rows = block[: 12 * AHEAD_CYCLES].reshape(3, AHEAD_CYCLES, 4)
    rows[0, :n] = ahead.voltage
    rows[1, :n] = ahead.position
    rows[2, :n] = ahead.velocity
    block[12 * AHEAD_CYCLES : 12 * AHEAD_CYCLES + 4] = ahead.stiffness
    block[12 * AHEAD_CYCLES + 4 :] = ahead.damping
    return n, block.tobytes(), int(ahead.vacuum) & 0xFFFFFFFF


def decode_drive_command(data: bytes) -> Command:
    """Deserialize a ``DriveCommand`` (ValueError for a buffer of another size).

    The planned cycles are read-only views of ``data`` (nothing copied).
    """
    if len(data) != DRIVE_COMMAND_SIZE:
        msg = f'DriveCommand is {DRIVE_COMMAND_SIZE} bytes, got {len(data)}'
        raise ValueError(msg)
    _, sec, nanosec, seq, v0, v1, v2, v3, enable, vacuum, repeat, n = _COMMAND_HEAD.unpack_from(
        data
    )
    bits, sample_seq = _COMMAND_TAIL.unpack_from(data, DRIVE_COMMAND_SIZE - _COMMAND_TAIL.size)
    ahead = None
    if n:
        n = min(n, AHEAD_CYCLES)
        block = np.frombuffer(data, _F8, _AHEAD_VALUES, _COMMAND_HEAD.size)
        rows = block[: 12 * AHEAD_CYCLES].reshape(3, AHEAD_CYCLES, 4)
        gain = block[12 * AHEAD_CYCLES :].reshape(2, 4)
        ahead = PlannedCommands(rows[0, :n], rows[1, :n], rows[2, :n], gain[0], gain[1], bits)
    return Command(
        sec * _NS + nanosec, seq, (v0, v1, v2, v3), enable, vacuum, repeat, ahead, sample_seq
    )


def encode_encoder_counts(
    stamp_ns: int,
    seq: int,
    counts: Vector4,
    command_seq: int,
    received_ns: int,
    status: int,
    vacuum: bool = False,
) -> bytes:
    """Serialize an ``EncoderCounts``.

    Args:
        stamp_ns: sample time (ns, system clock).
        seq: sample counter.
        counts: 4 encoder counts (654000 per revolution).
        command_seq: seq of the last command applied.
        received_ns: when that command was received (ns, system clock).
        status: STATUS_* bits.
        vacuum: the vacuum output as applied.
    """
    c0, c1, c2, c3 = counts
    return _ENCODER_COUNTS.pack(
        HEADER,
        *_time(stamp_ns),
        seq,
        int(c0),
        int(c1),
        int(c2),
        int(c3),
        command_seq,
        *_time(received_ns),
        status,
        vacuum,
    )


def decode_encoder_counts(data: bytes) -> EncoderSample:
    """Deserialize an ``EncoderCounts`` (ValueError for a buffer of another size)."""
    if len(data) != ENCODER_COUNTS_SIZE:
        msg = f'EncoderCounts is {ENCODER_COUNTS_SIZE} bytes, got {len(data)}'
        raise ValueError(msg)
    (_, sec, nanosec, seq, c0, c1, c2, c3, command_seq, _rs, _rn, status, vacuum) = (
        _ENCODER_COUNTS.unpack(data)
    )
    return EncoderSample(sec * _NS + nanosec, seq, (c0, c1, c2, c3), command_seq, status, vacuum)


def encode_controller_state(
    stamp_ns: int,
    cycle: int,
    mode: int,
    block: np.ndarray | Sequence[Vector4],
    lateness: float,
    compute_time: float,
    speed_scale: float = 1.0,
    trajectory_cycle: int | None = None,
) -> bytes:
    """Serialize a ``ControllerState`` from its state block.

    The seven 4-vectors are contiguous in the message: a (7, 4) float64 array's 28 doubles
    are copied from its memory at once (no Python float per value).

    Args:
        stamp_ns: stamp (ns, system clock).
        cycle: control cycle counter.
        mode: MODE_* value.
        block: the rows of :data:`h4_control.interfaces.STATE_ROWS` (q, q_desired, qd,
            qd_desired, x, x_desired, voltage: rad, rad/s, m and rad, V), a (7, 4) float64
            array (e.g. :attr:`h4_control.control.records.CoreSnapshot.block`) or any
            sequence of seven 4-vectors.
        lateness: this cycle's lateness (s).
        compute_time: this cycle's compute time (s).
        speed_scale: the time scale in effect (0..1).
        trajectory_cycle: the cycle the trajectory was read at (the robot's time); None =
            ``cycle``.

    Raises:
        ValueError: ``block`` is not 7 x 4 numbers.
    """
    if not (
        type(block) is np.ndarray
        and (block.dtype is _F8 or block.dtype == _F8)
        and block.shape == _BLOCK_SHAPE
    ):
        try:
            block = np.asarray(block, dtype=_F8)
        except (TypeError, ValueError) as err:
            msg = f'the state block must be {_BLOCK_SHAPE} numbers, got {block!r:.80}'
            raise ValueError(msg) from err
        if block.shape != _BLOCK_SHAPE:
            msg = f'the state block must be {_BLOCK_SHAPE} numbers, got shape {block.shape}'
            raise ValueError(msg)
    return b''.join(
        (
            _STATE_HEAD.pack(HEADER, *_time(stamp_ns), cycle, mode),
            block.tobytes(),
            _STATE_TAIL.pack(
                lateness,
                compute_time,
                speed_scale,
                cycle if trajectory_cycle is None else trajectory_cycle,
            ),
        )
    )
