"""The plant's arithmetic, compiled: DAC, equations (S1)-(S2), velocity Verlet, encoders.

These are the numba kernels (:func:`h4_control.jit.kernel`) that
:class:`h4_control.plant.drive_model.DriveModel` runs every tick; the model keeps the
orchestration (watchdog, fault latching, brakes) in Python. Every formula of the integrated
plant is stated here once; ``kernel.py_func`` is the same function run as plain Python (the
tests compare the two).

Equations, per evaluation of the accelerations at ``(q, qd, x, xd)`` (SI units: rad, rad/s,
m, m/s; ``lambda`` in N/m, the forearm tensions divided by their length):

    (S1)  S lambda = Jq Ia^-1 tau' + c' + Jx Mx^-1 Gx,   S = Jx Mx^-1 Jx^T + Jq Ia^-1 Jq
    (S2)  qdd = Ia^-1 (tau' - Jq lambda),   xdd = Mx^-1 (Jx^T lambda - Gx)

with ``Jx`` the rows ``[w_i, (r_i x w_i)·z]`` (m), ``Jq = diag(l (w_i·e'_i))`` (m²),
``Ia = diag(arm_inertia)`` (kg·m²), ``Mx = diag(m, m, m, I_theta)`` (kg, kg·m²),
``Gx = [0, 0, m g, 0]`` (N), the joint torque ``tau' = tau_motor + g (m_a r_a + m_f l/2) cos q
- b qd - F tanh(qd / v_s) + tau_stop`` (N·m) and ``c' = c - 2 omega (Jx xd - Jq qd) + omega²
phi / 2`` (m²/s²): ``c`` of (D3) in :mod:`h4_control.model.dynamics` plus the Baumgarte terms that
hold the state on the constraints ``phi_i = |w_i|² - L² = 0`` (m²). ``S`` (m²/kg) is solved by
a hand-written LDL^T factorisation. The amplifier's fold-back and the mechanical stops are
part of ``tau'``; see the :mod:`h4_control.plant.drive_model` docstring for the whole signal chain.

Array layouts (all float64 and C-contiguous unless stated; the column and index names below
are module constants):

* ``state`` (4, 4): rows :data:`Q`, :data:`QD`, :data:`X`, :data:`XD`: joints (rad), joint
  rates (rad/s), pose ``[x, y, z, theta]`` (m, rad), its rates (m/s, rad/s), updated in place;
* ``chains`` (4, :data:`N_CHAIN`): per-chain constants, columns ``P_*`` ... ``STOP_HI``;
* ``consts`` (:data:`N_CONST`,): scalar constants, ``ARM`` ... ``PEAK_TORQUE``;
* ``geo`` (4, :data:`N_GEO`) and ``ldl`` (:data:`N_LDL`,): the configuration terms and the
  factors of ``S``, a cache refreshed every ``refresh`` substeps (``stale``, int64 (1,),
  counts the substeps since the last refresh);
* ``out`` (3, 4): rows :data:`QDD`, :data:`XDD`, :data:`TORQUE`: accelerations (rad/s²;
  m/s², rad/s²) and motor torques after fold-back (N·m) of the last evaluation;
* ``work`` (2, 4): scratch (the predicted velocities);
* ``counts`` int64 (4,): the encoder counts ``floor(q * counts_per_rad)``.

The kernels allocate nothing: every output is written into the caller's arrays.
"""

from __future__ import annotations

import math
from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

from h4_control.jit import kernel

__all__ = [
    "KERNELS",
    "N_CHAIN",
    "N_CONST",
    "N_GEO",
    "N_LDL",
    "accel",
    "compiled_count",
    "dac",
    "evaluate",
    "refresh_geometry",
    "sensors",
    "substeps",
]

FloatArray: TypeAlias = NDArray[np.float64]
IntArray: TypeAlias = NDArray[np.int64]

# --- rows of ``state`` and ``out`` -------------------------------------------------------------
Q, QD, X, XD = 0, 1, 2, 3
QDD, XDD, TORQUE = 0, 1, 2

