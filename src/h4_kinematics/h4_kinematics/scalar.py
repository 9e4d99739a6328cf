"""Scalar statements of the models for one pose: plain Python that numba can also compile.

Each function is the one statement of its formula for a single pose (``math``, arithmetic and
indexing only): it runs on Python lists in :class:`~h4_kinematics.H4Kinematics` and compiles
unchanged into h4_control's kernels. Outputs go into the caller's buffers and an outcome is
a status code. The list of statements: ``doc/kinematics.md`` (Scalar statements).
"""

from __future__ import annotations

import math
from typing import Any

from .chains import ARM, BRANCH, COS_A, D_X, D_Y, H_X, H_Y, H_Z, IK_K, SIN_A, U_X, U_Y, U_Z

__all__ = [
    "CONVERGED",
    "INFO_SIZE",
    "NOT_CONVERGED",
    "SINGULAR",
    "UNREACHABLE",
    "WORK_ROWS",
    "chain_point",
    "ik_coefficients",
    "jacobian_row",
    "newton_solve",
    "newton_update",
    "solve4",
    "velocity_product",
]

# ``Any`` below: a list of floats (Python) or a float64 array (numba), indexed alike.
Buffer = Any

_TWO_PI = 2.0 * math.pi

CONVERGED = 0
NOT_CONVERGED = 1
"""No update below tol within ``max_iter`` evaluations."""
UNREACHABLE = 2
"""The start, or every damped update, is outside the workspace."""
SINGULAR = 3
"""Jx has a zero or non-finite pivot."""

INFO_SIZE = 8
"""Length of the ``info`` buffer of the recurrence.

0: evaluations made; 1: size of the last update (m or rad); 2: failing chain (UNREACHABLE)
or pivot column (SINGULAR), 1-based; 3: ``|G| / sqrt(M^2 + N^2)`` of that chain, or the
pivot's magnitude; 4-7: the estimate ``[x, y, z, theta]`` at which the failing update was
evaluated.
"""

WORK_ROWS = 7
"""Rows of 4 floats of the recurrence's ``work`` buffer.

0-3: Jx, eliminated in place; 4: the right-hand side; 5: the current update; 6: the next one
(:func:`newton_update` uses rows 0-4).
"""


# --- chain geometry --------------------------------------------------------------------------


def chain_point(
    c: Buffer, x: float, y: float, z: float, ct: float, st: float
) -> tuple[float, float, float, float, float]:
    """The forearm end of one chain seen from its motor, ``P_iA_i``, at a pose.

    Args:
        c: the chain's row of the chain table.
        x: nacelle x (m).
        y: nacelle y (m).
        z: nacelle z (m).
        ct: cos theta.
        st: sin theta.

    Returns:
        ``(dcx, dcy, px, py, pz)``: the horizontal part of ``Rz(theta) DC_j`` and
        ``P_iA_i`` (m).
    """
    dcx = ct * c[D_X] - st * c[D_Y]
    dcy = st * c[D_X] + ct * c[D_Y]
    return dcx, dcy, x + dcx + c[H_X], y + dcy + c[H_Y], z + c[H_Z]


def ik_coefficients(c: Buffer, px: float, py: float, pz: float) -> tuple[float, float, float]:
    """Coefficients of equation (1), ``M cos q + N sin q = G``, of one chain.

    ``M = -2 l (P_iA_ix cos alpha_i + P_iA_iy sin alpha_i)``, ``N = 2 l P_iA_iz``,
    ``G = L^2 - l^2 - |P_iA_i|^2``.

    Args:
        c: the chain's row of the chain table.
        px: x of ``P_iA_i`` (m).
        py: y of ``P_iA_i`` (m).
        pz: z of ``P_iA_i`` (m).

    Returns:
        ``(M, N, G)`` (m²).
    """
    two_l = 2.0 * c[ARM]
    return (
        -two_l * (px * c[COS_A] + py * c[SIN_A]),
        two_l * pz,
        c[IK_K] - px * px - py * py - pz * pz,
    )


