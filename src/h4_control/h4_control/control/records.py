"""The controller core's records: its settings, its answers, its snapshot and its orders.

* :class:`ControllerConfig` -- the settings, validated at construction;
* :class:`DriveOutput` -- the command of one cycle (``DriveCommand``);
* :class:`MoveResult` -- the answer to a move order (``Move`` response);
* :class:`FaultEntry` -- an entry into FAULT, with its reason;
* :class:`CoreSnapshot` -- the state the real-time step writes every cycle
  (``ControllerState``): its seven 4-vectors are the rows of one (7, 4) block, in the order
  and units of :data:`h4_control.interfaces.STATE_ROWS`;
* :class:`Track`, :class:`EnableOrder`, :class:`MoveOrder`, :class:`StopOrder`,
  :class:`PauseOrder`, :class:`SpeedOrder`, :class:`GainsOrder` and :class:`OrderSlots` --
  what the executor side hands to the step.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from h4_control.control.control_law import Gains
from h4_control.control.latest_value import LatestValue
from h4_control.control.planner import Limits
from h4_control.errors import ParameterError
from h4_control.interfaces import STATE_ROW_NAMES, Mode, PlannedCommands
from h4_control.validation import finite_float, integer, positive_float

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from h4_control.control.trajectory import SampledTrajectory

    FloatArray = NDArray[np.float64]

__all__ = [
    "NO_FAULT",
    "ORDER_KINDS",
    "ControllerConfig",
    "CoreSnapshot",
    "DriveOutput",
    "EnableOrder",
    "FaultEntry",
    "GainsOrder",
    "MoveOrder",
    "MoveResult",
    "OrderSlots",
    "PauseOrder",
    "ProgramPlanWithPath",
    "SpeedOrder",
    "StopOrder",
    "Track",
]


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the controller core (validated at construction).

    Attributes:
        period: control period (s).
        gains: the cascade's gains and control mode.
        margin: fraction of the motors' peak speed and torque a planned move may use
            (dimensionless, in (0, 1]).
        program_margin: the same for the legs of a program (dimensionless, in (0, 1]); the
            ramps of the time scale (a stop, a pause, the override) keep the model's torque
            within the larger of the two.
        following_error_limit: largest ``|q_desired - q|`` on any joint before FAULT (rad);
            the default 0.15 rad is twice what mode ``paper`` needs on the paper's typical
            move.
        stale_limit: largest number of consecutive cycles the loop runs without a new
            encoder sample (cycles; a stall of the loop counts as one); one more is a fault.
        feedforward_lookahead: how far ahead of the sample's time the feedforward torque is
            read from the trajectory (samples, fractional values interpolate).
        velocity_lookahead: same for the velocity feedforward ``qd_ref`` (samples).
        limits: motor and workspace limits of planning; None = from the robot's motors and
            geometry.
        speed_scaling: the speed override at start (0..1): the time scale a move runs at.
        scale_rate_limit: largest rate of change of the time scale (1/s): a stop from full
            speed lasts at least its inverse.
        scale_acceleration_limit: largest second derivative of the time scale (1/s²), so
            that the torque of a ramp starts and ends without a step.
        order_timeout: how long the executor-side handlers wait for the step to take an
            order (s); 0 = do not wait (the offline simulation).
        enable_low_cycles: cycles of ``enable = false`` sent after an enable order, before
            ``enable = true`` (cycles, >= 1).
        drive_ack_limit: cycles the drive may take to apply the enable command (cycles).
        overspeed_fault: the drive's OVERSPEED bit is a fault (True) or ignored (False).
        robot_clock: the trajectory's time is the robot's (the realtime clock): each new
            sample's ``sample_time`` moves it on to the cycle whose deadline follows the
            sample, and it waits while no new sample comes, so that a pause of the simulated
            robot pauses the trajectory too. False: the trajectory follows ``cycle``.
    """

    period: float = 1e-3
    gains: Gains = field(default_factory=Gains)
    margin: float = 0.8
    program_margin: float = 0.83
    following_error_limit: float = 0.15
    stale_limit: int = 5
    feedforward_lookahead: float = 2.0
    velocity_lookahead: float = 0.0
    limits: Limits | None = None
    speed_scaling: float = 1.0
    scale_rate_limit: float = 50.0
    scale_acceleration_limit: float = 2500.0
    order_timeout: float = 0.0
    enable_low_cycles: int = 1
    drive_ack_limit: int = 50
    overspeed_fault: bool = True
    robot_clock: bool = False

    def __post_init__(self) -> None:
        """Validate every field (ParameterError naming the field, the value and the unit)."""
        positive_float("controller.period", self.period, "s")
        finite_float("controller.margin", self.margin, low=0.0, high=1.0, strict=True)
        finite_float(
            "controller.program_margin", self.program_margin, low=0.0, high=1.0, strict=True
        )
        positive_float("controller.following_error_limit", self.following_error_limit, "rad")
        finite_float("controller.speed_scaling", self.speed_scaling, low=0.0, high=1.0)
        positive_float("controller.scale_rate_limit", self.scale_rate_limit, "1/s")
        positive_float(
            "controller.scale_acceleration_limit", self.scale_acceleration_limit, "1/s^2"
        )
        ranges = (
            ("feedforward_lookahead", self.feedforward_lookahead, "samples"),
            ("velocity_lookahead", self.velocity_lookahead, "samples"),
            ("order_timeout", self.order_timeout, "s"),
        )
        for name, value, unit in ranges:
            finite_float(f"controller.{name}", value, unit, low=0.0, high=10.0)
        counts = (
            ("stale_limit", self.stale_limit, 1),
            ("enable_low_cycles", self.enable_low_cycles, 1),
            ("drive_ack_limit", self.drive_ack_limit, 1),
        )
        for name, value, low in counts:
            integer(f"controller.{name}", value, "cycles", low=low, exact=True)
        if not isinstance(self.gains, Gains):
            msg = f"controller.gains: must be a control_law.Gains, got {self.gains!r}"
            raise ParameterError(msg)
        if self.limits is not None and not isinstance(self.limits, Limits):
            msg = f"controller.limits: must be a planner.Limits or None, got {self.limits!r}"
            raise ParameterError(msg)
        if not isinstance(self.robot_clock, bool):
            msg = f"controller.robot_clock: must be a bool, got {self.robot_clock!r}"
            raise ParameterError(msg)
        if not isinstance(self.overspeed_fault, bool):
            msg = f"controller.overspeed_fault: must be a bool, got {self.overspeed_fault!r}"
            raise ParameterError(msg)


