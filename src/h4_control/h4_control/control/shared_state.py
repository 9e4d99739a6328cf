"""The controller's state in shared memory: the loop writes it, the mailbox process reads it.

The paper's RTX and Windows NT processes shared a memory mailbox. Here the loop's process
writes each cycle's :class:`~.records.CoreSnapshot` (and, once a second, its loop
statistics) into a shared memory buffer under a sequence lock; the mailbox process, which
serves the services, reads them without ever making the loop wait. Entry points:
:class:`SharedState` (either side), :meth:`SharedState.write_snapshot`,
:meth:`SharedState.snapshot`. See ``doc/motion.md`` (the two processes).
"""

from __future__ import annotations

import mmap
import os
import pickle
import struct
import time
from typing import Any

import numpy as np

from h4_control.control.records import CoreSnapshot, FaultEntry
from h4_control.interfaces import Mode

__all__ = ["SharedState"]

_SEQ = struct.Struct("<Q")
# Integers: cycle, mode, drive_status, sample_age, order_ack, trajectory_id, trajectory_start,
# trajectory_end, hold_id, control_status, enable, paused, stop_cycle, fault number, fault
# cycle, stop_from length, text version, vacuum, trajectory_cycle; floats: lateness, compute_time,
# speed_scale, path_position, scale_rate, stop_from (3), tracking_error_max.
_FIXED = struct.Struct("<19q9d")
_BLOCK = 7 * 4 * 8
_TEXT = 64 * 1024  # the faults and the last fault's reason, pickled
_STATS = 4 * 1024  # the loop statistics, pickled
_SNAP_AT = 8
_BLOCK_AT = _SNAP_AT + _FIXED.size
_TEXT_LEN_AT = _BLOCK_AT + _BLOCK
_TEXT_AT = _TEXT_LEN_AT + 8
_STATS_SEQ_AT = _TEXT_AT + _TEXT
_STATS_LEN_AT = _STATS_SEQ_AT + 8
_STATS_AT = _STATS_LEN_AT + 8
SIZE = _STATS_AT + _STATS
"""Bytes of the shared buffer."""
_RETRY_S = 20e-6


