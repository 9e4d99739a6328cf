"""Trajectories of the H4: the paper's 5th-order polynomial, in joint or Cartesian space.

:class:`JointTrajectory` (one quintic per joint) and :class:`CartesianTrajectory` (a straight
line through the inverse kinematics) are sampled at any time by ``sample(t)``;
:class:`SampledTrajectory` tabulates one at the control period, with the feedforward torque,
for O(1) look-ups in the loop. Rates come exactly from the velocity model, paper eq. (2).
How each is built and sampled: ``doc/planning.md`` (Trajectories).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

from h4_control.interfaces import Space
from h4_kinematics import (
    H4KinematicsError,
    acceleration_bias,
    cartesian_accelerations,
    cartesian_rates,
    jacobians_batch,
    joint_accelerations,
    joint_rates,
    quintic,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    from numpy.typing import ArrayLike, NDArray

    from h4_kinematics import H4Geometry

    FloatArray = NDArray[np.float64]
    InverseDynamics = Callable[[FloatArray, FloatArray, FloatArray, FloatArray], FloatArray]

__all__ = [
    "CartesianTrajectory",
    "JointTrajectory",
    "Kinematics",
    "SampledTrajectory",
    "Setpoint",
    "Space",
    "cartesian_to_joint",
    "joint_to_cartesian",
]


class Kinematics(Protocol):
    """What the trajectories need from :class:`h4_kinematics.H4Kinematics`."""

    @property
    def geometry(self) -> H4Geometry:
        """The robot design."""
        ...

    def inverse_batch(self, X: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """IK of (N, 4) poses: (N, 4) joints (NaN rows where unreachable) and the mask."""
        ...

    def inverse(self, x: FloatArray) -> FloatArray:
        """IK of one pose ``x`` (m, rad): joints (rad); H4KinematicsError if unreachable."""
        ...

    def forward(self, q: FloatArray, x0: FloatArray) -> FloatArray:
        """FK of joints ``q`` (rad) by Newton from the guess ``x0`` (m, rad)."""
        ...


class Setpoint(NamedTuple):
    """A desired state, for one time (arrays of shape (4,)) or N times (shape (N, 4)).

    Attributes:
        q: joint positions (rad).
        qd: joint velocities (rad/s).
        qdd: joint accelerations (rad/s²).
        x: nacelle pose x, y, z (m), theta (rad).
        xd: nacelle velocity (m/s, rad/s).
        xdd: nacelle acceleration (m/s², rad/s²).
        tau_ff: feedforward torque (N·m), zero when no dynamic model was given.
    """

    q: FloatArray
    qd: FloatArray
    qdd: FloatArray
    x: FloatArray
    xd: FloatArray
    xdd: FloatArray
    tau_ff: FloatArray


def cartesian_to_joint(
    kin: Kinematics, X: FloatArray, Xd: FloatArray, Xdd: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Joint positions, velocities and accelerations of a nacelle motion, sample by sample.

    ``q = IK(x)``, ``qd = Jq^-1 Jx xd``, ``qdd = Jq^-1 (Jx xdd - c)`` with
    ``c = Jq' qd - Jx' xd`` (:mod:`h4_kinematics.rates`).

    Args:
        kin: the kinematics.
        X: (N, 4) poses (m, rad).
        Xd: (N, 4) nacelle velocities (m/s, rad/s).
        Xdd: (N, 4) nacelle accelerations (m/s², rad/s²).

    Returns:
        ``(Q, Qd, Qdd)``, (N, 4) each (rad, rad/s, rad/s²); NaN rows where unreachable.
    """
    Q, _ = kin.inverse_batch(X)
    Jx, jq = jacobians_batch(kin.geometry, X, Q)
    Qd = joint_rates(Jx, jq, Xd)
    with np.errstate(divide="ignore", invalid="ignore"):
        c = acceleration_bias(kin.geometry, X, Q, Xd, Qd)
    Qdd = joint_accelerations(Jx, jq, Xdd, c)
    return Q, Qd, Qdd


def forward_path(kin: Kinematics, Q: FloatArray, x0: FloatArray) -> FloatArray:
    """Forward kinematics along a sequence of joint vectors, each warm-started on the last.

    Args:
        kin: the kinematics.
        Q: (N, 4) joints (rad), in path order.
        x0: a pose near the first sample (m, rad).

    Returns:
        (N, 4) poses (m, rad); NaN rows where the forward model fails.
    """
    X = np.full(Q.shape, np.nan)
    guess = np.asarray(x0, dtype=np.float64)
    for k in range(Q.shape[0]):
        if not np.all(np.isfinite(Q[k])):
            continue
        try:
            X[k] = kin.forward(Q[k], guess)
        except H4KinematicsError:
            continue
        guess = X[k]
    return X