# --- columns of the per-chain table ``chains`` (4, N_CHAIN) ------------------------------------
P_X, P_Y, P_Z = 0, 1, 2  # motor point P_i (m)
COS_A, SIN_A = 3, 4  # cos, sin of the arm azimuth
A_X, A_Y, A_Z = 5, 6, 7  # attachment offset C_jA_i (m)
R_X, R_Y, R_Z = 8, 9, 10  # bar vector DC_j of the chain's bar joint at theta = 0 (m)
INV_IA = 11  # 1 / effective arm inertia (1/(kg·m²))
G_MOMENT = 12  # g (m_a r_a + m_f l / 2), the arm's gravity torque at q = 0 (N·m)
VISCOUS = 13  # viscous friction b (N·m·s/rad)
COULOMB = 14  # Coulomb friction F (N·m)
STOP_LO, STOP_HI = 15, 16  # mechanical stops (rad)
LIMIT_LO, LIMIT_HI = 17, 18  # travel range, ``motors.joint_limits`` (rad)
N_CHAIN = 19

# --- scalar constants ``consts`` (N_CONST,) ----------------------------------------------------
ARM = 0  # arm length l (m)
FOREARM2 = 1  # forearm length squared L² (m²)
GRAVITY = 2  # g (m/s²)
INV_MASS = 3  # 1 / nacelle translating mass (1/kg)
INV_THETA = 4  # 1 / nacelle rotation inertia (1/(kg·m²))
INV_VS = 5  # 1 / friction smoothing velocity (s/rad)
PEAK_SPEED = 6  # amplifier peak speed (rad/s)
FOLD_SPAN = 7  # speed band of the torque fold-back (rad/s)
K_STOP = 8  # stop stiffness (N·m/rad); 0 = no stops
C_STOP = 9  # stop damping (N·m·s/rad)
TWO_OMEGA = 10  # 2 omega, Baumgarte (1/s)
HALF_OMEGA2 = 11  # omega² / 2, Baumgarte (1/s²)
COUNTS_PER_RAD = 12  # encoder counts per radian
V_LIMIT = 13  # valid command range +-V_LIMIT (V)
LSB = 14  # DAC step (V)
CODE_MIN, CODE_MAX = 15, 16  # DAC code range
GAIN = 17  # amplifier gain (N·m/V)
PEAK_TORQUE = 18  # amplifier peak torque (N·m)
N_CONST = 19

# --- columns of the configuration terms ``geo`` (4, N_GEO) ------------------------------------
W_X, W_Y, W_Z = 0, 1, 2  # w_i = B_i - A_i (m), the first three columns of the Jx row
JX_TH = 3  # (r_i x w_i)·z, the theta column of the Jx row (m²)
JQ = 4  # Jq_ii = l (w_i · e'_i) (m²)
DE_X, DE_Y, DE_Z = 5, 6, 7  # e'_i = de_i/dq_i
ROT_X, ROT_Y = 8, 9  # r_i rotated by theta, x and y (m)
W_E = 10  # w_i · e_i (m)
W_R = 11  # (w_i · r_i) in the xy plane (m²)
PHI = 12  # phi_i = |w_i|² - L², the constraint error (m²)
GRAV_TORQUE = 13  # g (m_a r_a + m_f l / 2) cos q_i (N·m)
N_GEO = 14

# --- entries of ``ldl`` (N_LDL,): S = L D L^T, L unit lower triangular -------------------------
L10, L20, L30, L21, L31, L32 = 0, 1, 2, 3, 4, 5
INV_D0, INV_D1, INV_D2, INV_D3 = 6, 7, 8, 9
N_LDL = 10


@kernel
def _coupling(a: FloatArray, b: FloatArray, inv_mass: float, inv_theta: float) -> float:
    """Entry ``(Jx Mx^-1 Jx^T)_ab`` of (S1) from the ``geo`` rows of chains a and b (m²/kg)."""
    result: float = (a[W_X] * b[W_X] + a[W_Y] * b[W_Y] + a[W_Z] * b[W_Z]) * inv_mass + a[JX_TH] * b[
        JX_TH
    ] * inv_theta
    return result