class SharedState:
    """The shared buffer, on an anonymous memory file (``memfd``) both processes map.

    Args:
        fd: the memory file of the other side (a child process); None = create one.
    """

    def __init__(self, fd: int | None = None) -> None:
        if fd is None:
            fd = os.memfd_create("h4-controller-state", os.MFD_CLOEXEC)
            os.ftruncate(fd, SIZE)
        self.fd = fd
        self._map = mmap.mmap(fd, SIZE)
        self._block = np.frombuffer(self._map, dtype=np.float64, count=28, offset=_BLOCK_AT)
        self._text_version = 0
        self._text_key: tuple[object, object] = ((), None)
        self._read_version = -1
        self._read_text: tuple[tuple[str, ...], str] = ((), "")
        self._stats_seq = 0

    def close(self) -> None:
        """Unmap the buffer and close the memory file."""
        self._block = np.zeros(28)
        self._map.close()
        os.close(self.fd)

    # --- the loop's side -------------------------------------------------------------------

    def write_snapshot(self, s: CoreSnapshot) -> None:
        """Publish ``s`` (the loop thread, every cycle; a few microseconds)."""
        m = self._map
        seq = _SEQ.unpack_from(m, 0)[0] + 1
        _SEQ.pack_into(m, 0, seq)  # odd: being written
        if (s.faults, s.last_fault) != self._text_key:  # new texts: rarely
            self._text_key = (s.faults, s.last_fault)
            self._text_version += 1
            data = pickle.dumps((s.faults, s.last_fault.reason))[: _TEXT - 8]
            _SEQ.pack_into(m, _TEXT_LEN_AT, len(data))
            m[_TEXT_AT : _TEXT_AT + len(data)] = data
        stop_from = s.stop_from if len(s.stop_from) == 3 else (0.0, 0.0, 0.0)
        _FIXED.pack_into(
            m,
            _SNAP_AT,
            s.cycle,
            int(s.mode),
            s.drive_status,
            s.sample_age,
            s.order_ack,
            s.trajectory_id,
            s.trajectory_start,
            s.trajectory_end,
            s.hold_id,
            int(s.control_status),
            int(s.enable),
            int(s.paused),
            s.stop_cycle,
            s.last_fault.number,
            s.last_fault.cycle,
            len(s.stop_from),
            self._text_version,
            int(s.vacuum),
            s.trajectory_cycle,
            s.lateness,
            s.compute_time,
            s.speed_scale,
            s.path_position,
            s.scale_rate,
            *stop_from,
            s.tracking_error_max,
        )
        self._block[:] = s.block.reshape(28)
        _SEQ.pack_into(m, 0, seq + 1)

    def write_stats(self, stats: dict[str, Any]) -> None:
        """Publish the loop statistics (a dict of plain values; once a second)."""
        data = pickle.dumps(stats)[:_STATS]
        m = self._map
        self._stats_seq += 1
        _SEQ.pack_into(m, _STATS_SEQ_AT, 2 * self._stats_seq - 1)
        _SEQ.pack_into(m, _STATS_LEN_AT, len(data))
        m[_STATS_AT : _STATS_AT + len(data)] = data
        _SEQ.pack_into(m, _STATS_SEQ_AT, 2 * self._stats_seq)

    # --- the mailbox's side ----------------------------------------------------------------

    def snapshot(self) -> CoreSnapshot:
        """The newest snapshot the loop wrote (never a half-written one)."""
        m = self._map
        while True:
            seq = _SEQ.unpack_from(m, 0)[0]
            if seq & 1:
                time.sleep(_RETRY_S)
                continue
            fixed = _FIXED.unpack_from(m, _SNAP_AT)
            block = self._block.reshape(7, 4).copy()
            version = fixed[16]
            text = self._read_text
            if version != self._read_version and version > 0:
                n = _SEQ.unpack_from(m, _TEXT_LEN_AT)[0]
                try:
                    text = pickle.loads(bytes(m[_TEXT_AT : _TEXT_AT + n]))
                except Exception:  # overwritten while read: read again
                    time.sleep(_RETRY_S)
                    continue
            if _SEQ.unpack_from(m, 0)[0] == seq:
                break
            time.sleep(_RETRY_S)
        if version != self._read_version:
            self._read_version, self._read_text = version, text
        faults, reason = text
        n_from = fixed[15]
        return CoreSnapshot(
            cycle=fixed[0],
            mode=Mode(fixed[1]),
            block=block,
            lateness=fixed[19],
            compute_time=fixed[20],
            faults=tuple(faults),
            drive_status=fixed[2],
            sample_age=fixed[3],
            order_ack=fixed[4],
            trajectory_id=fixed[5],
            trajectory_start=fixed[6],
            trajectory_end=fixed[7],
            hold_id=fixed[8],
            control_status=fixed[9],
            enable=bool(fixed[10]),
            last_fault=FaultEntry(fixed[13], reason, fixed[14]),
            speed_scale=fixed[21],
            path_position=fixed[22],
            scale_rate=fixed[23],
            paused=bool(fixed[11]),
            stop_cycle=fixed[12],
            stop_from=tuple(fixed[24 : 24 + n_from]),
            vacuum=bool(fixed[17]),
            tracking_error_max=fixed[27],
            trajectory_cycle=fixed[18],
        )

    def stats(self) -> dict[str, Any]:
        """The newest loop statistics ({} before the first)."""
        m = self._map
        while True:
            seq = _SEQ.unpack_from(m, _STATS_SEQ_AT)[0]
            if seq == 0:
                return {}
            if not seq & 1:
                n = _SEQ.unpack_from(m, _STATS_LEN_AT)[0]
                data = bytes(m[_STATS_AT : _STATS_AT + n])
                if _SEQ.unpack_from(m, _STATS_SEQ_AT)[0] == seq:
                    stats: dict[str, Any] = pickle.loads(data)
                    return stats
            time.sleep(_RETRY_S)
