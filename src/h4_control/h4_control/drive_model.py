"""The simulated plant: amplifiers, DAC, encoders, faults and the H4 dynamics, integrated.

:class:`DriveModel` stands in for the paper's lab-made I/O board, the amplifiers, the DD
motors and the robot. It is pure (no ROS) and deterministic: the same calls give the same
results bit for bit, so the same model drives the offline closed-loop simulation and the
drive node. Usage: ``command(voltages, enable, seq, t)`` whenever a command arrives (it is
held, like an analog input, until the next one), then ``step(dt)`` every cycle, which
advances the plant by ``dt`` and returns the encoder sample.

Signal chain, per joint:

* **DAC**: the command must be finite and within ``[-10, 10]`` V; otherwise the whole
  command is applied as 0 V and BAD_COMMAND is latched (a partial command would apply three
  torques out of four to a parallel robot). A valid voltage is quantised to the 16-bit DAC,
  ``code = clip(round(v / lsb), -2**15, 2**15 - 1)`` with ``lsb = 20 V / 2**16``.
* **Amplifier** (torque mode): ``tau = gain * v``, clipped to the peak torque (15 N·m).
  Above the peak speed (2.4 rev/s) the *motoring* torque (same sign as the speed) folds back
  linearly to zero over ``foldback_band`` (10 %) of the peak speed; braking torque is
  never reduced. OVERSPEED is set for any tick in which a joint exceeded the peak speed.
* **Encoder**: ``counts = floor(q * 654000 / (2 pi))``, an integer count from an index at
  ``q = 0`` (int64).
* **Mechanical stops** (not in the paper, for a torque-off fall): a stiff one-sided
  spring-damper ``stop_margin`` beyond each joint limit.

Faults are status bits matching ``h4_interfaces/msg/EncoderCounts`` (:class:`DriveStatus`).
WATCHDOG (enabled and no command for more than ``watchdog_timeout``, 20 ms), OVERTRAVEL (a
joint *leaves* its ``motors.joint_limits`` range: edge-triggered, so the drive can be
re-enabled while a joint is still outside to bring it back) and BAD_COMMAND are latched and
turn the torque off. A latched fault clears only when a command with ``enable = false`` is
followed by one with ``enable = true``. ``enable = false`` turns the torque off without a
fault. ENABLED is set while torque is applied. With the torque off, holding brakes keep the
joints where they are (``DriveConfig.brake``, default on, as on most industrial arms);
without them (``brake=False``) the robot falls under
gravity onto its stops, as the real one would.

Integration (per tick of ``dt``, ``n = ceil(dt * substep_rate)`` substeps of ``h = dt/n``):
the state is ``(q, qd)`` and the nacelle's ``(x, xd)``, coupled by the four constraints
``|B_i(q_i) - A_i(x)|² = L²`` with multipliers ``lambda`` (the forearm tensions). The
accelerations solve the equations (D1)-(D5) of :mod:`h4_control.dynamics` written in
constraint form (same model, no inverse of Jx):

    (S1)  S lambda = Jq Ia^-1 tau' + c' + Jx Mx^-1 Gx,   S = Jx Mx^-1 Jx^T + Jq Ia^-1 Jq
    (S2)  qdd = Ia^-1 (tau' - Jq lambda),   xdd = Mx^-1 (Jx^T lambda - Gx)

with ``tau' = tau_motor + g (m_a r_a + m_f l/2) cos q - f(qd) + tau_stop``, ``c`` of (D3)
plus Baumgarte terms ``c' = c - 2 omega (Jx xd - Jq qd) + omega² phi / 2`` (``phi_i =
|w_i|² - L²``, omega = ``constraint_rate``, 1000/s) that hold the pose on the constraints.
``S`` is symmetric positive definite whenever Jq has no zero or Jx is regular, so the model
also runs through parallel singularities. The step is velocity Verlet (kick-drift-kick,
second order): ``v += h/2 a; p += h v; a = a(p, v + h/2 a); v += h/2 a``, the acceleration
at the new position taken with the predicted velocity; one evaluation per substep plus one
at the start of each tick, where the held command may change. Everything runs on plain
Python floats with a hand-written 4x4 LDL^T solve: numpy costs about 1 µs per call on such
small arrays, more than the arithmetic. The configuration terms (``w``, ``Jx``, ``Jq`` and
the factors of ``S``) can be frozen for ``geometry_refresh`` substeps (default 1: never).

Accuracy and cost (``test/benchmarks/bench_drive_model.py``, the typical move driven open
loop by its inverse-dynamics torques, 170 ms; one core of the 2-core development machine):

    substeps/ms  refresh  max |q - q_ref|   max |x - x_ref|   cost per 1 ms tick
        10          1        2.2e-07 rad       3.2e-08 m          124 µs  (default)
        10          2        8.9e-05 rad       1.5e-05 m          101 µs
        10          5        3.6e-04 rad       5.6e-05 m           83 µs
        20          1        6.3e-08 rad       9.4e-09 m          229 µs

against a 200 kHz reference; freezing the geometry saves little time for a large loss of
accuracy, hence the default. Energy drift in free fall (no friction, 150 ms, 1.8 J of kinetic
energy gained): 1e-7 J at 10 kHz, a quarter of that at 20 kHz (``test_drive_model.py``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntFlag
from typing import TYPE_CHECKING, NamedTuple, TypeAlias

import numpy as np
from numpy.typing import NDArray

from h4_control.dynamics import H4Dynamics, chain_constants
from h4_control.errors import ParameterError
from h4_control.robot_params import PlantFactors, apply_plant_factors

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.robot_params import DynamicParams, RobotModel

__all__ = ["DriveConfig", "DriveModel", "DriveSample", "DriveStatus"]

FloatArray: TypeAlias = NDArray[np.float64]

_TWO_PI = 2.0 * math.pi


class DriveStatus(IntFlag):
    """Status bits of the drive, equal to the ``STATUS_*`` constants of EncoderCounts."""

    ENABLED = 1
    WATCHDOG = 2
    OVERTRAVEL = 4
    OVERSPEED = 8
    BAD_COMMAND = 16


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

    def __post_init__(self) -> None:
        """Validate every field (ParameterError naming the field, value and unit)."""
        checks: tuple[tuple[str, float, float, str], ...] = (
            ("substep_rate", self.substep_rate, 10_000.0, "Hz"),
            ("watchdog_timeout", self.watchdog_timeout, 0.0, "s"),
            ("foldback_band", self.foldback_band, 0.0, "-"),
            ("stop_margin", self.stop_margin, 0.0, "rad"),
            ("stop_stiffness", self.stop_stiffness, 0.0, "N m/rad"),
            ("stop_damping", self.stop_damping, 0.0, "N m s/rad"),
            ("constraint_rate", self.constraint_rate, 0.0, "1/s"),
        )
        for name, value, low, unit in checks:
            if not (isinstance(value, int | float) and math.isfinite(value) and value >= low):
                msg = f"drive.{name}: must be a finite number >= {low:g} {unit}, got {value!r}"
                raise ParameterError(msg)
        if self.foldback_band <= 0.0 or self.watchdog_timeout <= 0.0:
            msg = (f"drive.foldback_band and drive.watchdog_timeout must be > 0, got "
                   f"{self.foldback_band!r} and {self.watchdog_timeout!r} s")
            raise ParameterError(msg)
        if not isinstance(self.geometry_refresh, int) or self.geometry_refresh < 1:
            msg = f"drive.geometry_refresh: must be an integer >= 1, got {self.geometry_refresh!r}"
            raise ParameterError(msg)
        pose = self.initial_pose
        if len(pose) != 4 or not all(math.isfinite(float(v)) for v in pose):
            msg = f"drive.initial_pose: must be 4 finite numbers (m, m, m, rad), got {pose!r}"
            raise ParameterError(msg)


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
    """

    t: float
    counts: NDArray[np.int64]
    command_seq: int
    status: DriveStatus
    q: FloatArray
    qd: FloatArray
    x: FloatArray
    torque: FloatArray


