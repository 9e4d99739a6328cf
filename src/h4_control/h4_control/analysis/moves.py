"""The moves of a recorded run and their figures of merit, beside the paper's (section 6).

:func:`analyze_moves` finds each run of MOVING (or STOPPING) samples and reports its duration,
tracking errors, peak speed and acceleration (desired and measured) and how it ended
(``done``, ``FAULT``, ``CUT``). The derivative fits and the outcomes: ``doc/analysis.md``.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.errors import AnalysisError
from h4_control.interfaces import DriveStatus, Mode
from h4_kinematics import paper

if TYPE_CHECKING:
    from h4_control.analysis.bag_series import EncoderSeries, StateSeries

__all__ = [
    "DESIRED_WINDOW",
    "MEASURED_WINDOW",
    "MODE_MOVING",
    "PAPER_RESULTS",
    "PAPER_TYPICAL_MOVE",
    "G",
    "Kinematics",
    "MoveMetrics",
    "PaperResults",
    "TypicalMove",
    "analyze_moves",
    "cycle_time",
    "follows_one_quintic",
    "local_poly_derivatives",
    "moving_intervals",
    "nacelle_kinematics",
]

G = paper.STANDARD_GRAVITY  # m/s^2, standard gravity
MODE_MOVING = 2  # ControllerState.MODE_MOVING
MODE_STOPPING = 5  # ControllerState.MODE_STOPPING: a stop ramps the move's time scale to 0
DESIRED_WINDOW = 0.005  # s, fit window for the desired pose
MEASURED_WINDOW = 0.021  # s, fit window for the measured pose
FIT_ORDER = 3  # degree of the local polynomial
_CHUNK = 20_000  # windows fitted at once


class TypicalMove(NamedTuple):
    """The paper's typical displacement (section 6)."""

    start: tuple[float, float, float, float]  # x, y, z (m), theta (rad)
    end: tuple[float, float, float, float]
    duration: float  # s


class PaperResults(NamedTuple):
    """The paper's measured figures for its typical move (Figures 15 and 16)."""

    max_position_error: float  # m
    max_theta_error: float  # rad
    peak_speed: float  # m/s
    peak_acceleration: float  # m/s^2


PAPER_TYPICAL_MOVE = TypicalMove(
    start=paper.TYPICAL_START, end=paper.TYPICAL_TARGET, duration=paper.TYPICAL_DURATION
)
PAPER_RESULTS = PaperResults(
    max_position_error=paper.MAX_POSITION_ERROR,
    max_theta_error=paper.MAX_THETA_ERROR,
    peak_speed=paper.PEAK_SPEED,
    peak_acceleration=paper.PEAK_ACCELERATION,
)
# How close a move must come to PAPER_TYPICAL_MOVE to be called "typical".
TYPICAL_POSITION_TOL = 0.002  # m
TYPICAL_ANGLE_TOL = math.radians(1.0)  # rad
TYPICAL_DURATION_TOL = 0.010  # s
DONE, FAULT, CUT = 'done', 'FAULT', 'CUT'  # MoveMetrics.outcome
QUINTIC_TOL = 1e-6  # relative spread of the path parameter and of T for one quintic
_DRIVE_FAULT_BITS = (
    DriveStatus.WATCHDOG,
    DriveStatus.OVERTRAVEL,
    DriveStatus.BAD_COMMAND,
    DriveStatus.OVERSPEED,
)


