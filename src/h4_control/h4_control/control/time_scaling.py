"""Time scaling of the active trajectory in the real-time step: override, pause and stop.

The step reads the planned path at a path position ``s`` that advances by ``r`` samples a
cycle, ``0 <= r <= 1``; ``r`` moves toward its target (the speed override, or 0 for a pause
or a stop) at a bounded rate. The path never changes with ``r``. Entry points:
:func:`path_terms` (executor side, once per plan), :func:`advance` and
:func:`scaled_setpoint` (the step), :func:`predict` (the stop's answer). The derivation is in
``doc/motion.md``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.jit import kernel

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from h4_control.control.trajectory import InverseDynamics, SampledTrajectory

    FloatArray = NDArray[np.float64]

__all__ = [
    "PATH_ROWS",
    "SCALE_PARAM_SIZE",
    "SCALE_STATE_SIZE",
    "ScaleLimits",
    "advance",
    "path_terms",
    "predict",
    "predict_rest",
    "scale_params",
    "scaled_setpoint",
]

PATH_ROWS = 8
"""Rows of one path sample: q (rad), q' (rad/s at r = 1), q'' (rad/s²), x (m, rad), x' (m/s,
rad/s), gravity torque G (N·m), inertial torque I = M q'' + C(q, q') q' (N·m), path inertia
B = M q' (N·m·s)."""
P_Q, P_QD, P_QDD, P_X, P_XD, P_G, P_I, P_B = range(PATH_ROWS)

SCALE_STATE_SIZE = 6
"""The scaling state: 0 ``s`` (path position, samples), 1 ``r`` (time scale), 2 ``rd``
(dr/dt, 1/s), 3 the target of ``r``, 4-5 the admissible ``rd`` interval of the last cycle
(1/s)."""
S_POS, S_R, S_RD, S_TARGET, S_LO, S_HI = range(SCALE_STATE_SIZE)

SCALE_PARAM_SIZE = 19
"""The parameters: 0 period (s), 1 ``rd`` limit (1/s), 2 ``r''`` limit (1/s²), 3 torque
limit (N·m), 4 torque feedforward lookahead (samples), 5 velocity feedforward lookahead
(samples), 6 friction velocity scale (rad/s), 7-10 viscous friction (N·m·s/rad), 11-14
Coulomb friction (N·m), 15-18 spare."""

ADVANCING, AT_END, AT_REST = 0, 1, 2
"""What :func:`advance` returns: the path goes on, it reached its last sample, ``r`` is 0
at rest with a target of 0 (a stop or a pause is complete)."""


class ScaleLimits(NamedTuple):
    """Bounds of the time scale's motion.

    Attributes:
        rate: largest ``|dr/dt|`` (1/s); 1/rate is the shortest ramp from full speed to rest.
        acceleration: largest ``|d²r/dt²|`` (1/s²), so the torque changes smoothly.
        torque: largest joint torque of the nominal model during a ramp (N·m).
    """

    rate: float
    acceleration: float
    torque: float


def scale_params(
    limits: ScaleLimits,
    period: float,
    feedforward_lookahead: float,
    velocity_lookahead: float,
    friction: tuple[FloatArray, FloatArray, float],
) -> FloatArray:
    """The parameter array of the kernels (:data:`SCALE_PARAM_SIZE`).

    Args:
        limits: the bounds of the ramp.
        period: the control period (s), the path's sample step.
        feedforward_lookahead: samples ahead the torque feedforward is read.
        velocity_lookahead: samples ahead the velocity feedforward is read.
        friction: viscous (N·m·s/rad) and Coulomb (N·m) friction per joint and the Coulomb
            term's velocity scale (rad/s), as in
            :meth:`~h4_control.model.dynamics.H4Dynamics.friction`.

    Returns:
        The (19,) float64 array.
    """
    p = np.zeros(SCALE_PARAM_SIZE)
    p[0:7] = (
        period,
        limits.rate,
        limits.acceleration,
        limits.torque,
        feedforward_lookahead,
        velocity_lookahead,
        friction[2],
    )
    p[7:11] = friction[0]
    p[11:15] = friction[1]
    return p


def path_terms(table: SampledTrajectory, inverse_dynamics: InverseDynamics | None) -> FloatArray:
    """The path samples of a tabulated trajectory with the torque terms of time scaling.

    With ``qdot = r q'`` and ``qddot = r² q'' + rd q'`` the model's torque is (equation (T1)
    of ``doc/motion.md``) ``tau = G + r² I + rd B + f(r q')``. The terms come from the
    nominal inverse dynamics ``ID(q, qd, qdd)``: ``G = ID(q, 0, 0)``, ``B = ID(q, 0, q') -
    G``, the friction ``f(q') = (ID(q, q', 0) - ID(q, -q', 0)) / 2`` (the velocity product
    is even in ``q'``, friction odd), and ``I = tau_ff - G - f(q')``.

    Args:
        table: the trajectory tabulated every control period (its ``tau_ff`` at r = 1).
        inverse_dynamics: the nominal model ``tau(q, qd, qdd, x)`` on (N, 4) arrays (N·m);
            None = no torque terms (zeros).

    Returns:
        (N, :data:`PATH_ROWS`, 4) float64, C-contiguous.
    """
    t = table.table
    out = np.zeros((table.n, PATH_ROWS, 4))
    out[:, P_Q] = t.q
    out[:, P_QD] = t.qd
    out[:, P_QDD] = t.qdd
    out[:, P_X] = t.x
    out[:, P_XD] = t.xd
    if inverse_dynamics is not None:
        zero = np.zeros_like(t.q)
        g = np.asarray(inverse_dynamics(t.q, zero, zero, t.x), dtype=np.float64)
        b = np.asarray(inverse_dynamics(t.q, zero, t.qd, t.x), dtype=np.float64) - g
        ahead = np.asarray(inverse_dynamics(t.q, t.qd, zero, t.x), dtype=np.float64)
        back = np.asarray(inverse_dynamics(t.q, -t.qd, zero, t.x), dtype=np.float64)
        out[:, P_G] = g
        out[:, P_B] = b
        out[:, P_I] = t.tau_ff - g - 0.5 * (ahead - back)
    return np.ascontiguousarray(out)


@kernel
def _friction(v: float, j: int, prm: FloatArray) -> float:
    """Joint ``j``'s friction at ``v`` rad/s (N·m): ``b v + F tanh(v / v_s)`` (equation (F1))."""
    value: float = prm[7 + j] * v + prm[11 + j] * math.tanh(v / prm[6])
    return value


@kernel
def _locate(path: FloatArray, p: float) -> tuple[int, float]:
    """Sample index ``k`` and weight ``w`` in [0, 1] of position ``p`` (samples), clamped."""
    last = path.shape[0] - 1
    if not p > 0.0:
        return 0, 0.0
    if p >= last:
        return max(last - 1, 0), 1.0 if last > 0 else 0.0
    k = int(p)  # p > 0: truncation is the floor
    return k, p - k


@kernel
def _linear(path: FloatArray, row: int, k: int, w: float, j: int) -> float:
    """Row ``row`` of the path between samples ``k`` and ``k + 1``, linearly, joint ``j``."""
    if w == 0.0 or path.shape[0] == 1:
        return path[k, row, j]  # type: ignore[no-any-return]
    return path[k, row, j] * (1.0 - w) + path[k + 1, row, j] * w  # type: ignore[no-any-return]


@kernel
def _hermite(path: FloatArray, row: int, rate: int, k: int, w: float, j: int, dt: float) -> float:
    """Row ``row`` between samples ``k`` and ``k + 1``, cubic Hermite with rates ``rate``."""
    if w == 0.0 or path.shape[0] == 1:
        return path[k, row, j]  # type: ignore[no-any-return]
    w2 = w * w
    w3 = w2 * w
    h00 = 2.0 * w3 - 3.0 * w2 + 1.0
    h10 = w3 - 2.0 * w2 + w
    h01 = -2.0 * w3 + 3.0 * w2
    h11 = w3 - w2
    a = path[k]
    b = path[k + 1]
    value: float = h00 * a[row, j] + h10 * dt * a[rate, j]
    value += h01 * b[row, j] + h11 * dt * b[rate, j]
    return value


@kernel
def scaled_setpoint(path: FloatArray, sc: FloatArray, prm: FloatArray, out: FloatArray) -> int:
    """The setpoint rows of the scaled path at the state ``sc``, in place.

    ``q`` and ``x`` at ``s`` (cubic Hermite between samples), ``qd = r q'(s)``, ``qd_ref =
    r q'(s + r L_v)``, ``tau_ff = G + r² I + rd B + f(r q')`` at ``s + r L_ff`` (equation
    (T1) of ``doc/motion.md``; ``L`` the lookaheads in samples).

    Args:
        path: (N, :data:`PATH_ROWS`, 4) samples of :func:`path_terms`.
        sc: the scaling state (:data:`SCALE_STATE_SIZE`).
        prm: the parameters (:data:`SCALE_PARAM_SIZE`).
        out: (5, 4) setpoint rows q, qd_ref, tau_ff, qd, x (the step's ``SETPOINT_ROWS``).

    Returns:
        0.
    """
    dt = prm[0]
    s = sc[0]
    r = sc[1]
    rd = sc[2]
    k, w = _locate(path, s)
    kv, wv = _locate(path, s + r * prm[5])
    kf, wf = _locate(path, s + r * prm[4])
    for j in range(4):
        out[0, j] = _hermite(path, P_Q, P_QD, k, w, j, dt)
        out[4, j] = _hermite(path, P_X, P_XD, k, w, j, dt)
        out[3, j] = r * _linear(path, P_QD, k, w, j)
        out[1, j] = r * _linear(path, P_QD, kv, wv, j)
        g = _linear(path, P_G, kf, wf, j)
        inertial = _linear(path, P_I, kf, wf, j)
        b = _linear(path, P_B, kf, wf, j)
        v = r * _linear(path, P_QD, kf, wf, j)
        out[2, j] = g + r * r * inertial + rd * b + _friction(v, j, prm)
    return 0


@kernel
def _admissible(path: FloatArray, sc: FloatArray, prm: FloatArray, r: float, s: float) -> None:
    """The interval of ``rd`` (1/s) that keeps every joint's model torque within the limit.

    Per joint ``|a + rd b| <= tau_max`` with ``a = G + r² I + f(r q')`` and ``b = B`` at
    time scale ``r`` and path position ``s`` (samples), where the torque feedforward is
    read (``s + r L_ff``); the interval always holds 0 (``rd = 0`` leaves the torque of the
    scaled path, which the planner kept within its margin). Written to ``sc[4:6]``.
    """
    lo = -prm[1]
    hi = prm[1]
    tau_max = prm[3]
    r = min(max(r, 0.0), 1.0)
    k, w = _locate(path, s + r * prm[4])
    for j in range(4):
        b = _linear(path, P_B, k, w, j)
        if abs(b) < 1e-9:
            continue
        a = (
            _linear(path, P_G, k, w, j)
            + r * r * _linear(path, P_I, k, w, j)
            + _friction(r * _linear(path, P_QD, k, w, j), j, prm)
        )
        first = (-tau_max - a) / b
        second = (tau_max - a) / b
        low = min(first, second)
        high = max(first, second)
        lo = max(lo, min(low, 0.0))
        hi = min(hi, max(high, 0.0))
    sc[4] = lo
    sc[5] = hi


@kernel
def advance(path: FloatArray, sc: FloatArray, prm: FloatArray, cycles: int) -> int:
    """Advance the scaling state by ``cycles`` control periods, in place.

    ``r`` moves toward its target with ``|rd|`` within the rate limit and the admissible
    interval of :func:`_admissible`, ``|d rd / dt|`` within the acceleration limit, and
    ``rd`` falling to 0 as ``r`` reaches the target (equation (T2) of ``doc/motion.md``:
    the rate from which braking at the acceleration limit ends there);
    ``s`` advances by the mean of ``r`` over the step times ``cycles``.

    Args:
        path: (N, :data:`PATH_ROWS`, 4) samples of :func:`path_terms`.
        sc: the scaling state (:data:`SCALE_STATE_SIZE`).
        prm: the parameters (:data:`SCALE_PARAM_SIZE`).
        cycles: periods since the last call (>= 1).

    Returns:
        :data:`ADVANCING`, :data:`AT_END` (``s`` at the last sample) or :data:`AT_REST`.
    """
    h = prm[0] * cycles
    r = sc[1]
    rd = sc[2]
    target = sc[3]
    e = target - r
    if e != 0.0 or rd != 0.0:
        # The torque bounds at the state this step heads for, predicted, then at the one
        # it reaches (so the bound holds there to third order in the step).
        _admissible(path, sc, prm, r + rd * h, sc[0] + r * cycles)
        jerk = prm[2]
        # The rate after this step from which braking at the acceleration limit ends at the
        # target exactly: 0.5 (rd + v) h + v^2 / (2 r''_max) = |e| (equation (T2)).
        sign = 1.0 if e > 0.0 else -1.0
        disc = 0.25 * h * h + 2.0 * (abs(e) - 0.5 * h * rd * sign) / jerk
        want = jerk * (math.sqrt(disc) - 0.5 * h) if disc > 0.0 else 0.0
        if want > prm[1]:
            want = prm[1]
        want *= sign
        want = min(max(want, sc[4]), sc[5])
        step = jerk * h
        new = rd + min(max(want - rd, -step), step)
        new = min(max(new, sc[4]), sc[5])
        r_new = r + 0.5 * (rd + new) * h
        _admissible(path, sc, prm, r_new, sc[0] + 0.5 * (r + r_new) * cycles)
        new = min(max(new, sc[4]), sc[5])
        r_new = r + 0.5 * (rd + new) * h
        if (target - r_new) * e <= 0.0 or (abs(rd) <= step and abs(e) <= 0.5 * step * h):
            r_new = target  # reached, crossed, or within one last step of rate <= step
            new = 0.0
        r_new = min(max(r_new, 0.0), 1.0)
        sc[1] = r_new
        sc[2] = new
        s_new = sc[0] + 0.5 * (r + r_new) * cycles
    else:
        s_new = sc[0] + r * cycles
    last = path.shape[0] - 1.0
    if s_new >= last:
        sc[0] = last
        return AT_END
    sc[0] = s_new
    if sc[1] == 0.0 and sc[2] == 0.0 and target == 0.0:
        return AT_REST
    return ADVANCING


@kernel
def predict(path: FloatArray, sc: FloatArray, prm: FloatArray, limit: int, out: FloatArray) -> int:
    """Run :func:`advance` on a copy of ``sc`` until rest or the path's end.

    Args:
        path: (N, :data:`PATH_ROWS`, 4) samples of :func:`path_terms`.
        sc: the scaling state to start from (not changed).
        prm: the parameters (:data:`SCALE_PARAM_SIZE`).
        limit: the most cycles to run.
        out: (2,) output: the cycles to rest, the nacelle's path length on the way (m).

    Returns:
        What the last :func:`advance` returned.
    """
    state = sc.copy()
    status = ADVANCING
    n = 0
    length = 0.0
    k, w = _locate(path, state[0])
    x0 = _hermite(path, P_X, P_XD, k, w, 0, prm[0])
    y0 = _hermite(path, P_X, P_XD, k, w, 1, prm[0])
    z0 = _hermite(path, P_X, P_XD, k, w, 2, prm[0])
    while n < limit:
        status = advance(path, state, prm, 1)
        n += 1
        k, w = _locate(path, state[0])
        x1 = _hermite(path, P_X, P_XD, k, w, 0, prm[0])
        y1 = _hermite(path, P_X, P_XD, k, w, 1, prm[0])
        z1 = _hermite(path, P_X, P_XD, k, w, 2, prm[0])
        length += math.sqrt((x1 - x0) ** 2 + (y1 - y0) ** 2 + (z1 - z0) ** 2)
        x0, y0, z0 = x1, y1, z1
        if status != ADVANCING:
            break
    out[0] = n
    out[1] = length
    return status


def predict_rest(
    path: FloatArray, s: float, r: float, rd: float, prm: FloatArray, limit: float = 60.0
) -> tuple[int, float]:
    """Cycles to rest and the nacelle's distance (m) of a ramp to 0 from ``(s, r, rd)``.

    Args:
        path: the path samples (:func:`path_terms`).
        s: path position (samples).
        r: time scale (dimensionless).
        rd: its rate (1/s).
        prm: the parameters (:func:`scale_params`).
        limit: the longest ramp considered (s).

    Returns:
        ``(cycles, distance)``; at the path's end first, the cycles to that end.
    """
    sc = np.array([s, r, rd, 0.0, 0.0, 0.0])
    out = np.zeros(2)
    predict(path, sc, prm, int(limit / prm[0]), out)
    return int(out[0]), float(out[1])