class DriveModel:
    """The plant: DAC + amplifiers + DD motors + H4 dynamics with the true parameters + encoders.

    Args:
        robot: the robot design (kinematics, nominal dynamics, motors).
        factors: true-versus-nominal factors (default :class:`PlantFactors`).
        config: drive settings (default :class:`DriveConfig`).

    Raises:
        ParameterError: a bad configuration.
        h4_kinematics.UnreachablePose: the initial pose is unreachable.
    """

    def __init__(
        self, robot: RobotModel, factors: PlantFactors | None = None,
        config: DriveConfig | None = None,
    ) -> None:
        self.robot = robot
        self.factors = PlantFactors() if factors is None else factors
        self.config = DriveConfig() if config is None else config
        self.true_params: DynamicParams = apply_plant_factors(robot.dynamics, self.factors)
        self.dynamics = H4Dynamics(robot.kin, self.true_params)
        """The true dynamics, for analysis and tests (energy, accelerations)."""
        self._setup_constants()
        self.reset()

    # --- set-up --------------------------------------------------------------------------

    def _setup_constants(self) -> None:
        motors = self.robot.motors
        cfg = self.config
        dyn = self.dynamics
        cc = chain_constants(self.robot.kin)
        self._l = cc.arm
        self._l2 = cc.forearm * cc.forearm
        self._g = dyn.g
        self._inv_m = 1.0 / dyn.nacelle_mass
        self._inv_i = 1.0 / float(dyn.mx[3])
        bars = np.asarray(self.robot.kin.geometry.bar_joints, dtype=float).reshape(2, 3)
        self._bars = tuple(tuple(float(v) for v in row) for row in bars)
        chain_bar = [int(j) for j in np.asarray(self.robot.kin.geometry.chain_bar)]
        limits = motors.joint_limits
        self._chains = tuple(
            (
                float(cc.p[i, 0]), float(cc.p[i, 1]), float(cc.p[i, 2]),
                float(cc.cos_a[i]), float(cc.sin_a[i]),
                float(cc.attach[i, 0]), float(cc.attach[i, 1]), float(cc.attach[i, 2]),
                chain_bar[i],
                1.0 / float(dyn.arm_inertia[i]),
                self._g * float(dyn.arm_moment[i]),
                float(dyn.viscous[i]), float(dyn.coulomb[i]),
                limits[i][0] - cfg.stop_margin, limits[i][1] + cfg.stop_margin,
            )
            for i in range(4)
        )
        self._inv_vs = 1.0 / dyn.friction_velocity
        self._peak_torque = motors.peak_torque
        self._peak_speed = motors.peak_speed
        self._fold_span = cfg.foldback_band * motors.peak_speed
        self._gain = motors.amplifier_gain
        self._v_limit = motors.voltage_limit
        self._lsb = 2.0 * motors.voltage_limit / (1 << motors.dac_bits)
        self._code_max = (1 << (motors.dac_bits - 1)) - 1
        self._code_min = -(1 << (motors.dac_bits - 1))
        self._counts_per_rad = motors.encoder_counts_per_rev / _TWO_PI
        self._limits = tuple((float(lo), float(hi)) for lo, hi in limits)
        self._watchdog_ns = round(cfg.watchdog_timeout * 1e9)
        self._max_substep = 1.0 / cfg.substep_rate
        self._refresh = cfg.geometry_refresh
        self._two_omega = 2.0 * cfg.constraint_rate
        self._half_omega2 = 0.5 * cfg.constraint_rate**2
        self._k_stop = cfg.stop_stiffness
        self._c_stop = cfg.stop_damping
        self._tp = [0.0, 0.0, 0.0, 0.0]
        self._rhs = [0.0, 0.0, 0.0, 0.0]

    def reset(
        self, q0: Sequence[float] | FloatArray | None = None,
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
        self._q = [float(v) for v in q]
        self._qd = [float(v) for v in qd]
        self._x = [float(v) for v in x]
        self._xd = [float(v) for v in xd]
        self._t_ns = 0
        self._last_command_ns = 0
        self._command_seq = 0
        self._enable = False
        self._prev_enable = False
        self._latched = DriveStatus(0)
        self._overspeed = False
        self._torque_cmd = [0.0, 0.0, 0.0, 0.0]
        self._torque_out = [0.0, 0.0, 0.0, 0.0]
        self._armed = [lo <= qi <= hi for qi, (lo, hi) in zip(self._q, self._limits, strict=True)]
        self._stale = 0
        self._geo: list[tuple[float, ...]] = []

    # --- inputs ----------------------------------------------------------------------------

    def command(
        self, voltages: Sequence[float] | FloatArray, enable: bool, seq: int,
        t: float | None = None,
    ) -> None:
        """Receive an analog command; it is held until the next one (zero-order hold).

        Args:
            voltages: amplifier input per motor (V), valid range [-10, 10].
            enable: amplifiers on. A false -> true sequence clears the latched faults.
            seq: the command's sequence number (reported as ``command_seq``).
            t: arrival time on the drive clock (s); default: now.
        """
        self._last_command_ns = self._t_ns if t is None else round(t * 1e9)
        self._command_seq = int(seq)
        if enable and not self._prev_enable:
            self._latched = DriveStatus(0)
        self._prev_enable = bool(enable)
        self._enable = bool(enable)
        volts = self._valid_voltages(voltages)
        if volts is None:
            self._latched |= DriveStatus.BAD_COMMAND
            self._torque_cmd = [0.0, 0.0, 0.0, 0.0]
            return
        torques = []
        for v in volts:
            code = min(max(round(v / self._lsb), self._code_min), self._code_max)
            tau = self._gain * (code * self._lsb)
            torques.append(min(max(tau, -self._peak_torque), self._peak_torque))
        self._torque_cmd = torques

    def _valid_voltages(self, voltages: Sequence[float] | FloatArray) -> list[float] | None:
        """Return the voltages as 4 floats, or None when the command is malformed."""
        try:
            volts = [float(v) for v in voltages]
        except (TypeError, ValueError):
            return None
        if len(volts) != 4:
            return None
        limit = self._v_limit
        for v in volts:
            if not (math.isfinite(v) and -limit <= v <= limit):
                return None
        return volts

    # --- state -----------------------------------------------------------------------------

    @property
    def t(self) -> float:
        """Drive clock (s)."""
        return self._t_ns * 1e-9

    @property
    def torque_on(self) -> bool:
        """True while the amplifiers apply torque (enabled and no latched fault)."""
        return self._enable and not self._latched

    @property
    def status(self) -> DriveStatus:
        """Current status bits."""
        status = self._latched
        if self.torque_on:
            status |= DriveStatus.ENABLED
        if self._overspeed:
            status |= DriveStatus.OVERSPEED
        return status

    def state(self) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """Return copies of the true ``(q, qd, x, xd)`` (rad, rad/s, m and rad, m/s and rad/s)."""
        return (np.array(self._q), np.array(self._qd), np.array(self._x), np.array(self._xd))

    def counts(self) -> NDArray[np.int64]:
        """Encoder counts of the current true angles, int64 (4,)."""
        k = self._counts_per_rad
        return np.array([math.floor(qi * k) for qi in self._q], dtype=np.int64)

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
        if not (math.isfinite(dt) and dt > 0.0):
            msg = f"drive step dt must be a finite positive time, got {dt!r} s"
            raise ParameterError(msg)
        dt_ns = round(dt * 1e9)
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
        return DriveSample(
            t=self._t_ns * 1e-9,
            counts=self.counts(),
            command_seq=self._command_seq,
            status=self.status,
            q=np.array(self._q),
            qd=np.array(self._qd),
            x=np.array(self._x),
            torque=np.array(self._torque_out),
        )

    def _advance(self, dt_ns: int) -> None:
        """Integrate ``dt_ns`` (ns) under the held command (brakes hold while torque is off)."""
        dt = dt_ns * 1e-9
        n = max(1, math.ceil(dt / self._max_substep - 1e-9))
        if self.torque_on or not self.config.brake:
            overspeed = self._overspeed
            self._integrate(n, dt / n, self.torque_on)
            self._overspeed |= overspeed
        else:  # holding brakes engaged: at rest where the torque went off
            self._qd = [0.0, 0.0, 0.0, 0.0]
            self._xd = [0.0, 0.0, 0.0, 0.0]
            self._torque_out = [0.0, 0.0, 0.0, 0.0]
        self._t_ns += dt_ns

    def _check_faults(self) -> None:
        """Latch the watchdog and over-travel faults at the end of a tick."""
        if self._enable and self._t_ns - self._last_command_ns > self._watchdog_ns:
            self._latched |= DriveStatus.WATCHDOG
        for i, (lo, hi) in enumerate(self._limits):
            inside = lo <= self._q[i] <= hi
            if not inside and self._armed[i]:
                self._latched |= DriveStatus.OVERTRAVEL
            self._armed[i] = inside

    def _refresh_geometry(self, q: list[float], pose: list[float]) -> None:
        """Recompute the configuration terms and the LDL^T factors of S (equation (S1))."""
        x, y, z, th = pose
        l = self._l  # noqa: E741
        ct = math.cos(th)
        st = math.sin(th)
        rot = [(ct * dx - st * dy, st * dx + ct * dy, dz) for dx, dy, dz in self._bars]
        geo = []
        for i in range(4):
            px, py, pz, ca, sa, ax, ay, az, jb, _, gmom = self._chains[i][:11]
            rx, ry, rz = rot[jb]
            cq = math.cos(q[i])
            sq = math.sin(q[i])
            ex = cq * ca
            ey = cq * sa
            dex = -sq * ca
            dey = -sq * sa
            wx = px + l * ex - (x + rx + ax)
            wy = py + l * ey - (y + ry + ay)
            wz = pz - l * sq - (z + rz + az)
            geo.append((
                wx, wy, wz, rx * wy - ry * wx,                    # Jx row
                l * (wx * dex + wy * dey - wz * cq),              # Jq_ii
                dex, dey, -cq,                                    # de_i/dq_i
                rx, ry,
                wx * ex + wy * ey - wz * sq,                      # w.e
                wx * rx + wy * ry,                                # w.r (xy)
                wx * wx + wy * wy + wz * wz - self._l2,           # phi_i
                gmom * cq,                                        # -gravity torque of arm
            ))
        self._geo = geo
        im = self._inv_m
        ii = self._inv_i
        g0, g1, g2, g3 = geo

        def s(a: tuple[float, ...], b: tuple[float, ...]) -> float:
            return (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) * im + a[3] * b[3] * ii

        ch = self._chains
        s00 = s(g0, g0) + g0[4] * g0[4] * ch[0][9]
        s11 = s(g1, g1) + g1[4] * g1[4] * ch[1][9]
        s22 = s(g2, g2) + g2[4] * g2[4] * ch[2][9]
        s33 = s(g3, g3) + g3[4] * g3[4] * ch[3][9]
        s10 = s(g1, g0)
        s20 = s(g2, g0)
        s30 = s(g3, g0)
        s21 = s(g2, g1)
        s31 = s(g3, g1)
        s32 = s(g3, g2)
        d0 = s00
        l10 = s10 / d0
        l20 = s20 / d0
        l30 = s30 / d0
        d1 = s11 - l10 * l10 * d0
        l21 = (s21 - l20 * l10 * d0) / d1
        l31 = (s31 - l30 * l10 * d0) / d1
        d2 = s22 - l20 * l20 * d0 - l21 * l21 * d1
        l32 = (s32 - l30 * l20 * d0 - l31 * l21 * d1) / d2
        d3 = s33 - l30 * l30 * d0 - l31 * l31 * d1 - l32 * l32 * d2
        self._ldl = (l10, l20, l30, l21, l31, l32, 1.0 / d0, 1.0 / d1, 1.0 / d2, 1.0 / d3)

    def accelerations(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Accelerations of the true plant at the current state under the held command.

        Returns:
            ``(qdd, xdd, torque)``: joint accelerations (rad/s²), nacelle accelerations
            (m/s², rad/s²) and the motor torques after fold-back (N·m).
        """
        qdd = [0.0, 0.0, 0.0, 0.0]
        tau_cmd = self._torque_cmd if self.torque_on else [0.0, 0.0, 0.0, 0.0]
        xdd = self._accel(self._q, self._qd, self._x, self._xd, tau_cmd, qdd)
        return np.array(qdd), np.array(xdd), np.array(self._torque_out)

    def _integrate(self, n: int, h: float, torque_on: bool) -> None:
        """Take ``n`` velocity-Verlet substeps of ``h`` seconds (equations (S1), (S2)).

        Kick-drift-kick: ``v += h/2 a; p += h v; a = a(p, v + h/2 a); v += h/2 a``, the
        acceleration at the new position taken with the predicted velocity, one evaluation
        per substep (plus one at the start of the tick, where the command may change).
        """
        q = self._q
        qd = self._qd
        x = self._x
        xd = self._xd
        tau_cmd = self._torque_cmd if torque_on else [0.0, 0.0, 0.0, 0.0]
        half = 0.5 * h
        qdd = [0.0, 0.0, 0.0, 0.0]
        vq = [0.0, 0.0, 0.0, 0.0]
        pq = [0.0, 0.0, 0.0, 0.0]
        px = [0.0, 0.0, 0.0, 0.0]
        accel = self._accel
        self._overspeed = False
        a0, a1, a2, a3 = accel(q, qd, x, xd, tau_cmd, qdd)
        for _ in range(n):
            for i in range(4):
                v = qd[i] + half * qdd[i]
                vq[i] = v
                q[i] += h * v
                pq[i] = v + half * qdd[i]
            v0 = xd[0] + half * a0
            v1 = xd[1] + half * a1
            v2 = xd[2] + half * a2
            v3 = xd[3] + half * a3
            x[0] += h * v0
            x[1] += h * v1
            x[2] += h * v2
            x[3] += h * v3
            px[0] = v0 + half * a0
            px[1] = v1 + half * a1
            px[2] = v2 + half * a2
            px[3] = v3 + half * a3
            self._stale += 1
            a0, a1, a2, a3 = accel(q, pq, x, px, tau_cmd, qdd)
            for i in range(4):
                qd[i] = vq[i] + half * qdd[i]
            xd[0] = v0 + half * a0
            xd[1] = v1 + half * a1
            xd[2] = v2 + half * a2
            xd[3] = v3 + half * a3

    def _accel(
        self, q: list[float], qd: list[float], x: list[float], xd: list[float],
        tau_cmd: list[float], qdd: list[float],
    ) -> tuple[float, float, float, float]:
        """Solve (S1), (S2) at ``(q, qd, x, xd)``: fill ``qdd`` and return ``xdd``.

        Also records the motor torques after fold-back and the overspeed flag.
        """
        if self._stale >= self._refresh or not self._geo:
            self._refresh_geometry(q, x)
            self._stale = 0
        geo = self._geo
        chains = self._chains
        l = self._l  # noqa: E741
        peak = self._peak_speed
        k_stop = self._k_stop
        c_stop = self._c_stop
        two_omega = self._two_omega
        half_omega2 = self._half_omega2
        inv_vs = self._inv_vs
        g = self._g
        tau_out = self._torque_out
        tp = self._tp
        rhs = self._rhs
        vx, vy, vz, thd = xd
        for i in range(4):
            w = qd[i]
            ch = chains[i]
            gi = geo[i]
            tau = tau_cmd[i]
            speed = abs(w)
            if speed > peak:
                self._overspeed = True
                if tau * w > 0.0:
                    tau *= max(0.0, 1.0 - (speed - peak) / self._fold_span)
            tau_out[i] = tau
            total = tau + gi[13] - ch[11] * w - ch[12] * math.tanh(w * inv_vs)
            qi = q[i]
            if k_stop > 0.0:
                if qi < ch[13]:
                    total += max(0.0, k_stop * (ch[13] - qi) - c_stop * w)
                elif qi > ch[14]:
                    total -= max(0.0, k_stop * (qi - ch[14]) + c_stop * w)
            tp[i] = total
            wx, wy, wz, kk, jq, dex, dey, dez, rx, ry, we, wr, phi = gi[:13]
            lw = l * w
            wdx = lw * dex - vx + thd * ry
            wdy = lw * dey - vy - thd * rx
            wdz = lw * dez - vz
            c = wdx * wdx + wdy * wdy + wdz * wdz - lw * w * we + thd * thd * wr
            ev = wx * vx + wy * vy + wz * vz + kk * thd - jq * w
            rhs[i] = jq * total * ch[9] + c - two_omega * ev + half_omega2 * phi + wz * g
        l10, l20, l30, l21, l31, l32, i0, i1, i2, i3 = self._ldl
        y0 = rhs[0]
        y1 = rhs[1] - l10 * y0
        y2 = rhs[2] - l20 * y0 - l21 * y1
        y3 = rhs[3] - l30 * y0 - l31 * y1 - l32 * y2
        m3 = y3 * i3
        m2 = y2 * i2 - l32 * m3
        m1 = y1 * i1 - l21 * m2 - l31 * m3
        m0 = y0 * i0 - l10 * m1 - l20 * m2 - l30 * m3
        g0, g1, g2, g3 = geo
        qdd[0] = (tp[0] - m0 * g0[4]) * chains[0][9]
        qdd[1] = (tp[1] - m1 * g1[4]) * chains[1][9]
        qdd[2] = (tp[2] - m2 * g2[4]) * chains[2][9]
        qdd[3] = (tp[3] - m3 * g3[4]) * chains[3][9]
        im = self._inv_m
        return (
            (m0 * g0[0] + m1 * g1[0] + m2 * g2[0] + m3 * g3[0]) * im,
            (m0 * g0[1] + m1 * g1[1] + m2 * g2[1] + m3 * g3[1]) * im,
            (m0 * g0[2] + m1 * g1[2] + m2 * g2[2] + m3 * g3[2]) * im - g,
            (m0 * g0[3] + m1 * g1[3] + m2 * g2[3] + m3 * g3[3]) * self._inv_i,
        )
