"""Rigid-body dynamics of the H4 in joint space (lumped model, mapped through the Jacobian).

:class:`H4Dynamics` evaluates the mass matrix (D1), the ``Jdot qd`` term (D2)-(D3), gravity
(D4), the inverse dynamics (D5) and the friction (F1), batched over (N, 4) samples for the
planner; :class:`ScalarInverseDynamics` evaluates (D5) for one sample in plain floats, for the
controller's per-cycle feedforward. The pose ``x`` must be the forward kinematics of ``q``.
The bodies, the assumptions and the equations: ``doc/plant.md`` (The rigid-body model).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple, TypeAlias

import numpy as np
from numpy.typing import NDArray

from h4_control.errors import DynamicsError
from h4_kinematics import (
    acceleration_bias,
    cartesian_accelerations,
    cartesian_rates,
    chain_constants,
    jacobians_batch,
    joint_accelerations,
    joint_rates,
    scalar,
)
from h4_kinematics.chains import chain_table

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.model.robot_params import DynamicParams
    from h4_kinematics import H4Geometry, H4Kinematics

__all__ = ["ChainTerms", "H4Dynamics", "ScalarInverseDynamics", "chain_terms"]

FloatArray: TypeAlias = NDArray[np.float64]


class ChainTerms(NamedTuple):
    """Configuration-dependent terms of the four chains (leading batch dims ``...``).

    Attributes:
        jx: Jx, (..., 4, 4) (rows ``[A_iB_i^T, (DC_j x A_iB_i)·z]``, m).
        jq: diagonal of Jq, (..., 4) (m²).
        q: the joints, (N, 4) (rad), flattened over the batch.
        x: the poses, (N, 4) (m, rad), flattened over the batch.
    """

    jx: FloatArray
    jq: FloatArray
    q: FloatArray
    x: FloatArray


def chain_terms(geometry: H4Geometry, q: FloatArray, x: FloatArray) -> ChainTerms:
    """The Jacobians Jx, Jq (paper eq. (2)) of :func:`h4_kinematics.jacobians_batch`.

    Args:
        geometry: the robot design.
        q: joint angles, (..., 4) (rad).
        x: poses ``[x, y, z, theta]``, (..., 4) (m, rad), the FK of ``q``.

    Returns:
        The terms, with the batch dimensions of ``q`` and ``x`` broadcast together.
    """
    q, x = np.broadcast_arrays(q, x)
    batch = q.shape[:-1]
    q_flat = np.ascontiguousarray(q.reshape(-1, 4))
    x_flat = np.ascontiguousarray(x.reshape(-1, 4))
    jx, jq = jacobians_batch(geometry, x_flat, q_flat)
    return ChainTerms(jx=jx.reshape(*batch, 4, 4), jq=jq.reshape(*batch, 4), q=q_flat, x=x_flat)


def _solve(a: FloatArray, b: FloatArray) -> FloatArray:
    """Solve ``a y = b`` for stacks of 4x4 matrices and 4-vectors."""
    try:
        # numpy types solve's result as floating[Any]; float64 operands give float64.
        result: FloatArray = np.linalg.solve(a, b[..., None])[..., 0]  # type: ignore[assignment]
        return result
    except np.linalg.LinAlgError:
        msg = "singular Jacobian or mass matrix: the pose is at a singularity"
        raise DynamicsError(msg) from None


class H4Dynamics:
    """Joint-space rigid-body dynamics of the H4, equations (D1)-(D5) of the module docstring.

    Args:
        kin: the kinematics (geometry).
        params: dynamic parameters (nominal for the controller, true for the plant).
        carrying: the nacelle carries ``params.payload_mass`` (the gripper's vacuum on).

    Every ``q``, ``qd``, ``qdd``, ``x`` argument has shape (4,) or (N, 4); results have the
    same batch shape.
    """

    def __init__(self, kin: H4Kinematics, params: DynamicParams, *, carrying: bool = False) -> None:
        self.kin = kin
        self.params = params
        self.carrying = bool(carrying)
        payload = float(params.payload_mass) if carrying else 0.0
        self.chains = chain_constants(kin.geometry)
        l = self.chains.arm  # noqa: E741
        m_f = np.asarray(params.forearm_mass, dtype=float)
        m_a = np.asarray(params.arm_mass, dtype=float)
        r_a = np.asarray(params.arm_com, dtype=float)
        self.g = float(params.gravity)
        self.arm_inertia = np.asarray(params.arm_inertia, dtype=float) + 0.5 * m_f * l * l
        """Effective arm inertia about the motor axis, elbow half-forearm included (kg·m²)."""
        self.arm_moment = m_a * r_a + 0.5 * m_f * l
        """First moment of arm + elbow mass about the motor axis (kg·m)."""
        self.nacelle_mass = float(params.nacelle_mass) + 0.5 * float(np.sum(m_f)) + payload
        """Translating mass at the nacelle point, half-forearms (and a payload carried)
        included (kg)."""
        self.mx = np.array([self.nacelle_mass] * 3 + [float(params.theta_inertia)])
        """Diagonal of the nacelle's Cartesian mass matrix Mx (kg, kg, kg, kg·m²)."""
        self.viscous = np.asarray(params.viscous_friction, dtype=float)
        self.coulomb = np.asarray(params.coulomb_friction, dtype=float)
        self.friction_velocity = float(params.friction_velocity)

    def with_payload(self, carrying: bool = True) -> H4Dynamics:
        """The same model carrying ``params.payload_mass`` (or, False, empty-handed)."""
        if carrying == self.carrying:
            return self
        return H4Dynamics(self.kin, self.params, carrying=carrying)

    # --- kinematic terms -------------------------------------------------------------------

    def terms(self, q: FloatArray, x: FloatArray) -> ChainTerms:
        """Jacobians Jx, Jq at ``(q, x)`` (see :func:`chain_terms`)."""
        return chain_terms(
            self.kin.geometry, np.asarray(q, dtype=float), np.asarray(x, dtype=float)
        )

    def jacobian(self, q: FloatArray, x: FloatArray) -> FloatArray:
        """Return J = Jx^-1 Jq, ``xd = J qd`` (paper eq. (2)), shape (..., 4, 4)."""
        t = self.terms(q, x)
        return _solve_matrix(t.jx, t.jq)

    def _constraint_c(self, t: ChainTerms, qd: FloatArray, xd: FloatArray) -> FloatArray:
        """Return ``c`` of equation (D3), ``Jx xdd = Jq qdd + c`` (m²/s²).

        :func:`h4_kinematics.acceleration_bias`, over the batch of ``t``.
        """
        qd, xd = np.broadcast_arrays(qd, xd)
        c = acceleration_bias(self.kin.geometry, t.x, t.q, xd.reshape(-1, 4), qd.reshape(-1, 4))
        return c.reshape(t.jq.shape)

    def _jdot_qd(self, t: ChainTerms, qd: FloatArray, xd: FloatArray) -> FloatArray:
        """Return ``Jdot qd = Jx^-1 c`` (equations (D2), (D3)), in (m/s², rad/s²)."""
        return _solve(t.jx, self._constraint_c(t, qd, xd))

    def cartesian_rates(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        x: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Map joint rates to nacelle rates (equation (D2)).

        Args:
            q: joints (rad).
            qd: joint rates (rad/s).
            qdd: joint accelerations (rad/s²).
            x: the pose, FK of ``q`` (m, rad).

        Returns:
            ``(xd, xdd)``, in (m/s, rad/s) and (m/s², rad/s²).
        """
        q, qd, qdd, x = (np.asarray(v, dtype=float) for v in (q, qd, qdd, x))
        t = self.terms(q, x)
        xd = _finite(cartesian_rates(t.jx, t.jq, qd), t.jx)
        c = self._constraint_c(t, qd, xd)
        return xd, _finite(cartesian_accelerations(t.jx, t.jq, qdd, c), t.jx)

    def joint_rates(
        self,
        q: FloatArray,
        x: FloatArray,
        xd: FloatArray,
        xdd: FloatArray,
    ) -> tuple[FloatArray, FloatArray]:
        """Map nacelle rates to joint rates (inverse of equation (D2)), e.g. for a Cartesian path.

        ``qd = Jq^-1 Jx xd`` and ``qdd = Jq^-1 (Jx xdd - c)``.

        Args:
            q: joints (rad), IK of ``x``.
            x: the pose (m, rad).
            xd: nacelle rates (m/s, rad/s).
            xdd: nacelle accelerations (m/s², rad/s²).

        Returns:
            ``(qd, qdd)`` in rad/s and rad/s².

        Raises:
            DynamicsError: a serial singularity (a zero diagonal entry of Jq).
        """
        q, x, xd, xdd = (np.asarray(v, dtype=float) for v in (q, x, xd, xdd))
        t = self.terms(q, x)
        if np.any(t.jq == 0.0):
            msg = f"serial singularity: Jq diagonal {t.jq!r} m^2 has a zero"
            raise DynamicsError(msg)
        qd = joint_rates(t.jx, t.jq, xd)
        c = self._constraint_c(t, qd, xd)
        return qd, joint_accelerations(t.jx, t.jq, xdd, c)

    # --- dynamics --------------------------------------------------------------------------

    def mass_matrix(self, q: FloatArray, x: FloatArray) -> FloatArray:
        """Joint-space mass matrix ``M = Ia + J^T Mx J`` (equation (D1)).

        Args:
            q: joints (rad).
            x: the pose, FK of ``q`` (m, rad).

        Returns:
            M, shape (..., 4, 4) (kg·m²), symmetric positive definite off singularities.
        """
        j = self.jacobian(q, x)
        return _mass_from_jacobian(j, self.arm_inertia, self.mx)

    def gravity_torque(self, q: FloatArray, x: FloatArray) -> FloatArray:
        """Gravity torques ``g(q) = dV/dq`` (equation (D4)): the torque that holds the robot.

        Args:
            q: joints (rad).
            x: the pose, FK of ``q`` (m, rad).

        Returns:
            g, shape (..., 4) (N·m).
        """
        q = np.asarray(q, dtype=float)
        j = self.jacobian(q, x)
        return self._gravity(q, j)

    def _gravity(self, q: FloatArray, j: FloatArray) -> FloatArray:
        arm = -self.g * self.arm_moment * np.cos(q)
        result: FloatArray = arm + j[..., 2, :] * (self.nacelle_mass * self.g)
        return result

    def bias(self, q: FloatArray, qd: FloatArray, x: FloatArray) -> FloatArray:
        """Coriolis/centripetal plus gravity torques, ``J^T Mx Jdot qd + g(q)`` ((D4), (D5)).

        Args:
            q: joints (rad).
            qd: joint rates (rad/s).
            x: the pose, FK of ``q`` (m, rad).

        Returns:
            The bias torques, shape (..., 4) (N·m).
        """
        q, qd, x = (np.asarray(v, dtype=float) for v in (q, qd, x))
        t = self.terms(q, x)
        j = _solve_matrix(t.jx, t.jq)
        xd = np.einsum("...ij,...j->...i", j, qd)
        fx = self.mx * self._jdot_qd(t, qd, xd)
        result: FloatArray = np.einsum("...ji,...j->...i", j, fx) + self._gravity(q, j)
        return result

    def friction(self, qd: FloatArray) -> FloatArray:
        """Joint friction ``b qd + F tanh(qd / v_s)`` (equation (F1)).

        Args:
            qd: joint rates, (..., 4) (rad/s).

        Returns:
            The friction torques opposing the motion, (..., 4) (N·m).

        >>> import numpy as np
        >>> from types import SimpleNamespace
        >>> dyn = SimpleNamespace(viscous=np.full(4, 0.1), coulomb=np.full(4, 0.2),
        ...                       friction_velocity=0.01)
        >>> H4Dynamics.friction(dyn, np.array([0.0, 1.0, -1.0, 0.01])).round(4).tolist()
        [0.0, 0.3, -0.3, 0.1533]
        """
        qd = np.asarray(qd, dtype=float)
        result: FloatArray = self.viscous * qd + self.coulomb * np.tanh(qd / self.friction_velocity)
        return result

    def inverse_dynamics(
        self,
        q: FloatArray,
        qd: FloatArray,
        qdd: FloatArray,
        x: FloatArray,
        *,
        with_friction: bool = True,
    ) -> FloatArray:
        """Motor torques for a motion, ``tau = M qdd + bias + f(qd)`` (equation (D5)).

        Vectorised: for a trajectory pass arrays of shape (N, 4).

        Args:
            q: joints (rad).
            qd: joint rates (rad/s).
            qdd: joint accelerations (rad/s²).
            x: poses, FK of ``q`` (m, rad).
            with_friction: include the friction torques of :meth:`friction`.

        Returns:
            tau, shape (..., 4) (N·m).
        """
        q, qd, qdd, x = (np.asarray(v, dtype=float) for v in (q, qd, qdd, x))
        t = self.terms(q, x)
        j = _solve_matrix(t.jx, t.jq)
        xd = np.einsum("...ij,...j->...i", j, qd)
        xdd = np.einsum("...ij,...j->...i", j, qdd) + self._jdot_qd(t, qd, xd)
        tau = self.arm_inertia * qdd + np.einsum("...ji,...j->...i", j, self.mx * xdd)
        tau = tau + self._gravity(q, j)
        if with_friction:
            tau = tau + self.friction(qd)
        result: FloatArray = tau
        return result

    def forward_dynamics(
        self,
        q: FloatArray,
        qd: FloatArray,
        tau: FloatArray,
        x: FloatArray,
        *,
        with_friction: bool = True,
    ) -> FloatArray:
        """Joint accelerations under motor torques, ``qdd = M^-1 (tau - bias - f(qd))``.

        Args:
            q: joints (rad).
            qd: joint rates (rad/s).
            tau: motor torques (N·m).
            x: poses, FK of ``q`` (m, rad).
            with_friction: include the friction torques of :meth:`friction`.

        Returns:
            qdd, shape (..., 4) (rad/s²).

        Raises:
            DynamicsError: a singular mass matrix.
        """
        q, qd, tau, x = (np.asarray(v, dtype=float) for v in (q, qd, tau, x))
        rhs = tau - self.bias(q, qd, x)
        if with_friction:
            rhs = rhs - self.friction(qd)
        return _solve(self.mass_matrix(q, x), rhs)

    def kinetic_energy(self, q: FloatArray, qd: FloatArray, x: FloatArray) -> FloatArray:
        """Kinetic energy ``qd^T M qd / 2`` (J).

        Args:
            q: joints (rad).
            qd: joint rates (rad/s).
            x: the pose (m, rad).

        Returns:
            T, shape ``...`` (J).
        """
        qd = np.asarray(qd, dtype=float)
        m = self.mass_matrix(q, x)
        result: FloatArray = 0.5 * np.einsum("...i,...ij,...j->...", qd, m, qd)
        return result

    def potential_energy(self, q: FloatArray, x: FloatArray) -> FloatArray:
        """Gravitational potential energy, zero at z = 0 for every body (J).

        Args:
            q: joints (rad).
            x: the pose (m, rad).

        Returns:
            V, shape ``...`` (J).
        """
        q = np.asarray(q, dtype=float)
        x = np.asarray(x, dtype=float)
        pz = self.chains.motor_points[:, 2]
        m_a = np.asarray(self.params.arm_mass, dtype=float)
        m_f = np.asarray(self.params.forearm_mass, dtype=float)
        heights = m_a * pz + 0.5 * m_f * pz - self.arm_moment * np.sin(q)
        result: FloatArray = self.g * (np.sum(heights, axis=-1) + self.nacelle_mass * x[..., 2])
        return result


def _solve_matrix(jx: FloatArray, jq: FloatArray) -> FloatArray:
    """Return ``Jx^-1 diag(jq)`` for stacks (m/m² -> m/rad, rad/rad)."""
    try:
        return np.linalg.inv(jx) * jq[..., None, :]
    except np.linalg.LinAlgError:
        msg = "singular Jx: the pose is at a parallel singularity"
        raise DynamicsError(msg) from None


def _finite(result: FloatArray, jx: FloatArray) -> FloatArray:
    """``result``, or DynamicsError where Jx is finite and the result is not (singular Jx)."""
    bad = ~np.all(np.isfinite(result), axis=-1) & np.all(np.isfinite(jx), axis=(-2, -1))
    if np.any(bad):
        msg = "singular Jx: the pose is at a parallel singularity"
        raise DynamicsError(msg)
    return result


def _mass_from_jacobian(j: FloatArray, arm_inertia: FloatArray, mx: FloatArray) -> FloatArray:
    """Return ``diag(arm_inertia) + J^T diag(mx) J`` (equation (D1))."""
    m = np.einsum("...ki,k,...kj->...ij", j, mx, j)
    result: FloatArray = m + np.diag(arm_inertia)
    return result


class ScalarInverseDynamics:
    """Equation (D5) for one sample in plain Python floats: the controller's per-cycle path.

    Same model and result as :meth:`H4Dynamics.inverse_dynamics` (with friction), on the
    scalar statements of :mod:`h4_kinematics.scalar`. In constraint form: ``Jx xd = Jq qd``,
    ``Jx xdd = Jq qdd + c`` (D3), nacelle forces ``Jx^T lambda = Mx xdd + [0, 0, m_n g, 0]``
    and ``tau = Ia qdd + g_arm(q) + f(qd) + Jq lambda``, three solves of the 4x4 solver.

    Args:
        dyn: the model whose parameters are used.
    """

    def __init__(self, dyn: H4Dynamics) -> None:
        self._table = chain_table(dyn.kin.geometry).tolist()
        self._l = dyn.chains.arm
        self._cos_a = dyn.chains.cos_a.tolist()
        self._sin_a = dyn.chains.sin_a.tolist()
        self._joint = tuple(
            (
                float(dyn.arm_inertia[i]),
                dyn.g * float(dyn.arm_moment[i]),
                float(dyn.viscous[i]),
                float(dyn.coulomb[i]),
            )
            for i in range(4)
        )
        self._m = dyn.nacelle_mass
        self._i = float(dyn.mx[3])
        self._mg = dyn.nacelle_mass * dyn.g
        self._inv_vs = 1.0 / dyn.friction_velocity

    def __call__(
        self,
        q: Sequence[float],
        qd: Sequence[float],
        qdd: Sequence[float],
        x: Sequence[float],
    ) -> list[float]:
        """Motor torques for one sample (N·m).

        Args:
            q: joint angles (rad).
            qd: joint rates (rad/s).
            qdd: joint accelerations (rad/s²).
            x: the pose ``[x, y, z, theta]``, FK of ``q`` (m, rad).

        Returns:
            The four torques (N·m), friction included.

        Raises:
            DynamicsError: Jx is singular.
        """
        px_, py_, pz_, th = (float(v) for v in x)
        l = self._l  # noqa: E741
        ct = math.cos(th)
        st = math.sin(th)
        rows = [[0.0, 0.0, 0.0, 0.0] for _ in range(4)]
        jq = [0.0, 0.0, 0.0, 0.0]
        rest = []
        for i in range(4):
            cq = math.cos(q[i])
            sq = math.sin(q[i])
            ca = self._cos_a[i]
            sa = self._sin_a[i]
            c = self._table[i]
            dcx, dcy, px, py, pz = scalar.chain_point(c, px_, py_, pz_, ct, st)
            row = rows[i]
            jq[i] = scalar.jacobian_row(c, dcx, dcy, px, py, pz, cq, sq, row)
            wx, wy, wz = row[0], row[1], row[2]
            we = (wx * ca + wy * sa) * cq - wz * sq
            rest.append((-sq * ca, -sq * sa, -cq, dcx, dcy, we, wx * dcx + wy * dcy, cq))
        v = _solve4([list(r) for r in rows], [jq[i] * qd[i] for i in range(4)])
        vx, vy, vz, thd = v
        rhs = []
        for i in range(4):
            dex, dey, dez, rx, ry, we, wr, _ = rest[i]
            c_i = scalar.velocity_product(
                l * qd[i], qd[i], dex, dey, dez, vx, vy, vz, thd, rx, ry, we, wr
            )
            rhs.append(jq[i] * qdd[i] + c_i)
        ax_, ay_, az_, at_ = _solve4([list(r) for r in rows], rhs)
        transposed = [[rows[r][col] for r in range(4)] for col in range(4)]
        lam = _solve4(
            transposed, [self._m * ax_, self._m * ay_, self._m * az_ + self._mg, self._i * at_]
        )
        tau = []
        inv_vs = self._inv_vs
        for i, (inertia, moment, viscous, coulomb) in enumerate(self._joint):
            w = qd[i]
            tau.append(
                inertia * qdd[i]
                - moment * rest[i][7]
                + viscous * w
                + coulomb * math.tanh(w * inv_vs)
                + jq[i] * lam[i]
            )
        return tau


def _solve4(a: list[list[float]], b: list[float]) -> list[float]:
    """``a x = b`` by :func:`h4_kinematics.scalar.solve4`; DynamicsError when singular."""
    x = [0.0, 0.0, 0.0, 0.0]
    if scalar.solve4(a, b, x) != 0:
        msg = "singular Jx: the pose is at a parallel singularity"
        raise DynamicsError(msg)
    return x
