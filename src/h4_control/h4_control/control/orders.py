"""The controller core's executor side: the orders of the mailbox (move, stop, enable, gains).

:class:`OrderDesk` runs in the service threads (the paper's mailbox "orders"). A move may take
tens of milliseconds to plan, here, never in the real-time step; a stop, a pause or a speed
change is only posted (the step ramps the time scale itself) and never waits behind a plan.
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
from typing import TYPE_CHECKING, Any

import numpy as np

from h4_control.control.control_law import Gains
from h4_control.control.records import (
    ControllerConfig,
    CoreSnapshot,
    EnableOrder,
    GainsOrder,
    MoveOrder,
    MoveResult,
    PauseOrder,
    SpeedOrder,
    StopOrder,
    Track,
)
from h4_control.control.time_scaling import path_terms, predict_rest
from h4_control.errors import ParameterError, PlanningError
from h4_control.interfaces import Mode, Space
from h4_control.validation import finite_float
from h4_kinematics.errors import H4KinematicsError

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from numpy.typing import NDArray

    from h4_control.control.planner_process import Planner
    from h4_control.control.program_planner import ProgramPlan
    from h4_control.control.trajectory import SampledTrajectory

    FloatArray = NDArray[np.float64]

__all__ = ["ENABLED_MODES", "OrderDesk", "prepare_track"]

ENABLED_MODES = (Mode.IDLE, Mode.MOVING, Mode.HOLDING, Mode.STOPPING)
"""The modes in which the amplifiers are on."""


def prepare_track(
    table: SampledTrajectory, path: FloatArray | None, config: ControllerConfig
) -> Track:
    """A trajectory's rows as the step reads them, the feedforward columns shifted ahead.

    Args:
        table: the tabulated trajectory.
        path: its samples with the torque terms of time scaling
            (:func:`~.time_scaling.path_terms`); None = computed here without torque terms.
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
    if path is None:
        path = path_terms(table, None)
    return Track(table, np.ascontiguousarray(rows, dtype=np.float64), path)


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
        post: hands an order to the step: ``post(kind, order)`` with a slot name of
            :class:`~.records.OrderSlots` (its :meth:`~.records.OrderSlots.post`, or the
            connection to the loop's process).
        snapshot: returns the latest snapshot the step wrote.
        scale_params: the step's time-scaling parameters
            (:func:`~.time_scaling.scale_params`), for the predictions of stops and pauses.
    """

    def __init__(
        self,
        config: ControllerConfig,
        planner: Planner,
        post: Callable[[str, Any], None],
        snapshot: Callable[[], CoreSnapshot],
        scale_params: FloatArray,
    ) -> None:
        self.config = config
        self.planner = planner
        self._send = post
        self._snapshot = snapshot
        self._scale_params = scale_params
        self._lock = threading.Lock()  # one move or enable at a time
        self._motion_lock = threading.Lock()  # stops, pauses, speed: never behind a plan
        self._seq_lock = threading.Lock()
        self._seq = 0
        self._stops = 0  # stop requests so far: a move planned across one is dropped
        self._awaited = 0  # seq of the newest order whose taking the step acknowledges
        self._speed = config.speed_scaling
        self.payload_mass = 0.0
        """The payload the model of a program carries between a pick and a place (kg)."""
        self._last_move: tuple[int, Track] | None = None

    def _next_seq(self) -> int:
        with self._seq_lock:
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

    def _remaining(self, snap: CoreSnapshot) -> str:
        """How long the active move still runs at its current speed scale, in words."""
        last = self._last_move
        if snap.speed_scale <= 0.0 or last is None or last[0] != snap.trajectory_id:
            return "paused on its path" if snap.speed_scale <= 0.0 else "running"
        left = (last[1].path.shape[0] - 1 - snap.path_position) * self.config.period
        return f"ends in {left / snap.speed_scale:.3f} s at speed scale {snap.speed_scale:.2f}"

    def _not_taken(self) -> str | None:
        """Why a new order must wait: the previous one has not reached the loop yet."""
        snap = self._wait_taken(self._awaited)
        if snap.order_ack < self._awaited:
            return "busy: the previous order has not been taken by the control loop yet; retry"
        return None

    # --- move ------------------------------------------------------------------------------

    def handle_move(
        self, target: Sequence[float], space: int, duration: float, max_speed: float = 0.0
    ) -> MoveResult:
        """Plan a move from the hold setpoint and hand it to the loop, or refuse it.

        Refusals (nothing moves): mode DISABLED ("disabled"), FAULT ("faulted", with the
        active faults), MOVING or STOPPING ("busy"; "paused" while paused), a speed override
        of 0, a stop requested while the move was planned, an order not yet taken by the
        loop ("busy"), and
        every refusal of :func:`h4_control.control.planner.plan_move`: NaN or infinite
        values, an unknown space, a negative duration, a target outside the cube, the theta
        range or the reachable set, a path through a badly conditioned region, a move too
        fast for the motors (with the minimum feasible duration).

        Args:
            target: x, y, z (m), theta (rad) for ``space`` 0 (Cartesian), q1..q4 (rad) for
                ``space`` 1 (joint).
            space: 0 = Cartesian straight line, 1 = quintic per joint.
            duration: duration (s); 0 = the fastest within the limits.
            max_speed: the paper's "maximal velocity": m/s at the nacelle point (Cartesian),
                rad/s per joint (joint); 0 = only the motors' limits.

        Returns:
            The :class:`~.records.MoveResult`.
        """
        with self._lock:
            try:
                return self._handle_move(target, space, duration, max_speed)
            except Exception as err:
                return MoveResult(
                    False, f"move refused: internal error: {type(err).__name__}: {err}"
                )

    def _handle_move(
        self, target: Sequence[float], space: int, duration: float, max_speed: float
    ) -> MoveResult:
        stops = self._stops
        busy = self._busy()
        if busy is not None:
            return MoveResult(False, busy)
        snap = self._snapshot()
        refusal = self._unable(snap)
        if refusal is not None:
            return MoveResult(False, refusal)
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
                max_speed=max_speed,
            )
        except PlanningError as err:
            return MoveResult(False, str(err))
        except (H4KinematicsError, ValueError, TypeError) as err:
            return MoveResult(False, f"move refused: {err}")
        if self._stops != stops:
            return MoveResult(False, "stopped: a stop was requested while the move was planned")
        seq = self._next_seq()
        track = prepare_track(plan.table, plan.path, cfg)
        self._last_move = (seq, track)
        self._post("move", MoveOrder(seq, snap.hold_id, track))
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

    # --- program ---------------------------------------------------------------------------

    def handle_program(
        self, waypoints: Sequence[Any], loop: int
    ) -> tuple[MoveResult, ProgramPlan | None]:
        """Plan a program from the hold setpoint and hand it to the loop as one trajectory.

        The refusals of a move (disabled, faulted, busy, paused, speed 0) and every refusal
        of :func:`~h4_control.control.program_planner.plan_program`, which names the
        waypoint and the reason. The legs use ``config.program_margin`` of the motors; the
        model carries :attr:`payload_mass` between a pick and a place. The gripper's events
        travel with the trajectory (:class:`.MoveOrder`).

        Args:
            waypoints: the program's waypoints (records, messages or mappings).
            loop: runs of the program (0 = once).

        Returns:
            The answer and, when accepted, the plan (its rows of the waypoints, its times).
        """
        with self._lock:
            try:
                return self._handle_program(waypoints, loop)
            except Exception as err:
                why = f"program refused: internal error: {type(err).__name__}: {err}"
                return MoveResult(False, why), None

    def _handle_program(
        self, waypoints: Sequence[Any], loop: int
    ) -> tuple[MoveResult, ProgramPlan | None]:
        stops = self._stops
        snap = self._snapshot()
        refusal = self._busy() or self._unable(snap)
        if refusal is not None:
            return MoveResult(False, refusal), None
        cfg = self.config
        try:
            planned = self.planner.program_plan(
                waypoints,
                snap.q_desired,
                start_x=snap.x_desired,
                margin=cfg.program_margin,
                dt=cfg.period,
                payload_mass=self.payload_mass,
                loop=int(loop),
            )
        except PlanningError as err:
            return MoveResult(False, str(err)), None
        except (H4KinematicsError, ValueError, TypeError) as err:
            return MoveResult(False, f"program refused: {err}"), None
        if self._stops != stops:
            return MoveResult(False, "stopped: a stop was requested while it was planned"), None
        plan = planned.plan
        seq = self._next_seq()
        track = prepare_track(plan.table, planned.path, cfg)
        self._last_move = (seq, track)
        self._post("move", MoveOrder(seq, snap.hold_id, track, plan.events))
        msg = (
            f"accepted: program of {len(plan.legs)} legs, {plan.duration:.3f} s, cycle "
            f"{plan.cycle_time:.3f} s (bound {plan.bound:.3f} s), peak {plan.peak_speed:.2f} "
            f"m/s, {plan.peak_acceleration:.1f} m/s^2"
        )
        result = MoveResult(True, msg, plan.duration, plan.peak_speed, plan.peak_acceleration, seq)
        if cfg.order_timeout > 0.0:
            after = self._wait_taken(seq)
            if after.order_ack >= seq and after.trajectory_id != seq:
                why = f"refused: the controller changed state (mode {after.mode.name})"
                return MoveResult(False, why), None
        return result, plan

    def _busy(self) -> str | None:
        """Why no new motion may be posted now: the previous order not yet taken."""
        return self._not_taken()

    def _unable(self, snap: CoreSnapshot) -> str | None:
        """Why no motion can start from the state ``snap``, or None."""
        if snap.mode == Mode.DISABLED:
            return "disabled: enable the controller first (enable true)"
        if snap.mode == Mode.FAULT:
            faults = "; ".join(snap.faults) or "unknown fault"
            return f"faulted: {faults}; clear with enable true"
        if snap.mode == Mode.MOVING and snap.paused:
            return "paused: a move is paused; resume or stop it first"
        if snap.mode in (Mode.MOVING, Mode.STOPPING):
            stopping = snap.mode == Mode.STOPPING
            what = "a stop is in progress" if stopping else "a move is in progress"
            return (
                f"busy: {what} ({self._remaining(snap)}); moves are "
                "not preempted, retry when it has ended"
            )
        if self._speed == 0.0:
            return "speed_scaling is 0: raise it (e.g. h4 speed 100) to move"
        return None

    # --- stop, pause, resume, speed ---------------------------------------------------------

    def handle_stop(self) -> tuple[bool, str]:
        """Stop the running move on its path (IEC 60204-1 category 2: controlled, power kept).

        The step itself ramps the time scale to 0 from the cycle that takes the order (mode
        STOPPING), then holds where it stopped (HOLDING); nothing is planned here. The
        answer gives the stopping time and the nacelle's distance, predicted from the first
        STOPPING state with the step's own ramp (:func:`~.time_scaling.predict`).

        Returns:
            ``(success, message)``.
        """
        with self._motion_lock:
            try:
                return self._handle_stop()
            except Exception as err:
                return False, f"stop failed: internal error: {type(err).__name__}: {err}"

    def _handle_stop(self) -> tuple[bool, str]:
        self._stops += 1
        snap = self._snapshot()
        if snap.mode not in (Mode.MOVING, Mode.STOPPING):
            state = {Mode.DISABLED: "disabled", Mode.FAULT: "faulted"}.get(
                snap.mode, "already at rest"
            )
            return True, f"not moving: {state}"
        if snap.mode == Mode.STOPPING:
            return True, f"already stopping{self._prediction(snap)}"
        seq = self._post("stop", StopOrder(self._next_seq(), snap.trajectory_id))
        if self.config.order_timeout <= 0.0:  # the caller steps the loop: from the next cycle
            return True, f"stopping from the next cycle{self._prediction(snap, 1)}"
        after = self._wait_taken(seq)
        if after.mode == Mode.STOPPING:
            return True, f"stopping{self._prediction(after)}"
        if after.order_ack < seq:
            return True, "stop order sent; the control loop has not taken it yet"
        return True, f"stopped: {after.mode.name}"

    def _prediction(self, snap: CoreSnapshot, ahead: int = 0) -> str:
        """'': at rest in T s after D mm', from the scaling state of ``snap``.

        From the first STOPPING state when ``snap`` is one of the stop's (it may be a later
        one); otherwise from ``snap``, the ramp starting ``ahead`` cycles after it.
        """
        last = self._last_move
        if last is None or last[0] != snap.trajectory_id:
            return ""
        s, r, rd = snap.path_position, snap.speed_scale, snap.scale_rate
        if snap.mode == Mode.STOPPING and len(snap.stop_from) == 3:
            s, r, rd = snap.stop_from
        cycles, length = predict_rest(last[1].path, s, r, rd, self._scale_params)
        return (
            f": at rest in {(cycles + ahead) * self.config.period:.3f} s after "
            f"{length * 1e3:.2f} mm on the path (speed scale {snap.speed_scale:.2f})"
        )

    def handle_pause(self, paused: bool) -> tuple[bool, str]:
        """Pause (ramp the time scale to 0 on the path and hold there) or resume the move.

        Refused when no move runs, while stopping, a pause when paused and a resume when
        not paused.

        Args:
            paused: True to pause, False to resume.

        Returns:
            ``(success, message)``.
        """
        with self._motion_lock:
            try:
                return self._handle_pause(bool(paused))
            except Exception as err:
                verb = "pause" if paused else "resume"
                return False, f"{verb} failed: internal error: {type(err).__name__}: {err}"

    def _handle_pause(self, paused: bool) -> tuple[bool, str]:
        verb = "pause" if paused else "resume"
        snap = self._snapshot()
        if snap.mode == Mode.STOPPING:
            return False, f"cannot {verb}: the move is stopping"
        if snap.mode != Mode.MOVING:
            return False, f"cannot {verb}: no move is running (mode {snap.mode.name})"
        if snap.paused == paused:
            return False, f"cannot {verb}: the move is {'already' if paused else 'not'} paused"
        seq = self._post("pause", PauseOrder(self._next_seq(), snap.trajectory_id, paused))
        after = self._wait_taken(seq)
        if paused:
            return True, f"pausing on the path{self._prediction(after)}"
        return True, f"resuming at speed scale {self._speed:.2f}"

    def set_speed_scaling(self, value: float) -> None:
        """The speed override (0..1) for the running move and the next ones.

        Args:
            value: the time scale to run at (dimensionless).

        Raises:
            ParameterError: not a finite number in [0, 1].
        """
        v = finite_float("speed_scaling", value, low=0.0, high=1.0)
        with self._motion_lock:
            self._speed = v
            self._post("speed", SpeedOrder(self._next_seq(), v))

    def _post(self, kind: str, order: Any) -> int:
        """Hand ``order`` to the step's slot ``kind``; return its seq.

        The step acknowledges the orders it takes (``order_ack``) except the speed and the
        gains (fire and forget: they may come from another writer than the services).
        """
        if kind not in ("speed", "gains"):
            self._awaited = int(order.seq)
        self._send(kind, order)
        return int(order.seq)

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
            self._post("enable", EnableOrder(seq, False))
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
        self._post("enable", EnableOrder(seq, True))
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
            self._post("gains", GainsOrder(seq, gains))
