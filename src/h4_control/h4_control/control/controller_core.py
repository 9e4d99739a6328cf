"""The controller's pure core: the paper's RTX process without ROS (issue 5).

:class:`ControllerCore` has two sides that run in two threads of one process:

* the **executor side** — :meth:`ControllerCore.handle_move`, :meth:`~ControllerCore.handle_stop`,
  :meth:`~ControllerCore.handle_enable`, :meth:`~ControllerCore.set_gains` and
  :meth:`~ControllerCore.snapshot`, called from the service callbacks (the paper's mailbox
  "orders"). They may take tens of milliseconds: planning a move or a stop happens here,
  never in the real-time step (``test/benchmarks/bench_controller_core.py`` measures both);
* the **real-time side** — :meth:`ControllerCore.step`, called once per control period by the
  loop thread (ros2_control's ``read() -> update() -> write()``). It never waits on a lock and
  never raises: every failure becomes mode FAULT with a zero command and ``enable = false``.
  Its numerical work runs in compiled kernels (:mod:`h4_control.control.control_kernel`: the forward
  recurrence, the cascade law, the state block); :meth:`ControllerCore.warm_up` compiles or
  loads them before the loop starts. The benchmark above prints the step's cost and split.

Hand-over: each kind of order (enable/disable, move, stop, gains) goes through its own
:class:`~h4_control.control.mailbox.LatestValue` slot (the "swapped single slot" of ros2_control's
``RealtimeBuffer``); the step polls them with the non-blocking ``read_rt`` and sees an order
as new by its sequence number. The step publishes a :class:`CoreSnapshot` every cycle by
replacing one reference (atomic; a snapshot never changes once published). Orders carry a
global sequence number; the snapshot's ``order_ack`` is the highest one the step has taken,
so the executor knows when an order has reached the loop (``ControllerConfig.order_timeout``
> 0 makes the handlers wait for it; 0, for the offline simulation where the caller itself
runs the steps, returns at once).

Modes (:class:`Mode`, the ``ControllerState.MODE_*`` values)::

    DISABLED --enable--> IDLE --move--> MOVING --end of trajectory--> HOLDING --move--> MOVING
       ^                  |               |  stop: brake, still MOVING      |
       +----disable-------+---------------+---------------------------------+
    any enabled mode --fault--> FAULT --enable--> IDLE (faults cleared)

IDLE and HOLDING hold a setpoint at rest (with its gravity torque as feedforward in mode
``feedforward``): after an enable, the measured pose; after a trajectory, its last row. A
move always starts from that hold setpoint, so the first row of a trajectory is exactly where
the robot is held. A move while MOVING (a stop's brake included) is refused ("busy"): there
is no preemption.

Timing convention (the graph's one-sample delay): the command computed at cycle ``k`` from the
sample read at ``k`` is applied by the drive during cycle ``k + 1`` and shows in the sample
read at ``k + 2``. The command is a torque held over ``[t_(k+1), t_(k+2)]``, whose middle is
``t_k + 1.5 dt``: the feedforward torque is therefore read from the trajectory ahead of the
sample's time, ``feedforward_lookahead`` samples (default 2; fractional values interpolate
between rows). In the offline closed loop of the paper's typical move (feedforward mode) the
maximum tracking error is 0.40 mm with no lookahead, 0.21 mm with 1, 0.15 mm with 1.5,
0.135 mm with 2 and 0.136 mm with 2.5 (the velocity estimate's filter adds some lag to the
1.5 samples). The velocity feedforward is best taken at the sample's own time
(``velocity_lookahead`` 0: 0.135 mm; 1: 0.57 mm; 2: 1.05 mm), as is the position
reference. The shifted columns are prepared on the executor side when
the trajectory is handed over, so the step only indexes arrays.

Faults (each listed in :attr:`CoreSnapshot.faults` as a sentence):

* no new encoder sample for more than ``stale_limit`` cycles, or an invalid sample;
* following error ``|q_desired - q|`` over ``following_error_limit`` on any joint;
* a drive status bit among WATCHDOG, OVERTRAVEL, BAD_COMMAND, and OVERSPEED when
  ``overspeed_fault`` (default True: the planner keeps joint speeds at 80 % of the peak, so a
  joint over the peak speed means the motion is no longer under control);
* the drive not reporting ENABLED once it has applied the enable command, or not applying it
  within ``drive_ack_limit`` cycles;
* a failing forward model at the measured joints, a non-finite control input, or any
  unexpected exception inside the step.

The drive's latched faults clear only on an ``enable`` false -> true sequence, so after an
enable the step sends ``enable = false`` for ``enable_low_cycles`` cycles, then true. The
step's :class:`DriveOutput` carries ``seq`` (the cycle): the node publishes it as
``DriveCommand.seq`` and passes the drive's echo (``EncoderCounts.command_seq``) back to the
step, which ignores the drive's stale fault bits until the echo shows that the drive has
applied the first ``enable = true`` command.

While no new sample arrives (up to ``stale_limit`` cycles) the step repeats the previous
command and the trajectory goes on; the next sample's velocity estimate uses the real time
between the two samples. The ``cycle`` argument should count deadlines (after an overrun the
cycle number jumps), so that trajectories follow real time and staleness counts missed cycles.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.control import control_kernel as ck
from h4_control.control.control_law import CascadeController, ControlStatus, Gains
from h4_control.control.mailbox import LatestValue
from h4_control.control.planner import Limits, plan_move, plan_stop
from h4_control.errors import ParameterError, PlanningError
from h4_control.interfaces import DriveStatus, Mode, Space
from h4_control.jit import warm_up as run_warm_up
from h4_control.model.dynamics import H4Dynamics, ScalarInverseDynamics
from h4_kinematics.errors import H4KinematicsError

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from numpy.typing import NDArray

    from h4_control.control.trajectory import SampledTrajectory
    from h4_control.model.robot_params import RobotModel

    FloatArray = NDArray[np.float64]

FK_STEP_TOLERANCE = 2e-4
"""Update size (m, rad) below which one step of the forward recurrence is taken as converged."""
FK_MAX_ITER = 20
"""Evaluation budget of the loop's forward recurrence (as ``H4Kinematics.forward``'s)."""

__all__ = [
    "ControllerConfig",
    "ControllerCore",
    "CoreSnapshot",
    "DriveOutput",
    "MoveResult",
]


_ENABLED = (Mode.IDLE, Mode.MOVING, Mode.HOLDING)

_FAULT_BITS = (
    DriveStatus.WATCHDOG,
    DriveStatus.OVERTRAVEL,
    DriveStatus.BAD_COMMAND,
    DriveStatus.OVERSPEED,
)
_ENABLED_BIT = int(DriveStatus.ENABLED)
_I64 = np.dtype(np.int64)


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the controller core (validated at construction).

    Attributes:
        period: control period (s).
        gains: the cascade's gains and control mode.
        margin: fraction of the motors' peak speed and torque a planned move or stop may use
            (dimensionless, in (0, 1]).
        following_error_limit: largest ``|q_desired - q|`` on any joint before FAULT (rad);
            the default 0.15 rad is twice the 0.075 rad that mode ``paper`` needs on the
            paper's typical move (mode ``feedforward``: 0.0006 rad).
        stale_limit: largest number of consecutive cycles without a new encoder sample
            (cycles); one more is a fault.
        feedforward_lookahead: how far ahead of the sample's time the feedforward torque is
            read from the trajectory (samples, fractional values interpolate).
        velocity_lookahead: same for the velocity feedforward ``qd_ref`` (samples).
        limits: motor and workspace limits of planning; None = from the robot's motors and
            geometry.
        stop_allowance: time allowed to plan a stop; the brake starts that long after the
            stop order (s). Doubled and re-planned when planning took longer.
        late_stop_tolerance: cycles by which the step may still start a brake whose switch
            cycle it missed (the setpoint then differs from the brake's by terms in jerk
            times the lateness cubed); later than that the stop order is dropped (cycles).
        order_timeout: how long the executor-side handlers wait for the step to take an
            order (s); 0 = do not wait (the offline simulation).
        enable_low_cycles: cycles of ``enable = false`` sent after an enable order, before
            ``enable = true`` (cycles, >= 1).
        drive_ack_limit: cycles the drive may take to apply the enable command (cycles).
        overspeed_fault: the drive's OVERSPEED bit is a fault (True) or ignored (False).
    """

    period: float = 1e-3
    gains: Gains = field(default_factory=Gains)
    margin: float = 0.8
    following_error_limit: float = 0.15
    stale_limit: int = 5
    feedforward_lookahead: float = 2.0
    velocity_lookahead: float = 0.0
    limits: Limits | None = None
    stop_allowance: float = 0.1
    late_stop_tolerance: int = 3
    order_timeout: float = 0.0
    enable_low_cycles: int = 1
    drive_ack_limit: int = 50
    overspeed_fault: bool = True

    def __post_init__(self) -> None:
        """Validate every field (ParameterError naming the field, the value and the unit)."""
        positive = (
            ("period", self.period, "s"),
            ("margin", self.margin, "-"),
            ("following_error_limit", self.following_error_limit, "rad"),
            ("stop_allowance", self.stop_allowance, "s"),
        )
        for name, value, unit in positive:
            if not _is_number(value) or not (math.isfinite(value) and value > 0.0):
                msg = f"controller.{name}: must be a finite number > 0 ({unit}), got {value!r}"
                raise ParameterError(msg)
        if self.margin > 1.0:
            msg = f"controller.margin: must be in (0, 1] (dimensionless), got {self.margin!r}"
            raise ParameterError(msg)
        ranges = (
            ("feedforward_lookahead", self.feedforward_lookahead, 0.0, 10.0, "samples"),
            ("velocity_lookahead", self.velocity_lookahead, 0.0, 10.0, "samples"),
            ("order_timeout", self.order_timeout, 0.0, 10.0, "s"),
        )
        for name, value, low, high, unit in ranges:
            if not _is_number(value) or not low <= value <= high:
                msg = (
                    f"controller.{name}: must be a number in [{low:g}, {high:g}] {unit}, "
                    f"got {value!r}"
                )
                raise ParameterError(msg)
        counts = (
            ("stale_limit", self.stale_limit, 1),
            ("enable_low_cycles", self.enable_low_cycles, 1),
            ("late_stop_tolerance", self.late_stop_tolerance, 0),
            ("drive_ack_limit", self.drive_ack_limit, 1),
        )
        for name, value, low in counts:
            if isinstance(value, bool) or not isinstance(value, int) or value < low:
                msg = f"controller.{name}: must be an integer >= {low} (cycles), got {value!r}"
                raise ParameterError(msg)
        if not isinstance(self.gains, Gains):
            msg = f"controller.gains: must be a control_law.Gains, got {self.gains!r}"
            raise ParameterError(msg)
        if self.limits is not None and not isinstance(self.limits, Limits):
            msg = f"controller.limits: must be a planner.Limits or None, got {self.limits!r}"
            raise ParameterError(msg)
        if not isinstance(self.overspeed_fault, bool):
            msg = f"controller.overspeed_fault: must be a bool, got {self.overspeed_fault!r}"
            raise ParameterError(msg)