def jacobian_row(
    c: Buffer,
    dcx: float,
    dcy: float,
    px: float,
    py: float,
    pz: float,
    cq: float,
    sq: float,
    row: Buffer,
) -> float:
    """Row i of Jx and the diagonal term Jq_ii of paper equation (2), ``Jx xd = Jq qd``.

    ``Jx`` row ``= [A_iB_i^T, (DC_j x A_iB_i) . z]``, ``Jq_ii = (P_iB_i x A_iB_i) . u_i``,
    with ``P_iB_i = l (cos q (cos alpha, sin alpha, 0) + sin q (0, 0, -1))``.

    Args:
        c: the chain's row of the chain table.
        dcx: x of ``Rz(theta) DC_j`` (m), from :func:`chain_point`.
        dcy: y of ``Rz(theta) DC_j`` (m).
        px: x of ``P_iA_i`` (m).
        py: y of ``P_iA_i`` (m).
        pz: z of ``P_iA_i`` (m).
        cq: cos q_i.
        sq: sin q_i.
        row: output, four floats: ``A_iB_i`` (m) and the theta column (m²).

    Returns:
        ``Jq_ii`` (m²).
    """
    ell = c[ARM]
    pbh = ell * cq
    pbx = pbh * c[COS_A]
    pby = pbh * c[SIN_A]
    pbz = -ell * sq
    abx = pbx - px
    aby = pby - py
    abz = pbz - pz
    row[0] = abx
    row[1] = aby
    row[2] = abz
    row[3] = dcx * aby - dcy * abx
    jq: float = (
        c[U_X] * (pby * abz - pbz * aby)
        + c[U_Y] * (pbz * abx - pbx * abz)
        + c[U_Z] * (pbx * aby - pby * abx)
    )
    return jq


def velocity_product(
    lw: float,
    qd: float,
    dex: float,
    dey: float,
    dez: float,
    vx: float,
    vy: float,
    vz: float,
    thd: float,
    rx: float,
    ry: float,
    we: float,
    wr: float,
) -> float:
    """``c_i`` of ``Jx xdd = Jq qdd + c``: the second derivative of ``|A_iB_i|^2 = L^2``.

    ``c_i = |wd_i|^2 - l qd_i^2 (w_i . e_i) + thd^2 (w_i . r_i)_xy`` with ``w_i = A_iB_i``,
    ``e_i`` the arm direction, ``r_i = Rz(theta) DC_j`` and ``wd_i = l qd_i e'_i - (v + thd z x
    r_i)`` the rate of ``w_i``.

    Args:
        lw: ``l qd_i`` (m/s).
        qd: the joint rate qd_i (rad/s).
        dex: x of ``e'_i = de_i/dq_i``.
        dey: y of ``e'_i``.
        dez: z of ``e'_i``.
        vx: nacelle velocity x (m/s).
        vy: nacelle velocity y (m/s).
        vz: nacelle velocity z (m/s).
        thd: nacelle angular rate (rad/s).
        rx: x of ``r_i`` (m).
        ry: y of ``r_i`` (m).
        we: ``w_i . e_i`` (m).
        wr: ``w_ix r_ix + w_iy r_iy`` (m²).

    Returns:
        ``c_i`` (m²/s²).
    """
    wdx = lw * dex - vx + thd * ry
    wdy = lw * dey - vy - thd * rx
    wdz = lw * dez - vz
    return wdx * wdx + wdy * wdy + wdz * wdz - lw * qd * we + thd * thd * wr


# --- the 4x4 solver --------------------------------------------------------------------------


def _pivot(m0: float, m1: float, m2: float, m3: float) -> tuple[int, float]:
    """The first row of the largest magnitude among up to four candidates (-1.0 = absent)."""
    p = 0
    big = m0
    if m1 > big:
        p = 1
        big = m1
    if m2 > big:
        p = 2
        big = m2
    if m3 > big:
        p = 3
        big = m3
    return p, big


def _eliminate(rk: Buffer, row: Buffer, k: int, inv: float) -> float:
    """Subtract ``f`` times pivot row ``rk`` from ``row`` (columns after k); return f."""
    f: float = row[k] * inv
    if f != 0.0:
        for col in range(k + 1, 4):
            row[col] -= f * rk[col]
    return f