@kernel
def refresh_geometry(
    q: FloatArray,
    x: FloatArray,
    chains: FloatArray,
    consts: FloatArray,
    geo: FloatArray,
    ldl: FloatArray,
) -> None:
    """Recompute the configuration terms ``geo`` at ``(q, x)`` and the LDL^T factors of S (S1).

    Args:
        q: joint angles (4,) (rad).
        x: pose (4,) (m, rad), the forward kinematics of ``q``.
        chains: per-chain constants (4, N_CHAIN).
        consts: scalar constants (N_CONST,).
        geo: output, configuration terms (4, N_GEO).
        ldl: output, factors of S (N_LDL,): L below the diagonal, 1/D.
    """
    l = consts[ARM]  # noqa: E741
    ct = math.cos(x[3])
    st = math.sin(x[3])
    for i in range(4):
        c = chains[i]
        g = geo[i]
        rx = ct * c[R_X] - st * c[R_Y]
        ry = st * c[R_X] + ct * c[R_Y]
        cq = math.cos(q[i])
        sq = math.sin(q[i])
        ex = cq * c[COS_A]
        ey = cq * c[SIN_A]
        dex = -sq * c[COS_A]
        dey = -sq * c[SIN_A]
        wx = c[P_X] + l * ex - (x[0] + rx + c[A_X])
        wy = c[P_Y] + l * ey - (x[1] + ry + c[A_Y])
        wz = c[P_Z] - l * sq - (x[2] + c[R_Z] + c[A_Z])
        g[W_X] = wx
        g[W_Y] = wy
        g[W_Z] = wz
        g[JX_TH] = rx * wy - ry * wx
        g[JQ] = l * (wx * dex + wy * dey - wz * cq)
        g[DE_X] = dex
        g[DE_Y] = dey
        g[DE_Z] = -cq
        g[ROT_X] = rx
        g[ROT_Y] = ry
        g[W_E] = wx * ex + wy * ey - wz * sq
        g[W_R] = wx * rx + wy * ry
        g[PHI] = wx * wx + wy * wy + wz * wz - consts[FOREARM2]
        g[GRAV_TORQUE] = c[G_MOMENT] * cq
    im = consts[INV_MASS]
    ii = consts[INV_THETA]
    g0, g1, g2, g3 = geo[0], geo[1], geo[2], geo[3]
    s00 = _coupling(g0, g0, im, ii) + g0[JQ] * g0[JQ] * chains[0, INV_IA]
    s11 = _coupling(g1, g1, im, ii) + g1[JQ] * g1[JQ] * chains[1, INV_IA]
    s22 = _coupling(g2, g2, im, ii) + g2[JQ] * g2[JQ] * chains[2, INV_IA]
    s33 = _coupling(g3, g3, im, ii) + g3[JQ] * g3[JQ] * chains[3, INV_IA]
    s10 = _coupling(g1, g0, im, ii)
    s20 = _coupling(g2, g0, im, ii)
    s30 = _coupling(g3, g0, im, ii)
    s21 = _coupling(g2, g1, im, ii)
    s31 = _coupling(g3, g1, im, ii)
    s32 = _coupling(g3, g2, im, ii)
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
    ldl[L10] = l10
    ldl[L20] = l20
    ldl[L30] = l30
    ldl[L21] = l21
    ldl[L31] = l31
    ldl[L32] = l32
    ldl[INV_D0] = 1.0 / d0
    ldl[INV_D1] = 1.0 / d1
    ldl[INV_D2] = 1.0 / d2
    ldl[INV_D3] = 1.0 / d3


