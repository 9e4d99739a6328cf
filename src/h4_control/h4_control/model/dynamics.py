"""Rigid-body dynamics of the H4 in joint space (lumped model, mapped through the Jacobian).

Model (bodies and assumptions):

* **Arms** rotate about the motor axes ``u_i``; ``arm_inertia`` is arm + DD rotor about that
  axis. The arm's centre of mass lies on the arm at ``arm_com`` from the axis.
* **Forearms** (parallelograms) are two point masses: half of ``forearm_mass`` at the elbow
  ``B_i`` (it turns with the arm: ``m_f/2 * l**2`` is added to the arm inertia, and its
  weight to the arm's gravity torque), half at the nacelle point ``D``. Their own rotational
  inertia is neglected (thin carbon rods), as is usual for Delta-like robots.
* **Nacelle**: a translating mass ``m_n = nacelle_mass + sum(forearm_mass)/2`` at ``D`` and
  a rotation theta about z with inertia ``I_theta = theta_inertia`` (bar + tool reflected
  through the 4:1 gear). The lateral parts translate only; their offsets from ``D`` are not
  modelled (they are assumed symmetric about ``D``, so no translation/rotation coupling).
* Gravity is ``-gravity * z``; joints are frictionless here except for :meth:`friction`.
* The chains are massless constraints ``|B_i(q_i) - A_i(x)| = L`` (rigid, no backlash).

Equations. With ``xd = J qd``, ``J = Jx^-1 Jq`` (paper eq. (2), rows ``[A_iB_i^T,
(DC_j x A_iB_i)·z]`` and ``Jq = diag((P_iB_i x A_iB_i)·u_i)``), the nacelle's Cartesian mass
matrix ``Mx = diag(m_n, m_n, m_n, I_theta)`` is constant, so Lagrange's equations give

    (D1)  M(q) = Ia + J^T Mx J                              (kg·m²)
    (D2)  xdd = J qdd + Jd_qd,   Jd_qd = Jx^-1 c            (the ``Jdot qd`` term)
    (D3)  c_i = |wd_i|² - l qd_i² (w_i·e_i) + thd² (w_i·r_i,xy)
    (D4)  g(q) = -g (m_a r_a + m_f l / 2) cos q  +  J^T [0, 0, m_n g, 0]
    (D5)  tau = M qdd + J^T Mx Jd_qd + g(q) + f(qd)

where ``Ia = diag(arm_inertia + m_f l²/2)``, ``w_i = B_i - A_i`` (the vector A_iB_i),
``e_i = (cos q cos a, cos q sin a, -sin q)`` the arm direction, ``r_i = DC_j`` the bar
vector of the chain's bar joint, ``wd_i = l qd_i e'_i - (v + thd z x r_i)`` its rate and
``f`` the friction of :meth:`H4Dynamics.friction`. (D3) is the second time-derivative of
the constraint ``|w_i|² = L²``. The energy is ``T = qd^T M qd / 2`` and
``V = g sum(m_a (P_iz - r_a sin q_i) + m_f/2 (P_iz - l sin q_i)) + m_n g z``.

Friction (F1): ``f_i = b_i qd_i + F_i tanh(qd_i / v_s)``: viscous plus a Coulomb term
smoothed over ``v_s = friction_velocity`` (default 0.01 rad/s), odd, continuous and zero at
``qd = 0`` (no stiction: a joint at rest under a torque below ``F_i`` creeps slowly instead
of sticking). The smoothing keeps the explicit integrator of the drive model stable.

The Jacobians are computed from the geometry with the kinematics' formulas
(:mod:`h4_kinematics.geometry` states the conventions),
vectorised over any leading batch dimension (the tests check them against
``H4Kinematics.jacobians``). Every method takes ``q`` and ``x`` of shape (4,) or (N, 4):
the batch form serves the planner, which checks torques sample by sample along a path.
The pose ``x`` must be the forward kinematics of ``q`` (the caller has it; no FK here).
For the controller's per-cycle feedforward, :class:`ScalarInverseDynamics` evaluates (D5)
for one sample in plain floats, without the numpy form's per-call overhead.

Typical move of the paper (150 ms quintic line ``[0, 0, -0.3 m, 0] -> [0.025, 0.075,
-0.5 m, 20 deg]``, ``config/h4.yaml``): peak torque 9.1 N·m nominal, 9.4 N·m with the
true plant factors (limit 15 N·m); peak joint speed 9.3 rad/s = 1.48 rev/s (limit 2.4).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple, TypeAlias

import numpy as np
from numpy.typing import NDArray

from h4_control.errors import DynamicsError

if TYPE_CHECKING:
    from collections.abc import Sequence

    from h4_control.model.robot_params import DynamicParams
    from h4_kinematics import H4Kinematics

__all__ = ["ChainTerms", "H4Dynamics", "ScalarInverseDynamics", "chain_constants"]

FloatArray: TypeAlias = NDArray[np.float64]


class ChainConstants(NamedTuple):
    """Constant geometry of the four chains, as arrays (SI units).

    Attributes:
        p: motor points P_i, (4, 3) (m).
        cos_a: cos of the arm azimuths, (4,).
        sin_a: sin of the arm azimuths, (4,).
        arm: arm length l (m).
        forearm: forearm length L (m).
        bar: bar joint vector DC_j at theta = 0 for each chain, (4, 3) (m).
        attach: attachment offsets C_jA_i, (4, 3) (m).
    """

    p: FloatArray
    cos_a: FloatArray
    sin_a: FloatArray
    arm: float
    forearm: float
    bar: FloatArray
    attach: FloatArray


def chain_constants(kin: H4Kinematics) -> ChainConstants:
    """Extract the constant chain geometry from the kinematics (:mod:`h4_kinematics.geometry`).

    Args:
        kin: the kinematics.

    Returns:
        The constants, one row per chain.
    """
    g = kin.geometry
    azimuths = np.asarray(g.azimuths, dtype=float)
    chain_bar = np.asarray(g.chain_bar, dtype=int)
    return ChainConstants(
        p=np.asarray(g.motor_points, dtype=float).reshape(4, 3).copy(),
        cos_a=np.cos(azimuths),
        sin_a=np.sin(azimuths),
        arm=float(g.arm_length),
        forearm=float(g.forearm_length),
        bar=np.asarray(g.bar_joints, dtype=float).reshape(2, 3)[chain_bar].copy(),
        attach=np.asarray(g.attachments, dtype=float).reshape(4, 3).copy(),
    )


class ChainTerms(NamedTuple):
    """Configuration-dependent terms of the four chains (leading batch dims ``...``).

    Attributes:
        jx: Jx, (..., 4, 4) (rows ``[A_iB_i^T, (DC_j x A_iB_i)·z]``, m).
        jq: diagonal of Jq, (..., 4) (m²).
        w: A_iB_i = B_i - A_i, (..., 4, 3) (m).
        e: arm directions, (..., 4, 3).
        de: their derivatives with respect to q_i, (..., 4, 3).
        r: bar vectors DC_j for each chain, (..., 4, 3) (m).
    """

    jx: FloatArray
    jq: FloatArray
    w: FloatArray
    e: FloatArray
    de: FloatArray
    r: FloatArray


def chain_terms(cc: ChainConstants, q: FloatArray, x: FloatArray) -> ChainTerms:
    """Evaluate the chain vectors and the Jacobians Jx, Jq (paper eq. (2)).

    Args:
        cc: the constant chain geometry.
        q: joint angles, (..., 4) (rad).
        x: poses ``[x, y, z, theta]``, (..., 4) (m, rad), the FK of ``q``.

    Returns:
        The terms, with the batch dimensions of ``q``.
    """
    cq = np.cos(q)[..., None]
    sq = np.sin(q)[..., None]
    horizontal = np.stack([cc.cos_a, cc.sin_a, np.zeros(4)], axis=-1)  # (4, 3)
    down = np.array([0.0, 0.0, -1.0])
    e = cq * horizontal + sq * down
    de = -sq * horizontal + cq * down
    th = x[..., 3, None]
    ct, st = np.cos(th), np.sin(th)
    dx, dy, dz = cc.bar[:, 0], cc.bar[:, 1], cc.bar[:, 2]
    r = np.stack(
        [ct * dx - st * dy, st * dx + ct * dy, np.broadcast_to(dz, (*ct.shape[:-1], 4))], axis=-1
    )
    b = cc.p + cc.arm * e
    a = x[..., None, :3] + r + cc.attach
    w = b - a
    k = r[..., 0] * w[..., 1] - r[..., 1] * w[..., 0]
    jx = np.concatenate([w, k[..., None]], axis=-1)
    jq = cc.arm * np.sum(w * de, axis=-1)
    return ChainTerms(jx=jx, jq=jq, w=w, e=e, de=de, r=r)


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

    Every ``q``, ``qd``, ``qdd``, ``x`` argument has shape (4,) or (N, 4); results have the
    same batch shape.
    """

    def __init__(self, kin: H4Kinematics, params: DynamicParams) -> None:
        self.kin = kin
        self.params = params
        self.chains = chain_constants(kin)
        l = self.chains.arm  # noqa: E741
        m_f = np.asarray(params.forearm_mass, dtype=float)
        m_a = np.asarray(params.arm_mass, dtype=float)
        r_a = np.asarray(params.arm_com, dtype=float)
        self.g = float(params.gravity)
        self.arm_inertia = np.asarray(params.arm_inertia, dtype=float) + 0.5 * m_f * l * l
        """Effective arm inertia about the motor axis, elbow half-forearm included (kg·m²)."""
        self.arm_moment = m_a * r_a + 0.5 * m_f * l
        """First moment of arm + elbow mass about the motor axis (kg·m)."""
        self.nacelle_mass = float(params.nacelle_mass) + 0.5 * float(np.sum(m_f))
        """Translating mass at the nacelle point, half-forearms included (kg)."""
        self.mx = np.array([self.nacelle_mass] * 3 + [float(params.theta_inertia)])
        """Diagonal of the nacelle's Cartesian mass matrix Mx (kg, kg, kg, kg·m²)."""
        self.viscous = np.asarray(params.viscous_friction, dtype=float)
        self.coulomb = np.asarray(params.coulomb_friction, dtype=float)
        self.friction_velocity = float(params.friction_velocity)

    # --- kinematic terms -------------------------------------------------------------------

    def terms(self, q: FloatArray, x: FloatArray) -> ChainTerms:
        """Chain vectors and Jacobians Jx, Jq at ``(q, x)`` (see :func:`chain_terms`)."""
        return chain_terms(self.chains, np.asarray(q, dtype=float), np.asarray(x, dtype=float))

    def jacobian(self, q: FloatArray, x: FloatArray) -> FloatArray:
        """Return J = Jx^-1 Jq, ``xd = J qd`` (paper eq. (2)), shape (..., 4, 4)."""
        t = self.terms(q, x)
        return _solve_matrix(t.jx, t.jq)

    def _constraint_c(self, t: ChainTerms, qd: FloatArray, xd: FloatArray) -> FloatArray:
        """Return ``c`` of equation (D3), ``Jx xdd = Jq qdd + c`` (m²/s²)."""
        l = self.chains.arm  # noqa: E741
        z_cross_r = np.stack([-t.r[..., 1], t.r[..., 0], np.zeros_like(t.r[..., 0])], axis=-1)
        wd = l * qd[..., None] * t.de - (xd[..., None, :3] + xd[..., 3, None, None] * z_cross_r)
        thd = xd[..., 3, None]
        result: FloatArray = (
            np.sum(wd * wd, axis=-1)
            - l * qd * qd * np.sum(t.w * t.e, axis=-1)
            + thd * thd * (t.w[..., 0] * t.r[..., 0] + t.w[..., 1] * t.r[..., 1])
        )
        return result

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
        j = _solve_matrix(t.jx, t.jq)
        xd = np.einsum("...ij,...j->...i", j, qd)
        return xd, np.einsum("...ij,...j->...i", j, qdd) + self._jdot_qd(t, qd, xd)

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
        qd = np.einsum("...ij,...j->...i", t.jx, xd) / t.jq
        c = self._constraint_c(t, qd, xd)
        qdd = (np.einsum("...ij,...j->...i", t.jx, xdd) - c) / t.jq
        return qd, qdd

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
        pz = self.chains.p[:, 2]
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


