"""The :class:`H4Kinematics` facade: every geometric and velocity model of one H4 design.

Single-pose methods run scalar ``math`` code with the design's constants pre-computed;
batch methods are numpy-vectorised. See ``doc/kinematics.md``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .errors import SingularPose, UnreachablePose
from .forward import ForwardResult, NewtonSolver, forward_all
from .geometry import H4Geometry
from .inverse import (
    IKForm,
    InverseSolver,
    attachment_points_batch,
    elbows_batch,
    inverse_batch,
)
from .jacobian import JacobianSolver, check_condition, condition_batch, jacobians_batch, solve4
from .tool import nacelle_to_tool, tool_to_nacelle
from .types import BoolArray, FloatArray, Joints, JointsBatch, Mat4, Pose, PoseBatch, Vec3x4

__all__ = ["H4Kinematics"]

ArrayLike4 = Sequence[float] | FloatArray


class H4Kinematics:
    """Inverse, forward and velocity models of an H4 (paper section 4).

    Poses are ``x = [x, y, z, theta]`` (m, m, m, rad; theta is the nacelle angle before the
    gear); joints are ``q = [q1, q2, q3, q4]`` (rad, positive = arm down).

    Args:
        geometry: the validated design, e.g. ``H4Geometry.from_yaml("config/h4.yaml")``.

    >>> from pathlib import Path
    >>> path = Path(__file__).resolve().parents[3] / "config" / "h4.yaml"
    >>> kin = H4Kinematics(H4Geometry.from_yaml(path))
    >>> x = [0.025, 0.075, -0.5, 0.349]
    >>> q = kin.inverse(x)
    >>> bool(np.allclose(kin.forward(q, kin.geometry.center_pose), x, atol=1e-12))
    True
    """

    def __init__(self, geometry: H4Geometry) -> None:
        self.geometry = geometry
        self._ik = InverseSolver(geometry)
        self._jac = JacobianSolver(geometry)
        self._newton = NewtonSolver(geometry)
        self._lc = geometry.characteristic_length

    # Inverse model ---------------------------------------------------------------------

    def inverse(self, x: ArrayLike4) -> Joints:
        """Joint angles of one pose, singularity-free atan2/acos form (paper eq. 1).

        Args:
            x: pose ``[x, y, z, theta]`` (m, rad).

        Returns:
            (4,) joint angles in [-pi, pi) (rad), branches from the design.

        Raises:
            UnreachablePose: a chain cannot reach; the message names it.
        """
        a, b, c, t = (float(v) for v in x)
        return np.array(self._ik.solve(a, b, c, t))

    def inverse_batch(self, X: PoseBatch, form: IKForm = "atan2") -> tuple[JointsBatch, BoolArray]:
        """Joint angles of N poses, vectorised.

        Args:
            X: (N, 4) poses (m, rad).
            form: ``"atan2"`` (singularity-free, default) or ``"tan_half"`` (tan-half-angle).

        Returns:
            (N, 4) joint angles (rad) with NaN rows for unreachable poses, and the (N,)
            reachable mask.
        """
        return inverse_batch(self.geometry, X, form)

    # Points ----------------------------------------------------------------------------

    def elbows(self, q: ArrayLike4) -> Vec3x4:
        """Elbow centres ``B_i`` for joint angles q.

        Args:
            q: (4,) joint angles (rad).

        Returns:
            (4, 3) points (m).
        """
        result: FloatArray = elbows_batch(
            self.geometry, np.asarray(q, dtype=np.float64).reshape(1, 4)
        )[0]
        return result

    def attachment_points(self, x: ArrayLike4) -> Vec3x4:
        """Forearm end points ``A_i`` on the nacelle for pose x.

        Args:
            x: (4,) pose (m, rad).

        Returns:
            (4, 3) points (m).
        """
        X = np.asarray(x, dtype=np.float64).reshape(1, 4)
        result: FloatArray = attachment_points_batch(self.geometry, X)[0]
        return result

    # Velocity model --------------------------------------------------------------------

    def jacobians(self, x: ArrayLike4, q: ArrayLike4 | None = None) -> tuple[Mat4, Mat4]:
        """Jx and Jq of paper equation (2), ``Jx xdot = Jq qdot``.

        Args:
            x: (4,) pose (m, rad).
            q: (4,) joint angles of that pose (rad); computed by the inverse model if None.

        Returns:
            Jx (4, 4) (m; last column m^2) and the diagonal matrix Jq (4, 4) (m^2).

        Raises:
            UnreachablePose: q is None and x is unreachable.
        """
        a, b, c, t = (float(v) for v in x)
        qq = self._ik.solve(a, b, c, t) if q is None else [float(v) for v in q]
        rows, jq = self._jac.matrices(a, b, c, t, qq)
        return np.array(rows), np.diag(jq)

    def jacobian(self, x: ArrayLike4, q: ArrayLike4 | None = None, *, check: bool = True) -> Mat4:
        """Robot Jacobian ``J = Jx^-1 Jq``, so that ``xdot = J qdot``.

        Cheap path for high-rate callers (e.g. a plant model at 10 kHz): pass the known joint
        angles q to skip the inverse model, and ``check=False`` to skip the condition number
        (an SVD); Jx is then only required to be invertible.

        Args:
            x: (4,) pose (m, rad).
            q: (4,) joint angles of that pose (rad); computed by the inverse model if None.
            check: raise SingularPose when the scaled condition number exceeds the design's
                ``condition_limit``.

        Returns:
            (4, 4) Jacobian (m/rad in rows 1-3, rad/rad in row 4).

        Raises:
            UnreachablePose: q is None and x is unreachable.
            SingularPose: Jx is singular, or ``check`` and the conditioning bound is crossed.
        """
        a, b, c, t = (float(v) for v in x)
        qq = self._ik.solve(a, b, c, t) if q is None else [float(v) for v in q]
        rows, jq = self._jac.matrices(a, b, c, t, qq)
        Jx = np.array(rows)
        try:
            J = np.linalg.solve(Jx, np.diag(jq))
        except np.linalg.LinAlgError:
            msg = f"Jx is singular at pose [{a:.6f} m, {b:.6f} m, {c:.6f} m, {t:.6f} rad]"
            raise SingularPose(msg, math.inf, self.geometry.condition_limit) from None
        if check:
            Js = J.copy()
            Js[3] *= self._lc
            s = np.linalg.svd(Js, compute_uv=False)
            cond = float(s[0] / s[-1]) if s[-1] > 0.0 else math.inf
            check_condition(cond, self.geometry.condition_limit, (a, b, c, t))
        return J

    def condition(self, x: ArrayLike4, q: ArrayLike4 | None = None) -> float:
        """Condition number of ``S J``, theta scaled by the characteristic length.

        Args:
            x: (4,) pose (m, rad).
            q: (4,) joint angles of that pose (rad); computed if None.

        Returns:
            The 2-norm condition number (dimensionless, ``inf`` at a singularity).

        Raises:
            UnreachablePose: q is None and x is unreachable.
        """
        Jx, Jq = self.jacobians(x, q)
        return float(condition_batch(self.geometry, Jx[None], np.diag(Jq)[None])[0])

    def condition_batch(self, X: PoseBatch) -> FloatArray:
        """Scaled condition numbers of N poses (NaN where unreachable).

        Args:
            X: (N, 4) poses (m, rad).

        Returns:
            (N,) condition numbers (dimensionless).
        """
        X = np.asarray(X, dtype=np.float64)
        Q, _ = inverse_batch(self.geometry, X)
        Jx, Jq = jacobians_batch(self.geometry, X, Q)
        return condition_batch(self.geometry, Jx, Jq)

    def joint_to_cartesian_velocity(
        self, x: ArrayLike4, qd: ArrayLike4, q: ArrayLike4 | None = None
    ) -> FloatArray:
        """Nacelle velocity ``xdot = J qdot``.

        Args:
            x: (4,) pose (m, rad).
            qd: (4,) joint rates (rad/s).
            q: (4,) joint angles of x (rad); computed if None.

        Returns:
            (4,) ``[xdot, ydot, zdot, thetadot]`` (m/s, rad/s).

        Raises:
            UnreachablePose: q is None and x is unreachable.
            SingularPose: Jx is singular.
        """
        a, b, c, t = (float(v) for v in x)
        qq = self._ik.solve(a, b, c, t) if q is None else [float(v) for v in q]
        rows, jq = self._jac.matrices(a, b, c, t, qq)
        return np.array(solve4(rows, [jq[i] * float(qd[i]) for i in range(4)]))

    def cartesian_to_joint_velocity(
        self, x: ArrayLike4, xd: ArrayLike4, q: ArrayLike4 | None = None
    ) -> FloatArray:
        """Joint rates ``qdot = Jq^-1 Jx xdot`` (no inversion of Jx needed).

        Args:
            x: (4,) pose (m, rad).
            xd: (4,) nacelle velocity (m/s, rad/s).
            q: (4,) joint angles of x (rad); computed if None.

        Returns:
            (4,) joint rates (rad/s).

        Raises:
            UnreachablePose: q is None and x is unreachable.
            SingularPose: a chain is at a serial singularity (Jq term zero).
        """
        a, b, c, t = (float(v) for v in x)
        qq = self._ik.solve(a, b, c, t) if q is None else [float(v) for v in q]
        rows, jq = self._jac.matrices(a, b, c, t, qq)
        v = [float(w) for w in xd]
        out = []
        for i in range(4):
            if jq[i] == 0.0:
                msg = (
                    f"chain {i + 1} is at a serial singularity (arm and forearm aligned) at "
                    f"pose [{a:.6f} m, {b:.6f} m, {c:.6f} m, {t:.6f} rad]"
                )
                raise SingularPose(msg, math.inf, self.geometry.condition_limit)
            r = rows[i]
            out.append((r[0] * v[0] + r[1] * v[1] + r[2] * v[2] + r[3] * v[3]) / jq[i])
        return np.array(out)

    # Forward model ---------------------------------------------------------------------

    def forward(
        self, q: ArrayLike4, x0: ArrayLike4 | None = None, tol: float = 1e-12, max_iter: int = 20
    ) -> Pose:
        """Pose for joint angles q, the paper's Newton recurrence started at x0.

        ``x(n+1) = x(n) + J(x(n), q(n)) (q - q(n))`` with ``q(n)`` the inverse model of x(n).
        From the previous sample of a 1 kHz loop it needs two or three iterations; when x0 is
        already within tol of the solution it returns after one evaluation. Use the result of
        the previous call as x0 at high rates.

        Args:
            q: (4,) joint angles (rad).
            x0: (4,) starting pose (m, rad). If None, the assembly mode of the working
                configuration nearest the workspace centre is taken from :meth:`forward_all`.
            tol: update size at which to stop (m for x, y, z; rad for theta).
            max_iter: iteration budget.

        Returns:
            (4,) pose (m, rad).

        Raises:
            ForwardConvergenceError: no convergence in max_iter iterations.
            UnreachablePose: x0 is outside the workspace, or (x0 None) no mode exists.
            SingularPose: Jx singular on the way.
        """
        return self.forward_newton(q, x0, tol, max_iter).x

    def forward_newton(
        self, q: ArrayLike4, x0: ArrayLike4 | None = None, tol: float = 1e-12, max_iter: int = 20
    ) -> ForwardResult:
        """Like :meth:`forward`, also returning the iteration count and last update size.

        Args:
            q: (4,) joint angles (rad).
            x0: (4,) starting pose (m, rad), or None (see :meth:`forward`).
            tol: update size at which to stop (m, rad).
            max_iter: iteration budget.

        Returns:
            ForwardResult(x, iterations, step).

        Raises:
            ForwardConvergenceError: no convergence in max_iter iterations.
            UnreachablePose: x0 is outside the workspace, or no working mode exists.
            SingularPose: Jx singular on the way.
        """
        qd = [float(v) for v in q]
        if x0 is None:
            x0 = self.working_mode(qd)
        start = [float(v) for v in x0]
        x, n, size = self._newton.solve(qd, start, tol, max_iter)
        return ForwardResult(np.array(x), n, size)

    def forward_all(self, q: ArrayLike4) -> PoseBatch:
        """Every assembly mode for joint angles q (degree-8 elimination, see forward.py).

        Args:
            q: (4,) joint angles (rad).

        Returns:
            (M, 4) poses (m, rad), M <= 8, nearest to the workspace centre first.

        Raises:
            SingularPose: the elimination degenerates.
        """
        return forward_all(self.geometry, np.asarray(q, dtype=np.float64))

    def working_mode(self, q: ArrayLike4) -> Pose:
        """The assembly mode whose inverse model (design branches) gives back q.

        Args:
            q: (4,) joint angles (rad).

        Returns:
            (4,) pose (m, rad), the one nearest the workspace centre if several qualify.

        Raises:
            UnreachablePose: no assembly mode is consistent with the design's branches.
        """
        qq = np.asarray(q, dtype=np.float64)
        for x in self.forward_all(qq):
            Q, ok = inverse_batch(self.geometry, x[None])
            if ok[0] and np.max(np.abs(np.angle(np.exp(1j * (Q[0] - qq))))) < 1e-7:
                result: FloatArray = x
                return result
        msg = (
            f"joint angles {np.round(qq, 6).tolist()} rad have no assembly mode with the "
            "design's branches"
        )
        raise UnreachablePose(msg, 0, tuple(float(v) for v in qq))

    # Tool ------------------------------------------------------------------------------

    def nacelle_to_tool(self, theta: float) -> float:
        """Tool angle ``gear_ratio * theta`` (rad) for a nacelle angle theta (rad)."""
        return nacelle_to_tool(theta, self.geometry.gear_ratio)

    def tool_to_nacelle(self, angle: float) -> float:
        """Nacelle angle (rad) for a tool angle (rad), ``angle / gear_ratio``."""
        return tool_to_nacelle(angle, self.geometry.gear_ratio)
