"""The joint control law: the paper's PID position loop cascaded with a PI velocity loop.

:class:`CascadeController` keeps the law's parameters and state and calls the compiled
:func:`h4_control.control.core_kernels.cascade_step` once per period: velocity estimate
(first-order low-pass), PID position loop, PI velocity loop with anti-windup, torque clip,
voltage; the feedforward terms in mode ``feedforward`` only. :data:`PARAMETERS` describes the
gains once; :func:`validate_gains` checks a set of them. The equations, the velocity filter,
the anti-windup and the tuning of the default gains: ``doc/controller.md`` (The cascade law).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from enum import IntEnum, StrEnum
from typing import TYPE_CHECKING

import numpy as np

from h4_control.control import core_kernels as ck
from h4_control.errors import ParameterError
from h4_control.validation import ParameterSpec, describe, integer, positive_float

if TYPE_CHECKING:
    from collections.abc import Mapping

    from numpy.typing import ArrayLike, NDArray

    from h4_control.control.trajectory import Setpoint

__all__ = [
    "PARAMETERS",
    "CascadeController",
    "ControlMode",
    "ControlStatus",
    "Gains",
    "validate_gains",
]


class ControlMode(StrEnum):
    """What the control law adds to the paper's cascade."""

    PAPER = "paper"
    """PID position loop + PI velocity loop only, as in the paper."""
    FEEDFORWARD = "feedforward"
    """The cascade plus velocity feedforward and inverse-dynamics torque feedforward."""


class ControlStatus(IntEnum):
    """Outcome of one control step."""

    OK = 0
    SATURATED = 1
    """At least one joint's command was clipped to the voltage limit."""
    BAD_INPUT = 2
    """A non-finite measurement or setpoint: the command is zero, the state unchanged."""


PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "control_mode",
        ControlMode.FEEDFORWARD.value,
        "'paper': PID position + PI velocity cascade only; 'feedforward': the "
        "cascade plus velocity and inverse-dynamics torque feedforward",
        choices=tuple(m.value for m in ControlMode),
    ),
    ParameterSpec(
        "kp_position",
        120.0,
        "position loop proportional gain: velocity reference per position error (1/s)",
        0.0,
        1000.0,
        unit="1/s",
    ),
    ParameterSpec(
        "ki_position",
        200.0,
        "position loop integral gain (1/s^2)",
        0.0,
        1.0e5,
        unit="1/s^2",
    ),
    ParameterSpec(
        "kd_position",
        0.0,
        "position loop derivative gain on (qd_ref - qd_hat) (dimensionless)",
        0.0,
        10.0,
    ),
    ParameterSpec(
        "kp_velocity",
        6.0,
        "velocity loop proportional gain: torque per velocity error (N m s/rad)",
        0.0,
        100.0,
        unit="N m s/rad",
    ),
    ParameterSpec(
        "ki_velocity",
        150.0,
        "velocity loop integral gain: torque per integrated velocity error (N m/rad)",
        0.0,
        1.0e5,
        unit="N m/rad",
    ),
    ParameterSpec(
        "velocity_cutoff",
        500.0,
        "cut-off frequency of the first-order low-pass on the encoder velocity "
        "(Hz); below the Nyquist frequency of the loop",
        1.0,
        2000.0,
        unit="Hz",
    ),
    ParameterSpec(
        "antiwindup_time",
        0.01,
        "back-calculation time constant of the velocity integrator while the torque saturates (s)",
        1.0e-4,
        10.0,
        unit="s",
    ),
    ParameterSpec(
        "torque_feedforward_scale",
        1.0,
        "factor on the inverse-dynamics feedforward torque in mode 'feedforward' (dimensionless)",
        0.0,
        2.0,
    ),
    ParameterSpec(
        "voltage_limit",
        10.0,
        "clip of the analog command (V), at most the amplifiers' 10 V",
        0.0,
        10.0,
        unit="V",
    ),
)
"""Every control parameter with its default, description, range and unit; all may change
while the controller runs (the node declares them as ROS parameters)."""

_SPECS = {p.name: p for p in PARAMETERS}


def _float_default(name: str) -> float:
    """The default of the numeric control parameter ``name``."""
    default = _SPECS[name].default
    if isinstance(default, bool) or not isinstance(default, int | float):
        msg = f"{name} is not a numeric parameter"
        raise TypeError(msg)
    return float(default)