class DriveOutput(NamedTuple):
    """The command of one cycle, for ``h4_interfaces/msg/DriveCommand``.

    Attributes:
        voltage: amplifier input per motor (4,) (V), within the voltage limit.
        enable: amplifiers on.
        seq: sequence number to publish as ``DriveCommand.seq`` (the cycle); the drive's
            echo of it is the ``command_seq_echo`` of a later step.
        vacuum: the gripper's vacuum output (``DriveCommand.vacuum``).
        repeat: no new sample this cycle: the command of the cycle before
            (``DriveCommand.repeat``).
        ahead: the next cycles planned (``DriveCommand.*_ahead``), or None: the drive
            holds this command.
    """

    voltage: FloatArray
    enable: bool
    seq: int = 0
    vacuum: bool = False
    repeat: bool = False
    ahead: PlannedCommands | None = None


class MoveResult(NamedTuple):
    """Answer to a move order (``h4_interfaces/srv/Move`` response).

    Attributes:
        accepted: True when the move was handed to the real-time loop.
        message: the reason of a refusal, or a summary of the accepted plan.
        duration: planned duration (s); 0 when refused.
        peak_speed: peak nacelle speed of the plan (m/s).
        peak_acceleration: peak nacelle acceleration of the plan (m/s²).
        move_id: the order's sequence number (0 when refused): the ``trajectory_id`` the
            snapshot shows while this move runs.
    """

    accepted: bool
    message: str
    duration: float = 0.0
    peak_speed: float = 0.0
    peak_acceleration: float = 0.0
    move_id: int = 0


