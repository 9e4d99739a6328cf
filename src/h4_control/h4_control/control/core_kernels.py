"""The controller's compiled kernels: the forward recurrence and the cascade law (1 kHz).

Plain-float loops over small float64 arrays, compiled by :func:`h4_control.jit.kernel`; they
never raise (an outcome is a status code). :func:`forward_recurrence` and :func:`sample_pose`
(the paper's forward recurrence, from encoder counts to the pose), :func:`cascade_step` (the
law of :mod:`h4_control.control.control_law`, whose arithmetic exists only here) and
:func:`publish_rows` (the state block). The array layouts are the module's constants
(``*_ROW``, ``LAW_*``, ``*_SIZE``). More: ``doc/controller.md`` (The compiled kernels).
"""

from __future__ import annotations

import math
from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

from h4_control.jit import kernel
from h4_kinematics import scalar
from h4_kinematics.chains import chain_table
from h4_kinematics.forward import forward_error

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from h4_kinematics.geometry import H4Geometry

    FloatArray = NDArray[np.float64]
    IntArray = NDArray[np.int64]
    BoolArray = NDArray[np.bool_]

__all__ = [
    "COMMAND_KEEP",
    "COMMAND_LAW",
    "COMMAND_ZERO",
    "FK_STATE_SIZE",
    "INFO_SIZE",
    "LAW_PARAM_SIZE",
    "LAW_STATE_ROWS",
    "SETPOINT_ROWS",
    "SNAPSHOT_ROWS",
    "ForwardStatus",
    "cascade_step",
    "forward_geometry",
    "forward_message",
    "forward_recurrence",
    "forward_update",
    "plan_ahead",
    "publish_rows",
    "sample_pose",
    "velocity_estimate",
]


class ForwardStatus(IntEnum):
    """Outcome of :func:`forward_recurrence` (the exception the reference would raise)."""

    CONVERGED = scalar.CONVERGED
    NOT_CONVERGED = scalar.NOT_CONVERGED
    """``ForwardConvergenceError``: no update below tol within ``max_iter`` evaluations."""
    UNREACHABLE = scalar.UNREACHABLE
    """``UnreachablePose``: the start, or every damped update, is outside the workspace."""
    SINGULAR = scalar.SINGULAR
    """``SingularPose``: Jx has a zero or non-finite pivot."""
    NON_FINITE = 4
    """The pose converged to a non-finite value (:func:`sample_pose` only)."""


# --- forward recurrence ----------------------------------------------------------------------

INFO_SIZE = scalar.INFO_SIZE
"""Length of the ``info`` array of :func:`forward_recurrence` (see
:data:`h4_kinematics.scalar.INFO_SIZE`)."""

_WORK_ROWS = scalar.WORK_ROWS


def forward_geometry(geometry: H4Geometry) -> FloatArray:
    """The constants of the recurrence: the chain table of :func:`h4_kinematics.chain_table`.

    Args:
        geometry: the robot design.

    Returns:
        The (4, N_CHAIN_COLUMNS) float64 table.
    """
    return chain_table(geometry)


forward_update = kernel(scalar.newton_update)
"""One update of the recurrence, :func:`h4_kinematics.scalar.newton_update` compiled."""


@kernel
def forward_recurrence(
    g: FloatArray,
    q_d: FloatArray,
    x0: FloatArray,
    tol: float,
    max_iter: int,
    x_out: FloatArray,
    info: FloatArray,
) -> int:
    """The recurrence from ``x0`` until an update is below ``tol``, compiled.

    :func:`h4_kinematics.scalar.newton_solve` (the statement that
    :class:`h4_kinematics.forward.NewtonSolver` runs as Python) with its scratch buffer.

    Args:
        g: the constants of :func:`forward_geometry`.
        q_d: (4,) joint angles (rad).
        x0: (4,) starting pose (m, rad); may be the same array as ``x_out``.
        tol: stop when ``max(|dx|, |dy|, |dz|, |dtheta|) < tol`` (m, rad).
        max_iter: evaluation budget.
        x_out: (4,) output, the pose (m, rad), written only when converged.
        info: (8,) output: evaluations and last update size always, the failure otherwise
            (see :data:`INFO_SIZE`).

    Returns:
        A :class:`ForwardStatus` value: CONVERGED, NOT_CONVERGED, UNREACHABLE or SINGULAR.
    """
    work = np.empty((_WORK_ROWS, 4))
    return scalar.newton_solve(g, q_d, x0, tol, max_iter, x_out, info, work)