def validate_gains(values: Mapping[str, object]) -> str | None:
    """Check control parameters; return what is wrong as a sentence, or None.

    Only the names present are checked; unknown names are an error.

    Args:
        values: parameter name -> value (units as in :data:`PARAMETERS`).

    Returns:
        None when every value is valid, else one sentence naming the first bad parameter,
        its value and the reason (:meth:`~h4_control.validation.ParameterSpec.check`).

    >>> validate_gains({"kp_position": 50.0}) is None
    True
    >>> validate_gains({"kp_velocity": -1.0})
    'kp_velocity: is below the minimum 0 (N m s/rad), got -1.0'
    """
    for name, value in values.items():
        spec = _SPECS.get(name)
        if spec is None:
            return describe(name, value, f"is no control parameter; known: {', '.join(_SPECS)}")
        reason = spec.check(value)
        if reason is not None:
            return reason
    return None


@dataclass(frozen=True)
class Gains:
    """Gains and settings of the cascade (see the module docstring for the law).

    Attributes:
        control_mode: ``"paper"`` or ``"feedforward"``.
        kp_position: position proportional gain (1/s).
        ki_position: position integral gain (1/s²).
        kd_position: position derivative gain (dimensionless).
        kp_velocity: velocity proportional gain (N·m·s/rad).
        ki_velocity: velocity integral gain (N·m/rad).
        velocity_cutoff: velocity low-pass cut-off (Hz).
        antiwindup_time: back-calculation time constant (s).
        torque_feedforward_scale: factor on ``tau_ff`` (dimensionless).
        voltage_limit: command clip (V).

    Raises:
        ParameterError: a value outside its range (the sentence of :func:`validate_gains`).
    """

    control_mode: str = str(_SPECS["control_mode"].default)
    kp_position: float = _float_default("kp_position")
    ki_position: float = _float_default("ki_position")
    kd_position: float = _float_default("kd_position")
    kp_velocity: float = _float_default("kp_velocity")
    ki_velocity: float = _float_default("ki_velocity")
    velocity_cutoff: float = _float_default("velocity_cutoff")
    antiwindup_time: float = _float_default("antiwindup_time")
    torque_feedforward_scale: float = _float_default("torque_feedforward_scale")
    voltage_limit: float = _float_default("voltage_limit")

    def __post_init__(self) -> None:
        """Validate every field."""
        error = validate_gains(asdict(self))
        if error is not None:
            raise ParameterError(error)

    @classmethod
    def from_dict(cls, values: Mapping[str, object], base: Gains | None = None) -> Gains:
        """Gains from ``base`` (default: the defaults) with ``values`` applied.

        Raises:
            ParameterError: an unknown name or a bad value.
        """
        error = validate_gains(values)
        if error is not None:
            raise ParameterError(error)
        # validate_gains has checked every name and value: the fields' own types.
        return replace(base if base is not None else cls(), **values)  # type: ignore[arg-type]

    @property
    def mode(self) -> ControlMode:
        """The control mode as an enum."""
        return ControlMode(self.control_mode)