@kernel
def accel(
    q: FloatArray,
    qd: FloatArray,
    x: FloatArray,
    xd: FloatArray,
    tau_cmd: FloatArray,
    chains: FloatArray,
    consts: FloatArray,
    geo: FloatArray,
    ldl: FloatArray,
    qdd: FloatArray,
    xdd: FloatArray,
    tau_out: FloatArray,
) -> bool:
    """Solve (S1), (S2) at ``(q, qd, x, xd)`` with the configuration terms ``geo``, ``ldl``.

    Args:
        q: joint angles (4,) (rad).
        qd: joint rates (4,) (rad/s).
        x: pose (4,) (m, rad); only through ``geo`` (the terms must be of this pose).
        xd: pose rates (4,) (m/s, rad/s).
        tau_cmd: motor torques commanded, after the DAC and the peak clip (4,) (N·m).
        chains: per-chain constants (4, N_CHAIN).
        consts: scalar constants (N_CONST,).
        geo: configuration terms (4, N_GEO), from :func:`refresh_geometry`.
        ldl: factors of S (N_LDL,), from :func:`refresh_geometry`.
        qdd: output, joint accelerations (4,) (rad/s²).
        xdd: output, nacelle accelerations (4,) (m/s², rad/s²).
        tau_out: output, motor torques after fold-back (4,) (N·m).

    Returns:
        True when a joint exceeds the amplifiers' peak speed (OVERSPEED).
    """
    l = consts[ARM]  # noqa: E741
    peak = consts[PEAK_SPEED]
    k_stop = consts[K_STOP]
    c_stop = consts[C_STOP]
    g = consts[GRAVITY]
    vx = xd[0]
    vy = xd[1]
    vz = xd[2]
    thd = xd[3]
    overspeed = False
    for i in range(4):
        c = chains[i]
        gi = geo[i]
        w = qd[i]
        # Amplifier fold-back: above the peak speed the motoring torque decreases linearly.
        tau = tau_cmd[i]
        speed = abs(w)
        if speed > peak:
            overspeed = True
            if tau * w > 0.0:
                tau *= max(0.0, 1.0 - (speed - peak) / consts[FOLD_SPAN])
        tau_out[i] = tau
        # tau' = motor + arm gravity - friction (F1) + stops.
        total = tau + gi[GRAV_TORQUE] - c[VISCOUS] * w - c[COULOMB] * math.tanh(w * consts[INV_VS])
        qi = q[i]
        if k_stop > 0.0:
            if qi < c[STOP_LO]:
                total += max(0.0, k_stop * (c[STOP_LO] - qi) - c_stop * w)
            elif qi > c[STOP_HI]:
                total -= max(0.0, k_stop * (qi - c[STOP_HI]) + c_stop * w)
        qdd[i] = total  # tau'_i for now; (S2) below turns it into qdd_i
        # c_i of (D3), the constraint velocity Jx xd - Jq qd, and the right side of (S1).
        lw = l * w
        wdx = lw * gi[DE_X] - vx + thd * gi[ROT_Y]
        wdy = lw * gi[DE_Y] - vy - thd * gi[ROT_X]
        wdz = lw * gi[DE_Z] - vz
        ci = wdx * wdx + wdy * wdy + wdz * wdz - lw * w * gi[W_E] + thd * thd * gi[W_R]
        ev = gi[W_X] * vx + gi[W_Y] * vy + gi[W_Z] * vz + gi[JX_TH] * thd - gi[JQ] * w
        xdd[i] = (
            gi[JQ] * total * c[INV_IA]
            + ci
            - consts[TWO_OMEGA] * ev
            + consts[HALF_OMEGA2] * gi[PHI]
            + gi[W_Z] * g
        )  # right side of (S1) for now
    # (S1): lambda by forward and back substitution with S = L D L^T.
    y0 = xdd[0]
    y1 = xdd[1] - ldl[L10] * y0
    y2 = xdd[2] - ldl[L20] * y0 - ldl[L21] * y1
    y3 = xdd[3] - ldl[L30] * y0 - ldl[L31] * y1 - ldl[L32] * y2
    m3 = y3 * ldl[INV_D3]
    m2 = y2 * ldl[INV_D2] - ldl[L32] * m3
    m1 = y1 * ldl[INV_D1] - ldl[L21] * m2 - ldl[L31] * m3
    m0 = y0 * ldl[INV_D0] - ldl[L10] * m1 - ldl[L20] * m2 - ldl[L30] * m3
    # (S2).
    g0, g1, g2, g3 = geo[0], geo[1], geo[2], geo[3]
    qdd[0] = (qdd[0] - m0 * g0[JQ]) * chains[0, INV_IA]
    qdd[1] = (qdd[1] - m1 * g1[JQ]) * chains[1, INV_IA]
    qdd[2] = (qdd[2] - m2 * g2[JQ]) * chains[2, INV_IA]
    qdd[3] = (qdd[3] - m3 * g3[JQ]) * chains[3, INV_IA]
    im = consts[INV_MASS]
    xdd[0] = (m0 * g0[W_X] + m1 * g1[W_X] + m2 * g2[W_X] + m3 * g3[W_X]) * im
    xdd[1] = (m0 * g0[W_Y] + m1 * g1[W_Y] + m2 * g2[W_Y] + m3 * g3[W_Y]) * im
    xdd[2] = (m0 * g0[W_Z] + m1 * g1[W_Z] + m2 * g2[W_Z] + m3 * g3[W_Z]) * im - g
    xdd[3] = (m0 * g0[JX_TH] + m1 * g1[JX_TH] + m2 * g2[JX_TH] + m3 * g3[JX_TH]) * consts[INV_THETA]
    return overspeed