FK_STATE_SIZE = 20
"""Length of the loop's forward-model state, :func:`sample_pose`'s ``fk`` array.

0-3: the next start (the pose extrapolated from the last two); 4-7: the previous pose;
8-15: the ``info`` of the last solve; 16: 1.0 when 4-7 hold the previous sample's pose;
17: radians per encoder count; 18: tol (m, rad); 19: the evaluation budget.
"""

SNAPSHOT_ROWS = 7
"""Rows of the controller's state block: q, q_desired, qd, qd_desired, x, x_desired, voltage."""
Q_ROW, Q_DESIRED_ROW, QD_ROW, QD_DESIRED_ROW, X_ROW, X_DESIRED_ROW, VOLTAGE_ROW = range(7)

SETPOINT_ROWS = 5
"""Rows of one setpoint: q (rad), qd_ref (rad/s), tau_ff (N·m), qd (rad/s), x (m, rad).

Rows 0-2 are what the law reads (its ``ref``); rows 0, 3 and 4 are the snapshot's
``q_desired``, ``qd_desired`` and ``x_desired``.
"""


@kernel
def sample_pose(
    sample: IntArray, counts: IntArray, rt: FloatArray, fk: FloatArray, g: FloatArray
) -> int:
    """The loop's forward model of one encoder sample: joints, pose, next start.

    ``counts = sample``; ``rt[Q_ROW] = counts * rad_per_count``; one solve of
    :func:`forward_recurrence` from the extrapolated start ``fk[0:4]``; on success
    ``rt[X_ROW]`` is the pose and the next start is ``2 x - x_prev``; on failure
    ``rt[X_ROW]`` is NaN and the extrapolation restarts.

    Args:
        sample: (4,) encoder counts of the sample (may be ``counts`` itself).
        counts: (4,) the loop's copy of the counts (output).
        rt: the (7, 4) state block (rows of :data:`SNAPSHOT_ROWS`).
        fk: the forward-model state (:data:`FK_STATE_SIZE`).
        g: the constants of :func:`forward_geometry`.

    Returns:
        A :class:`ForwardStatus` value (NON_FINITE for a non-finite converged pose).
    """
    rpc = fk[17]
    q = rt[0]
    for i in range(4):
        counts[i] = sample[i]
        q[i] = counts[i] * rpc
    x = rt[4]
    info = fk[8:16]
    status = forward_recurrence(g, q, fk[0:4], fk[18], int(fk[19]), x, info)
    if status == 0 and not math.isfinite(x[0] + x[1] + x[2] + x[3]):
        status = 4
    if status != 0:
        for i in range(4):
            x[i] = math.nan
        fk[16] = 0.0
        return status
    if fk[16] == 0.0:
        for i in range(4):
            fk[4 + i] = x[i]
        fk[16] = 1.0
    for i in range(4):
        fk[i] = 2.0 * x[i] - fk[4 + i]
        fk[4 + i] = x[i]
    return 0


def forward_message(status: int, info: FloatArray, tol: float, max_iter: int) -> str:
    """The sentence of the exception the reference solver raises for this outcome.

    Args:
        status: a :class:`ForwardStatus` value other than CONVERGED.
        info: the ``info`` array of the solve (see :data:`INFO_SIZE`).
        tol: the tolerance of the solve (m, rad).
        max_iter: its evaluation budget.

    Returns:
        The message of :func:`h4_kinematics.forward.forward_error`, or "non-finite pose".
    """
    if status == ForwardStatus.NON_FINITE:
        return "non-finite pose"
    return str(forward_error(status, info, tol, max_iter))


# --- cascade law -----------------------------------------------------------------------------

LAW_PARAM_SIZE = 13
"""Length of the law's parameter array (:func:`cascade_step`'s ``params``).

0 rad per count; 1 kp_position (1/s); 2 ki_position (1/s²); 3 kd_position; 4 kp_velocity
(N·m·s/rad); 5 ki_velocity (N·m/rad); 6 velocity_cutoff (Hz); 7 antiwindup_time (s);
8 torque_feedforward_scale; 9 torque limit (N·m); 10 amplifier gain (N·m/V); 11 1.0 in mode
``feedforward``, else 0.0; 12 the sampling period (s).
"""