def _mass_from_jacobian(j: FloatArray, arm_inertia: FloatArray, mx: FloatArray) -> FloatArray:
    """Return ``diag(arm_inertia) + J^T diag(mx) J`` (equation (D1))."""
    m = np.einsum("...ki,k,...kj->...ij", j, mx, j)
    result: FloatArray = m + np.diag(arm_inertia)
    return result


def _lu4(a: list[list[float]]) -> tuple[list[list[float]], list[int]]:
    """LU factorisation with partial pivoting of a 4x4 matrix (rows as lists), in place."""
    perm = [0, 1, 2, 3]
    for k in range(3):
        pivot = max(range(k, 4), key=lambda r: abs(a[r][k]))
        if a[pivot][k] == 0.0:
            msg = "singular Jx: the pose is at a parallel singularity"
            raise DynamicsError(msg)
        if pivot != k:
            a[k], a[pivot] = a[pivot], a[k]
            perm[k], perm[pivot] = perm[pivot], perm[k]
        rk = a[k]
        inv = 1.0 / rk[k]
        for r in range(k + 1, 4):
            row = a[r]
            f = row[k] * inv
            row[k] = f
            for c in range(k + 1, 4):
                row[c] -= f * rk[c]
    if a[3][3] == 0.0:
        msg = "singular Jx: the pose is at a parallel singularity"
        raise DynamicsError(msg)
    return a, perm