def solve4(a: Buffer, b: Buffer, x: Buffer) -> int:
    """Solve the 4x4 system ``A x = b``: Gaussian elimination with partial pivoting.

    The one 4x4 solver of the models (its reference is ``numpy.linalg.solve``). Rows are
    exchanged by reference, not copied; the pivot of each column is its first entry of the
    largest magnitude.

    Args:
        a: the matrix, rows 0-3 of four floats (overwritten).
        b: four right-hand sides (read only; may not be ``x``).
        x: output, the solution; on failure only ``x[0]``, the magnitude of the pivot.

    Returns:
        0, or the 1-based column whose pivot is zero or not finite.
    """
    r0 = a[0]
    r1 = a[1]
    r2 = a[2]
    r3 = a[3]
    b0 = b[0]
    b1 = b[1]
    b2 = b[2]
    b3 = b[3]
    # Column 1.
    p, big = _pivot(abs(r0[0]), abs(r1[0]), abs(r2[0]), abs(r3[0]))
    if not big > 0.0 or big == math.inf:
        x[0] = big
        return 1
    if p == 1:
        r0, r1 = r1, r0
        b0, b1 = b1, b0
    elif p == 2:
        r0, r2 = r2, r0
        b0, b2 = b2, b0
    elif p == 3:
        r0, r3 = r3, r0
        b0, b3 = b3, b0
    inv = 1.0 / r0[0]
    f = _eliminate(r0, r1, 0, inv)
    b1 -= f * b0
    f = _eliminate(r0, r2, 0, inv)
    b2 -= f * b0
    f = _eliminate(r0, r3, 0, inv)
    b3 -= f * b0
    # Column 2.
    p, big = _pivot(abs(r1[1]), abs(r2[1]), abs(r3[1]), -1.0)
    if not big > 0.0 or big == math.inf:
        x[0] = big
        return 2
    if p == 1:
        r1, r2 = r2, r1
        b1, b2 = b2, b1
    elif p == 2:
        r1, r3 = r3, r1
        b1, b3 = b3, b1
    inv = 1.0 / r1[1]
    f = _eliminate(r1, r2, 1, inv)
    b2 -= f * b1
    f = _eliminate(r1, r3, 1, inv)
    b3 -= f * b1
    # Column 3.
    p, big = _pivot(abs(r2[2]), abs(r3[2]), -1.0, -1.0)
    if not big > 0.0 or big == math.inf:
        x[0] = big
        return 3
    if p == 1:
        r2, r3 = r3, r2
        b2, b3 = b3, b2
    f = _eliminate(r2, r3, 2, 1.0 / r2[2])
    b3 -= f * b2
    # Column 4.
    big = abs(r3[3])
    if not big > 0.0 or big == math.inf:
        x[0] = big
        return 4
    # Back substitution.
    x3 = b3 / r3[3]
    x2 = (b2 - r2[3] * x3) / r2[2]
    x1 = (b1 - r1[2] * x2 - r1[3] * x3) / r1[1]
    x[0] = (b0 - r0[1] * x1 - r0[2] * x2 - r0[3] * x3) / r0[0]
    x[1] = x1
    x[2] = x2
    x[3] = x3
    return 0


# --- the forward recurrence ------------------------------------------------------------------


def _failed(
    info: Buffer,
    status: int,
    where: float,
    value: float,
    x: float,
    y: float,
    z: float,
    theta: float,
) -> int:
    """Record a failure in ``info`` (see :data:`INFO_SIZE`) and return its status."""
    info[2] = where
    info[3] = value
    info[4] = x
    info[5] = y
    info[6] = z
    info[7] = theta
    return status