class MoveMetrics(NamedTuple):
    """Figures of merit of one move (SI units)."""

    index: int  # type: ignore[assignment]  # 1-based, in time order (shadows tuple.index)
    t_start: float  # s, first MOVING sample
    t_end: float  # s, first sample after the move (or last sample + one period)
    start: tuple[float, float, float, float]  # desired pose at the start (m, m, m, rad)
    end: tuple[float, float, float, float]  # desired pose at the end
    max_position_error: float  # m, max |x - x_desired| over x, y, z
    max_theta_error: float  # rad, max |theta - theta_desired|
    max_joint_error: float  # rad, max over joints of |q - q_desired|
    peak_speed_desired: float | None  # m/s, nacelle point; None unless the move is done
    peak_speed_measured: float | None  # m/s
    peak_acceleration_desired: float | None  # m/s^2
    peak_acceleration_measured: float | None  # m/s^2
    typical: bool  # whether it is the paper's typical move (and done)
    outcome: str = DONE  # DONE, FAULT or CUT
    reason: str = ''  # why a FAULT or CUT move ended, a sentence; '' when done

    @property
    def duration(self) -> float:
        """Duration of the move (s)."""
        return self.t_end - self.t_start

    @property
    def done(self) -> bool:
        """Whether the move reached its end as planned (its peaks are figures of it)."""
        return self.outcome == DONE

    @property
    def peak_acceleration_desired_g(self) -> float | None:
        """Peak desired acceleration in units of g (None unless done)."""
        a = self.peak_acceleration_desired
        return None if a is None else a / G

    @property
    def peak_acceleration_measured_g(self) -> float | None:
        """Peak measured acceleration in units of g (None unless done)."""
        a = self.peak_acceleration_measured
        return None if a is None else a / G


class Kinematics(NamedTuple):
    """Nacelle-point speed and acceleration magnitudes, sample by sample."""

    speed_desired: np.ndarray  # (N,) m/s
    speed_measured: np.ndarray  # (N,) m/s
    acceleration_desired: np.ndarray  # (N,) m/s^2
    acceleration_measured: np.ndarray  # (N,) m/s^2


def moving_intervals(mode: np.ndarray) -> list[tuple[int, int]]:
    """Return the index ranges ``[i0, i1)`` of the maximal runs of MOVING (or STOPPING) samples.

    A move that is stopped goes on through STOPPING to its rest point: one run.

    >>> moving_intervals(np.array([1, 2, 2, 3, 2, 2, 5, 5, 3]))
    [(1, 3), (4, 8)]
    """
    m = np.asarray(mode)
    moving = np.concatenate(([False], (m == MODE_MOVING) | (m == MODE_STOPPING), [False]))
    edges = np.flatnonzero(np.diff(moving.astype(np.int8)))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def cycle_time(state: StateSeries) -> np.ndarray:
    """Return the samples' times on the trajectory's clock (s, same origin as ``t``).

    ``t[0] + (trajectory_cycle - lag - cycle[0]) * period``, the period being the median
    stamp interval per cycle and ``lag`` the median of ``trajectory_cycle - cycle`` (so that
    the clock keeps the stamps' origin): the robot's time, at which the controller read its
    trajectory (on the realtime clock it waits while the drive stalls, and a move is one
    quintic on it). A bag without ``trajectory_cycle``, or with one that goes back, uses
    ``cycle``. Falls back to the stamps ``t`` when the cycle counter does not increase
    strictly.
    """
    t = np.asarray(state.t, dtype=np.float64)
    cycle = np.asarray(state.cycle, dtype=np.int64)
    if t.size < 2:
        return t
    dc = np.diff(cycle)
    if np.any(dc <= 0):
        return t
    period = float(np.median(np.diff(t) / dc))
    if not period > 0.0:
        return t
    clock = cycle
    if state.trajectory_cycle is not None and state.trajectory_cycle.size == t.size:
        robot = np.asarray(state.trajectory_cycle, dtype=np.int64)
        if robot.any() and not np.any(np.diff(robot) < 0):  # all zeros: a writer left it out
            clock = robot - int(np.median(robot - cycle))
    uniform: np.ndarray = t[0] + (clock - cycle[0]) * period
    return uniform


SAMPLE_GAP_MAX = 20
"""The longest run of states (cycles) with a repeated ``q`` that is taken for missing samples:
the controller's stale limit. A longer run is a robot that stands still."""


