"""The plant's arithmetic, compiled: DAC, equations (S1)-(S2), velocity Verlet, encoders.

These are the numba kernels (:func:`h4_control.jit.kernel`) that
:class:`~h4_control.plant.drive_model.DriveModel` runs every tick (:func:`substeps`); the model
keeps the orchestration in Python. Every formula of the integrated plant is stated here once,
and ``kernel.py_func`` runs it as plain Python. The kernels allocate nothing: every output is
written into the caller's arrays, whose layouts are the module's constants. The equations
and the arrays: ``doc/plant.md`` (The compiled plant).
"""

from __future__ import annotations

import math
from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

from h4_control.jit import kernel
from h4_kinematics import scalar
from h4_kinematics.chains import ARM, COS_A, FOREARM_SQ, N_CHAIN_COLUMNS, SIN_A

__all__ = [
    "KERNELS",
    "N_CHAIN",
    "N_CONST",
    "N_GEO",
    "N_SYSTEM_ROWS",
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
# 0 .. N_CHAIN_COLUMNS - 1: the chain table of h4_kinematics (h4_kinematics.chains), then:
INV_IA = N_CHAIN_COLUMNS  # 1 / effective arm inertia (1/(kg·m²))
G_MOMENT = N_CHAIN_COLUMNS + 1  # g (m_a r_a + m_f l / 2), the arm's gravity torque at q = 0 (N·m)
VISCOUS = N_CHAIN_COLUMNS + 2  # viscous friction b (N·m·s/rad)
COULOMB = N_CHAIN_COLUMNS + 3  # Coulomb friction F (N·m)
STOP_LO, STOP_HI = N_CHAIN_COLUMNS + 4, N_CHAIN_COLUMNS + 5  # mechanical stops (rad)
LIMIT_LO, LIMIT_HI = N_CHAIN_COLUMNS + 6, N_CHAIN_COLUMNS + 7  # ``motors.joint_limits`` (rad)
N_CHAIN = N_CHAIN_COLUMNS + 8

# --- scalar constants ``consts`` (N_CONST,) ----------------------------------------------------
GRAVITY = 0  # g (m/s²)
INV_MASS = 1  # 1 / nacelle translating mass (1/kg)
INV_THETA = 2  # 1 / nacelle rotation inertia (1/(kg·m²))
INV_VS = 3  # 1 / friction smoothing velocity (s/rad)
PEAK_SPEED = 4  # amplifier peak speed (rad/s)
FOLD_SPAN = 5  # speed band of the torque fold-back (rad/s)
K_STOP = 6  # stop stiffness (N·m/rad); 0 = no stops
C_STOP = 7  # stop damping (N·m·s/rad)
TWO_OMEGA = 8  # 2 omega, Baumgarte (1/s)
HALF_OMEGA2 = 9  # omega² / 2, Baumgarte (1/s²)
COUNTS_PER_RAD = 10  # encoder counts per radian
V_LIMIT = 11  # valid command range +-V_LIMIT (V)
LSB = 12  # DAC step (V)
CODE_MIN, CODE_MAX = 13, 14  # DAC code range
GAIN = 15  # amplifier gain (N·m/V)
PEAK_TORQUE = 16  # amplifier peak torque (N·m)
N_CONST = 17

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

# --- rows of ``system`` (N_SYSTEM_ROWS, 4) ---------------------------------------------------
S_ROWS = 0  # rows 0-3: S of (S1) (m²/kg)
SCRATCH_ROWS = 4  # rows 4-7: the solver's copy of S
LAMBDA = 8  # lambda (N/m)
N_SYSTEM_ROWS = 9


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
    system: FloatArray,
) -> None:
    """Recompute the configuration terms ``geo`` at ``(q, x)`` and the matrix S of (S1).

    Args:
        q: joint angles (4,) (rad).
        x: pose (4,) (m, rad), the forward kinematics of ``q``.
        chains: per-chain constants (4, N_CHAIN).
        consts: scalar constants (N_CONST,).
        geo: output, configuration terms (4, N_GEO).
        system: output, S in rows 0-3 (N_SYSTEM_ROWS, 4) (m²/kg).
    """
    ct = math.cos(x[3])
    st = math.sin(x[3])
    for i in range(4):
        c = chains[i]
        g = geo[i]
        cq = math.cos(q[i])
        sq = math.sin(q[i])
        dcx, dcy, px, py, pz = scalar.chain_point(c, x[0], x[1], x[2], ct, st)
        g[JQ] = scalar.jacobian_row(c, dcx, dcy, px, py, pz, cq, sq, g)  # W_*, JX_TH
        wx = g[W_X]
        wy = g[W_Y]
        wz = g[W_Z]
        g[DE_X] = -sq * c[COS_A]
        g[DE_Y] = -sq * c[SIN_A]
        g[DE_Z] = -cq
        g[ROT_X] = dcx
        g[ROT_Y] = dcy
        g[W_E] = (wx * c[COS_A] + wy * c[SIN_A]) * cq - wz * sq
        g[W_R] = wx * dcx + wy * dcy
        g[PHI] = wx * wx + wy * wy + wz * wz - c[FOREARM_SQ]
        g[GRAV_TORQUE] = c[G_MOMENT] * cq
    im = consts[INV_MASS]
    ii = consts[INV_THETA]
    for a in range(4):
        ga = geo[a]
        row = system[S_ROWS + a]
        for b in range(a + 1):
            entry = _coupling(ga, geo[b], im, ii)
            if a == b:
                entry += ga[JQ] * ga[JQ] * chains[a, INV_IA]
            row[b] = entry
            system[S_ROWS + b, a] = entry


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
    system: FloatArray,
    qdd: FloatArray,
    xdd: FloatArray,
    tau_out: FloatArray,
) -> bool:
    """Solve (S1), (S2) at ``(q, qd, x, xd)`` with the configuration terms ``geo``, ``system``.

    Args:
        q: joint angles (4,) (rad).
        qd: joint rates (4,) (rad/s).
        x: pose (4,) (m, rad); only through ``geo`` (the terms must be of this pose).
        xd: pose rates (4,) (m/s, rad/s).
        tau_cmd: motor torques commanded, after the DAC and the peak clip (4,) (N·m).
        chains: per-chain constants (4, N_CHAIN).
        consts: scalar constants (N_CONST,).
        geo: configuration terms (4, N_GEO), from :func:`refresh_geometry`.
        system: S (N_SYSTEM_ROWS, 4), from :func:`refresh_geometry`; its scratch rows and
            lambda are written.
        qdd: output, joint accelerations (4,) (rad/s²).
        xdd: output, nacelle accelerations (4,) (m/s², rad/s²).
        tau_out: output, motor torques after fold-back (4,) (N·m).

    Returns:
        True when a joint exceeds the amplifiers' peak speed (OVERSPEED).
    """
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
        ci = scalar.velocity_product(
            c[ARM] * w,
            w,
            gi[DE_X],
            gi[DE_Y],
            gi[DE_Z],
            vx,
            vy,
            vz,
            thd,
            gi[ROT_X],
            gi[ROT_Y],
            gi[W_E],
            gi[W_R],
        )
        ev = gi[W_X] * vx + gi[W_Y] * vy + gi[W_Z] * vz + gi[JX_TH] * thd - gi[JQ] * w
        xdd[i] = (
            gi[JQ] * total * c[INV_IA]
            + ci
            - consts[TWO_OMEGA] * ev
            + consts[HALF_OMEGA2] * gi[PHI]
            + gi[W_Z] * g
        )  # right side of (S1) for now
    # (S1): lambda by the 4x4 solver, on a copy of S (S stays valid for the next substeps).
    for r in range(4):
        for col in range(4):
            system[SCRATCH_ROWS + r, col] = system[S_ROWS + r, col]
    lam = system[LAMBDA]
    if scalar.solve4(system[SCRATCH_ROWS : SCRATCH_ROWS + 4], xdd, lam) != 0:
        for r in range(4):
            lam[r] = math.nan  # a singular S: the state turns NaN, which the callers see
    m0 = lam[0]
    m1 = lam[1]
    m2 = lam[2]
    m3 = lam[3]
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
    system: FloatArray,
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
        system: S and the solver's rows (N_SYSTEM_ROWS, 4), updated.
        stale: int64 (1,), substeps since the last refresh, updated.
        qdd: output, joint accelerations (4,) (rad/s²).
        xdd: output, nacelle accelerations (4,) (m/s², rad/s²).
        tau_out: output, motor torques after fold-back (4,) (N·m).

    Returns:
        The overspeed flag of :func:`accel`.
    """
    if stale[0] >= refresh:
        refresh_geometry(q, x, chains, consts, geo, system)
        stale[0] = 0
    return accel(q, qd, x, xd, tau_cmd, chains, consts, geo, system, qdd, xdd, tau_out)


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
    system: FloatArray,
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
        system: S and the solver's rows (N_SYSTEM_ROWS, 4), updated.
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
        refresh, q, qd, x, xd, tau_cmd, chains, consts, geo, system, stale, qdd, xdd, tau_out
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
            refresh, q, pq, x, px, tau_cmd, chains, consts, geo, system, stale, qdd, xdd, tau_out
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