@kernel
def evaluate(
    refresh: int,
    q: FloatArray,
    qd: FloatArray,
    x: FloatArray,
    xd: FloatArray,
    tau_cmd: FloatArray,
    chains: FloatArray,
    consts: FloatArray,
    geo: FloatArray,
    ldl: FloatArray,
    stale: IntArray,
    qdd: FloatArray,
    xdd: FloatArray,
    tau_out: FloatArray,
) -> bool:
    """The accelerations of :func:`accel`, refreshing the configuration terms when due.

    The terms are recomputed when ``stale[0] >= refresh`` (substeps since the last refresh;
    a caller sets it to ``refresh`` when ``geo`` is not yet valid), which resets ``stale``.

    Args:
        refresh: substeps between refreshes of the configuration terms (>= 1).
        q: joint angles (4,) (rad).
        qd: joint rates (4,) (rad/s).
        x: pose (4,) (m, rad).
        xd: pose rates (4,) (m/s, rad/s).
        tau_cmd: motor torques commanded (4,) (N·m).
        chains: per-chain constants (4, N_CHAIN).
        consts: scalar constants (N_CONST,).
        geo: configuration terms (4, N_GEO), updated when due.
        ldl: factors of S (N_LDL,), updated when due.
        stale: int64 (1,), substeps since the last refresh, updated.
        qdd: output, joint accelerations (4,) (rad/s²).
        xdd: output, nacelle accelerations (4,) (m/s², rad/s²).
        tau_out: output, motor torques after fold-back (4,) (N·m).

    Returns:
        The overspeed flag of :func:`accel`.
    """
    if stale[0] >= refresh:
        refresh_geometry(q, x, chains, consts, geo, ldl)
        stale[0] = 0
    return accel(q, qd, x, xd, tau_cmd, chains, consts, geo, ldl, qdd, xdd, tau_out)


@kernel
def sensors(q: FloatArray, chains: FloatArray, consts: FloatArray, counts: IntArray) -> int:
    """Encoder counts ``floor(q * counts_per_rad)`` (0 at ``q = 0``) and the travel check.

    Args:
        q: joint angles (4,) (rad).
        chains: per-chain constants (4, N_CHAIN).
        consts: scalar constants (N_CONST,).
        counts: output, int64 (4,).

    Returns:
        The joints within their travel range ``[LIMIT_LO, LIMIT_HI]``: bit i for joint i.
    """
    k = consts[COUNTS_PER_RAD]
    inside = 0
    for i in range(4):
        counts[i] = math.floor(q[i] * k)
        if chains[i, LIMIT_LO] <= q[i] <= chains[i, LIMIT_HI]:
            inside |= 1 << i
    return inside