def measured_cycles(state: StateSeries) -> np.ndarray:
    """Which states carry a new measurement: (N,) bool.

    False where ``q`` repeats the state's before it, in runs of at most
    :data:`SAMPLE_GAP_MAX` states: the controller took no new sample in those cycles and
    reports the last one. Tracking errors are maxima over the others, as the controller's own
    ``tracking_error_max``: a repeated ``q`` set against a setpoint that moved on reads the
    setpoint's travel (2.7 mm a cycle at 2.7 m/s) as an error of the robot. A longer run is a
    robot that stands still (at rest, or held by its brakes while the setpoint goes on), and its
    errors count.
    """
    n = len(state.q)
    fresh = np.ones(n, dtype=bool)
    if n < 2:
        return fresh
    repeat = np.zeros(n, dtype=bool)
    repeat[1:] = np.all(state.q[1:] == state.q[:-1], axis=1)
    edges = np.diff(np.concatenate(([0], repeat.view(np.int8), [0])))
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1), strict=True):
        if b - a <= SAMPLE_GAP_MAX:
            fresh[a:b] = False
    return fresh


def _pose(row: np.ndarray) -> tuple[float, float, float, float]:
    """One (4,) pose row as a tuple of floats (m, m, m, rad)."""
    return (float(row[0]), float(row[1]), float(row[2]), float(row[3]))


def _window_samples(t: np.ndarray, window: float) -> int:
    """Odd number of samples spanning ``window`` s at the median sample interval."""
    dt = float(np.median(np.diff(t)))
    n = round(window / dt) if dt > 0 else FIT_ORDER + 2
    n = max(n, FIT_ORDER + 2)
    return n if n % 2 == 1 else n + 1