LAW_STATE_ROWS = 12
"""Rows of the law's state (:func:`cascade_step`'s ``state``, (12, 4)).

0 q (rad); 1 qd, the filtered velocity (rad/s); 2 voltage (V); 3 torque after the clip
(N·m); 4 velocity reference (rad/s); 5 position integrator (rad/s); 6 velocity integrator
(N·m); 7 previous q (rad); 8 position error ``q_ref - q`` (rad); 9: largest ``|q_ref - q|``
(rad), its joint (0-3), 1.0 once the previous q is set, unused; 10 velocity error
``v_ref - qd`` (rad/s); 11 torque before the clip (N·m).
"""
(
    LAW_Q,
    LAW_QD,
    LAW_VOLTAGE,
    LAW_TORQUE,
    LAW_VREF,
    LAW_IP,
    LAW_IV,
    LAW_QPREV,
    LAW_ERROR,
    LAW_MISC,
    LAW_VERROR,
    LAW_TORQUE_UNCLIPPED,
) = range(LAW_STATE_ROWS)


@kernel
def velocity_estimate(
    counts: IntArray | FloatArray,
    h: float,
    rad_per_count: float,
    cutoff: float,
    period: float,
    state: FloatArray,
) -> int:
    """The law's velocity estimate from one encoder sample, in place in its ``state``.

    Per joint: ``q = counts * rad_per_count``; ``qd += a ((q - q_prev) / h - qd)`` with
    ``a = 1 - exp(-2 pi f_c h)`` (a finite difference through a first-order low-pass);
    ``q_prev = q``. After missed samples (``h`` over 1.5 periods) the mean rate over ``h``
    is the rate at ``t - h / 2``, and the rate at ``t`` its line through the estimate at
    ``t - h``: ``qd = 2 (q - q_prev) / h - qd`` (exact at a constant acceleration; the
    filtered difference would lag by ``h / 2`` and kick the velocity loop). The first
    sample after a reset only sets ``q_prev``. :func:`cascade_step`
    starts with it; the controller also runs it alone while disabled or faulted, so that the
    estimate follows the encoders in every mode.

    Args:
        counts: (4,) encoder counts (int64 or float64), finite.
        h: time since the previous sample (s), > 0.
        rad_per_count: radians per encoder count.
        cutoff: the low-pass cut-off ``f_c`` (Hz).
        period: the sampling period (s).
        state: the law's (12, 4) state (:data:`LAW_STATE_ROWS`): rows q, qd, previous q
            and the flag of ``LAW_MISC`` are updated.

    Returns:
        0.
    """
    q = state[0]
    qd = state[1]
    q_prev = state[7]
    misc = state[9]
    for i in range(4):
        q[i] = float(counts[i]) * rad_per_count
    if misc[2] == 0.0:
        for i in range(4):
            q_prev[i] = q[i]
        misc[2] = 1.0
    if h > 1.5 * period:  # samples missed: the mean rate over h is the rate at t - h / 2
        for i in range(4):
            qd[i] = 2.0 * (q[i] - q_prev[i]) / h - qd[i]
            q_prev[i] = q[i]
        return 0
    alpha = 1.0 - math.exp(-2.0 * math.pi * cutoff * h)
    for i in range(4):
        wi = q[i] - q_prev[i]
        wi = wi / h
        wi = wi - qd[i]
        wi = wi * alpha
        qd[i] = qd[i] + wi
        q_prev[i] = q[i]
    return 0