class FaultEntry(NamedTuple):
    """An entry into FAULT.

    Attributes:
        number: entries into FAULT since the core was made, this one included (0: none).
        reason: the fault that caused this entry ("" before the first).
        cycle: the cycle of this entry (-1 before the first).
    """

    number: int = 0
    reason: str = ""
    cycle: int = -1


NO_FAULT = FaultEntry()
"""The :class:`FaultEntry` of a core that has not entered FAULT yet."""

_Q, _Q_DESIRED, _QD, _QD_DESIRED, _X, _X_DESIRED, _VOLTAGE = (
    STATE_ROW_NAMES.index(name)
    for name in ("q", "q_desired", "qd", "qd_desired", "x", "x_desired", "voltage")
)


class CoreSnapshot(NamedTuple):
    """The state written by the real-time step at the end of a cycle (``ControllerState``).

    The seven 4-vectors of a cycle are the rows of one (7, 4) array, :attr:`block`, in the
    order and units of :data:`h4_control.interfaces.STATE_ROWS`; the properties :attr:`q`,
    :attr:`q_desired`, :attr:`qd`, :attr:`qd_desired`, :attr:`x`, :attr:`x_desired` and
    :attr:`voltage` are views of its rows. A snapshot never changes once written.

    In every mode the measured rows are what is measured now: ``q`` the newest sample,
    ``qd`` the velocity estimate of the encoders (NaN while no sample is fresh), ``x`` the
    forward model of ``q``, ``voltage`` the command sent (zero in DISABLED and FAULT).

    Attributes:
        cycle: the cycle of this state (-1 before the first step).
        mode: the mode after this cycle.
        block: (7, 4) rows q, q_desired, qd, qd_desired, x, x_desired, voltage.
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
        hold_id: counter of hold setpoints; a move planned from one starts only if it is
            still the current one.
        control_status: :class:`~h4_control.control.control_law.ControlStatus` of the last
            law step.
        enable: the ``enable`` flag of this cycle's command.
        last_fault: the latest entry into FAULT (:class:`FaultEntry`; its number grows with
            each entry, so a reader that sees it grow has a new fault to report).
        speed_scale: the time scale ``r`` in effect (0..1); outside a move the speed
            override the next move starts at.
        path_position: where the active trajectory is read (samples from its start).
        scale_rate: ``dr/dt`` this cycle (1/s).
        paused: the active move is paused (or pausing).
        stop_cycle: the cycle of the first STOPPING state of the active move (-1: none).
        stop_from: the time-scaling state of that state: path position (samples), time
            scale, its rate (1/s); empty before a stop.
        vacuum: the gripper's vacuum output of this cycle's command.
        tracking_error_max: largest nacelle position error ``|x - x_desired|`` of the active
            (or the last) trajectory so far (m).
        trajectory_cycle: the cycle the trajectory (or the hold) was read at: ``cycle``, or
            with ``ControllerConfig.robot_clock`` the robot's time (it waits while no new
            sample comes); -1 before the first step.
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
    hold_id: int = 0
    control_status: int = 0
    enable: bool = False
    last_fault: FaultEntry = NO_FAULT
    speed_scale: float = 1.0
    path_position: float = 0.0
    scale_rate: float = 0.0
    paused: bool = False
    stop_cycle: int = -1
    stop_from: tuple[float, ...] = ()
    vacuum: bool = False
    tracking_error_max: float = 0.0
    trajectory_cycle: int = -1

    def _row(self, index: int) -> FloatArray:
        row: FloatArray = self.block[index]
        return row

    @property
    def q(self) -> FloatArray:
        """Measured joints (rad)."""
        return self._row(_Q)

    @property
    def q_desired(self) -> FloatArray:
        """Joint setpoint of this cycle (rad).

        The hold setpoint in IDLE/HOLDING, the measured joints in DISABLED/FAULT.
        """
        return self._row(_Q_DESIRED)

    @property
    def qd(self) -> FloatArray:
        """Joint rates estimated from the encoders (rad/s); NaN with no fresh sample."""
        return self._row(_QD)

    @property
    def qd_desired(self) -> FloatArray:
        """Joint rate setpoint (rad/s)."""
        return self._row(_QD_DESIRED)

    @property
    def x(self) -> FloatArray:
        """Pose from the forward model of ``q``: x, y, z (m), theta (rad)."""
        return self._row(_X)

    @property
    def x_desired(self) -> FloatArray:
        """Pose setpoint (m, rad)."""
        return self._row(_X_DESIRED)

    @property
    def voltage(self) -> FloatArray:
        """The command of this cycle (V)."""
        return self._row(_VOLTAGE)


class Track(NamedTuple):
    """A trajectory prepared for the step: the table and its rows as the step reads them.

    ``rows[k]`` is the (5, 4) setpoint of row k at full speed: q, the shifted velocity and
    torque feedforward, qd, x (:data:`h4_control.control.core_kernels.SETPOINT_ROWS`);
    ``path`` the samples with the torque terms of time scaling
    (:func:`h4_control.control.time_scaling.path_terms`), read at any other speed.
    """

    table: SampledTrajectory
    rows: FloatArray
    path: FloatArray


class ProgramPlanWithPath(NamedTuple):
    """A planned program and its path samples for time scaling.

    ``plan`` is a :class:`~.program_planner.ProgramPlan`, ``path`` its (N, PATH_ROWS, 4)
    samples (:func:`~.program_planner.program_path_terms`).
    """

    plan: Any
    path: FloatArray


class EnableOrder(NamedTuple):
    """Enable (``on``) or disable; ``seq`` is the order's sequence number."""

    seq: int
    on: bool


