"""The simulated plant: amplifiers, DAC, encoders, faults and the H4 dynamics, integrated.

:class:`DriveModel` stands in for the paper's I/O board, amplifiers, DD motors and robot;
pure (no ROS) and deterministic. ``command(voltages, enable, seq, t)`` holds a command until
the next one; ``step(dt)`` (or, in a real-time loop after ``warm_up()``, ``tick(dt)``, which
allocates nothing) advances the plant and gives the encoder sample. The arithmetic, equations
(S1)-(S2) integrated by velocity Verlet, is in :mod:`h4_control.plant.drive_model_kernels`; this
class keeps the watchdog, the faults and the brakes. The signal chain, the faults, the brakes
and the integration: ``doc/plant.md`` (The drive model).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, TypeAlias

import numpy as np
from numpy.typing import NDArray

from h4_control.errors import ParameterError
from h4_control.interfaces import AHEAD_CYCLES, DriveStatus, PlannedCommands
from h4_control.jit import warm_up
from h4_control.model.dynamics import H4Dynamics
from h4_control.model.robot_params import PlantFactors, apply_plant_factors
from h4_control.plant import drive_model_kernels as pk
from h4_control.validation import finite_float, integer, positive_float, vector4
from h4_kinematics.chains import N_CHAIN_COLUMNS, chain_table

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.model.robot_params import DynamicParams, RobotModel

__all__ = ["DriveConfig", "DriveModel", "DriveSample"]

FloatArray: TypeAlias = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi


LATCHED_FAULTS = DriveStatus.WATCHDOG | DriveStatus.OVERTRAVEL | DriveStatus.BAD_COMMAND
"""The faults that latch and turn the torque off until the enable false -> true sequence."""


@dataclass(frozen=True)
class DriveConfig:
    """Settings of the simulated drive that are not robot design.

    Attributes:
        substep_rate: internal integration rate, at least 10 kHz (Hz).
        geometry_refresh: substeps between recomputations of the configuration terms
            (1 = every substep).
        watchdog_timeout: longest silence between commands while enabled (s).
        initial_pose: pose ``[x, y, z, theta]`` the model starts from, at rest (m, rad).
        foldback_band: speed band above the peak speed over which the motoring torque folds
            back to zero, as a fraction of the peak speed (dimensionless).
        stop_margin: distance of the mechanical stops beyond the joint limits (rad).
        stop_stiffness: stiffness of the stops (N·m/rad); 0 removes them.
        stop_damping: damping of the stops while in contact (N·m·s/rad).
        constraint_rate: Baumgarte rate omega that keeps the state on the constraints (1/s).
        brake: holding brakes on the motor shafts, engaged whenever the torque is off (an
            ideal brake: the joints stop and stay where they are); False lets the robot fall
            onto its stops under gravity.
        payload_mass: mass the gripper holds while its vacuum is on (kg).
    """

    substep_rate: float = 10_000.0
    geometry_refresh: int = 1
    watchdog_timeout: float = 0.020
    initial_pose: tuple[float, float, float, float] = (0.0, 0.0, -0.3, 0.0)
    foldback_band: float = 0.1
    stop_margin: float = 0.1
    stop_stiffness: float = 2000.0
    stop_damping: float = 10.0
    constraint_rate: float = 1000.0
    brake: bool = True
    payload_mass: float = 0.0

    def __post_init__(self) -> None:
        """Validate every field (ParameterError naming the field, value and unit)."""
        finite_float("drive.substep_rate", self.substep_rate, "Hz", low=10_000.0)
        positive_float("drive.watchdog_timeout", self.watchdog_timeout, "s")
        positive_float("drive.foldback_band", self.foldback_band)
        finite_float("drive.stop_margin", self.stop_margin, "rad", low=0.0)
        finite_float("drive.stop_stiffness", self.stop_stiffness, "N m/rad", low=0.0)
        finite_float("drive.stop_damping", self.stop_damping, "N m s/rad", low=0.0)
        finite_float("drive.constraint_rate", self.constraint_rate, "1/s", low=0.0)
        integer("drive.geometry_refresh", self.geometry_refresh, low=1, exact=True)
        vector4("drive.initial_pose", self.initial_pose, "m, m, m, rad")
        finite_float("drive.payload_mass", self.payload_mass, "kg", low=0.0)


class DriveSample(NamedTuple):
    """One encoder sample, plus the true state for tests and analysis.

    Attributes:
        t: time of the sample, drive clock (s).
        counts: encoder counts, int64 (4,) (654000 per revolution, 0 at q = 0).
        command_seq: seq of the last command applied.
        status: status bits.
        q: true joint angles (4,) (rad).
        qd: true joint rates (4,) (rad/s).
        x: true pose ``[x, y, z, theta]`` (4,) (m, rad).
        torque: motor torque applied at the end of the tick, after fold-back (4,) (N·m).
        vacuum: the gripper's vacuum as applied (on: the payload is carried).
    """

    t: float
    counts: NDArray[np.int64]
    command_seq: int
    status: DriveStatus
    q: FloatArray
    qd: FloatArray
    x: FloatArray
    torque: FloatArray
    vacuum: bool = False


_ENABLED = int(DriveStatus.ENABLED)
_WATCHDOG = int(DriveStatus.WATCHDOG)
_OVERTRAVEL = int(DriveStatus.OVERTRAVEL)
_OVERSPEED = int(DriveStatus.OVERSPEED)
_BAD_COMMAND = int(DriveStatus.BAD_COMMAND)


class DriveModel:
    """The plant: DAC + amplifiers + DD motors + H4 dynamics with the true parameters + encoders.

    Args:
        robot: the robot design (kinematics, nominal dynamics, motors).
        factors: true-versus-nominal factors (default :class:`PlantFactors`).
        config: drive settings (default :class:`DriveConfig`).

    Attributes:
        counts_out: encoder counts at the end of the last :meth:`tick` or :meth:`step` (or
            at the :meth:`reset`), int64 (4,), written in place (one array for the model's
            lifetime).

    Raises:
        ParameterError: a bad configuration.
        h4_kinematics.UnreachablePose: the initial pose is unreachable.
    """

    def __init__(
        self,
        robot: RobotModel,
        factors: PlantFactors | None = None,
        config: DriveConfig | None = None,
    ) -> None:
        self.robot = robot
        self.factors = PlantFactors() if factors is None else factors
        self.config = DriveConfig() if config is None else config
        self.true_params: DynamicParams = apply_plant_factors(robot.dynamics, self.factors)
        self.dynamics = H4Dynamics(robot.kin, self.true_params)
        """The true dynamics, for analysis and tests (energy, accelerations)."""
        self._setup_constants()
        # The state and the kernels' buffers, used in place (rows are views of 2-D arrays).
        self._state = np.zeros((4, 4))
        self._q, self._qd, self._x, self._xd = self._state
        self._out = np.zeros((3, 4))
        self._qdd, self._xdd, self._torque_out = self._out
        self._work = np.zeros((2, 4))
        self._geo = np.zeros((4, pk.N_GEO))
        self._system = np.zeros((pk.N_SYSTEM_ROWS, 4))
        self._stale = np.zeros(1, dtype=np.int64)
        self._torque_cmd = np.zeros(4)
        self._no_torque = np.zeros(4)
        self._ahead = np.zeros((3, AHEAD_CYCLES, 4))  # V, rad, rad/s: the planned cycles
        self._ahead_gain = np.zeros((2, 4))  # V/rad, V per rad/s
        self._ahead_vacuum = 0  # bit d: the vacuum of planned cycle d
        self._ahead_n = 0  # rows of _ahead that are valid (-1: in _ahead_src, not read yet)
        self._ahead_i = 0  # the next row to apply
        self._ahead_src: PlannedCommands | None = None
        # The encoder samples of the last two ticks' starts (rad) and the tick between them
        # (s): what the controller would read in a planned cycle, and its rate.
        self._seen = np.zeros((2, 4))
        self._seen_dt = 0.0
        self._tick_dt = 0.0
        self._planned_v = np.zeros(4)
        self._rad_per_count = _TWO_PI / robot.motors.encoder_counts_per_rev
        self._fresh = False  # a command came since the last tick
        self.counts_out = np.zeros(4, dtype=np.int64)
        self.reset()

    # --- set-up --------------------------------------------------------------------------

    def _setup_constants(self) -> None:
        motors = self.robot.motors
        cfg = self.config
        dyn = self.dynamics
        limits = motors.joint_limits
        chains = np.zeros((4, pk.N_CHAIN))
        chains[:, :N_CHAIN_COLUMNS] = chain_table(self.robot.kin.geometry)
        chains[:, pk.INV_IA] = 1.0 / np.asarray(dyn.arm_inertia, dtype=float)
        chains[:, pk.G_MOMENT] = dyn.g * np.asarray(dyn.arm_moment, dtype=float)
        chains[:, pk.VISCOUS] = dyn.viscous
        chains[:, pk.COULOMB] = dyn.coulomb
        chains[:, pk.STOP_LO] = [lo - cfg.stop_margin for lo, _ in limits]
        chains[:, pk.STOP_HI] = [hi + cfg.stop_margin for _, hi in limits]
        chains[:, pk.LIMIT_LO] = [lo for lo, _ in limits]
        chains[:, pk.LIMIT_HI] = [hi for _, hi in limits]
        self._chains = chains
        consts = np.zeros(pk.N_CONST)
        consts[pk.GRAVITY] = dyn.g
        consts[pk.INV_MASS] = 1.0 / dyn.nacelle_mass
        self._inv_mass = (1.0 / dyn.nacelle_mass, 1.0 / (dyn.nacelle_mass + cfg.payload_mass))
        consts[pk.INV_THETA] = 1.0 / float(dyn.mx[3])
        consts[pk.INV_VS] = 1.0 / dyn.friction_velocity
        consts[pk.PEAK_SPEED] = motors.peak_speed
        consts[pk.FOLD_SPAN] = cfg.foldback_band * motors.peak_speed
        consts[pk.K_STOP] = cfg.stop_stiffness
        consts[pk.C_STOP] = cfg.stop_damping
        consts[pk.TWO_OMEGA] = 2.0 * cfg.constraint_rate
        consts[pk.HALF_OMEGA2] = 0.5 * cfg.constraint_rate**2
        consts[pk.COUNTS_PER_RAD] = motors.encoder_counts_per_rev / _TWO_PI
        consts[pk.V_LIMIT] = motors.voltage_limit
        consts[pk.LSB] = 2.0 * motors.voltage_limit / (1 << motors.dac_bits)
        consts[pk.CODE_MIN] = -(1 << (motors.dac_bits - 1))
        consts[pk.CODE_MAX] = (1 << (motors.dac_bits - 1)) - 1
        consts[pk.GAIN] = motors.amplifier_gain
        consts[pk.PEAK_TORQUE] = motors.peak_torque
        self._consts = consts
        self._watchdog_ns = round(cfg.watchdog_timeout * 1e9)
        self._max_substep = 1.0 / cfg.substep_rate
        self._refresh = int(cfg.geometry_refresh)
        self._brake = bool(cfg.brake)

    def reset(
        self,
        q0: Sequence[float] | FloatArray | None = None,
        qd0: Sequence[float] | FloatArray | None = None,
    ) -> None:
        """Put the plant at rest (or at ``qd0``) at ``q0`` and clear every fault and command.

        Args:
            q0: joint angles (rad); default: the IK of ``config.initial_pose``.
            qd0: joint rates (rad/s); default zero.

        Raises:
            h4_kinematics.UnreachablePose: the initial pose is unreachable.
        """
        kin = self.robot.kin
        x_guess = np.asarray(self.config.initial_pose, dtype=float)
        if q0 is None:
            q = np.asarray(kin.inverse(x_guess), dtype=float)
            x = x_guess.copy()
        else:
            q = np.asarray(q0, dtype=float).reshape(4)
            x = np.asarray(kin.forward(q, x_guess), dtype=float)
        qd = np.zeros(4) if qd0 is None else np.asarray(qd0, dtype=float).reshape(4)
        xd = self.dynamics.cartesian_rates(q, qd, np.zeros(4), x)[0]
        self._q[:] = q
        self._qd[:] = qd
        self._x[:] = x
        self._xd[:] = xd
        self._t_ns = 0
        self._last_command_ns = 0
        self._command_seq = 0
        self._enable = False
        self._prev_enable = False
        self._latched = 0
        self._overspeed = False
        self._torque_cmd.fill(0.0)
        self._ahead_n = self._ahead_i = 0
        self._seen_dt = self._tick_dt = 0.0
        self._fresh = False
        self._out.fill(0.0)
        self._set_vacuum(False)
        # The joints inside their range, which arms the over-travel check (the same kernel as
        # every tick's, run as Python here so that making a model compiles nothing).
        sensors = getattr(pk.sensors, "py_func", pk.sensors)
        self._armed = sensors(self._q, self._chains, self._consts, self.counts_out)
        self._stale[0] = self._refresh  # no configuration terms yet: refreshed when next used

    def warm_up(self) -> tuple[float, bool]:
        """Compile (first start) or load from the cache (later) the plant's kernels.

        Runs each kernel once on a scratch copy of the state (the model is unchanged), with
        the argument types of the hot path, so that no later call compiles.

        Returns:
            ``(seconds, compiled)``: the wall time taken, and whether a kernel was compiled
            in this process rather than loaded from the cache.
        """
        before = pk.compiled_count()
        seconds = warm_up(self._exercise_kernels)
        return seconds, pk.compiled_count() > before

    def _exercise_kernels(self) -> None:
        """Call every kernel once on scratch arrays of the hot path's types."""
        state = self._state.copy()
        out = np.zeros_like(self._out)
        tau = np.zeros(4)
        geo = self._geo.copy()
        system = self._system.copy()
        stale = self._stale.copy()
        counts = np.zeros_like(self.counts_out)
        pk.dac(0.0, 0.0, 0.0, 0.0, self._consts, tau)
        pk.substeps(
            1,
            self._max_substep,
            self._refresh,
            state,
            tau,
            self._chains,
            self._consts,
            geo,
            system,
            stale,
            out,
            np.zeros_like(self._work),
        )
        pk.evaluate(
            self._refresh,
            state[0],
            state[1],
            state[2],
            state[3],
            tau,
            self._chains,
            self._consts,
            geo,
            system,
            stale,
            out[0],
            out[1],
            out[2],
        )
        pk.sensors(state[0], self._chains, self._consts, counts)

    # --- inputs ----------------------------------------------------------------------------

    def command(
        self,
        voltages: Sequence[float] | FloatArray,
        enable: bool,
        seq: int,
        t: float | None = None,
        *,
        vacuum: bool = False,
        repeat: bool = False,
        ahead: PlannedCommands | None = None,
        late: int = 0,
    ) -> None:
        """Receive an analog command; it is held until the next one (zero-order hold).

        A tick that starts without a command since the one before applies instead the next
        of the cycles planned ``ahead`` of the last one (:class:`PlannedCommands`: its
        voltage, corrected by the position and rate the controller would have read then,
        and its vacuum), and then holds the last of them; a ``repeat`` refreshes the
        watchdog, the seq, the enable and the vacuum and goes on with that plan. A planned
        cycle that is not a number is a bad command when it is applied.

        Args:
            voltages: amplifier input per motor (V), valid range [-10, 10].
            enable: amplifiers on. A false -> true sequence clears the latched faults.
            seq: the command's sequence number (reported as ``command_seq``).
            t: arrival time on the drive clock (s); default: now.
            vacuum: the gripper's vacuum output (on: the nacelle carries the payload).
            repeat: the sender's last command again (it had no new sample).
            ahead: the cycles planned after this command, at most ``AHEAD_CYCLES``; None:
                hold this command. Ignored with ``repeat``.
            late: the ticks this command comes after the one it was meant for (the link
                was late). From 1 to ``AHEAD_CYCLES``, with ``ahead``, the next tick applies
                its planned cycle ``late - 1`` (or the last) instead of its voltage, whose
                time has passed; later than that (a sender that does not count) it is new.
        """
        if bool(vacuum) != self._vacuum:
            self._set_vacuum(bool(vacuum))
        self._last_command_ns = self._t_ns if t is None else round(t * 1e9)
        self._command_seq = int(seq)
        enable = bool(enable)
        if enable and not self._prev_enable:
            self._latched = 0
        self._prev_enable = enable
        self._enable = enable
        if repeat and self._ahead_n:
            return
        self._fresh = True
        self._ahead_n = self._ahead_i = 0
        try:
            v0, v1, v2, v3 = voltages
            valid = pk.dac(
                float(v0), float(v1), float(v2), float(v3), self._consts, self._torque_cmd
            )
        except (TypeError, ValueError, OverflowError):  # not four numbers
            valid = False
        if not valid:
            self._latched |= _BAD_COMMAND
            self._torque_cmd.fill(0.0)
        elif ahead is not None:
            self._ahead_src = ahead  # read when its first cycle is applied (most never are)
            self._ahead_n = -1
            if 0 < late <= AHEAD_CYCLES:  # read at its age: the next tick is cycle late - 1
                self._fresh = False
                self._ahead_i = late - 1

    def _read_plan(self, plan: PlannedCommands) -> int:
        """Copy the planned cycles in; return how many (0: a misshaped plan, none)."""
        try:
            rows = [
                np.asarray(a, dtype=np.float64).reshape(-1, 4)
                for a in (plan.voltage, plan.position, plan.velocity)
            ]
            gain = np.asarray((plan.stiffness, plan.damping), dtype=np.float64).reshape(2, 4)
            vacuum = int(plan.vacuum)
        except (TypeError, ValueError, AttributeError):
            return 0
        n = min(rows[0].shape[0], AHEAD_CYCLES)
        if rows[1].shape[0] < n or rows[2].shape[0] < n:
            return 0
        for i in range(3):
            self._ahead[i, :n] = rows[i][:n]
        self._ahead_gain[:] = gain
        self._ahead_vacuum = vacuum
        return n

    def _apply_planned(self) -> None:
        """A tick without a new command: the next planned cycle, if one is left, held from now.

        Its voltage with the law's correction for where the encoders are: ``stiffness
        (position - q) + damping (velocity - qd)`` on the sample of the last tick's start
        and its rate (the sample and the delay of the controller's own cycle), clipped.
        """
        if self._ahead_n < 0:  # the plan's first use
            self._ahead_n = 0 if self._ahead_src is None else self._read_plan(self._ahead_src)
            if self._ahead_n == 0:
                return
            self._ahead_i = min(self._ahead_i, self._ahead_n - 1)  # a late plan's last at most
        d = self._ahead_i
        self._ahead_i += 1
        planned, position, velocity = self._ahead[:, d]
        v = self._planned_v
        if self._seen_dt > 0.0:
            q, q_before = self._seen
            rate = (q - q_before) / self._seen_dt
            v[:] = planned + self._ahead_gain[0] * (position - q)
            v += self._ahead_gain[1] * (velocity - rate)
        else:
            v[:] = planned
        limit = self._consts[pk.V_LIMIT]
        np.clip(v, -limit, limit, out=v)  # NaN stays NaN: a bad command
        ok = pk.dac(v[0], v[1], v[2], v[3], self._consts, self._torque_cmd)
        if not ok:
            self._latched |= _BAD_COMMAND
            self._torque_cmd.fill(0.0)
            self._ahead_n = 0
            return
        on = bool((self._ahead_vacuum >> d) & 1)
        if on != self._vacuum:
            self._set_vacuum(on)

    def _set_vacuum(self, on: bool) -> None:
        """Apply the vacuum: the nacelle's translating mass with or without the payload."""
        self._vacuum = on
        self._consts[pk.INV_MASS] = self._inv_mass[1 if on else 0]
        self._stale[0] = self._refresh  # S of (S1) depends on the mass: refresh it

    def set_payload_mass(self, mass: float) -> None:
        """Change the payload the gripper holds while the vacuum is on (kg), from now on.

        Raises:
            ParameterError: a negative or non-finite mass.
        """
        m = finite_float("drive.payload_mass", mass, "kg", low=0.0)
        nacelle = 1.0 / self._inv_mass[0]
        self._inv_mass = (self._inv_mass[0], 1.0 / (nacelle + m))
        self._set_vacuum(self._vacuum)

    @property
    def vacuum(self) -> bool:
        """The gripper's vacuum as applied (on: the payload is carried)."""
        return self._vacuum

    def trip_watchdog(self) -> None:
        """Latch WATCHDOG now: torque off until the enable false -> true sequence.

        The lockstep drive calls it when no command answers its sample in wall-clock time.
        """
        self._latched |= _WATCHDOG

    # --- state -----------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Drive clock (s)."""
        return self._t_ns * 1e-9

    @property
    def command_seq(self) -> int:
        """Sequence number of the last command received."""
        return self._command_seq

    @property
    def torque_on(self) -> bool:
        """True while the amplifiers apply torque (enabled and no latched fault)."""
        return self._enable and not self._latched

    @property
    def status(self) -> DriveStatus:
        """Current status bits."""
        return DriveStatus(self._status_bits())

    def _status_bits(self) -> int:
        status = self._latched
        if self._enable and not status:
            status |= _ENABLED
        if self._overspeed:
            status |= _OVERSPEED
        return status

    def state(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return copies of the true ``(q, qd, x, xd)`` (rad, rad/s, m and rad, m/s and rad/s)."""
        return self._q.copy(), self._qd.copy(), self._x.copy(), self._xd.copy()

    def counts(self) -> NDArray[np.int64]:
        """Encoder counts of the current true angles, int64 (4,)."""
        counts = np.empty(4, dtype=np.int64)
        pk.sensors(self._q, self._chains, self._consts, counts)
        return counts

    # --- time ------------------------------------------------------------------------------

    def step(self, dt: float) -> DriveSample:
        """Advance the plant by ``dt`` under the held command and return the sample.

        Args:
            dt: time step (s), typically 1e-3.

        Returns:
            The encoder sample at the end of the step (and the true state).

        Raises:
            ParameterError: ``dt`` is not a finite positive number.
        """
        status = self.tick(dt)
        return DriveSample(
            t=self._t_ns * 1e-9,
            counts=self.counts_out.copy(),
            command_seq=self._command_seq,
            status=DriveStatus(status),
            q=self._q.copy(),
            qd=self._qd.copy(),
            x=self._x.copy(),
            torque=self._torque_out.copy(),
            vacuum=self._vacuum,
        )

    def tick(self, dt: float) -> int:
        """Advance the plant by ``dt`` like :meth:`step`, for a real-time loop: no allocation.

        The encoder counts are left in :attr:`counts_out`, the seq of the last command in
        :attr:`command_seq`.

        Args:
            dt: time step (s), typically 1e-3.

        Returns:
            The status bits at the end of the step (an int of :class:`DriveStatus` bits).

        Raises:
            ParameterError: ``dt`` is not a finite positive number.
        """
        if not (math.isfinite(dt) and dt > 0.0):
            msg = f"drive step dt must be a finite positive time, got {dt!r} s"
            raise ParameterError(msg)
        dt_ns = round(dt * 1e9)
        if not self._fresh and (self._ahead_n < 0 or self._ahead_i < self._ahead_n):
            self._apply_planned()
        self._fresh = False
        seen = self._seen
        seen[1] = seen[0]
        seen[0] = self.counts_out
        seen[0] *= self._rad_per_count
        self._seen_dt = self._tick_dt  # the tick between the two samples (0: one sample)
        self._tick_dt = dt
        # A step longer than the watchdog's remaining time (a stalled caller) is split where
        # the watchdog expires, so the torque goes off at that instant, not at the step's end.
        expiry_ns = self._last_command_ns + self._watchdog_ns + 1
        self._overspeed = False
        if self.torque_on and self._t_ns < expiry_ns < self._t_ns + dt_ns:
            first_ns = expiry_ns - self._t_ns
            self._advance(first_ns)
            self._check_faults()
            dt_ns -= first_ns
        self._advance(dt_ns)
        self._check_faults()
        return self._status_bits()

    def _advance(self, dt_ns: int) -> None:
        """Integrate ``dt_ns`` (ns) under the held command (brakes hold while torque is off)."""
        dt = dt_ns * 1e-9
        n = max(1, math.ceil(dt / self._max_substep - 1e-9))
        torque_on = self.torque_on
        if torque_on or not self._brake:
            if pk.substeps(
                n,
                dt / n,
                self._refresh,
                self._state,
                self._torque_cmd if torque_on else self._no_torque,
                self._chains,
                self._consts,
                self._geo,
                self._system,
                self._stale,
                self._out,
                self._work,
            ):
                self._overspeed = True
        else:  # holding brakes engaged: at rest where the torque went off
            self._qd.fill(0.0)
            self._xd.fill(0.0)
            self._torque_out.fill(0.0)
        self._t_ns += dt_ns

    def _check_faults(self) -> None:
        """Sample the encoders; latch the watchdog and over-travel faults (end of a tick)."""
        if self._enable and self._t_ns - self._last_command_ns > self._watchdog_ns:
            self._latched |= _WATCHDOG
        inside = pk.sensors(self._q, self._chains, self._consts, self.counts_out)
        if self._armed & ~inside:  # a joint left its range (bits: joints)
            self._latched |= _OVERTRAVEL
        self._armed = inside

    def accelerations(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Accelerations of the true plant at the current state under the held command.

        Returns:
            ``(qdd, xdd, torque)``: joint accelerations (rad/s²), nacelle accelerations
            (m/s², rad/s²) and the motor torques after fold-back (N·m).
        """
        tau_cmd = self._torque_cmd if self.torque_on else self._no_torque
        if pk.evaluate(
            self._refresh,
            self._q,
            self._qd,
            self._x,
            self._xd,
            tau_cmd,
            self._chains,
            self._consts,
            self._geo,
            self._system,
            self._stale,
            self._qdd,
            self._xdd,
            self._torque_out,
        ):
            self._overspeed = True
        return self._qdd.copy(), self._xdd.copy(), self._torque_out.copy()