def _is_number(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, int | float)


class DriveOutput(NamedTuple):
    """The command of one cycle, for ``h4_interfaces/msg/DriveCommand``.

    Attributes:
        voltage: amplifier input per motor (4,) (V), within the voltage limit.
        enable: amplifiers on.
        seq: sequence number to publish as ``DriveCommand.seq`` (the cycle); the drive's
            echo of it is the ``command_seq_echo`` of a later :meth:`ControllerCore.step`.
    """

    voltage: FloatArray
    enable: bool
    seq: int = 0


class MoveResult(NamedTuple):
    """Answer to a move order (``h4_interfaces/srv/Move`` response).

    Attributes:
        accepted: True when the move was handed to the real-time loop.
        message: the reason of a refusal, or a summary of the accepted plan.
        duration: planned duration (s); 0 when refused.
        peak_speed: peak nacelle speed of the plan (m/s).
        peak_acceleration: peak nacelle acceleration of the plan (m/s²).
        min_duration: shortest feasible duration of the path when known (s), else NaN.
        move_id: the order's sequence number (0 when refused): the ``trajectory_id`` the
            snapshot shows while this move runs.
    """

    accepted: bool
    message: str
    duration: float = 0.0
    peak_speed: float = 0.0
    peak_acceleration: float = 0.0
    min_duration: float = math.nan
    move_id: int = 0


