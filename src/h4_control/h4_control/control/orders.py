"""The controller core's executor side: the orders of the mailbox (move, stop, enable, gains).

:class:`OrderDesk` runs in the service threads (the paper's mailbox "orders"). It may take
tens of milliseconds: planning a move or a stop happens here, never in the real-time step.
Each order goes to the step through its own single slot of :class:`~.records.OrderSlots`
with a global sequence number; the step's snapshot carries the highest one it has taken
(``order_ack``), so the desk knows when an order has reached the loop
(``ControllerConfig.order_timeout`` > 0 makes the handlers wait for it; 0, for the offline
simulation where the caller itself runs the steps, returns at once).

Refusals are answers, never exceptions: a handler that fails inside answers with the error.
"""

from __future__ import annotations

import math
import threading
import time
from typing import TYPE_CHECKING

import numpy as np

from h4_control.control.control_law import Gains
from h4_control.control.records import (
    ControllerConfig,
    CoreSnapshot,
    EnableOrder,
    GainsOrder,
    MoveOrder,
    MoveResult,
    OrderSlots,
    StopOrder,
    Track,
)
from h4_control.errors import ParameterError, PlanningError
from h4_control.interfaces import Mode, Space
from h4_kinematics.errors import H4KinematicsError

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from numpy.typing import NDArray

    from h4_control.control.planning import Planner
    from h4_control.control.trajectory import SampledTrajectory

    FloatArray = NDArray[np.float64]

__all__ = ["ENABLED_MODES", "OrderDesk", "prepare_track"]

ENABLED_MODES = (Mode.IDLE, Mode.MOVING, Mode.HOLDING)
"""The modes in which the amplifiers are on."""


def prepare_track(table: SampledTrajectory, braking: bool, config: ControllerConfig) -> Track:
    """A trajectory's rows as the step reads them, the feedforward columns shifted ahead.

    Args:
        table: the tabulated trajectory.
        braking: the trajectory is a stop's brake.
        config: the lookaheads (samples).

    Returns:
        The :class:`~.records.Track`: per row q, qd_ref (``velocity_lookahead`` ahead),
        tau_ff (``feedforward_lookahead`` ahead), qd, x.
    """
    t = table.table
    rows = np.stack(
        [
            t.q,
            _shifted(t.qd, config.velocity_lookahead),
            _shifted(t.tau_ff, config.feedforward_lookahead),
            t.qd,
            t.x,
        ],
        axis=1,
    )
    return Track(table, np.ascontiguousarray(rows, dtype=np.float64), braking)


def _shifted(column: FloatArray, lookahead: float) -> FloatArray:
    """``column`` read ``lookahead`` rows ahead, linearly interpolated, the last row held."""
    n = column.shape[0]
    pos = np.minimum(np.arange(n, dtype=np.float64) + lookahead, n - 1.0)
    k = np.minimum(np.floor(pos).astype(np.int64), n - 1)
    k1 = np.minimum(k + 1, n - 1)
    w = (pos - k)[:, None]
    return np.ascontiguousarray(column[k] * (1.0 - w) + column[k1] * w)


def _fmt_pose(x: Sequence[float] | FloatArray) -> str:
    return (
        f"[{x[0] * 1e3:.1f} mm, {x[1] * 1e3:.1f} mm, {x[2] * 1e3:.1f} mm, "
        f"{math.degrees(x[3]):.2f} deg]"
    )