def newton_update(
    t: Buffer,
    x: float,
    y: float,
    z: float,
    theta: float,
    q_d: Buffer,
    d: Buffer,
    info: Buffer,
    work: Buffer,
) -> int:
    """One update ``d = J(x, q) (q_d - q)`` of the recurrence, q the inverse model of x.

    The elbow's ``cos q`` and ``sin q`` come from M, N, G without further trigonometry;
    ``Jx d = Jq (q_d - q)`` is solved by :func:`solve4`. Joint residuals are wrapped to
    [-pi, pi).

    Args:
        t: the chain table (four rows).
        x: nacelle x (m).
        y: nacelle y (m).
        z: nacelle z (m).
        theta: nacelle angle (rad).
        q_d: the four measured joint angles (rad).
        d: output, the update ``[dx, dy, dz, dtheta]`` (m, rad).
        info: output on failure (see :data:`INFO_SIZE`).
        work: scratch of at least five rows of four (see :data:`WORK_ROWS`).

    Returns:
        CONVERGED (0) when the update was computed, UNREACHABLE or SINGULAR.
    """
    ct = math.cos(theta)
    st = math.sin(theta)
    rhs = work[4]
    for i in range(4):
        c = t[i]
        dcx, dcy, px, py, pz = chain_point(c, x, y, z, ct, st)
        mm, nn, gg = ik_coefficients(c, px, py, pz)
        r2 = mm * mm + nn * nn
        s2 = r2 - gg * gg
        if not s2 >= 0.0:
            r = math.sqrt(r2)
            ratio = abs(gg) / r if r > 0 else math.inf
            return _failed(info, UNREACHABLE, i + 1, ratio, x, y, z, theta)
        s = c[BRANCH] * math.sqrt(s2)
        q = math.atan2(nn, mm) + math.atan2(s, gg)
        cq = (mm * gg - nn * s) / r2
        sq = (nn * gg + mm * s) / r2
        res = q_d[i] - q
        res = (res + math.pi) % _TWO_PI - math.pi
        rhs[i] = jacobian_row(c, dcx, dcy, px, py, pz, cq, sq, work[i]) * res
    column = solve4(work, rhs, d)
    if column != 0:
        return _failed(info, SINGULAR, column, d[0], x, y, z, theta)
    return CONVERGED


def newton_solve(
    t: Buffer,
    q_d: Buffer,
    x0: Buffer,
    tol: float,
    max_iter: int,
    x_out: Buffer,
    info: Buffer,
    work: Buffer,
) -> int:
    """Iterate the recurrence from ``x0`` until an update is below ``tol``.

    An update that would leave the workspace is halved (down to 1/1024), which keeps a poor
    start from diverging; from the previous sample no damping happens. ``info[0]`` counts
    the evaluations of the inverse model and the Jacobians; the last update (below tol) is
    applied without a further evaluation.

    Args:
        t: the chain table (four rows).
        q_d: the four joint angles (rad).
        x0: starting pose (m, rad), usually the previous sample; may be ``x_out``.
        tol: stop when ``max(|dx|, |dy|, |dz|, |dtheta|) < tol`` (m, rad).
        max_iter: evaluation budget.
        x_out: output, the pose (m, rad), written only when converged.
        info: output: evaluations and last update size always, the failure otherwise
            (see :data:`INFO_SIZE`).
        work: scratch of :data:`WORK_ROWS` rows of four.

    Returns:
        CONVERGED, NOT_CONVERGED, UNREACHABLE or SINGULAR.
    """
    x = x0[0]
    y = x0[1]
    z = x0[2]
    th = x0[3]
    d = work[5]
    dn = work[6]
    info[0] = 0.0
    info[1] = math.nan
    status = newton_update(t, x, y, z, th, q_d, d, info, work)
    if status != CONVERGED:
        return status
    n = 1
    while True:
        # max() of four floats, in Python's order (a NaN first stays, a NaN later is skipped).
        size = abs(d[0])
        for j in range(1, 4):
            if abs(d[j]) > size:
                size = abs(d[j])
        info[0] = n
        info[1] = size
        if size < tol:
            x_out[0] = x + d[0]
            x_out[1] = y + d[1]
            x_out[2] = z + d[2]
            x_out[3] = th + d[3]
            return CONVERGED
        if n >= max_iter:
            return NOT_CONVERGED
        frac = 1.0
        while True:
            xn = x + frac * d[0]
            yn = y + frac * d[1]
            zn = z + frac * d[2]
            tn = th + frac * d[3]
            status = newton_update(t, xn, yn, zn, tn, q_d, dn, info, work)
            if status == CONVERGED:
                break
            if status != UNREACHABLE:
                return status
            frac *= 0.5
            if frac < 1e-3:
                return status
        x = xn
        y = yn
        z = zn
        th = tn
        for j in range(4):
            d[j] = dn[j]
        n += 1