class CascadeController:
    """The cascade for four joints, with pre-allocated state; :meth:`step` never raises.

    The law's arithmetic is :func:`h4_control.control.core_kernels.cascade_step` (compiled); this
    class holds its parameters and state and checks the inputs' types.

    Args:
        gains: the gains.
        amplifier_gain: amplifier torque per volt (N·m/V).
        counts_per_rev: encoder counts per revolution.
        dt: nominal control period (s).

    After :meth:`step`, the attributes ``voltage`` (V), ``torque`` (N·m, after the clip),
    ``q`` (rad), ``qd`` (rad/s, filtered), ``velocity_reference`` (rad/s),
    ``position_error`` (``q_ref - q``, rad) and ``saturated`` (bool per joint) hold this
    cycle's values (arrays reused every cycle, views of the kernel's state), and
    ``peak_error`` holds the largest ``|q_ref - q|`` (rad) and its joint (0-3). ``state``
    is the kernel's whole (12, 4) state, rows
    :data:`~h4_control.control.core_kernels.LAW_STATE_ROWS`.

    >>> ctl = CascadeController(Gains(), amplifier_gain=1.5, counts_per_rev=654000)
    >>> from h4_control.control.trajectory import Setpoint
    >>> z = np.zeros(4)
    >>> ctl.reset(np.zeros(4, dtype=np.int64))
    >>> sp = Setpoint(np.full(4, 1e-3), z, z, z, z, z, z)
    >>> ctl.step(np.zeros(4, dtype=np.int64), sp).name, bool(np.all(ctl.voltage > 0))
    ('OK', True)
    """

    def __init__(
        self, gains: Gains, *, amplifier_gain: float, counts_per_rev: int, dt: float = 1e-3
    ) -> None:
        self.amplifier_gain = positive_float("amplifier_gain", amplifier_gain, "N m/V")
        self.rad_per_count = (
            2.0 * math.pi / integer("encoder_counts_per_rev", counts_per_rev, "counts/rev", low=1)
        )
        self.dt = positive_float("dt", dt, "s")
        self.state = np.zeros((ck.LAW_STATE_ROWS, 4))
        st = self.state
        self.q = st[ck.LAW_Q]
        self.qd = st[ck.LAW_QD]
        self.voltage = st[ck.LAW_VOLTAGE]
        self.torque = st[ck.LAW_TORQUE]
        self.velocity_reference = st[ck.LAW_VREF]
        self.rt_integral_position = st[ck.LAW_IP]
        self.rt_integral_velocity = st[ck.LAW_IV]
        self._q_prev = st[ck.LAW_QPREV]
        self.position_error = st[ck.LAW_ERROR]
        self.peak_error = st[ck.LAW_MISC, 0:2]
        self._misc = st[ck.LAW_MISC]
        self._command = st[ck.LAW_VOLTAGE : ck.LAW_TORQUE + 1]
        self.saturated = np.zeros(4, dtype=bool)
        self._params = np.zeros(ck.LAW_PARAM_SIZE)
        self._ref = np.zeros((3, 4))
        self.set_gains(gains)

    def plan_ahead(
        self,
        rows: NDArray[np.float64],
        s: int,
        now: NDArray[np.float64],
        out: NDArray[np.float64],
    ) -> int:
        """The cycles after this step on a path read at full speed, written to ``out``.

        ``out`` (3, cycles, 4): the voltage if the errors stay (V), the positions (rad) and
        the rates (rad/s) the encoders then read, from path rows ``s + 1`` on and this
        step's setpoint rows ``now``
        (:func:`~h4_control.control.core_kernels.plan_ahead`).

        Returns:
            The cycles written (0 in mode ``paper``, which has no feedforward).
        """
        return int(ck.plan_ahead(rows, s, now, self._params, self.state, out))

    def set_gains(
        self, gains: Gains, setpoint: Setpoint | NDArray[np.float64] | None = None
    ) -> None:
        """Use new gains from the next step on, bumpless.

        The integrators hold gain-weighted values, so a change of gains keeps the command.
        A change of the feedforward (the control mode or ``torque_feedforward_scale``) at
        ``setpoint`` is transferred (equation (B1) of ``doc/motion.md``): ``I_v`` takes the
        change of ``k_ff tau_ff`` (N·m), so the torque the feedforward takes over (the hold's
        gravity) is carried once; to mode ``paper``, ``I_p`` takes the velocity feedforward
        ``qd_ref`` (rad/s), so the velocity reference is continuous; to mode
        ``feedforward``, ``I_p`` starts from 0, as after a fresh start (what the paper's
        cascade held there stood in for the feedforward, which now acts itself).

        Args:
            gains: the new gains (already validated by construction).
            setpoint: the setpoint of the current cycle (rows q, qd_ref, tau_ff of a
                (3+, 4) array, or a :class:`Setpoint`); None = no transfer.
        """
        old = getattr(self, "gains", None)
        if old is not None and setpoint is not None:
            self._transfer(old, gains, setpoint)
        self.gains = gains
        self._feedforward = gains.mode == ControlMode.FEEDFORWARD
        self._tau_max = self.amplifier_gain * gains.voltage_limit
        self._params[:] = (
            self.rad_per_count,
            gains.kp_position,
            gains.ki_position,
            gains.kd_position,
            gains.kp_velocity,
            gains.ki_velocity,
            gains.velocity_cutoff,
            gains.antiwindup_time,
            gains.torque_feedforward_scale,
            self._tau_max,
            self.amplifier_gain,
            1.0 if self._feedforward else 0.0,
            self.dt,
        )
        # The torque's slope in the error and in the rate error over the gain: the part of
        # the law the drive applies in a planned cycle (PlannedCommands; V/rad, V per rad/s).
        self.plan_gain = np.empty((2, 4))
        self.plan_gain[0] = gains.kp_velocity * gains.kp_position / self.amplifier_gain
        self.plan_gain[1] = gains.kp_velocity * (1.0 + gains.kd_position) / self.amplifier_gain

    def _transfer(self, old: Gains, new: Gains, setpoint: Setpoint | NDArray[np.float64]) -> None:
        """Move the change of the feedforward terms at ``setpoint`` into the integrators."""
        ff_old = old.mode == ControlMode.FEEDFORWARD
        ff_new = new.mode == ControlMode.FEEDFORWARD
        k_old = old.torque_feedforward_scale if ff_old else 0.0
        k_new = new.torque_feedforward_scale if ff_new else 0.0
        if ff_old == ff_new and k_old == k_new:
            return
        try:
            ref = self._reference(setpoint)
        except (TypeError, ValueError, AttributeError):
            return
        if not np.all(np.isfinite(ref[1:3])):
            return
        if ff_new and not ff_old:
            self.rt_integral_position[:] = 0.0
        elif ff_old and not ff_new:
            self.rt_integral_position += ref[1]
        self.rt_integral_velocity += (k_old - k_new) * ref[2]
        tau_max = self.amplifier_gain * new.voltage_limit
        np.clip(self.rt_integral_velocity, -tau_max, tau_max, out=self.rt_integral_velocity)

    def reset(self, counts: ArrayLike | None = None) -> None:
        """Clear the integrators and the velocity estimate; take ``counts`` as the position.

        Args:
            counts: current encoder counts (4,); None = the next step initialises.
        """
        self.rt_integral_position[:] = 0.0
        self.rt_integral_velocity[:] = 0.0
        self.qd[:] = 0.0
        self.voltage[:] = 0.0
        self.torque[:] = 0.0
        self.saturated[:] = False
        self._misc[2] = 0.0
        if counts is None:
            return
        c = np.asarray(counts, dtype=np.float64)
        if c.shape == (4,) and np.all(np.isfinite(c)):
            np.multiply(c, self.rad_per_count, out=self._q_prev)
            self.q[:] = self._q_prev
            self._misc[2] = 1.0

    def position(self, counts: ArrayLike) -> NDArray[np.float64]:
        """Joint angles of encoder counts (rad)."""
        return np.asarray(counts, dtype=np.float64) * self.rad_per_count

    def zero(self) -> None:
        """Set the command to zero (e.g. while disabled); the state is kept."""
        self._command.fill(0.0)

    def step(
        self, counts: ArrayLike, setpoint: Setpoint | NDArray[np.float64], dt: float | None = None
    ) -> ControlStatus:
        """One control period: encoder counts and setpoint in, voltages out.

        Args:
            counts: encoder counts (4,) (654000 per revolution).
            setpoint: the desired state; uses ``q`` (rad), ``qd`` (rad/s) and, in mode
                ``feedforward``, ``tau_ff`` (N·m). Or (the real-time path) a C-contiguous
                float64 array of (at least) three rows of four: q, qd and tau_ff.
            dt: time since the previous measurement (s); None = the nominal period.

        Returns:
            The status; the command is in :attr:`voltage` (V).
        """
        try:
            h = self.dt if dt is None else float(dt)
            # Only the array types the kernel is compiled for (C-contiguous, writeable) go to
            # it as they are (any other would compile a new specialization in the loop); the
            # rest is converted.
            if not (
                type(setpoint) is np.ndarray
                and setpoint.dtype is _F64
                and setpoint.ndim == 2
                and (f := setpoint.flags).c_contiguous
                and f.writeable
            ):
                setpoint = self._reference(setpoint)
            if not (
                type(counts) is np.ndarray
                and (counts.dtype is _I64 or counts.dtype is _F64)
                and counts.ndim == 1
                and (f := counts.flags).c_contiguous
                and f.writeable
            ):
                counts = np.array(counts, dtype=np.float64, ndmin=1)
                if counts.ndim != 1:
                    msg = f"counts must be a vector, got shape {counts.shape}"
                    raise ValueError(msg)
        except (TypeError, ValueError, AttributeError, OverflowError):
            self.zero()
            self.saturated[:] = False
            return ControlStatus.BAD_INPUT
        return _STATUS[
            ck.cascade_step(counts, setpoint, h, self._params, self.state, self.saturated)
        ]

    def _reference(self, setpoint: Setpoint | NDArray[np.float64]) -> NDArray[np.float64]:
        """The rows q, qd, tau_ff of a setpoint (or of a (3+, 4) array) in the (3, 4) array."""
        ref = self._ref
        if isinstance(setpoint, np.ndarray):
            rows: tuple[ArrayLike, ...] = tuple(setpoint[:3])
        else:
            rows = (setpoint.q, setpoint.qd, setpoint.tau_ff)
        for row, values in enumerate(rows):
            a = np.asarray(values, dtype=np.float64)
            if a.shape != (4,):
                msg = f"setpoint rows must have shape (4,), got {a.shape}"
                raise ValueError(msg)
            ref[row] = a
        return ref


_F64 = np.dtype(np.float64)
_I64 = np.dtype(np.int64)
_STATUS = (
    ControlStatus.OK,
    ControlStatus.SATURATED,
    ControlStatus.BAD_INPUT,
    ControlStatus.BAD_INPUT,
)
"""The kernel's status codes as :class:`ControlStatus` (2: state untouched, 3: after it)."""