class OrderDesk:
    """The executor side: plans, posts each order to its slot, answers from the snapshots.

    Args:
        config: the controller settings.
        planner: plans the moves and the stops (in this thread or in a process of its own).
        slots: the slots the real-time step reads.
        snapshot: returns the latest snapshot the step wrote.
    """

    def __init__(
        self,
        config: ControllerConfig,
        planner: Planner,
        slots: OrderSlots,
        snapshot: Callable[[], CoreSnapshot],
    ) -> None:
        self.config = config
        self.planner = planner
        self._slots = slots
        self._snapshot = snapshot
        self._lock = threading.Lock()
        self._seq = 0
        self._last_move: tuple[int, Track] | None = None

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def _wait_taken(self, seq: int, timeout: float | None = None) -> CoreSnapshot:
        """Poll the snapshot until the step has taken order ``seq`` or the timeout (s)."""
        limit = self.config.order_timeout if timeout is None else timeout
        snap = self._snapshot()
        if limit <= 0.0 or snap.order_ack >= seq:
            return snap
        deadline = time.monotonic() + limit
        while snap.order_ack < seq and time.monotonic() < deadline:
            time.sleep(self.config.period / 2.0)
            snap = self._snapshot()
        return snap

    def _not_taken(self) -> str | None:
        """Why a new order must wait: the previous one has not reached the loop yet."""
        snap = self._wait_taken(self._seq)
        if snap.order_ack < self._seq:
            return "busy: the previous order has not been taken by the control loop yet; retry"
        return None

    # --- move ------------------------------------------------------------------------------

    def handle_move(self, target: Sequence[float], space: int, duration: float) -> MoveResult:
        """Plan a move from the hold setpoint and hand it to the loop, or refuse it.

        Refusals (nothing moves): mode DISABLED ("disabled"), FAULT ("faulted", with the
        active faults), MOVING ("busy"), an order not yet taken by the loop ("busy"), and
        every refusal of :func:`h4_control.control.planner.plan_move`: NaN or infinite
        values, an unknown space, a negative duration, a target outside the cube, the theta
        range or the reachable set, a path through a badly conditioned region, a move too
        fast for the motors (with the minimum feasible duration).

        Args:
            target: x, y, z (m), theta (rad) for ``space`` 0 (Cartesian), q1..q4 (rad) for
                ``space`` 1 (joint).
            space: 0 = Cartesian straight line, 1 = quintic per joint.
            duration: duration (s); 0 = the fastest within the limits.

        Returns:
            The :class:`~.records.MoveResult`.
        """
        with self._lock:
            try:
                return self._handle_move(target, space, duration)
            except Exception as err:
                return MoveResult(
                    False, f"move refused: internal error: {type(err).__name__}: {err}"
                )

    def _handle_move(self, target: Sequence[float], space: int, duration: float) -> MoveResult:
        busy = self._not_taken()
        if busy is not None:
            return MoveResult(False, busy)
        snap = self._snapshot()
        if snap.mode == Mode.DISABLED:
            return MoveResult(False, "disabled: enable the controller first (enable true)")
        if snap.mode == Mode.FAULT:
            faults = "; ".join(snap.faults) or "unknown fault"
            return MoveResult(False, f"faulted: {faults}; clear with enable true")
        if snap.mode == Mode.MOVING:
            what = "a stop is in progress" if snap.braking else "a move is in progress"
            remaining = max(0, snap.trajectory_end - snap.cycle) * self.config.period
            return MoveResult(
                False,
                f"busy: {what} (ends in {remaining:.3f} s); moves are "
                "not preempted, retry when it has ended",
            )
        cfg = self.config
        try:
            plan = self.planner.move(
                snap.q_desired,
                target,
                space,
                duration,
                start_x=snap.x_desired,
                margin=cfg.margin,
                dt=cfg.period,
            )
        except PlanningError as err:
            return MoveResult(False, str(err))
        except (H4KinematicsError, ValueError, TypeError) as err:
            return MoveResult(False, f"move refused: {err}")
        seq = self._next_seq()
        track = prepare_track(plan.table, False, cfg)
        self._last_move = (seq, track)
        self._slots.move.write(MoveOrder(seq, snap.hold_id, track))
        self._slots.posted = seq
        space_name = Space(plan.space).name.lower()
        minimum = "" if math.isnan(plan.min_duration) else f" (fastest: {plan.min_duration:.3f} s)"
        msg = (
            f"accepted: {space_name} move of {plan.duration:.3f} s{minimum}, peak "
            f"{plan.peak_speed:.2f} m/s, {plan.peak_acceleration:.1f} m/s^2, peak joint "
            f"{plan.peak_joint_speed:.2f} rad/s, {plan.peak_torque:.2f} N m"
        )
        result = MoveResult(
            True,
            msg,
            plan.duration,
            plan.peak_speed,
            plan.peak_acceleration,
            seq,
        )
        if cfg.order_timeout > 0.0:
            after = self._wait_taken(seq)
            if after.order_ack >= seq and after.trajectory_id != seq:
                return MoveResult(
                    False,
                    f"refused: the controller changed state (mode "
                    f"{after.mode.name}) before the move could start",
                )
        return result

    # --- stop ------------------------------------------------------------------------------

    def handle_stop(self) -> tuple[bool, str]:
        """Decelerate to rest within the limits, never with a setpoint step.

        The brake (:func:`h4_control.control.planner.plan_stop`) starts from the trajectory's
        own setpoint (position, velocity, acceleration) at a predicted switch cycle, ``now +
        stop_allowance``, and the step switches to it exactly at that cycle. If the move
        ends first, the stop is a no-op (success).

        Returns:
            ``(success, message)``.
        """
        with self._lock:
            try:
                return self._handle_stop()
            except Exception as err:
                return False, f"stop failed: internal error: {type(err).__name__}: {err}"

    def _handle_stop(self) -> tuple[bool, str]:
        busy = self._not_taken()
        if busy is not None:
            return False, busy
        cfg = self.config
        allowance = cfg.stop_allowance
        for _ in range(4):
            snap = self._snapshot()
            if snap.mode != Mode.MOVING:
                state = {Mode.DISABLED: "disabled", Mode.FAULT: "faulted"}.get(
                    snap.mode, "already at rest"
                )
                return True, f"not moving: {state}"
            if snap.braking:
                return True, (
                    f"already stopping: at rest in "
                    f"{max(0, snap.trajectory_end - snap.cycle) * cfg.period:.3f} s"
                )
            if self._last_move is None or self._last_move[0] != snap.trajectory_id:
                return False, "stop failed: the active trajectory is unknown to the executor"
            move_id, track = self._last_move
            switch = snap.cycle + math.ceil(allowance / cfg.period - 1e-9)
            if switch >= snap.trajectory_end:
                left = (snap.trajectory_end - snap.cycle) * cfg.period
                return True, (
                    f"not moving for long: the move ends in {left:.3f} s, before "
                    "a brake could start; it ends at rest"
                )
            t = track.table.table
            k = switch - snap.trajectory_start
            plan = self.planner.stop(
                t.q[k],
                t.qd[k],
                t.qdd[k],
                x=t.x[k],
                margin=cfg.margin,
                dt=cfg.period,
            )
            now = self._snapshot().cycle
            if now + 1 < switch:
                seq = self._next_seq()
                brake = prepare_track(plan.table, True, cfg)
                self._slots.stop.write(StopOrder(seq, move_id, switch, brake))
                self._slots.posted = seq
                note = f"; {plan.message}" if plan.message else ""
                msg = (
                    f"stopping: brake of {plan.duration:.3f} s starting in "
                    f"{(switch - now) * cfg.period:.3f} s (cycle {switch}){note}"
                )
                if cfg.order_timeout > 0.0:
                    wait = (switch - now) * cfg.period + cfg.order_timeout
                    self._wait_taken(seq, wait)
                    if not self._brake_started(seq, switch, wait):
                        allowance *= 2.0  # the loop reached the switch too late: plan again
                        continue
                return True, msg
            allowance *= 2.0
        return False, (
            f"stop failed: planning the brake took longer than {allowance / 2.0:.3f} s four times"
        )

    def _brake_started(self, seq: int, switch: int, timeout: float) -> bool:
        """Whether the step started brake ``seq`` (or the move ended) once past ``switch``.

        A step that reaches the switch cycle more than ``late_stop_tolerance`` cycles late
        (this thread stalled) drops the brake rather than jump the setpoint; the caller then
        plans another one.
        """
        last = switch + self.config.late_stop_tolerance
        deadline = time.monotonic() + timeout
        snap = self._snapshot()
        while snap.mode == Mode.MOVING and snap.cycle <= last and time.monotonic() < deadline:
            time.sleep(self.config.period / 2.0)
            snap = self._snapshot()
        return snap.mode != Mode.MOVING or snap.trajectory_id == seq

    # --- enable ----------------------------------------------------------------------------

    def handle_enable(self, on: bool) -> tuple[bool, str]:
        """Enable (hold the measured pose, clear faults) or disable (zero command).

        Enabling works from DISABLED or FAULT and needs a fresh encoder sample (at most
        ``stale_limit`` cycles old). The step then holds the measured pose (mode IDLE) and
        sends ``enable = false`` for ``enable_low_cycles`` cycles, then true, which clears
        the drive's latched faults. Disabling: mode DISABLED, zero voltage, enable false.

        Args:
            on: True to enable, False to disable.

        Returns:
            ``(success, message)``.
        """
        with self._lock:
            try:
                return self._handle_enable(bool(on))
            except Exception as err:
                return False, f"enable failed: internal error: {type(err).__name__}: {err}"

    def _handle_enable(self, on: bool) -> tuple[bool, str]:
        cfg = self.config
        if not on:
            seq = self._next_seq()
            self._slots.enable.write(EnableOrder(seq, False))
            self._slots.posted = seq
            self._wait_taken(seq)
            return True, "disabled: zero voltage, drive enable false"
        busy = self._not_taken()
        if busy is not None:
            return False, busy
        snap = self._snapshot()
        if snap.mode in ENABLED_MODES:
            return True, f"already enabled (mode {snap.mode.name})"
        if snap.sample_age < 0 or snap.sample_age > cfg.stale_limit:
            last = (
                "none received"
                if snap.sample_age < 0
                else (f"the last one is {snap.sample_age} cycles old")
            )
            return False, (
                f"cannot enable: no fresh encoder sample ({last}; limit {cfg.stale_limit} cycles)"
            )
        seq = self._next_seq()
        self._slots.enable.write(EnableOrder(seq, True))
        self._slots.posted = seq
        cleared = f"; cleared faults: {'; '.join(snap.faults)}" if snap.faults else ""
        if cfg.order_timeout <= 0.0:
            return True, f"enabling: holding the measured pose from the next cycle{cleared}"
        after = self._wait_taken(seq)
        if after.order_ack < seq:
            return True, f"enable order sent; the control loop has not taken it yet{cleared}"
        if after.mode not in ENABLED_MODES:
            why = "; ".join(after.faults) or "no fresh encoder sample"
            return False, f"cannot enable: {why}"
        return True, f"enabled: holding {_fmt_pose(after.x_desired)}{cleared}"

    # --- gains -----------------------------------------------------------------------------

    def set_gains(self, gains: Gains) -> None:
        """Use new gains from the next cycle on (bumpless: the integrators are kept).

        Args:
            gains: the new gains, validated by construction.

        Raises:
            ParameterError: ``gains`` is not a :class:`~h4_control.control.control_law.Gains`.
        """
        if not isinstance(gains, Gains):
            msg = f"gains must be a control_law.Gains, got {gains!r}"
            raise ParameterError(msg)
        with self._lock:
            seq = self._next_seq()
            self._slots.gains.write(GainsOrder(seq, gains))
            self._slots.posted = seq