@kernel
def cascade_step(
    counts: FloatArray,
    ref: FloatArray,
    h: float,
    params: FloatArray,
    state: FloatArray,
    saturated: BoolArray,
) -> int:
    """One period of the cascade for four joints (the law of :mod:`h4_control.control.control_law`).

    Per joint: ``q`` and ``qd`` from :func:`velocity_estimate`, but after missed samples
    (``h`` over 1.5 periods) ``qd`` is the mean rate over ``h`` plus what the path's rate
    gained on the path's own mean rate over ``h``: ``(q - q_prev) / h + qd_ref - (q_ref -
    q_ref_prev) / h``, exact when the error moved at a constant rate meanwhile (the drive
    runs the law on the planned cycles, ``doc/controller.md``); ``e = q_ref - q``;
    ``v_ref = kp_p e + I_p [+ kd_p (qd_ref - qd)] [+ qd_ref]``;
    ``tau_u = kp_v (v_ref - qd) + I_v [+ k_ff tau_ff]``; ``tau`` the clip of ``tau_u`` to the
    torque limit; integrators with conditional integration (``I_p``) and back-calculation
    (``I_v``, then clipped) while any joint saturates; ``voltage = tau / gain``.

    Args:
        counts: (4,) encoder counts (int64 or float64).
        ref: (>= 3, 4) setpoint rows: q (rad), qd (rad/s), tau_ff (N·m).
        h: time since the previous measurement (s).
        params: the parameters (:data:`LAW_PARAM_SIZE`).
        state: the (12, 4) state (:data:`LAW_STATE_ROWS`), updated in place.
        saturated: (4,) output, joints whose torque was clipped.

    Returns:
        0 OK, 1 SATURATED, 2 BAD_INPUT with the state untouched (a non-finite or misshaped
        input), 3 BAD_INPUT after the update (a non-finite command); the command is then
        zero.
    """
    ok = (
        counts.shape[0] == 4
        and ref.shape[0] >= 3
        and ref.shape[1] == 4
        and h > 0.0
        and math.isfinite(h)
    )
    if ok:
        for i in range(4):
            if not (
                math.isfinite(float(counts[i]))
                and math.isfinite(ref[0, i])
                and math.isfinite(ref[1, i])
                and math.isfinite(ref[2, i])
            ):
                ok = False
    voltage = state[2]
    torque = state[3]
    if not ok:
        for i in range(4):
            voltage[i] = 0.0
            torque[i] = 0.0
            saturated[i] = False
        return 2
    rpc = params[0]
    kp_p = params[1]
    ki_p = params[2]
    kd_p = params[3]
    kp_v = params[4]
    ki_v = params[5]
    tau_max = params[9]
    feedforward = params[11] != 0.0
    q = state[0]
    qd = state[1]
    v_ref = state[4]
    i_p = state[5]
    i_v = state[6]
    e = state[8]
    w = state[10]
    q_prev = state[7]
    gap = h > 1.5 * params[12] and state[9, 2] != 0.0
    if gap:  # the rate after the gap, in w until velocity_estimate has run
        for i in range(4):
            path_mean = (ref[0, i] - (e[i] + q_prev[i])) / h  # q_ref_prev = e + q_prev
            w[i] = (float(counts[i]) * rpc - q_prev[i]) / h + ref[1, i] - path_mean
    velocity_estimate(counts, h, rpc, params[6], params[12], state)
    if gap:
        for i in range(4):
            qd[i] = w[i]
    tau_u = state[11]
    any_sat = False
    for i in range(4):
        # Position loop (PID) -> velocity reference.
        ei = ref[0, i] - q[i]
        e[i] = ei
        v = ei * kp_p
        v = v + i_p[i]
        if kd_p != 0.0:
            v = v + (ref[1, i] - qd[i]) * kd_p
        if feedforward:
            v = v + ref[1, i]
        v_ref[i] = v
        # Velocity loop (PI) -> torque.
        wi = v - qd[i]
        w[i] = wi
        tu = wi * kp_v
        tu = tu + i_v[i]
        if feedforward:
            tu = tu + params[8] * ref[2, i]
        tau_u[i] = tu
        t = tu
        if t < -tau_max:
            t = -tau_max
        elif t > tau_max:
            t = tau_max
        torque[i] = t
        sat = t != tu
        saturated[i] = sat
        any_sat = any_sat or sat
    # Integrators, with anti-windup (conditional integration, back-calculation).
    peak = -1.0
    joint = 0
    for i in range(4):
        ei = e[i]
        if any_sat:
            push = saturated[i] and ei * tau_u[i] > 0.0
            i_p[i] = i_p[i] + (0.0 if push else ki_p * h * ei)
            i_v[i] = i_v[i] + h * (ki_v * w[i] + (torque[i] - tau_u[i]) / params[7])
        else:
            i_p[i] = i_p[i] + (ki_p * h) * ei
            i_v[i] = i_v[i] + w[i] * (ki_v * h)
        iv = i_v[i]
        if iv < -tau_max:
            iv = -tau_max
        elif iv > tau_max:
            iv = tau_max
        i_v[i] = iv
        voltage[i] = torque[i] / params[10]
        if abs(ei) > peak:
            peak = abs(ei)
            joint = i
    misc = state[9]
    misc[0] = peak
    misc[1] = joint
    for i in range(4):
        if not math.isfinite(voltage[i]):
            for j in range(4):
                voltage[j] = 0.0
                torque[j] = 0.0
            return 3
    return 1 if any_sat else 0