class CoreSnapshot(NamedTuple):
    """The state written by the real-time step at the end of a cycle (``ControllerState``).

    The seven 4-vectors of a cycle are the rows of one (7, 4) array, :attr:`block`, copied
    once per cycle (the step's own block is reused); the properties :attr:`q`,
    :attr:`q_desired`, :attr:`qd`, :attr:`qd_desired`, :attr:`x`, :attr:`x_desired` and
    :attr:`voltage` are views of its rows. A snapshot never changes once written.

    Attributes:
        cycle: the cycle of this state (-1 before the first step).
        mode: the mode after this cycle.
        block: (7, 4) rows q, q_desired, qd, qd_desired, x, x_desired, voltage (the
            properties below), in the order and units of ``ControllerState``.
        lateness: wake-up time minus deadline of this cycle, as given to the step (s).
        compute_time: duration of the step (s).
        faults: active faults, human-readable (kept after a disable, cleared by an enable).
        drive_status: the drive's status bits of the newest sample.
        sample_age: cycles since the newest valid encoder sample (0 = this cycle).
        order_ack: highest order sequence number the step has taken.
        trajectory_id: sequence number of the move or stop order whose trajectory is or
            was last active (0 = none).
        trajectory_start: cycle of its first row.
        trajectory_end: cycle of its last row.
        braking: the active trajectory is a stop's brake.
        hold_id: counter of hold setpoints; a move planned from one starts only if it is
            still the current one.
        control_status: :class:`~h4_control.control.control_law.ControlStatus` of the last law step.
        enable: the ``enable`` flag of this cycle's command.
    """

    cycle: int
    mode: Mode
    block: FloatArray
    lateness: float
    compute_time: float
    faults: tuple[str, ...]
    drive_status: int = 0
    sample_age: int = -1
    order_ack: int = 0
    trajectory_id: int = 0
    trajectory_start: int = 0
    trajectory_end: int = 0
    braking: bool = False
    hold_id: int = 0
    control_status: int = 0
    enable: bool = False

    @property
    def q(self) -> FloatArray:
        """Measured joints (rad)."""
        return self.block[ck.Q_ROW]

    @property
    def q_desired(self) -> FloatArray:
        """Joint setpoint of this cycle (rad).

        The hold setpoint in IDLE/HOLDING, the measured joints in DISABLED/FAULT.
        """
        return self.block[ck.Q_DESIRED_ROW]

    @property
    def qd(self) -> FloatArray:
        """Estimated joint rates (rad/s)."""
        return self.block[ck.QD_ROW]

    @property
    def qd_desired(self) -> FloatArray:
        """Joint rate setpoint (rad/s)."""
        return self.block[ck.QD_DESIRED_ROW]

    @property
    def x(self) -> FloatArray:
        """Pose from the forward model of ``q``: x, y, z (m), theta (rad)."""
        return self.block[ck.X_ROW]

    @property
    def x_desired(self) -> FloatArray:
        """Pose setpoint (m, rad)."""
        return self.block[ck.X_DESIRED_ROW]

    @property
    def voltage(self) -> FloatArray:
        """The command of this cycle (V)."""
        return self.block[ck.VOLTAGE_ROW]


class _Track(NamedTuple):
    """A trajectory prepared for the step: the table and its rows as the step reads them.

    ``rows[k]`` is the (5, 4) setpoint of row k: q, the shifted velocity and torque
    feedforward, qd, x (:data:`h4_control.control.control_kernel.SETPOINT_ROWS`).
    """

    table: SampledTrajectory
    rows: FloatArray
    braking: bool


class _EnableOrder(NamedTuple):
    seq: int
    on: bool


class _MoveOrder(NamedTuple):
    seq: int
    hold_id: int
    track: _Track