def _lu4_solve(lu: list[list[float]], perm: list[int], b: list[float]) -> list[float]:
    """Solve ``A y = b`` from the factors of :func:`_lu4`."""
    y = [b[perm[0]], b[perm[1]], b[perm[2]], b[perm[3]]]
    for r in range(1, 4):
        row = lu[r]
        y[r] -= sum(row[c] * y[c] for c in range(r))
    for r in (3, 2, 1, 0):
        row = lu[r]
        y[r] = (y[r] - sum(row[c] * y[c] for c in range(r + 1, 4))) / row[r]
    return y


def _lu4_solve_transposed(lu: list[list[float]], perm: list[int], b: list[float]) -> list[float]:
    """Solve ``A^T y = b`` from the factors of :func:`_lu4` (``P A = L U``)."""
    z = list(b)
    for r in range(4):  # U^T z = b
        z[r] = (z[r] - sum(lu[c][r] * z[c] for c in range(r))) / lu[r][r]
    for r in (2, 1, 0):  # L^T w = z
        z[r] -= sum(lu[c][r] * z[c] for c in range(r + 1, 4))
    y = [0.0, 0.0, 0.0, 0.0]
    for k in range(4):
        y[perm[k]] = z[k]
    return y


class ScalarInverseDynamics:
    """Equation (D5) for one sample in plain Python floats: the controller's per-cycle path.

    Same model and result as :meth:`H4Dynamics.inverse_dynamics` (with friction), about five
    times cheaper for a single sample. In constraint form: ``Jx xd = Jq qd``, ``Jx xdd = Jq
    qdd + c`` (D3), nacelle forces ``Jx^T lambda = Mx xdd + [0, 0, m_n g, 0]`` and ``tau =
    Ia qdd + g_arm(q) + f(qd) + Jq lambda``, with one LU factorisation of Jx.

    Args:
        dyn: the model whose parameters are used.
    """

    def __init__(self, dyn: H4Dynamics) -> None:
        cc = dyn.chains
        self._l = cc.arm
        self._chains = tuple(
            (
                float(cc.p[i, 0]),
                float(cc.p[i, 1]),
                float(cc.p[i, 2]),
                float(cc.cos_a[i]),
                float(cc.sin_a[i]),
                float(cc.bar[i, 0]),
                float(cc.bar[i, 1]),
                float(cc.attach[i, 0]),
                float(cc.attach[i, 1]),
                float(cc.attach[i, 2] + cc.bar[i, 2]),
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
        rows = []
        jq = []
        rest = []
        for i, (px, py, pz, ca, sa, dx, dy, ax, ay, azd, _, _, _, _) in enumerate(self._chains):
            rx = ct * dx - st * dy
            ry = st * dx + ct * dy
            cq = math.cos(q[i])
            sq = math.sin(q[i])
            wx = px + l * cq * ca - (px_ + rx + ax)
            wy = py + l * cq * sa - (py_ + ry + ay)
            wz = pz - l * sq - (pz_ + azd)
            dex = -sq * ca
            dey = -sq * sa
            rows.append([wx, wy, wz, rx * wy - ry * wx])
            jq.append(l * (wx * dex + wy * dey - wz * cq))
            rest.append(
                (
                    wx,
                    wy,
                    wz,
                    dex,
                    dey,
                    -cq,
                    rx,
                    ry,
                    wx * cq * ca + wy * cq * sa - wz * sq,
                    wx * rx + wy * ry,
                    cq,
                )
            )
        lu, perm = _lu4(rows)
        vx, vy, vz, thd = _lu4_solve(lu, perm, [jq[i] * qd[i] for i in range(4)])
        rhs = []
        for i in range(4):
            wx, wy, wz, dex, dey, dez, rx, ry, we, wr, _ = rest[i]
            lw = l * qd[i]
            wdx = lw * dex - vx + thd * ry
            wdy = lw * dey - vy - thd * rx
            wdz = lw * dez - vz
            c = wdx * wdx + wdy * wdy + wdz * wdz - lw * qd[i] * we + thd * thd * wr
            rhs.append(jq[i] * qdd[i] + c)
        ax_, ay_, az_, at_ = _lu4_solve(lu, perm, rhs)
        lam = _lu4_solve_transposed(
            lu, perm, [self._m * ax_, self._m * ay_, self._m * az_ + self._mg, self._i * at_]
        )
        tau = []
        inv_vs = self._inv_vs
        for i, ch in enumerate(self._chains):
            w = qd[i]
            tau.append(
                ch[10] * qdd[i]
                - ch[11] * rest[i][10]
                + ch[12] * w
                + ch[13] * math.tanh(w * inv_vs)
                + jq[i] * lam[i]
            )
        return tau