def local_poly_derivatives(
    t: np.ndarray, y: np.ndarray, window: float, order: int = FIT_ORDER
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smooth ``y(t)`` and differentiate it twice with local least-squares polynomials.

    Savitzky-Golay on an uneven grid: for each sample i the polynomial of degree ``order``
    fitted to the ``n`` samples of a window centred on it (``n`` odd, about ``window`` s)
    gives y, dy/dt and d2y/dt2 at t_i; the first and last ``n // 2`` samples use the first
    and last full window. Series shorter than a window are fitted as one window.

    Args:
        t: (N,) sample times (s), increasing.
        y: (N,) or (N, k) samples (any unit u).
        window: fit window (s).
        order: polynomial degree (>= 2).

    Returns:
        ``(y_fit, dy, ddy)``, each shaped like ``y`` (u, u/s, u/s^2).

    Raises:
        AnalysisError: fewer than ``order + 1`` samples, or times not increasing.

    >>> t = np.linspace(0.0, 1.0, 101)
    >>> _, dy, ddy = local_poly_derivatives(t, t**3, window=0.05)
    >>> bool(np.allclose(dy, 3 * t**2) and np.allclose(ddy, 6 * t))
    True
    """
    t = np.asarray(t, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    flat = y.ndim == 1
    Y = y[:, None] if flat else y
    N = t.size
    if order < 2 or order + 1 > N:
        msg = f'need at least {order + 1} samples to differentiate, got {N}'
        raise AnalysisError(msg)
    if np.any(np.diff(t) <= 0):
        msg = 'sample times must increase strictly to differentiate'
        raise AnalysisError(msg)
    n = min(_window_samples(t, window), N if N % 2 == 1 else N - 1)
    h = n // 2
    if N - 2 * h <= 0 or n < order + 1:
        n, h = N, N // 2
    starts = np.arange(N - n + 1)  # window w covers samples starts[w] .. starts[w] + n - 1
    centre = starts + h  # the sample each window is centred on
    scale = np.maximum(t[starts + n - 1] - t[starts], 1e-12) / 2.0  # (W,) s
    coeffs = np.empty((starts.size, order + 1, Y.shape[1]))  # polynomial in tau about t[centre]
    for c0 in range(0, starts.size, _CHUNK):  # bounded memory for long recordings
        w = slice(c0, c0 + _CHUNK)
        idx = starts[w, None] + np.arange(n)[None, :]  # (W, n)
        tau = (t[idx] - t[centre[w]][:, None]) / scale[w, None]  # (W, n), in [-1, 1]
        V = tau[:, :, None] ** np.arange(order + 1)  # (W, n, p+1)
        Vt = np.swapaxes(V, 1, 2)
        coeffs[w] = np.linalg.solve(Vt @ V, Vt @ Y[idx])

    # Which window each sample uses, and where it sits in it (tau).
    w_of = np.clip(np.arange(N) - h, 0, starts[-1])
    tau_i = (t - t[centre[w_of]]) / scale[w_of]
    powers = np.arange(order + 1)
    c = coeffs[w_of]  # (N, p+1, k)
    basis0 = tau_i[:, None] ** powers
    basis1 = np.where(powers >= 1, powers * tau_i[:, None] ** np.maximum(powers - 1, 0), 0.0)
    basis2 = np.where(
        powers >= 2, powers * (powers - 1) * tau_i[:, None] ** np.maximum(powers - 2, 0), 0.0
    )
    s = scale[w_of][:, None]
    y_fit = np.einsum('np,npk->nk', basis0, c)
    dy = np.einsum('np,npk->nk', basis1, c) / s
    ddy = np.einsum('np,npk->nk', basis2, c) / s**2
    if flat:
        return y_fit[:, 0], dy[:, 0], ddy[:, 0]
    return y_fit, dy, ddy


def nacelle_kinematics(
    state: StateSeries,
    *,
    desired_window: float = DESIRED_WINDOW,
    measured_window: float = MEASURED_WINDOW,
) -> Kinematics:
    """Speed and acceleration magnitudes of the nacelle point D (x, y, z), every sample.

    Args:
        state: the ControllerState series.
        desired_window: fit window for the desired pose (s).
        measured_window: fit window for the measured pose (s).

    Returns:
        |v| (m/s) and |a| (m/s^2), desired and measured.
    """
    tc = cycle_time(state)
    # Samples of one time (the trajectory waited for the drive) are fitted once, by the
    # newest of them, whose derivatives each of them shows.
    newest = np.flatnonzero(np.append(np.diff(tc) > 0, True))
    of = np.searchsorted(newest, np.arange(tc.size))
    t_fit = tc[newest]
    _, vd, ad = local_poly_derivatives(t_fit, state.x_desired[newest, :3], desired_window)
    _, vm, am = local_poly_derivatives(t_fit, state.x[newest, :3], measured_window)
    norm = np.linalg.norm
    return Kinematics(
        norm(vd, axis=1)[of], norm(vm, axis=1)[of], norm(ad, axis=1)[of], norm(am, axis=1)[of]
    )


def _is_typical(start: np.ndarray, end: np.ndarray, duration: float) -> bool:
    ref = PAPER_TYPICAL_MOVE
    ok_pos = (
        np.abs(start[:3] - ref.start[:3]).max() <= TYPICAL_POSITION_TOL
        and np.abs(end[:3] - ref.end[:3]).max() <= TYPICAL_POSITION_TOL
    )
    ok_ang = (
        abs(start[3] - ref.start[3]) <= TYPICAL_ANGLE_TOL
        and abs(end[3] - ref.end[3]) <= TYPICAL_ANGLE_TOL
    )
    return bool(ok_pos and ok_ang and abs(duration - ref.duration) <= TYPICAL_DURATION_TOL)


def _quintic_inverse(s: np.ndarray) -> np.ndarray:
    """Invert the quintic: the tau in [0, 1] where ``10 tau^3 - 15 tau^4 + 6 tau^5 = s``."""
    grid = np.linspace(0.0, 1.0, 4097)
    tau = np.interp(s, 10 * grid**3 - 15 * grid**4 + 6 * grid**5, grid)
    for _ in range(3):  # Newton: the quintic is monotonic, its slope > 0 inside (0, 1)
        value = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
        slope = np.maximum(30 * tau**2 - 60 * tau**3 + 30 * tau**4, 1e-12)
        tau = np.clip(tau - (value - s) / slope, 0.0, 1.0)
    inverse: np.ndarray = tau
    return inverse


def follows_one_quintic(k: np.ndarray, path: np.ndarray, tol: float = QUINTIC_TOL) -> bool:
    """Whether ``path`` is one rest-to-rest quintic from its first row to its last.

    A planned move is ``p(t) = p0 + s(tau) (p1 - p0)``, ``s`` the 10-15-6 quintic and
    ``tau = t / T`` (joint space: p = q; Cartesian: p = x); a speed override or a pause
    changes its time law on the same path. Each row gives ``s`` per moving coordinate (all
    equal on the straight path), then ``T = t / tau(s)``, the same for every row of one
    quintic.

    Args:
        k: (N,) sample times from the move's first sample (cycles, or any unit of time).
        path: (N, 4) desired positions, the row after the move last (its target).
        tol: largest relative spread of ``s`` over the coordinates and of ``T`` over rows.

    Returns:
        True when it is one quintic, or when too little of it moved to tell.

    >>> tau = np.arange(151) / 150
    >>> line = np.outer(10 * tau**3 - 15 * tau**4 + 6 * tau**5, [0.025, 0.075, -0.2, 0.35])
    >>> follows_one_quintic(np.arange(151.0), line)
    True
    >>> braked = line.copy(); braked[100:] = line[100] + 0.5 * (line[100:] - line[100])
    >>> follows_one_quintic(np.arange(151.0), braked)
    False
    """
    delta = path[-1] - path[0]
    scale = np.abs(delta).max()
    moving = np.abs(delta) > 1e-3 * scale if scale > 0.0 else np.zeros(4, dtype=bool)
    if not moving.any():
        return True
    s_all = (path[:, moving] - path[0, moving]) / delta[moving]
    s = s_all.mean(axis=1)
    if np.abs(s_all - s[:, None]).max() > tol:
        return False  # off the straight path
    inner = (s > 0.05) & (s < 0.95)
    if np.count_nonzero(inner) < 3:
        return True
    T = np.asarray(k, dtype=np.float64)[inner] / np.maximum(_quintic_inverse(s[inner]), 1e-12)
    return bool((T.max() - T.min()) <= tol * np.median(T))


def _fault_reason(
    state: StateSeries, i_fault: int, t_move: float, encoders: EncoderSeries | None
) -> str:
    """What the bag shows of why the controller went to FAULT at sample ``i_fault``."""
    t_fault = float(state.t[i_fault])
    at = f'{(t_fault - t_move) * 1e3:.0f} ms into the move'
    found = []
    if encoders is not None and encoders.t.size:
        near = (encoders.t >= t_fault - 0.005) & (encoders.t <= t_fault + 0.0005)
        bits = (
            int(np.bitwise_or.reduce(encoders.status[near].astype(np.int64))) if near.any() else 0
        )
        names = [b.name or '?' for b in _DRIVE_FAULT_BITS if bits & b]
        if names:
            found.append(f'drive fault {", ".join(names)} in the encoder status')
        before = encoders.t[encoders.t <= t_fault]
        period = float(np.median(np.diff(encoders.t))) if encoders.t.size > 1 else 0.0
        if before.size and period > 0.0 and t_fault - before[-1] > 5 * period:
            found.append(
                f'no encoder sample for {(t_fault - before[-1]) * 1e3:.0f} ms before it'
                ' (stale samples)'
            )
        elif before.size == 0:
            found.append('no encoder sample before it')
    last = max(i_fault - 1, 0)
    err = np.abs(state.q[last] - state.q_desired[last])
    joint = int(np.argmax(err))
    follow = f'following error {float(err[joint]):.3f} rad on joint {joint + 1} just before it'
    if not found:
        return f'cause not in the bag (the controller logs it), {at}; {follow}'
    return f'{"; ".join(found)}, {at}; {follow}'


def _outcome(
    state: StateSeries,
    tc: np.ndarray,
    i0: int,
    i1: int,
    encoders: EncoderSeries | None,
) -> tuple[str, str]:
    """How the move of samples ``[i0, i1)`` ended: (DONE, FAULT or CUT, the reason)."""
    t_move = float(state.t[i0])
    if i1 >= state.t.size:
        return CUT, 'the recording ends during the move'
    after = int(state.mode[i1])
    if after == Mode.FAULT:
        return FAULT, _fault_reason(state, i1, t_move, encoders)
    stopping = np.flatnonzero(state.mode[i0:i1] == MODE_STOPPING)
    if stopping.size:
        at = (float(state.t[i0 + stopping[0]]) - t_move) * 1e3
        return CUT, f'stopped on its path {at:.0f} ms into the move (a stop order)'
    if after != Mode.HOLDING:
        name = Mode(after).name if after in Mode._value2member_map_ else str(after)
        at = (float(state.t[i1]) - t_move) * 1e3
        return CUT, f'mode {name} {at:.0f} ms into the move (disabled before its end)'
    k = tc[i0 : i1 + 1] - tc[i0]
    joint = follows_one_quintic(k, state.q_desired[i0 : i1 + 1])
    cartesian = follows_one_quintic(k, state.x_desired[i0 : i1 + 1])
    if not (joint or cartesian):
        return CUT, (
            'the desired path was not one quintic in time (a speed override, a pause, or a'
            " program's blended path: its cycles and legs are in the program table)"
        )
    return DONE, ''


def analyze_moves(
    state: StateSeries,
    kinematics: Kinematics | None = None,
    encoders: EncoderSeries | None = None,
) -> list[MoveMetrics]:
    """Segment the MOVING intervals of ``state``, measure each move and say how it ended.

    Args:
        state: the ControllerState series (at least ``FIT_ORDER + 1`` samples if it moves).
        kinematics: precomputed :func:`nacelle_kinematics` of ``state`` (computed if None).
        encoders: the EncoderCounts series, for the causes of a FAULT (drive fault bits,
            sample gaps); None = from the state alone.

    Returns:
        One :class:`MoveMetrics` per move, in time order (empty if the robot never moved);
        the peaks of a move that is not done are None.
    """
    intervals = moving_intervals(state.mode)
    if not intervals:
        return []
    kin = kinematics if kinematics is not None else nacelle_kinematics(state)
    t = state.t
    tc = cycle_time(state)
    period = float(np.median(np.diff(tc))) if t.size > 1 else 0.0
    fresh = measured_cycles(state)
    pos_err = np.where(fresh, np.linalg.norm(state.x[:, :3] - state.x_desired[:, :3], axis=1), 0.0)
    theta_err = np.where(fresh, np.abs(state.x[:, 3] - state.x_desired[:, 3]), 0.0)
    joint_err = np.where(fresh, np.abs(state.q - state.q_desired).max(axis=1), 0.0)
    moves = []
    for k, (i0, i1) in enumerate(intervals, start=1):
        sl = slice(i0, i1)
        t_end = float(t[i1]) if i1 < t.size else float(t[i1 - 1]) + period
        start = state.x_desired[i0]
        end = state.x_desired[i1] if i1 < t.size else state.x_desired[i1 - 1]
        # The planned duration is on the trajectory's clock (a stall of the drive paused it).
        tc_end = float(tc[i1]) if i1 < t.size else float(tc[i1 - 1]) + period
        duration = tc_end - float(tc[i0])
        outcome, reason = _outcome(state, tc, i0, i1, encoders)
        done = outcome == DONE
        moves.append(
            MoveMetrics(
                index=k,
                t_start=float(t[i0]),
                t_end=t_end,
                start=_pose(start),
                end=_pose(end),
                max_position_error=float(pos_err[sl].max()),
                max_theta_error=float(theta_err[sl].max()),
                max_joint_error=float(joint_err[sl].max()),
                peak_speed_desired=float(kin.speed_desired[sl].max()) if done else None,
                peak_speed_measured=float(kin.speed_measured[sl].max()) if done else None,
                peak_acceleration_desired=(
                    float(kin.acceleration_desired[sl].max()) if done else None
                ),
                peak_acceleration_measured=(
                    float(kin.acceleration_measured[sl].max()) if done else None
                ),
                typical=done and _is_typical(start, end, duration),
                outcome=outcome,
                reason=reason,
            )
        )
    return moves