@kernel
def plan_ahead(
    rows: FloatArray,
    s: int,
    now: FloatArray,
    params: FloatArray,
    state: FloatArray,
    out: FloatArray,
) -> int:
    """The cycles after this one on a path read at full speed, in place.

    Cycle ``d`` of ``out`` (the ``d + 1``-th after this one, path row ``k = s + 1 + d``;
    the rows past the path's end repeat its last row):

    * ``out[0, d]``: this cycle's torque before its clip, with row ``k``'s feedforward in
      place of this row's, over the gain (V): the command if the errors stay as they are;
    * ``out[1, d]``: ``q_ref[k] - e``, the position the encoders read then if it does (rad);
    * ``out[2, d]``: ``qd_ref[k] - (qd_ref - qd)``, the rate they read then (rad/s),

    with ``e``, ``qd_ref - qd`` this cycle's errors (``DriveCommand.*_ahead``; the drive adds
    the law's proportional and derivative parts on what it reads instead).

    Args:
        rows: (N, >= 3, 4) setpoint rows of the path (rows q, qd_ref, tau_ff: rad, rad/s, N·m).
        s: the path row of this cycle.
        now: (>= 3, 4) this cycle's setpoint rows (the same units).
        params: the law's parameters (:data:`LAW_PARAM_SIZE`).
        state: the law's state after this cycle's step (:data:`LAW_STATE_ROWS`).
        out: (3, cycles, 4) output.

    Returns:
        The cycles written: ``out``'s, or 0 without the feedforward (the paper's law).
    """
    if params[11] == 0.0:
        return 0
    last = rows.shape[0] - 1
    k_ff = params[8]
    gain = params[10]
    tau_u = state[11]
    qd = state[1]
    e = state[8]
    for d in range(out.shape[1]):
        k = min(s + 1 + d, last)
        for j in range(4):
            out[0, d, j] = (tau_u[j] + k_ff * (rows[k, 2, j] - now[2, j])) / gain
            out[1, d, j] = rows[k, 0, j] - e[j]
            out[2, d, j] = rows[k, 1, j] - (now[1, j] - qd[j])
    return int(out.shape[1])


# --- the controller's state block ------------------------------------------------------------

COMMAND_KEEP, COMMAND_LAW, COMMAND_ZERO = 0, 1, 2
"""The ``command`` of :func:`publish_rows`: repeat the voltage, take the law's, or zero."""


@kernel
def publish_rows(
    rt: FloatArray, sp: FloatArray, measured: bool, law: FloatArray, command: int
) -> int:
    """Complete the (7, 4) state block with this cycle's rows, in place.

    The caller copies the block for the snapshot (a copy made here and returned would cost
    more: numba boxes a returned array through a Python call).

    Args:
        rt: the state block (rows of :data:`SNAPSHOT_ROWS`); q and x are current.
        sp: the setpoint rows (:data:`SETPOINT_ROWS`).
        measured: the setpoint is the measurement (DISABLED, FAULT): ``q_desired = q``,
            ``qd_desired = 0``, ``x_desired = x``; ``sp`` is then not read.
        law: the law's state (:data:`LAW_STATE_ROWS`): its velocity estimate and voltage.
        command: COMMAND_KEEP (the voltage row stays), COMMAND_LAW (the law's voltage) or
            COMMAND_ZERO.

    Returns:
        0.
    """
    for i in range(4):
        rt[2, i] = law[1, i]
        if command == 1:
            rt[6, i] = law[2, i]
        elif command == 2:
            rt[6, i] = 0.0
        if measured:
            rt[1, i] = rt[0, i]
            rt[3, i] = 0.0
            rt[5, i] = rt[4, i]
        else:
            rt[1, i] = sp[0, i]
            rt[3, i] = sp[3, i]
            rt[5, i] = sp[4, i]
    return 0