class MoveOrder(NamedTuple):
    """A planned move, valid while the hold setpoint ``hold_id`` it starts from is current.

    ``events``: ``(row, vacuum)`` pairs in row order, the gripper's vacuum output from that
    row of the track on (a program's picks and places).
    """

    seq: int
    hold_id: int
    track: Track
    events: tuple[tuple[int, bool], ...] = ()


class StopOrder(NamedTuple):
    """Stop move ``move_id`` on its path: the time scale ramps to 0, then HOLDING."""

    seq: int
    move_id: int


class PauseOrder(NamedTuple):
    """Pause (``paused``) or resume move ``move_id``: the time scale ramps to 0 or back."""

    seq: int
    move_id: int
    paused: bool


class SpeedOrder(NamedTuple):
    """The speed override ``value`` (0..1), for the running move and the next ones."""

    seq: int
    value: float


class GainsOrder(NamedTuple):
    """New gains from the next cycle on."""

    seq: int
    gains: Gains


@dataclass(slots=True)
class OrderSlots:
    """The hand-over from the executor side to the step: one single slot per kind of order.

    Each slot is a :class:`~h4_control.control.latest_value.LatestValue` (the executor writes, the
    step reads without waiting); ``posted`` counts the orders written (:meth:`post`), which
    the step compares with the count it saw before looking at any slot.
    """

    enable: LatestValue[EnableOrder] = field(default_factory=LatestValue)
    move: LatestValue[MoveOrder] = field(default_factory=LatestValue)
    stop: LatestValue[StopOrder] = field(default_factory=LatestValue)
    pause: LatestValue[PauseOrder] = field(default_factory=LatestValue)
    speed: LatestValue[SpeedOrder] = field(default_factory=LatestValue)
    gains: LatestValue[GainsOrder] = field(default_factory=LatestValue)
    posted: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def post(self, kind: str, order: NamedTuple) -> None:
        """Write ``order`` to the slot ``kind`` (``"move"``, ``"stop"``, ...) and count it.

        Any thread; several writers (the services, the parameters) may post at once.

        Raises:
            ValueError: ``kind`` is not a slot.
        """
        if kind not in ORDER_KINDS:
            msg = f"unknown order kind {kind!r} (known: {', '.join(ORDER_KINDS)})"
            raise ValueError(msg)
        slot: LatestValue[Any] = getattr(self, kind)
        with self._lock:
            slot.write(order)
            self.posted += 1


ORDER_KINDS = ("enable", "move", "stop", "pause", "speed", "gains")
"""The slots of :class:`OrderSlots`."""