class _StopOrder(NamedTuple):
    seq: int
    move_id: int
    switch_cycle: int
    track: _Track


class _GainsOrder(NamedTuple):
    seq: int
    gains: Gains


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


class ControllerCore:
    """The controller without ROS: orders on the executor side, :meth:`step` in the loop.

    Args:
        robot: the robot design (kinematics, nominal dynamics, motors).
        config: the controller settings.

    Raises:
        ParameterError: a bad configuration.
    """

    def __init__(self, robot: RobotModel, config: ControllerConfig | None = None) -> None:
        self.robot = robot
        self.config = ControllerConfig() if config is None else config
        cfg = self.config
        self.kin = robot.kin
        self.dynamics = H4Dynamics(robot.kin, robot.dynamics)
        self._dynamics_fn: Callable[..., FloatArray] = self.dynamics.inverse_dynamics
        base = cfg.limits if cfg.limits is not None else Limits.from_motors(robot.motors)
        self.limits = base.resolved(robot.kin.geometry)
        self._gravity_fn = ScalarInverseDynamics(self.dynamics)
        self._rad_per_count = 2.0 * math.pi / robot.motors.encoder_counts_per_rev
        # --- executor side -----------------------------------------------------------------
        self._exec_lock = threading.Lock()
        self._seq = 0
        self._gains = cfg.gains
        self._last_move: tuple[int, _Track] | None = None
        self._enable_slot: LatestValue[_EnableOrder] = LatestValue()
        self._move_slot: LatestValue[_MoveOrder] = LatestValue()
        self._stop_slot: LatestValue[_StopOrder] = LatestValue()
        self._gains_slot: LatestValue[_GainsOrder] = LatestValue()
        self._posted = 0  # sequence number of the newest order written to a slot
        block = np.full((ck.SNAPSHOT_ROWS, 4), np.nan)
        block[ck.VOLTAGE_ROW] = 0.0
        initial = CoreSnapshot(
            cycle=-1,
            mode=Mode.DISABLED,
            block=block,
            lateness=0.0,
            compute_time=0.0,
            faults=(),
            sample_age=-1,
        )
        # The step publishes each snapshot by replacing this one reference (atomic: a reader
        # sees the previous snapshot or the new one, each complete and never changed).
        self.rt_last_snapshot = initial
        # --- real-time side (pre-allocated) ------------------------------------------------
        self.rt_ctl = CascadeController(
            cfg.gains,
            amplifier_gain=robot.motors.amplifier_gain,
            counts_per_rev=robot.motors.encoder_counts_per_rev,
            dt=cfg.period,
        )
        self._peak_error = self.rt_ctl.peak_error  # largest |q_ref - q| and its joint
        self.rt_mode = Mode.DISABLED
        self.rt_faults: list[str] = []
        self._rt_faults_t: tuple[str, ...] = ()  # rt_faults as the snapshot shows them
        self.rt_cycle = -1
        self.rt_counts = np.zeros(4, dtype=np.int64)
        self.rt_have_sample = False
        self.rt_sample_cycle = -1
        self.rt_ctl_cycle = -1
        self.rt_bad_sample = ""
        # The cycle's state block (q, q_desired, qd, qd_desired, x, x_desired, voltage): the
        # kernels write it in place; rt_q, rt_x and rt_voltage are views of its rows.
        self._rt_block = initial.block.copy()
        self.rt_q = self._rt_block[ck.Q_ROW]
        self.rt_x = self._rt_block[ck.X_ROW]
        self.rt_voltage = self._rt_block[ck.VOLTAGE_ROW]
        # The forward model's state: next start, previous pose, last info, settings.
        self._fk_geometry = ck.forward_geometry(robot.kin.geometry)
        fk = self._fk = np.zeros(ck.FK_STATE_SIZE)
        fk[0:4] = robot.kin.geometry.center_pose
        fk[4:8] = fk[0:4]
        fk[17] = self._rad_per_count
        fk[18] = FK_STEP_TOLERANCE
        fk[19] = FK_MAX_ITER
        self.rt_x_guess = fk[0:4]
        self.rt_x_prev = fk[4:8]
        self._fk_info = fk[8:16]
        self.rt_fk_error = ""
        self.rt_status = 0
        self.rt_seen = {"enable": 0, "move": 0, "stop": 0, "gains": 0}
        self.rt_posted_seen = 0
        mask = int(DriveStatus.WATCHDOG | DriveStatus.OVERTRAVEL | DriveStatus.BAD_COMMAND)
        if cfg.overspeed_fault:
            mask |= int(DriveStatus.OVERSPEED)
        self._fault_mask = mask
        self._status_mask = mask | _ENABLED_BIT  # fault bits and ENABLED: all fine = ENABLED
        self._stale_limit = cfg.stale_limit
        self._following_limit = cfg.following_error_limit
        self._period = cfg.period
        self.rt_ack = 0
        # The hold setpoint as setpoint rows (q, qd_ref = 0, tau_ff, qd = 0, x).
        self.rt_hold = np.zeros((ck.SETPOINT_ROWS, 4))
        self.rt_hold_q = self.rt_hold[0]
        self.rt_hold_tau = self.rt_hold[2]
        self.rt_hold_x = self.rt_hold[4]
        self.rt_hold_id = 0
        self.rt_track: _Track | None = None
        self.rt_track_id = 0
        self.rt_track_start = 0
        self.rt_track_end = 0
        self.rt_stop: _StopOrder | None = None
        self.rt_low_left = 0
        self.rt_enable_seq = -1
        self.rt_drive_confirmed = False
        self.rt_enable = False
        self._rt_command = ck.COMMAND_KEEP  # what _rt_publish does to the voltage row
        self.rt_control_status = ControlStatus.OK
        self._zeros = np.zeros(4)
        self._sp = self.rt_hold  # this cycle's setpoint rows, for the snapshot ...
        self._sp_measured = True  # ... or the measurement (DISABLED, FAULT)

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
        hold = self.rt_hold.copy()

        def forward() -> None:
            fk = self._fk.copy()
            counts = self.rt_counts.copy()
            ck.sample_pose(counts, counts, self._rt_block.copy(), fk, self._fk_geometry)

        def law() -> None:
            ctl = CascadeController(
                gains,
                amplifier_gain=motors.amplifier_gain,
                counts_per_rev=motors.encoder_counts_per_rev,
                dt=self.config.period,
            )
            ctl.step(np.zeros(4, dtype=np.int64), hold, self.config.period)

        def publish() -> None:
            law = np.zeros((ck.LAW_STATE_ROWS, 4))
            ck.publish_rows(self._rt_block.copy(), hold, False, law, ck.COMMAND_LAW)

        return run_warm_up(forward, law, publish)

    # ================================================================== executor side

    def snapshot(self) -> CoreSnapshot:
        """The latest state written by the real-time step (executor side)."""
        return self.rt_last_snapshot

    @property
    def gains(self) -> Gains:
        """The gains last set (executor side)."""
        return self._gains

    def _next_seq(self) -> int:
        self._seq += 1
        return self._seq

    def _wait_taken(self, seq: int, timeout: float | None = None) -> CoreSnapshot:
        """Poll the snapshot until the step has taken order ``seq`` or the timeout (s)."""
        limit = self.config.order_timeout if timeout is None else timeout
        snap = self.snapshot()
        if limit <= 0.0 or snap.order_ack >= seq:
            return snap
        deadline = time.monotonic() + limit
        while snap.order_ack < seq and time.monotonic() < deadline:
            time.sleep(self.config.period / 2.0)
            snap = self.snapshot()
        return snap

    def _not_taken(self) -> str | None:
        """Why a new order must wait: the previous one has not reached the loop yet."""
        snap = self._wait_taken(self._seq)
        if snap.order_ack < self._seq:
            return "busy: the previous order has not been taken by the control loop yet; retry"
        return None

    def _prepare(self, table: SampledTrajectory, braking: bool) -> _Track:
        cfg = self.config
        t = table.table
        rows = np.stack(
            [
                t.q,
                _shifted(t.qd, cfg.velocity_lookahead),
                _shifted(t.tau_ff, cfg.feedforward_lookahead),
                t.qd,
                t.x,
            ],
            axis=1,
        )
        return _Track(table, np.ascontiguousarray(rows, dtype=np.float64), braking)

    def handle_move(self, target: Sequence[float], space: int, duration: float) -> MoveResult:
        """Plan a move from the hold setpoint and hand it to the loop, or refuse it.

        Refusals (nothing moves): mode DISABLED ("disabled"), FAULT ("faulted", with the
        active faults), MOVING ("busy"), an order not yet taken by the loop ("busy"), and
        every refusal of :func:`h4_control.control.planner.plan_move`: NaN or infinite values, an
        unknown space, a negative duration, a target outside the cube, the theta range or
        the reachable set, a path through a badly conditioned region, a move too fast for
        the motors (with the minimum feasible duration).

        Args:
            target: x, y, z (m), theta (rad) for ``space`` 0 (Cartesian), q1..q4 (rad) for
                ``space`` 1 (joint).
            space: 0 = Cartesian straight line, 1 = quintic per joint.
            duration: duration (s); 0 = the fastest within the limits.

        Returns:
            The :class:`MoveResult`.
        """
        with self._exec_lock:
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
        snap = self.snapshot()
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
            plan = plan_move(
                self.kin,
                self._dynamics_fn,
                self.limits,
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
        track = self._prepare(plan.table, braking=False)
        self._last_move = (seq, track)
        self._move_slot.write(_MoveOrder(seq, snap.hold_id, track))
        self._posted = seq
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
            plan.min_duration,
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

    def handle_stop(self) -> tuple[bool, str]:
        """Decelerate to rest within the limits, never with a setpoint step.

        The brake (:func:`h4_control.control.planner.plan_stop`) starts from the trajectory's own
        setpoint (position, velocity, acceleration) at a predicted switch cycle, ``now +
        stop_allowance``, and the step switches to it exactly at that cycle. If the move
        ends first, the stop is a no-op (success).

        Returns:
            ``(success, message)``.
        """
        with self._exec_lock:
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
            snap = self.snapshot()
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
            plan = plan_stop(
                self.kin,
                self._dynamics_fn,
                self.limits,
                t.q[k],
                t.qd[k],
                t.qdd[k],
                x=t.x[k],
                margin=cfg.margin,
                dt=cfg.period,
            )
            now = self.snapshot().cycle
            if now + 1 < switch:
                seq = self._next_seq()
                self._stop_slot.write(
                    _StopOrder(seq, move_id, switch, self._prepare(plan.table, braking=True))
                )
                self._posted = seq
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
        snap = self.snapshot()
        while snap.mode == Mode.MOVING and snap.cycle <= last and time.monotonic() < deadline:
            time.sleep(self.config.period / 2.0)
            snap = self.snapshot()
        return snap.mode != Mode.MOVING or snap.trajectory_id == seq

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
        with self._exec_lock:
            try:
                return self._handle_enable(bool(on))
            except Exception as err:
                return False, f"enable failed: internal error: {type(err).__name__}: {err}"

    def _handle_enable(self, on: bool) -> tuple[bool, str]:
        cfg = self.config
        if not on:
            seq = self._next_seq()
            self._enable_slot.write(_EnableOrder(seq, False))
            self._posted = seq
            self._wait_taken(seq)
            return True, "disabled: zero voltage, drive enable false"
        busy = self._not_taken()
        if busy is not None:
            return False, busy
        snap = self.snapshot()
        if snap.mode in _ENABLED:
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
        self._enable_slot.write(_EnableOrder(seq, True))
        self._posted = seq
        cleared = f"; cleared faults: {'; '.join(snap.faults)}" if snap.faults else ""
        if cfg.order_timeout <= 0.0:
            return True, f"enabling: holding the measured pose from the next cycle{cleared}"
        after = self._wait_taken(seq)
        if after.order_ack < seq:
            return True, f"enable order sent; the control loop has not taken it yet{cleared}"
        if after.mode not in _ENABLED:
            why = "; ".join(after.faults) or "no fresh encoder sample"
            return False, f"cannot enable: {why}"
        return True, f"enabled: holding {_fmt_pose(after.x_desired)}{cleared}"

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
        with self._exec_lock:
            self._gains = gains
            seq = self._next_seq()
            self._gains_slot.write(_GainsOrder(seq, gains))
            self._posted = seq

    # ================================================================== real-time side

    def rt_snapshot(self) -> CoreSnapshot:
        """The snapshot the last :meth:`step` wrote, for the real-time thread (no lock).

        Call it from the thread that runs :meth:`step`, e.g. to publish ``ControllerState``
        right after the step; other threads use :meth:`snapshot`.
        """
        return self.rt_last_snapshot

    def step(
        self,
        counts: NDArray[np.int64] | None,
        drive_status: int,
        command_seq_echo: int,
        cycle: int,
        lateness: float = 0.0,
    ) -> DriveOutput:
        """One control period: encoder sample in, drive command out. Never raises.

        Args:
            counts: the newest encoder counts (4,) int64 (654000 per revolution), or None
                when no new sample arrived this cycle.
            drive_status: the drive's status bits (``EncoderCounts.status``).
            command_seq_echo: the drive's ``command_seq`` (seq of the last command applied).
            cycle: the cycle number (deadlines since the loop started).
            lateness: this cycle's wake-up lateness, copied into the snapshot (s).

        Returns:
            The command: voltages (V), enable, and the seq to publish.
        """
        t0 = time.perf_counter_ns()
        try:
            self._rt_step(counts, drive_status, command_seq_echo, cycle)
        except Exception as err:
            self._rt_internal_fault(err)
        try:
            voltage = self._rt_publish(lateness, t0)
        except Exception:  # a missed snapshot is written next cycle; the command is not lost
            voltage = self._rt_apply_command()
        # tuple.__new__: the NamedTuple without its Python-level __new__ (every field given).
        return _new_tuple(DriveOutput, (voltage, self.rt_enable, self.rt_cycle))

    def _rt_apply_command(self) -> FloatArray:
        """The voltage of this cycle's command, applied without the kernel (fallback)."""
        if self._rt_command == ck.COMMAND_LAW:
            self.rt_voltage[:] = self.rt_ctl.voltage
        elif self._rt_command == ck.COMMAND_ZERO:
            self.rt_voltage[:] = 0.0
        self._rt_command = ck.COMMAND_KEEP
        return self.rt_voltage.copy()

    def _rt_internal_fault(self, err: Exception) -> None:
        try:
            self._rt_fault(f"internal error in the control step: {type(err).__name__}: {err}")
        except Exception:  # last resort: the safe command below, mode FAULT
            self.rt_mode = Mode.FAULT
        self.rt_voltage[:] = 0.0
        self._rt_command = ck.COMMAND_ZERO
        self.rt_enable = False

    def _rt_cycle_of(self, cycle: object) -> int:
        try:
            c = int(cycle)  # type: ignore[call-overload]
        except (TypeError, ValueError, OverflowError):
            c = self.rt_cycle + 1
        if c <= self.rt_cycle:
            c = self.rt_cycle + 1
        return c

    def _rt_read(self, counts: object) -> bool:
        """Take a new encoder sample into ``rt_counts``/``rt_q``/``rt_x``; False if none or invalid.

        The forward model is one solve of the paper's recurrence per sample
        (:func:`h4_control.control.control_kernel.sample_pose`): from the pose extrapolated from the
        last two samples the update is at most ~1e-4 m (55 m/s^2 x 1 ms^2), and Newton's
        quadratic convergence leaves an error of ~1e-8 m after it, far below the encoder
        resolution (~3e-6 m at the nacelle). A larger update iterates on.
        """
        if counts is None:
            return False
        if type(counts) is np.ndarray and counts.dtype is _I64 and counts.shape == (4,):
            if (flags := counts.flags).c_contiguous and flags.writeable:
                sample = counts  # the kernel's own argument type: it copies it into rt_counts
            else:  # another layout would compile another specialization of the kernel
                self.rt_counts[:] = counts
                sample = self.rt_counts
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
                self.rt_bad_sample = f"invalid encoder sample {counts!r:.80}"
                return False
            self.rt_counts[:] = a.astype(np.int64)
            sample = self.rt_counts
        status = ck.sample_pose(sample, self.rt_counts, self._rt_block, self._fk, self._fk_geometry)
        if status:
            why = ck.forward_message(status, self._fk_info, FK_STEP_TOLERANCE, FK_MAX_ITER)
            self.rt_fk_error = (
                f"forward model fails at the measured joints "
                f"{np.round(self.rt_q, 4).tolist()} rad: {why}"
            )
        elif self.rt_fk_error:
            self.rt_fk_error = ""
        return True

    def _rt_fault(self, reason: str) -> None:
        if reason not in self.rt_faults:
            self.rt_faults.append(reason)
            self._rt_faults_t = tuple(self.rt_faults)
        self.rt_mode = Mode.FAULT
        self.rt_track = None
        self.rt_stop = None
        self.rt_ctl.zero()
        self.rt_voltage[:] = 0.0
        self._rt_command = ck.COMMAND_ZERO
        self.rt_enable = False

    def _rt_take(self, slot: LatestValue, kind: str) -> object | None:  # type: ignore[type-arg]
        order = slot.read_rt().value
        if order is None or order.seq <= self.rt_seen[kind]:
            return None
        self.rt_seen[kind] = order.seq
        self.rt_ack = max(self.rt_ack, order.seq)
        return order

    def _rt_orders(self, c: int) -> None:
        posted = self._posted
        if posted == self.rt_posted_seen:
            return  # no new order: the slots are not even looked at
        enable = self._rt_take(self._enable_slot, "enable")
        if enable is not None:
            self._rt_enable_order(enable.on, c)  # type: ignore[attr-defined]
        gains = self._rt_take(self._gains_slot, "gains")
        if gains is not None:
            self.rt_ctl.set_gains(gains.gains)  # type: ignore[attr-defined]
        if self.rt_low_left == 0:  # a move waits until the drive enable sequence is done
            move = self._rt_take(self._move_slot, "move")
            if move is not None:
                self._rt_move_order(move, c)  # type: ignore[arg-type]
        stop = self._rt_take(self._stop_slot, "stop")
        if stop is not None and self.rt_mode == Mode.MOVING and stop.move_id == self.rt_track_id:  # type: ignore[attr-defined]
            self.rt_stop = stop  # type: ignore[assignment]
        # A slot read fails only while the executor writes it, and then ``_posted`` changes
        # after the write, so the slots are polled again; a move waits while enable is low.
        self.rt_posted_seen = posted if self.rt_low_left == 0 else -1

    def _rt_enable_order(self, on: bool, c: int) -> None:
        if not on:
            self.rt_mode = Mode.DISABLED
            self.rt_track = None
            self.rt_stop = None
            self.rt_low_left = 0
            self.rt_ctl.zero()
            return
        if self.rt_mode in _ENABLED:
            return
        age = c - self.rt_sample_cycle
        if not self.rt_have_sample or age > self.config.stale_limit or self.rt_fk_error:
            return  # refused: the executor sees the mode unchanged
        self.rt_faults.clear()
        self._rt_faults_t = ()
        self.rt_hold_q[:] = self.rt_q
        self.rt_hold_x[:] = self.rt_x
        try:
            tau = self._gravity_fn(self.rt_q, self._zeros, self._zeros, self.rt_x)
            self.rt_hold_tau[:] = tau
            if not np.all(np.isfinite(self.rt_hold_tau)):
                self.rt_hold_tau[:] = 0.0
        except Exception:  # a singular pose: hold without gravity feedforward
            self.rt_hold_tau[:] = 0.0
        self.rt_hold_id += 1
        self.rt_track = None
        self.rt_stop = None
        self.rt_ctl.reset(self.rt_counts)
        self.rt_ctl_cycle = self.rt_sample_cycle
        self.rt_mode = Mode.IDLE
        self.rt_low_left = self.config.enable_low_cycles
        self.rt_enable_seq = -1
        self.rt_drive_confirmed = False

    def _rt_move_order(self, order: _MoveOrder, c: int) -> None:
        if self.rt_mode not in (Mode.IDLE, Mode.HOLDING) or order.hold_id != self.rt_hold_id:
            return  # dropped: the state changed since the move was planned
        self.rt_track = order.track
        self.rt_track_id = order.seq
        self.rt_track_start = c
        self.rt_track_end = c + order.track.table.n - 1
        self.rt_stop = None
        self.rt_mode = Mode.MOVING

    def _rt_check_faults(self, c: int, status: int, echo: int, new: bool) -> None:
        cfg = self.config
        age = c - self.rt_sample_cycle
        if self.rt_bad_sample:
            self._rt_fault(self.rt_bad_sample)
            return
        if age > cfg.stale_limit:
            self._rt_fault(
                f"encoder sample stale: no new sample for {age} cycles (limit {cfg.stale_limit})"
            )
            return
        if new and self.rt_fk_error:
            self._rt_fault(self.rt_fk_error)
            return
        if self.rt_enable_seq < 0:
            return  # still sending enable = false: the drive's old bits are not ours
        if not self.rt_drive_confirmed:
            if echo >= self.rt_enable_seq:
                self.rt_drive_confirmed = True
            elif c - self.rt_enable_seq > cfg.drive_ack_limit:
                self._rt_fault(
                    f"drive has not applied the enable command within "
                    f"{cfg.drive_ack_limit} cycles (command_seq echo {echo}, "
                    f"expected >= {self.rt_enable_seq})"
                )
                return
            else:
                return
        if status & self._fault_mask:
            bad = ", ".join(b.name or "?" for b in _FAULT_BITS if status & self._fault_mask & b)
            self._rt_fault(f"drive fault: {bad} (status 0x{status:02x})")
        elif not status & _ENABLED_BIT:
            self._rt_fault(f"drive reports the torque off (status 0x{status:02x}) while enabled")

    def _rt_setpoint(self, c: int) -> FloatArray:
        """This cycle's setpoint rows (q, qd_ref, tau_ff, qd, x): a trajectory row or the hold."""
        track = self.rt_track
        if self.rt_mode is Mode.MOVING and track is not None:
            stop = self.rt_stop
            if stop is not None and c >= stop.switch_cycle:
                self.rt_stop = None
                if c - stop.switch_cycle <= self.config.late_stop_tolerance:
                    track = self.rt_track = stop.track
                    self.rt_track_id = stop.seq
                    self.rt_track_start = stop.switch_cycle
                    self.rt_track_end = stop.switch_cycle + stop.track.table.n - 1
            k = c - self.rt_track_start
            last = track.rows.shape[0] - 1
            if k < last:
                return track.rows[k]  # type: ignore[no-any-return]
            t = track.table.table
            self.rt_hold_q[:] = t.q[last]
            self.rt_hold_x[:] = t.x[last]
            self.rt_hold_tau[:] = t.tau_ff[last]
            self.rt_hold_id += 1
            self.rt_track = None
            self.rt_stop = None
            self.rt_mode = Mode.HOLDING
        return self.rt_hold

    def _rt_step(
        self, counts: object, drive_status: object, echo_in: object, cycle: object
    ) -> None:
        c = cycle if type(cycle) is int and cycle > self.rt_cycle else self._rt_cycle_of(cycle)
        self.rt_cycle = c
        self.rt_bad_sample = ""
        self._rt_command = ck.COMMAND_KEEP  # no new sample: the previous command is repeated
        new = self._rt_read(counts)
        if new:
            self.rt_have_sample = True
            self.rt_sample_cycle = c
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
        if new:
            self.rt_status = status
        if self._posted != self.rt_posted_seen:
            self._rt_orders(c)
        if self.rt_mode in _ENABLED:
            if status < 0 or status > 0xFF:
                self._rt_fault(f"invalid drive status {drive_status!r:.40}")
            elif (
                self.rt_drive_confirmed
                and not self.rt_bad_sample
                and c - self.rt_sample_cycle <= self._stale_limit
                and not (new and self.rt_fk_error)
                and status & self._status_mask == _ENABLED_BIT
            ):
                pass  # the usual cycle: none of the faults of _rt_check_faults
            else:
                self._rt_check_faults(c, status, echo, new)
        if self.rt_mode not in _ENABLED:
            self.rt_ctl.zero()
            self._rt_command = ck.COMMAND_ZERO
            self.rt_enable = False
            self._sp_measured = True
            return
        self._sp_measured = False
        if self.rt_low_left > 0:
            self.rt_low_left -= 1
            if self.rt_low_left == 0:
                self.rt_enable_seq = c + 1
            self._rt_command = ck.COMMAND_ZERO
            self.rt_enable = False
            self._sp = self.rt_hold
            return
        self._sp = rows = self.rt_hold if self.rt_track is None else self._rt_setpoint(c)
        self.rt_enable = True
        if new:
            dt = (c - self.rt_ctl_cycle) * self._period
            self.rt_ctl_cycle = c
            status_law = self.rt_ctl.step(self.rt_counts, rows, dt)
            self.rt_control_status = status_law
            if status_law == ControlStatus.BAD_INPUT:
                self._rt_fault("control law: non-finite measurement or setpoint")
                return
            peak = self._peak_error  # [max |q_desired - q|, its joint], from the law
            if peak[0] > self._following_limit:
                limit = self._following_limit
                self._rt_fault(
                    f"following error on joint {int(peak[1]) + 1}: {peak[0]:.4f} "
                    f"rad > limit {limit:.4f} rad"
                )
                return
            self._rt_command = ck.COMMAND_LAW

    def _rt_publish(self, lateness: object, t0: int) -> FloatArray:
        """Write this cycle's snapshot; return the command's voltage (a row of its block)."""
        track = self.rt_track
        ck.publish_rows(
            self._rt_block, self._sp, self._sp_measured, self.rt_ctl.state, self._rt_command
        )
        self._rt_command = ck.COMMAND_KEEP
        block = self._rt_block.copy()
        self.rt_last_snapshot = _new_tuple(
            CoreSnapshot,
            (
                self.rt_cycle,
                self.rt_mode,
                block,
                lateness if type(lateness) is float else _seconds(lateness),
                (time.perf_counter_ns() - t0) * 1e-9,
                self._rt_faults_t,
                self.rt_status,
                self.rt_cycle - self.rt_sample_cycle if self.rt_have_sample else -1,
                self.rt_ack,
                self.rt_track_id,
                self.rt_track_start,
                self.rt_track_end,
                track.braking if track is not None else False,
                self.rt_hold_id,
                int(self.rt_control_status),
                self.rt_enable,
            ),
        )
        return block[ck.VOLTAGE_ROW]  # type: ignore[no-any-return]


_new_tuple = tuple.__new__


def _seconds(value: object) -> float:
    """A lateness given to the step as a float (s), NaN when it is not a number."""
    return float(value) if isinstance(value, int | float) else math.nan