def joint_to_cartesian(
    kin: Kinematics, Q: FloatArray, Qd: FloatArray, Qdd: FloatArray, x0: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Nacelle poses, velocities and accelerations of a joint motion, sample by sample.

    ``x = FK(q)``, ``xd = Jx^-1 Jq qd``, ``xdd = Jx^-1 (Jq qdd + c)`` with
    ``c = Jq' qd - Jx' xd`` (:mod:`h4_kinematics.rates`).

    Args:
        kin: the kinematics.
        Q: (N, 4) joints (rad), in path order (the forward model is warm-started).
        Qd: (N, 4) joint velocities (rad/s).
        Qdd: (N, 4) joint accelerations (rad/s²).
        x0: a pose near the first sample (m, rad).

    Returns:
        ``(X, Xd, Xdd)``, (N, 4) each (m, m/s, m/s² and rad, rad/s, rad/s²); NaN rows
        where the forward model fails.
    """
    X = forward_path(kin, Q, x0)
    Jx, jq = jacobians_batch(kin.geometry, X, Q)
    Xd = cartesian_rates(Jx, jq, Qd)
    c = acceleration_bias(kin.geometry, X, Q, Xd, Qd)
    Xdd = cartesian_accelerations(Jx, jq, Qdd, c)
    return X, Xd, Xdd


def _as4(value: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(value, dtype=np.float64).reshape(-1)
    if a.shape != (4,):
        msg = f"{name} must have 4 values, got {a.size}"
        raise ValueError(msg)
    return a


class _TimeScaledPath:
    """Base of the quintic trajectories: a path evaluated at unit duration, then scaled."""

    def __init__(self, duration: float, start_time: float) -> None:
        if not (duration > 0.0 and math.isfinite(duration)):
            msg = f"duration {duration} s must be positive and finite"
            raise ValueError(msg)
        self.duration = float(duration)
        self.start_time = float(start_time)

    @property
    def end_time(self) -> float:
        """Time at which the target is reached (s)."""
        return self.start_time + self.duration

    def unit_batch(self, tau: FloatArray) -> Setpoint:
        """The trajectory stretched to a duration of 1 s, at normalised times ``tau``.

        Args:
            tau: (N,) normalised times (dimensionless), clipped to [0, 1].

        Returns:
            A :class:`Setpoint` of (N, 4) arrays for ``T = 1 s``; for duration T divide the
            velocities by T and the accelerations by T² (``tau_ff`` is zero).
        """
        raise NotImplementedError

    def sample_batch(self, t: ArrayLike) -> Setpoint:
        """Setpoints at times ``t`` (s), vectorised.

        Args:
            t: (N,) times (s), on the same clock as ``start_time``.

        Returns:
            A :class:`Setpoint` of (N, 4) arrays; ``tau_ff`` is zero.
        """
        T = self.duration
        tau = (np.atleast_1d(np.asarray(t, dtype=np.float64)) - self.start_time) / T
        u = self.unit_batch(tau)
        return Setpoint(u.q, u.qd / T, u.qdd / (T * T), u.x, u.xd / T, u.xdd / (T * T), u.tau_ff)

    def sample(self, t: float) -> Setpoint:
        """The setpoint at time ``t`` (s); holds the start before it and the target after.

        Args:
            t: time (s), on the same clock as ``start_time``.

        Returns:
            A :class:`Setpoint` of (4,) arrays.
        """
        b = self.sample_batch(np.array([t]))
        return Setpoint(*(a[0] for a in b))

    def tabulate(self, dt: float, dynamics_fn: InverseDynamics | None = None) -> SampledTrajectory:
        """Tabulate at the control period (see :meth:`SampledTrajectory.from_trajectory`)."""
        return SampledTrajectory.from_trajectory(self, dt, dynamics_fn)


class JointTrajectory(_TimeScaledPath):
    """A quintic per joint, ``q(t) = q0 + s((t - t0) / T) (q1 - q0)``, all of duration T.

    Args:
        kin: the kinematics, for the nacelle pose (forward model) of each sample.
        q_start: start joints (rad).
        q_end: target joints (rad).
        duration: T (s), > 0.
        start_time: t0 (s).
        x_start: pose of ``q_start`` (m, rad), the forward model's first guess; None = the
            workspace centre.
    """

    def __init__(
        self,
        kin: Kinematics,
        q_start: ArrayLike,
        q_end: ArrayLike,
        duration: float,
        start_time: float = 0.0,
        x_start: ArrayLike | None = None,
    ) -> None:
        super().__init__(duration, start_time)
        self.kin = kin
        self.q_start = _as4(q_start, "q_start")
        self.q_end = _as4(q_end, "q_end")
        self.delta = self.q_end - self.q_start
        guess = kin.geometry.center_pose if x_start is None else _as4(x_start, "x_start")
        self.x_start = kin.forward(self.q_start, guess)

    def unit_batch(self, tau: FloatArray) -> Setpoint:
        """See :meth:`_TimeScaledPath.unit_batch`."""
        s, s1, s2 = quintic(tau)
        Q = self.q_start + s[:, None] * self.delta
        Qd = s1[:, None] * self.delta
        Qdd = s2[:, None] * self.delta
        X, Xd, Xdd = joint_to_cartesian(self.kin, Q, Qd, Qdd, self.x_start)
        return Setpoint(Q, Qd, Qdd, X, Xd, Xdd, np.zeros_like(Q))


class CartesianTrajectory(_TimeScaledPath):
    """A straight line in x, y, z with theta interpolated, ``x(t) = x0 + s (x1 - x0)``.

    Joint positions come from the inverse model at every sample, joint rates from the
    velocity model (see the module docstring).

    Args:
        kin: the kinematics.
        x_start: start pose (m, rad).
        x_end: target pose (m, rad).
        duration: T (s), > 0.
        start_time: t0 (s).
    """

    def __init__(
        self,
        kin: Kinematics,
        x_start: ArrayLike,
        x_end: ArrayLike,
        duration: float,
        start_time: float = 0.0,
    ) -> None:
        super().__init__(duration, start_time)
        self.kin = kin
        self.x_start = _as4(x_start, "x_start")
        self.x_end = _as4(x_end, "x_end")
        self.delta = self.x_end - self.x_start

    def unit_batch(self, tau: FloatArray) -> Setpoint:
        """See :meth:`_TimeScaledPath.unit_batch`."""
        s, s1, s2 = quintic(tau)
        X = self.x_start + s[:, None] * self.delta
        Xd = s1[:, None] * self.delta
        Xdd = s2[:, None] * self.delta
        Q, Qd, Qdd = cartesian_to_joint(self.kin, X, Xd, Xdd)
        return Setpoint(Q, Qd, Qdd, X, Xd, Xdd, np.zeros_like(Q))


class _Sampleable(Protocol):
    start_time: float
    duration: float

    def sample_batch(self, t: ArrayLike) -> Setpoint: ...


class SampledTrajectory:
    """A trajectory tabulated every ``dt`` from its start, with its feedforward torque.

    Row k holds the setpoint at ``start_time + min(k dt, duration)``, for k = 0 ..
    ``ceil(duration / dt)``; the last row is the end point. :meth:`sample_index` returns row
    views without computing anything (the real-time path); :meth:`sample` interpolates
    linearly between rows and holds the ends.

    Args:
        start_time: time of row 0 (s).
        dt: table period (s).
        duration: duration of the trajectory (s).
        table: the rows, a :class:`Setpoint` of (N, 4) arrays.
    """

    def __init__(self, start_time: float, dt: float, duration: float, table: Setpoint) -> None:
        self.start_time = float(start_time)
        self.dt = float(dt)
        self.duration = float(duration)
        self.table = Setpoint(*(np.ascontiguousarray(a, dtype=np.float64) for a in table))
        self.n = int(self.table.q.shape[0])

    @classmethod
    def from_trajectory(
        cls, trajectory: _Sampleable, dt: float, dynamics_fn: InverseDynamics | None = None
    ) -> SampledTrajectory:
        """Tabulate ``trajectory`` every ``dt``; add ``tau_ff`` from the inverse dynamics.

        Args:
            trajectory: any trajectory of this module.
            dt: table period (s), the control period.
            dynamics_fn: ``tau = f(q, qd, qdd, x)`` on (N, 4) arrays (N·m), e.g.
                :meth:`h4_control.model.dynamics.H4Dynamics.inverse_dynamics` with the nominal
                parameters; None = zero feedforward.

        Returns:
            The table.
        """
        if not (dt > 0.0 and math.isfinite(dt)):
            msg = f"table period {dt} s must be positive and finite"
            raise ValueError(msg)
        T = trajectory.duration
        n = math.ceil(T / dt - 1e-9) + 1
        times = trajectory.start_time + np.minimum(np.arange(n) * dt, T)
        b = trajectory.sample_batch(times)
        tau = b.tau_ff
        if dynamics_fn is not None:
            tau = np.asarray(dynamics_fn(b.q, b.qd, b.qdd, b.x), dtype=np.float64)
        return cls(trajectory.start_time, dt, T, b._replace(tau_ff=tau))

    @property
    def end_time(self) -> float:
        """Time of the last row (s)."""
        return self.start_time + self.duration

    def sample_index(self, k: int) -> Setpoint:
        """Row ``k`` (clipped to the table), as read-only views of (4,) arrays.

        Args:
            k: cycles since the start (row 0 = the start).

        Returns:
            The setpoint at ``start_time + min(k dt, duration)``.
        """
        k = 0 if k < 0 else (self.n - 1 if k >= self.n else k)
        t = self.table
        return Setpoint(t.q[k], t.qd[k], t.qdd[k], t.x[k], t.xd[k], t.xdd[k], t.tau_ff[k])

    def sample(self, t: float) -> Setpoint:
        """The setpoint at time ``t`` (s), linearly interpolated between rows.

        Args:
            t: time (s); before the start the first row, after the end the last row.

        Returns:
            A :class:`Setpoint` of new (4,) arrays.
        """
        u = t - self.start_time
        if not u > 0.0:
            return Setpoint(*(a[0].copy() for a in self.table))
        if u >= self.duration:
            return Setpoint(*(a[-1].copy() for a in self.table))
        k = min(int(u / self.dt), self.n - 2)
        t_k = k * self.dt
        span = min((k + 1) * self.dt, self.duration) - t_k
        w = min(max((u - t_k) / span, 0.0), 1.0)
        return Setpoint(*(a[k] + w * (a[k + 1] - a[k]) for a in self.table))