@kernel
def substeps(
    n: int,
    h: float,
    refresh: int,
    state: FloatArray,
    tau_cmd: FloatArray,
    chains: FloatArray,
    consts: FloatArray,
    geo: FloatArray,
    ldl: FloatArray,
    stale: IntArray,
    out: FloatArray,
    work: FloatArray,
) -> bool:
    """Take ``n`` velocity-Verlet substeps of ``h`` seconds (equations (S1), (S2)), in place.

    Kick-drift-kick: ``v += h/2 a; p += h v; a = a(p, v + h/2 a); v += h/2 a``, the
    acceleration at the new position taken with the predicted velocity; one evaluation per
    substep plus one at the start (the held torque may have changed since the last one).

    Args:
        n: number of substeps (>= 1).
        h: substep (s).
        refresh: substeps between refreshes of the configuration terms (>= 1).
        state: ``[q, qd, x, xd]`` (4, 4), advanced in place (rad, rad/s, m and rad, m/s and
            rad/s).
        tau_cmd: motor torques commanded, held over the substeps (4,) (N·m).
        chains: per-chain constants (4, N_CHAIN).
        consts: scalar constants (N_CONST,).
        geo: configuration terms (4, N_GEO), updated.
        ldl: factors of S (N_LDL,), updated.
        stale: int64 (1,), substeps since the last refresh, updated.
        out: output ``[qdd, xdd, torque]`` (3, 4) of the last evaluation (rad/s²; m/s², rad/s²;
            N·m).
        work: scratch (2, 4).

    Returns:
        True when a joint exceeded the peak speed in any evaluation (OVERSPEED).
    """
    q = state[Q]
    qd = state[QD]
    x = state[X]
    xd = state[XD]
    qdd = out[QDD]
    xdd = out[XDD]
    tau_out = out[TORQUE]
    pq = work[0]
    px = work[1]
    half = 0.5 * h
    overspeed = evaluate(
        refresh, q, qd, x, xd, tau_cmd, chains, consts, geo, ldl, stale, qdd, xdd, tau_out
    )
    for _ in range(n):
        for i in range(4):
            qd[i] += half * qdd[i]  # kick: v = qd + h/2 a
            q[i] += h * qd[i]  # drift
            pq[i] = qd[i] + half * qdd[i]  # predicted velocity at the new position
            xd[i] += half * xdd[i]
            x[i] += h * xd[i]
            px[i] = xd[i] + half * xdd[i]
        stale[0] += 1
        if evaluate(
            refresh, q, pq, x, px, tau_cmd, chains, consts, geo, ldl, stale, qdd, xdd, tau_out
        ):
            overspeed = True
        for i in range(4):
            qd[i] += half * qdd[i]  # kick with the new acceleration
            xd[i] += half * xdd[i]
    return overspeed


@kernel
def _quantise(v: float, consts: FloatArray) -> float:
    """DAC and amplifier for one valid voltage: the motor torque (N·m)."""
    code = min(max(np.rint(v / consts[LSB]), consts[CODE_MIN]), consts[CODE_MAX])
    tau = consts[GAIN] * (code * consts[LSB])
    result: float = min(max(tau, -consts[PEAK_TORQUE]), consts[PEAK_TORQUE])
    return result


@kernel
def _valid(v: float, limit: float) -> bool:
    """A finite voltage within ``[-limit, limit]``."""
    return math.isfinite(v) and -limit <= v <= limit


@kernel
def dac(
    v0: float,
    v1: float,
    v2: float,
    v3: float,
    consts: FloatArray,
    tau_cmd: FloatArray,
) -> bool:
    """Quantise a command on the 16-bit DAC and apply the amplifier gain and peak clip.

    ``code = clip(round(v / lsb), code_min, code_max)`` (round half to even), ``tau = gain
    code lsb`` clipped to the peak torque.

    Args:
        v0: voltage of motor 0 (V).
        v1: voltage of motor 1 (V).
        v2: voltage of motor 2 (V).
        v3: voltage of motor 3 (V).
        consts: scalar constants (N_CONST,).
        tau_cmd: output, the commanded torques (4,) (N·m); unchanged for an invalid command.

    Returns:
        False (and nothing written) when a voltage is not finite or out of range.
    """
    limit = consts[V_LIMIT]
    if not (_valid(v0, limit) and _valid(v1, limit) and _valid(v2, limit) and _valid(v3, limit)):
        return False
    tau_cmd[0] = _quantise(v0, consts)
    tau_cmd[1] = _quantise(v1, consts)
    tau_cmd[2] = _quantise(v2, consts)
    tau_cmd[3] = _quantise(v3, consts)
    return True


KERNELS = (dac, substeps, evaluate, sensors)
"""The kernels called from Python (the others are compiled into them)."""


def compiled_count() -> int:
    """Number of kernel compilations in this process (cache misses); 0 without the JIT."""
    total = 0
    for fn in KERNELS:
        stats = getattr(fn, "stats", None)
        if stats is not None:
            total += sum(stats.cache_misses.values())
    return total
