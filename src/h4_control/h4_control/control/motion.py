"""The motion side of the controller core's step: the active trajectory read on a time scale.

:class:`MotionSide` is the part of :class:`~h4_control.control.core.ControllerCore` that
takes the move, stop, pause and speed orders and gives each cycle's setpoint rows
(:meth:`MotionSide._setpoint`): the path position advanced by the time scale
(:mod:`h4_control.control.time_scaling`), the gripper events of a program applied on their
rows, the hold at the path's end or at rest after a stop. :class:`_Motion` and
:class:`_Hold` are its state. The time scale: ``doc/motion.md``; the step:
``doc/controller.md`` (The core's step).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from h4_control.control.time_scaling import (
    ADVANCING,
    AT_END,
    AT_REST,
    SCALE_STATE_SIZE,
    advance,
    scaled_setpoint,
)
from h4_control.interfaces import Mode, PlannedCommands

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from h4_control.control.control_law import CascadeController
    from h4_control.control.records import MoveOrder, PauseOrder, SpeedOrder, StopOrder, Track

    FloatArray = NDArray[np.float64]

__all__ = ["MotionSide"]

_S, _R, _RD, _TARGET = 0, 1, 2, 3  # rows of the time-scaling state


@dataclass(slots=True)
class _Hold:
    """The hold setpoint as setpoint rows (q, qd_ref = 0, tau_ff, qd = 0, x) and its id."""

    rows: FloatArray
    id: int = 0


def _scale_state() -> FloatArray:
    return np.zeros(SCALE_STATE_SIZE)


@dataclass(slots=True)
class _Motion:
    """The active trajectory and where it is read: the time-scaling state.

    ``scale`` holds the path position ``s`` (samples), the time scale ``r``, its rate (1/s)
    and its target (:data:`~h4_control.control.time_scaling.SCALE_STATE_SIZE`).
    """

    track: Track | None = None
    id: int = 0  # the order's sequence number
    start: int = 0  # cycle of its first row
    end: int = 0  # cycle of its last row at full speed
    last: int = 0  # cycle at which ``scale`` was last advanced
    paused: bool = False
    stop_cycle: int = -1  # cycle of the first STOPPING state (-1: not stopping)
    stop_from: tuple[float, ...] = ()  # s, r, rd of that state
    events: tuple[tuple[int, bool], ...] = ()  # (row, vacuum) of the gripper
    next_event: int = 0  # index of the next event to apply
    error_max: float = 0.0  # largest |x - x_desired| of the trajectory so far (m)
    scale: FloatArray = field(default_factory=_scale_state)


class MotionSide:
    """The move, stop, pause and speed orders and the setpoint of :class:`.ControllerCore`.

    A part of the core (its base class): the attributes below are the core's.
    """

    mode: Mode
    cycle: int
    _trajectory_cycle: int  # the cycle the trajectory is read at this step
    _motion: _Motion
    _hold: _Hold
    _override: float  # the speed override of the moves (0..1)
    _vacuum: bool  # the gripper's output
    _event_ahead: int  # samples ahead at which a gripper event takes effect
    _scaled: FloatArray  # setpoint rows read off full speed
    _scale_prm: FloatArray  # the time-scaling parameters
    _sp: FloatArray  # this cycle's setpoint rows
    _ahead: FloatArray  # (3, AHEAD_CYCLES, 4) the cycles planned ahead (V, rad, rad/s)
    law: CascadeController

    def _stop_order(self, order: StopOrder) -> None:
        m = self._motion
        if self.mode is Mode.MOVING and order.move_id == m.id and m.track is not None:
            self.mode = Mode.STOPPING
            m.scale[_TARGET] = 0.0
            m.stop_cycle = self._trajectory_cycle

    def _pause_order(self, order: PauseOrder) -> None:
        m = self._motion
        if self.mode is Mode.MOVING and order.move_id == m.id:
            m.paused = order.paused
            m.scale[_TARGET] = 0.0 if order.paused else self._override

    def _speed_order(self, order: SpeedOrder) -> None:
        self._override = order.value
        m = self._motion
        if self.mode is Mode.MOVING and not m.paused:
            m.scale[_TARGET] = order.value

    def _move_order(self, order: MoveOrder, c: int) -> None:
        if self.mode not in (Mode.IDLE, Mode.HOLDING) or order.hold_id != self._hold.id:
            return  # dropped: the state changed since the move was planned
        m = self._motion
        m.track = order.track
        m.id = order.seq
        m.start = m.last = c
        m.end = c + order.track.table.n - 1
        m.paused = False
        m.stop_cycle = -1
        m.stop_from = ()
        m.events = order.events
        m.next_event = 0
        m.error_max = 0.0
        sc = m.scale
        sc[:] = 0.0
        sc[_R] = sc[_TARGET] = self._override  # from rest: the path's speed is 0 at s = 0
        self.mode = Mode.MOVING

    def _setpoint(self, c: int) -> FloatArray:
        """This cycle's setpoint rows (q, qd_ref, tau_ff, qd, x): the scaled path or the hold.

        The path position advances by the time scale (:func:`~.time_scaling.advance`); at
        full speed on a whole sample the prepared row is read as it is, otherwise the
        rows are interpolated and scaled (:func:`~.time_scaling.scaled_setpoint`). At the
        path's end, or at rest after a stop, the robot holds there (HOLDING).
        """
        m = self._motion
        track = m.track
        if track is None:
            return self._hold.rows
        sc = m.scale
        status = ADVANCING
        cycles = c - m.last
        if cycles > 0:
            m.last = c
            if sc[_R] == 1.0 and sc[_TARGET] == 1.0 and sc[_RD] == 0.0:
                s = sc[_S] + cycles  # full speed: no ramp to compute
                last = track.rows.shape[0] - 1
                if s >= last:
                    s = last
                    status = AT_END
                sc[_S] = s
            else:
                status = _advance(track.path, sc, self._scale_prm, cycles)
        if m.stop_cycle == c:
            m.stop_from = (float(sc[_S]), float(sc[_R]), float(sc[_RD]))
        if m.next_event < len(m.events):
            self._gripper(m, sc[_S] + self._event_ahead, status == AT_END)
        if status == AT_END:
            t = track.table.table
            k = track.rows.shape[0] - 1
            hold = self._hold
            hold.rows[:] = 0.0
            hold.rows[0] = t.q[k]
            hold.rows[4] = t.x[k]
            hold.rows[2] = t.tau_ff[k]
            return self._hold_here()
        s = sc[_S]
        if sc[_R] == 1.0 and sc[_RD] == 0.0 and s == math.floor(s):
            return track.rows[int(s)]  # type: ignore[no-any-return]
        rows = self._scaled
        _scaled_setpoint(track.path, sc, self._scale_prm, rows)
        if status == AT_REST and self.mode is Mode.STOPPING:
            self._hold.rows[:] = rows
            return self._hold_here()
        return rows

    def _plan_ahead(self) -> PlannedCommands | None:
        """The cycles planned after this one (``DriveCommand.*_ahead``), or None.

        Planned on a path read at full speed on a whole row, the prepared rows; not in a
        ramp of the time scale (a stop, a pause, an override), a hold, or mode ``paper``:
        the drive then holds the command.
        """
        m = self._motion
        track = m.track
        if track is None:
            return None
        sc = m.scale
        s = sc[_S]
        if sc[_R] != 1.0 or sc[_RD] != 0.0 or sc[_TARGET] != 1.0 or s != math.floor(s):
            return None
        n = self.law.plan_ahead(track.rows, int(s), self._sp, self._ahead)
        if not n:
            return None
        rows = self._ahead[:, :n].copy()
        gain = self.law.plan_gain
        return PlannedCommands(
            rows[0], rows[1], rows[2], gain[0], gain[1], self._planned_vacuum(m, int(s), n)
        )

    def _planned_vacuum(self, m: _Motion, s: int, n: int) -> int:
        """Bit ``d``: the gripper's output ``d + 1`` cycles on (path row ``s + 1 + d``).

        The events :meth:`_gripper` applies by then: those of the rows up to the row reached
        plus the events' look-ahead, and all of them at the path's end.
        """
        full = (1 << n) - 1
        bits = full if self._vacuum else 0
        events = m.events
        last = 0 if m.track is None else m.track.rows.shape[0] - 1
        at_end = max(last - s - 1, 0)  # the first cycle d at the path's end
        for i in range(m.next_event, len(events)):
            row, on = events[i]
            d = min(max(row - self._event_ahead - s - 1, 0), at_end)
            if d >= n:
                break
            kept = (1 << d) - 1  # the cycles before the event
            bits = (bits & kept) | (full & ~kept if on else 0)
        return bits

    def _gripper(self, m: _Motion, reached: float, end: bool) -> None:
        """Apply the gripper events of the rows up to ``reached`` (all of them at the end)."""
        events = m.events
        while m.next_event < len(events) and (end or events[m.next_event][0] <= reached):
            self._vacuum = events[m.next_event][1]
            m.next_event += 1

    def _hold_here(self) -> FloatArray:
        """End the active trajectory: hold the hold rows just written (mode HOLDING)."""
        self._hold.id += 1
        self._motion.track = None
        self.mode = Mode.HOLDING
        return self._hold.rows


# The step's globals, bound once (a module attribute costs one more look-up per use).
_advance = advance
_scaled_setpoint = scaled_setpoint
