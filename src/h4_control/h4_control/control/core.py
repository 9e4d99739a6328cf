"""The controller's pure core: the paper's RTX process without ROS.

:class:`ControllerCore` has an executor side (the order handlers, :meth:`~ControllerCore.snapshot`)
and a real-time side, :meth:`ControllerCore.step`, called once per control period: it never
waits on a lock and never raises (every failure is mode FAULT with a zero command), and its
numbers run in the kernels of :mod:`h4_control.control.core_kernels`
(:meth:`~ControllerCore.warm_up` compiles them before the loop starts). Its parts: the
executor side in :mod:`~h4_control.control.core_executor`, the motion (orders, setpoint) in
:mod:`~h4_control.control.motion`, the faults in :mod:`~h4_control.control.core_faults`, the
step's state records in :mod:`~h4_control.control.core_state`. The modes, the faults, the
timing convention (the one-sample delay, the feedforward look-ahead) and the enable
sequence: ``doc/controller.md`` (The core's step).
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np

from h4_control.control import core_kernels as ck
from h4_control.control.control_law import CascadeController, ControlStatus
from h4_control.control.core_executor import ExecutorSide
from h4_control.control.core_faults import _ENABLED_BIT, FaultSide
from h4_control.control.core_state import (
    FK_MAX_ITER,
    FK_STEP_TOLERANCE,
    _DriveLink,
    _Faults,
    _forward_state,
    _Inbox,
    _Sample,
)
from h4_control.control.motion import _R, _RD, _S, MotionSide, _Hold, _Motion
from h4_control.control.orders import ENABLED_MODES, OrderDesk
from h4_control.control.planner import Limits
from h4_control.control.planner_process import Planner, PlanningContext
from h4_control.control.records import (
    ControllerConfig,
    CoreSnapshot,
    DriveOutput,
    EnableOrder,
    GainsOrder,
    MoveResult,
    OrderSlots,
)
from h4_control.control.time_scaling import (
    ScaleLimits,
    advance,
    predict,
    scale_params,
    scaled_setpoint,
)
from h4_control.interfaces import AHEAD_CYCLES, STATE_ROW_NAMES, DriveStatus, Mode
from h4_control.jit import warm_up as run_warm_up
from h4_control.model.dynamics import H4Dynamics, ScalarInverseDynamics

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import NDArray

    from h4_control.model.robot_params import RobotModel

    FloatArray = NDArray[np.float64]

__all__ = [
    "FK_MAX_ITER",
    "FK_STEP_TOLERANCE",
    "ControllerConfig",
    "ControllerCore",
    "CoreSnapshot",
    "DriveOutput",
    "MoveResult",
    "RobotTime",
]

_ENABLED = ENABLED_MODES
_I64 = np.dtype(np.int64)
_Q_ROW = STATE_ROW_NAMES.index("q")
_QD_ROW = STATE_ROW_NAMES.index("qd")
_X_ROW = STATE_ROW_NAMES.index("x")
_AT_REST = (0.0, 0.0, 0.0, 0.0)  # joint rates and accelerations of a hold (rad/s, rad/s^2)
_VOLTAGE_ROW = STATE_ROW_NAMES.index("voltage")
_XD_ROW = STATE_ROW_NAMES.index("x_desired")


class RobotTime:
    """The robot's time of each encoder sample, on the controller's cycle clock (cycles).

    The realtime drive advances its simulated robot by one period in each cycle it runs,
    numbered by the sample's ``seq``: when the drive's thread stalls, its robot pauses. So the
    robot's time of sample ``seq`` is ``seq + base``, with ``base`` the least ``wall - seq``
    seen, ``wall`` being when the drive took the sample on the controller's cycle clock (from
    the two stamps): the first sample taken on time sets it, and a drive that skipped
    deadlines shows a larger ``wall - seq`` from then on, its robot that far behind. A
    counter that does not go on (a new drive) starts it again.
    """

    def __init__(self) -> None:
        self._base = math.inf
        self._seq = -1

    def of(self, seq: int, wall: float) -> float:
        """The robot's time (cycles) of sample ``seq``, taken at ``wall`` (cycles).

        Returns infinity for a sample whose ``wall`` is not a number (no time known).
        """
        if seq <= self._seq:
            self._base = math.inf
        self._seq = seq
        base = wall - seq
        if base < self._base:
            self._base = base
        return seq + self._base


class ControllerCore(ExecutorSide, MotionSide, FaultSide):
    """The controller without ROS: orders on the executor side, :meth:`step` in the loop.

    Args:
        robot: the robot design (kinematics, nominal dynamics, motors).
        config: the controller settings.
        planner: makes the planner of the orders from the robot's models and limits: by
            default :class:`~h4_control.control.planner_process.Planner` (in the caller's thread);
            the live node passes :class:`~h4_control.control.planner_process.PlannerProcess`.

    Raises:
        ParameterError: a bad configuration.
    """

    def __init__(
        self,
        robot: RobotModel,
        config: ControllerConfig | None = None,
        planner: Callable[[PlanningContext], Planner] = Planner,
    ) -> None:
        self.robot = robot
        self.config = cfg = ControllerConfig() if config is None else config
        self.kin = robot.kin
        self.dynamics = H4Dynamics(robot.kin, robot.dynamics)
        base = cfg.limits if cfg.limits is not None else Limits.from_motors(robot.motors)
        self.limits = base.resolved(robot.kin.geometry)
        self.gravity = ScalarInverseDynamics(self.dynamics)
        """Joint torques of the nominal model at one pose (N·m): the hold's feedforward."""
        self._slots = OrderSlots()
        planning = PlanningContext(self.kin, self.dynamics.inverse_dynamics, self.limits)
        self.planning = planning
        """What planning needs from the robot (models, limits): a mailbox process plans too."""
        self.planner = planner(planning)
        """Plans the orders' moves."""
        dyn = self.dynamics
        self._scale_prm = scale_params(
            ScaleLimits(
                cfg.scale_rate_limit,
                cfg.scale_acceleration_limit,
                max(cfg.margin, cfg.program_margin) * self.limits.peak_torque,  # a program's too
            ),
            cfg.period,
            cfg.feedforward_lookahead,
            cfg.velocity_lookahead,
            (dyn.viscous, dyn.coulomb, dyn.friction_velocity),
        )
        self._desk = OrderDesk(cfg, self.planner, self._slots.post, self.snapshot, self._scale_prm)

        # The cycle's state block (rows of interfaces.STATE_ROWS): the kernels write it in
        # place; the snapshot is a copy of it.
        block = np.full((ck.SNAPSHOT_ROWS, 4), np.nan)
        block[_VOLTAGE_ROW] = 0.0
        # The step publishes each snapshot by replacing this one reference (atomic: a reader
        # sees the previous snapshot or the new one, each complete and never changed).
        self._last = CoreSnapshot(
            cycle=-1, mode=Mode.DISABLED, block=block, lateness=0.0, compute_time=0.0, faults=()
        )
        self._block = block.copy()
        self._voltage: FloatArray = self._block[_VOLTAGE_ROW]

        # --- real-time side (pre-allocated) ------------------------------------------------
        motors = robot.motors
        self.law = CascadeController(
            cfg.gains,
            amplifier_gain=motors.amplifier_gain,
            counts_per_rev=motors.encoder_counts_per_rev,
            dt=cfg.period,
        )
        self._peak_error = self.law.peak_error  # largest |q_ref - q| and its joint
        self._law_state = self.law.state  # the law's (12, 4) state, read by the publication
        self._law_time: float = -1  # sampling time (cycles) of the sample the law last took
        self._tracked = False  # this cycle took a current sample: its error counts
        self._control_status = ControlStatus.OK
        self.mode = Mode.DISABLED
        self.cycle = -1
        self._sample = _Sample(
            counts=np.zeros(4, dtype=np.int64),
            fk=_forward_state(robot, 2.0 * math.pi / motors.encoder_counts_per_rev),
            geometry=ck.forward_geometry(robot.kin.geometry),
        )
        self._hold = _Hold(np.zeros((ck.SETPOINT_ROWS, 4)))
        self._motion = _Motion()
        self._override = cfg.speed_scaling  # the speed override of the moves (0..1)
        self._vacuum = False  # the gripper's output
        # A gripper event takes effect when the torque feedforward (read this many samples
        # ahead) reaches its row, so the mass in the model and in the plant change together.
        self._event_ahead = round(cfg.feedforward_lookahead)
        self._scaled = np.zeros((ck.SETPOINT_ROWS, 4))  # setpoint rows read off full speed
        self._ahead = np.zeros((3, AHEAD_CYCLES, 4))  # the cycles planned ahead (V, rad, rad/s)
        self._link = _DriveLink()
        self._inbox = _Inbox()
        self._faults = _Faults()
        mask = int(DriveStatus.WATCHDOG | DriveStatus.OVERTRAVEL | DriveStatus.BAD_COMMAND)
        if cfg.overspeed_fault:
            mask |= int(DriveStatus.OVERSPEED)
        self._fault_mask = mask
        self._status_mask = mask | _ENABLED_BIT  # fault bits and ENABLED: all fine = ENABLED
        # The settings the step reads every cycle, as plain attributes.
        self._stale_limit = cfg.stale_limit
        self._following_limit = cfg.following_error_limit
        self._period = cfg.period
        self._command = ck.COMMAND_KEEP  # what the publication does to the voltage row
        self._sp = self._hold.rows  # this cycle's setpoint rows, for the snapshot ...
        self._sp_measured = True  # ... or the measurement (DISABLED, FAULT)
        self._robot_clock = cfg.robot_clock
        self._trajectory_cycle = -1  # the cycle the trajectory is read at (robot_clock)

    def warm_up(self) -> float:
        """Compile the step's kernels, or load them from the cache, before the loop starts.

        Runs each kernel once on scratch copies of the real-time state (nothing of this
        core changes), with the argument types the step passes; without it the first
        enabled cycles would compile (seconds on a fresh install).

        Returns:
            The seconds it took: the compile time on a first start, the cache load after.
        """
        gains = self.config.gains
        motors = self.robot.motors
        hold = self._hold.rows.copy()
        s = self._sample

        def forward() -> None:
            counts = s.counts.copy()
            ck.sample_pose(counts, counts, self._block.copy(), s.fk.copy(), s.geometry)

        def law() -> CascadeController:
            ctl = CascadeController(
                gains,
                amplifier_gain=motors.amplifier_gain,
                counts_per_rev=motors.encoder_counts_per_rev,
                dt=self.config.period,
            )
            ctl.step(np.zeros(4, dtype=np.int64), hold, self.config.period)
            return ctl

        def estimate() -> None:
            state = np.zeros((ck.LAW_STATE_ROWS, 4))
            ck.velocity_estimate(s.counts.copy(), 1e-3, 1e-5, gains.velocity_cutoff, 1e-3, state)

        def publish() -> None:
            state = np.zeros((ck.LAW_STATE_ROWS, 4))
            ck.publish_rows(self._block.copy(), hold, False, state, ck.COMMAND_LAW)
            rows = np.zeros((3, ck.SETPOINT_ROWS, 4))
            params = np.zeros(ck.LAW_PARAM_SIZE)
            ck.plan_ahead(rows, 0, hold, params, state, np.zeros((3, AHEAD_CYCLES, 4)))

        def scaling() -> None:
            path = np.zeros((3, 8, 4))
            sc = np.array([0.5, 0.5, -1.0, 0.0, 0.0, 0.0])
            advance(path, sc, self._scale_prm, 1)
            scaled_setpoint(path, sc, self._scale_prm, np.zeros((ck.SETPOINT_ROWS, 4)))
            predict(path, sc, self._scale_prm, 3, np.zeros(2))

        return run_warm_up(forward, law, estimate, publish, scaling)

    # ================================================================== real-time side

    def step(
        self,
        counts: NDArray[np.int64] | None,
        drive_status: int,
        command_seq_echo: int,
        cycle: int,
        lateness: float = 0.0,
        sample_time: float | None = None,
    ) -> DriveOutput:
        """One control period: encoder sample in, drive command out. Never raises.

        Args:
            counts: the newest encoder counts (4,) int64 (654000 per revolution), or None
                when no new sample arrived this cycle.
            drive_status: the drive's status bits (``EncoderCounts.status``).
            command_seq_echo: the drive's ``command_seq`` (seq of the last command applied).
            cycle: the cycle number (deadlines since the loop started).
            lateness: this cycle's wake-up lateness, copied into the snapshot (s).
            sample_time: the robot's time of ``counts`` on this clock (cycles, a float:
                ``cycle - 0.5`` for the graph's phases when neither loop stalled; see
                :class:`RobotTime`). None: ``cycle`` (the offline simulation, the lockstep
                clock). The velocity estimate divides by the time between samples; with
                ``robot_clock`` the trajectory is read at the cycle whose deadline follows
                the newest sample.

        Returns:
            The command: voltages (V), enable, and the seq to publish.
        """
        t0 = _perf_ns()
        try:
            self._step(counts, drive_status, command_seq_echo, cycle, sample_time)
        except Exception as err:
            self._internal_fault(err)
        kind = self._command
        try:
            voltage = self._publish(lateness, t0)
        except Exception:  # a missed snapshot is written next cycle; the command is not lost
            voltage = self._apply_command()
        ahead = None
        if kind == _LAW:
            try:
                ahead = self._plan_ahead()
            except Exception:  # the drive then holds the command
                ahead = None
        enable = self._link.enable
        # tuple.__new__: the NamedTuple without its Python-level __new__ (every field given).
        return _new_tuple(
            DriveOutput,
            (voltage, enable, self.cycle, self._vacuum, kind == _KEEP and enable, ahead),
        )

    def _apply_command(self) -> FloatArray:
        """The voltage of this cycle's command, applied without the kernel (fallback)."""
        if self._command == ck.COMMAND_LAW:
            self._voltage[:] = self.law.voltage
        elif self._command == ck.COMMAND_ZERO:
            self._voltage[:] = 0.0
        self._command = ck.COMMAND_KEEP
        return self._voltage.copy()

    def _cycle_of(self, cycle: object) -> int:
        c: int
        try:
            c = int(cycle)  # type: ignore[call-overload]
        except (TypeError, ValueError, OverflowError):
            c = self.cycle + 1
        if c <= self.cycle:
            c = self.cycle + 1
        return c

    def _read(self, counts: object) -> bool:
        """Take a new encoder sample into the sample's counts, ``q`` and ``x``.

        The forward model is one solve of the paper's recurrence per sample
        (:func:`h4_control.control.core_kernels.sample_pose`): from the pose extrapolated
        from the last two samples the update is at most ~1e-4 m (55 m/s^2 x 1 ms^2), and
        Newton's quadratic convergence leaves an error of ~1e-8 m after it, far below the
        encoder resolution (~3e-6 m at the nacelle). A larger update iterates on.

        Returns:
            False if there is no sample or an invalid one (its reason in ``bad``).
        """
        if counts is None:
            return False
        s = self._sample
        if type(counts) is np.ndarray and counts.dtype is _I64 and counts.shape == (4,):
            if (flags := counts.flags).c_contiguous and flags.writeable:
                sample = counts  # the kernel's own argument type: it copies it into counts
            else:  # another layout would compile another specialization of the kernel
                s.counts[:] = counts
                sample = s.counts
        else:
            try:
                a = np.asarray(counts, dtype=np.float64)
                ok = (
                    a.shape == (4,)
                    and bool(np.all(np.isfinite(a)))
                    and bool(np.all(np.abs(a) < 2.0**62))
                    and bool(np.all(a == np.floor(a)))
                )
            except (TypeError, ValueError, OverflowError):
                ok = False
            if not ok:
                s.bad = f"invalid encoder sample {counts!r:.80}"
                return False
            s.counts[:] = a.astype(np.int64)
            sample = s.counts
        status = _sample_pose(sample, s.counts, self._block, s.fk, s.geometry)
        if status:
            why = ck.forward_message(status, s.fk[8:16], FK_STEP_TOLERANCE, FK_MAX_ITER)
            q = self._block[_Q_ROW]
            s.fk_error = (
                f"forward model fails at the measured joints {np.round(q, 4).tolist()} rad: {why}"
            )
        elif s.fk_error:
            s.fk_error = ""
        return True

    def _orders(self, c: int, tc: int) -> None:
        slots = self._slots
        inbox = self._inbox
        posted = slots.posted
        if posted == inbox.posted_seen:
            return  # no new order: the slots are not even looked at
        enable = slots.enable.read_rt().value
        if enable is not None and enable.seq > inbox.enable:
            inbox.enable = enable.seq
            inbox.ack = max(inbox.ack, enable.seq)
            self._enable_order(enable, c)
        gains = slots.gains.read_rt().value
        if gains is not None and gains.seq > inbox.gains:
            inbox.gains = gains.seq  # not acknowledged: gains and speed are fire and forget
            self._gains_order(gains)
        if self._link.low_left == 0:  # a move waits until the drive enable sequence is done
            move = slots.move.read_rt().value
            if move is not None and move.seq > inbox.move:
                inbox.move = move.seq
                inbox.ack = max(inbox.ack, move.seq)
                self._move_order(move, tc)
        stop = slots.stop.read_rt().value
        if stop is not None and stop.seq > inbox.stop:
            inbox.stop = stop.seq
            inbox.ack = max(inbox.ack, stop.seq)
            self._stop_order(stop)
        pause = slots.pause.read_rt().value
        if pause is not None and pause.seq > inbox.pause:
            inbox.pause = pause.seq
            inbox.ack = max(inbox.ack, pause.seq)
            self._pause_order(pause)
        speed = slots.speed.read_rt().value
        if speed is not None and speed.seq > inbox.speed:
            inbox.speed = speed.seq
            self._speed_order(speed)
        # A slot read fails only while the executor writes it, and then ``posted`` changes
        # after the write, so the slots are polled again; a move waits while enable is low.
        inbox.posted_seen = posted if self._link.low_left == 0 else -1

    def _gains_order(self, order: GainsOrder) -> None:
        self.law.set_gains(order.gains, self._sp)

    def _enable_order(self, order: EnableOrder, c: int) -> None:
        m = self._motion
        link = self._link
        if not order.on:
            self.mode = Mode.DISABLED
            m.track = None
            link.low_left = 0
            self.law.zero()
            return
        if self.mode in _ENABLED:
            return
        s = self._sample
        if not s.have or s.missed > self.config.stale_limit or s.fk_error:
            return  # refused: the executor sees the mode unchanged
        self._faults.active.clear()
        self._faults.shown = ()
        hold = self._hold
        q = self._block[_Q_ROW]
        x = self._block[_X_ROW]
        hold.rows[0] = q
        hold.rows[4] = x
        try:
            tau = self.gravity(q, _AT_REST, _AT_REST, x)
            hold.rows[2] = tau
            if not np.all(np.isfinite(hold.rows[2])):
                hold.rows[2] = 0.0
        except Exception:  # a singular pose: hold without gravity feedforward
            hold.rows[2] = 0.0
        hold.id += 1
        m.track = None
        self.law.reset(s.counts)
        self._law_time = s.time
        self.mode = Mode.IDLE
        link.low_left = self.config.enable_low_cycles
        link.enable_seq = -1
        link.confirmed = False

    def _observe(self) -> None:
        """The velocity estimate from this cycle's sample, without a command."""
        law = self.law
        t = self._sample.time
        h = (t - self._law_time) * self._period
        self._law_time = t
        ck.velocity_estimate(
            self._sample.counts, h, law.rad_per_count, law.gains.velocity_cutoff, law.dt, law.state
        )

    def _step(
        self,
        counts: object,
        drive_status: object,
        echo_in: object,
        cycle: object,
        sample_time: float | None = None,
    ) -> None:
        c = cycle if type(cycle) is int and cycle > self.cycle else self._cycle_of(cycle)
        self.cycle = c
        s = self._sample
        s.bad = ""
        self._tracked = False
        self._command = _KEEP  # no new sample: the previous command is repeated
        if type(drive_status) is int:
            status = drive_status
        else:
            try:
                status = int(drive_status)  # type: ignore[call-overload]
            except (TypeError, ValueError, OverflowError):
                status = -1
        if type(echo_in) is int:
            echo = echo_in
        else:
            try:
                echo = int(echo_in)  # type: ignore[call-overload]
            except (TypeError, ValueError, OverflowError):
                echo = -1
        new = self._read(counts)
        if new:
            s.have = True
            s.cycle = c
            previous = s.time
            s.time = c
            # The sample's time (the robot's, on this clock) when told: a time that is not a
            # number or not after the previous sample's says nothing, the cycle's is used.
            if sample_time is not None and previous < sample_time < math.inf:
                s.time = sample_time
            if self._robot_clock:
                own = math.ceil(s.time)  # the cycle whose deadline follows the sample
                if own > self._trajectory_cycle:
                    self._trajectory_cycle = own
            s.status = status
            s.missed = 0
        else:
            s.missed += 1
        tc = self._trajectory_cycle if self._robot_clock else c
        if not self._robot_clock:
            self._trajectory_cycle = c
        if self._slots.posted != self._inbox.posted_seen:
            self._orders(c, tc)
        link = self._link
        if self.mode in _ENABLED:
            if status < 0 or status > 0xFF:
                self._fault(f"invalid drive status {drive_status!r:.40}")
            elif (
                link.confirmed
                and not s.bad
                and s.missed <= self._stale_limit
                and not (new and s.fk_error)
                and status & self._status_mask == _ENABLED_BIT
            ):
                pass  # the usual cycle: none of the faults of _check_faults
            else:
                self._check_faults(c, status, echo, new)
        if self.mode not in _ENABLED:
            if new:
                self._observe()
            self.law.zero()
            self._command = _ZERO
            link.enable = False
            self._sp_measured = True
            return
        self._sp_measured = False
        if link.low_left > 0:
            link.low_left -= 1
            if link.low_left == 0:
                link.enable_seq = c + 1
            self._command = ck.COMMAND_ZERO
            link.enable = False
            self._sp = self._hold.rows
            return
        self._sp = rows = self._hold.rows if self._motion.track is None else self._setpoint(tc)
        link.enable = True
        if new:
            dt = (s.time - self._law_time) * self._period
            self._law_time = s.time
            self._tracked = True
            status_law = self.law.step(s.counts, rows, dt)
            self._control_status = status_law
            if status_law is _BAD_INPUT:
                self._fault("control law: non-finite measurement or setpoint")
                return
            peak = self._peak_error  # [max |q_desired - q|, its joint], from the law
            limit = self._following_limit
            if peak[0] > limit:
                self._fault(
                    f"following error on joint {int(peak[1]) + 1}: {peak[0]:.4f} "
                    f"rad > limit {limit:.4f} rad"
                )
                return
            self._command = _LAW

    def _publish(self, lateness: object, t0: int) -> FloatArray:
        """Write this cycle's snapshot; return the command's voltage (a row of its block)."""
        m = self._motion
        s = self._sample
        f = self._faults
        measured = self._sp_measured
        _publish_rows(self._block, self._sp, measured, self._law_state, self._command)
        self._command = _KEEP
        age = s.missed if s.have else -1
        if measured and not 0 <= age <= self._stale_limit:
            self._block[_QD_ROW] = math.nan  # no fresh sample: the rate is unknown
        block = self._block.copy()
        moving = m.track is not None
        sc = m.scale
        if moving and self._tracked:  # a cycle without a current sample has no new error
            e = block[_X_ROW] - block[_XD_ROW]
            error = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
            if error > m.error_max:  # NaN (no pose) never counts
                m.error_max = error
        self._last = _new_tuple(
            CoreSnapshot,
            (
                self.cycle,
                self.mode,
                block,
                lateness if type(lateness) is float else _seconds(lateness),
                (_perf_ns() - t0) * 1e-9,
                f.shown,
                s.status,
                age,
                self._inbox.ack,
                m.id,
                m.start,
                m.end,
                self._hold.id,
                self._control_status,
                self._link.enable,
                f.last,
                float(sc[_R]) if moving else self._override,
                float(sc[_S]) if moving else 0.0,
                float(sc[_RD]) if moving else 0.0,
                moving and m.paused,
                m.stop_cycle if moving else -1,
                m.stop_from if moving else (),
                self._vacuum,
                m.error_max,
                self._trajectory_cycle,
            ),
        )
        return block[_VOLTAGE_ROW]  # type: ignore[no-any-return]


_new_tuple = tuple.__new__
# The step's globals, bound once (a module attribute costs one more look-up per use).
_KEEP, _LAW, _ZERO = ck.COMMAND_KEEP, ck.COMMAND_LAW, ck.COMMAND_ZERO
_BAD_INPUT = ControlStatus.BAD_INPUT
_publish_rows = ck.publish_rows
_sample_pose = ck.sample_pose
_perf_ns = time.perf_counter_ns


def _seconds(value: object) -> float:
    """A lateness given to the step as a float (s), NaN when it is not a number."""
    return float(value) if isinstance(value, int | float) else math.nan
