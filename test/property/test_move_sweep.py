"""Bad-input sweep of Move requests against the offline closed loop (controller + drive model).

Hypothesis generates requests of every kind: NaN, infinite, huge and tiny values, negative,
tiny and huge durations, every ``space`` value including invalid ones, targets inside, outside
and on the edge of the workspace cube and theta range, and near-singular poses (scaled
condition number far above the limit). Each one is given to a controller enabled at rest
(or, sometimes, still disabled) through :func:`h4_control.simulation.simulate`, and:

* either it is accepted with a message, and the move runs to its end within the limits: no
  FAULT, joints inside their over-travel ranges, joint speeds below the motors' peak speed,
  commands within the voltage limit (so torques within the peak torque), the nacelle inside
  the cube, and the setpoint ends on the target;
* or it is refused with a reason (a non-empty message that is not an internal error), and
  nothing moves afterwards: the mode never becomes MOVING and the joints stay where they
  were.

A request that raises, or an accepted move that exceeds a limit, fails the test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from h4_control.control.planner import MAX_DURATION
from h4_control.model.robot_params import load_robot
from h4_control.simulation import CONFIG, enable, move, simulate
from h4_kinematics import H4KinematicsError

ROBOT = load_robot(CONFIG)
KIN = ROBOT.kin
G = KIN.geometry
MOTORS = ROBOT.motors
H = float(G.cube_half_size)
CENTER = np.asarray(G.center, dtype=float)
THETA = float(G.theta_limit)
JOINT_LIMITS = np.array(MOTORS.joint_limits, dtype=float)  # (4, 2) rad

DT = 1e-3  # control period of the shipped controller (s)
T_ENABLE = 0.002  # s
T_ORDER = 0.010  # s, the move request (enable taken, IDLE by then)
K_ORDER = round(T_ORDER / DT)
AFTER_REFUSAL = 0.060  # s simulated after a refused request
SETTLE = 0.040  # s simulated after the end of an accepted move
LONGEST_SHORT_MOVE = 0.4  # s: explicit durations the sweep lets run (keeps it fast)

START_POSE = (0.0, 0.0, -0.3, 0.0)  # the drive model's default start (m, m, m, rad)
START_Q = KIN.inverse(START_POSE)

STILL = 1e-4  # rad: a joint that moved less than this after a refusal has not moved
JOINT_TOLERANCE = 2e-3  # rad beyond a joint range (tracking error of the loop)
THETA_TOLERANCE = math.radians(0.2)  # rad beyond the theta range: the loop's tracking goal
CUBE_TOLERANCE = 2e-3  # m beyond the cube (tracking error of the loop)

SPECIAL = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300, -1e-300, 5e-324, 0.0]


def _near_singular_poses() -> np.ndarray:
    """Poses around the cube whose scaled condition number is above 50 (m, m, m, rad)."""
    u = np.linspace(-1.6, 1.6, 9)
    t = np.linspace(-1.2, 1.2, 5) * THETA
    X = np.array(
        [[*(CENTER + H * np.array([a, b, c])), th] for a in u for b in u for c in u for th in t]
    )
    cond = KIN.condition_batch(X)
    return X[np.isfinite(cond) & (cond > 50.0)]


NEAR_SINGULAR = _near_singular_poses()


# --------------------------------------------------------------------------- strategies
def weighted(*choices: tuple[int, st.SearchStrategy]) -> st.SearchStrategy:
    """One of ``choices`` (weight, strategy), drawn in proportion to the weights."""
    table = [strategy for weight, strategy in choices for _ in range(weight)]
    return st.integers(0, len(table) - 1).flatmap(lambda i: table[i])


KINDS = weighted(
    (3, st.just('near')),  # a short move from the start: quick to simulate, usually accepted
    (2, st.just('inside')),
    (2, st.just('edge')),
    (1, st.just('outside')),
    (1, st.just('singular')),
    (2, st.just('malformed')),
)
"""Kinds of target, in proportion."""


def _value(scale: float) -> st.SearchStrategy[float]:
    """A coordinate: mostly ordinary numbers in ``[-scale, scale]``, sometimes special."""
    return st.one_of(
        st.floats(-scale, scale, allow_nan=False),
        st.sampled_from(SPECIAL),
        st.floats(allow_nan=True, allow_infinity=True),
    )


@st.composite
def cartesian_targets(draw: st.DrawFn) -> tuple[float, ...]:
    """x, y, z (m), theta (rad): inside, outside, on the edge, near-singular, or malformed."""
    kind = draw(KINDS)
    if kind == 'singular':
        return tuple(float(v) for v in NEAR_SINGULAR[draw(st.integers(0, len(NEAR_SINGULAR) - 1))])
    if kind == 'malformed':
        scales = (H, H, H, THETA)
        base = [*CENTER, 0.0]
        out = [base[i] + draw(st.floats(-1.0, 1.0)) * scales[i] for i in range(4)]
        for i in draw(st.lists(st.integers(0, 3), min_size=1, max_size=4, unique=True)):
            out[i] = draw(_value(1.0))
        return tuple(out)
    if kind == 'near':  # a short move from the start: quick to simulate, usually accepted
        d = draw(st.lists(st.floats(-0.03, 0.03), min_size=4, max_size=4))
        return tuple(float(START_POSE[i] + d[i]) for i in range(4))
    span = {'inside': 1.0, 'outside': 1.5}.get(kind, 1.0)
    u = np.array(draw(st.lists(st.floats(-span, span), min_size=4, max_size=4)))
    if kind == 'edge':  # one or more coordinates on a face, or just beyond / inside it
        for i in draw(st.lists(st.integers(0, 3), min_size=1, max_size=4, unique=True)):
            eps = draw(st.sampled_from([0.0, 1e-12, -1e-12, 1e-9, -1e-9, 1e-6, -1e-6, 1e-3]))
            u[i] = draw(st.sampled_from([-1.0, 1.0])) * (1.0 + eps)
    return (*(CENTER + H * u[:3]), float(THETA * u[3]))


@st.composite
def joint_targets(draw: st.DrawFn) -> tuple[float, ...]:
    """q1..q4 (rad): near the start, inside or beyond the ranges, near-singular, malformed."""
    kind = draw(KINDS).replace('inside', 'range').replace('outside', 'beyond')
    lo, hi = JOINT_LIMITS[:, 0], JOINT_LIMITS[:, 1]
    if kind == 'near':
        d = np.array(draw(st.lists(st.floats(-0.1, 0.1), min_size=4, max_size=4)))
        return tuple(float(v) for v in START_Q + d)
    if kind == 'singular':
        x = NEAR_SINGULAR[draw(st.integers(0, len(NEAR_SINGULAR) - 1))]
        try:
            return tuple(float(v) for v in KIN.inverse(x))
        except H4KinematicsError:  # an unreachable pose: its coordinates as they come
            return tuple(float(v) for v in x)
    if kind == 'malformed':
        q = [float(v) for v in START_Q]
        for i in draw(st.lists(st.integers(0, 3), min_size=1, max_size=4, unique=True)):
            q[i] = draw(_value(3.0))
        return tuple(q)
    s = np.array(draw(st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4)))
    if kind == 'beyond':
        s = s * 1.6 - 0.3
    elif kind == 'edge':
        s = np.round(s)
    return tuple(float(v) for v in lo + s * (hi - lo))


durations = weighted(
    (4, st.just(0.0)),  # the fastest within the limits
    (4, st.floats(0.02, LONGEST_SHORT_MOVE)),  # ordinary
    (1, st.floats(1e-300, 1e-3)),  # tiny: too fast
    (1, st.floats(-1e300, -1e-300)),  # negative
    (1, st.sampled_from([math.nan, math.inf, -math.inf, 5e-324, -0.0])),
    (1, st.floats(MAX_DURATION * (1.0 + 1e-12), 1e300)),  # huge: longer than any move
)

spaces = weighted(
    (8, st.sampled_from([0, 1])),  # Move.SPACE_CARTESIAN, Move.SPACE_JOINT
    (1, st.integers(2, 255)),  # the rest of the uint8 on the wire
    (1, st.integers(-(2**31), -1) | st.integers(256, 2**31)),  # off the wire; the core takes ints
)


@st.composite
def move_requests(draw: st.DrawFn) -> tuple[tuple[float, ...], int, float]:
    """A Move request: (target (m, rad), space, duration (s))."""
    space = draw(spaces)
    target = draw(joint_targets() if space == 1 else cartesian_targets())
    return target, space, draw(durations)


# --------------------------------------------------------------------------- the check
def run_request(
    target: tuple[float, ...], space: int, duration: float, enabled: bool = True
) -> None:
    """Give one request to the closed loop and check its outcome (see the module docstring)."""
    orders = ([enable(T_ENABLE)] if enabled else []) + [move(T_ORDER, target, space, duration)]
    first = simulate(orders, T_ORDER + AFTER_REFUSAL)
    reply = first.replies[-1]
    assert reply.kind == 'move'
    assert reply.message.strip(), f'empty message for {target}, space {space}, {duration} s'
    if not reply.accepted:
        check_refusal(first, reply.message)
        return
    assert enabled, f'a move accepted while disabled: {reply.message}'
    assert 0.0 < reply.duration <= LONGEST_SHORT_MOVE + 1.0, reply
    run = simulate(orders, T_ORDER + reply.duration + SETTLE)
    assert run.replies == first.replies  # deterministic: the same plan
    check_executed(run, target, space, reply.message)


def check_refusal(run, message: str) -> None:
    """A refusal has a reason, and nothing moves after it."""
    assert 'internal error' not in message, message
    after = slice(K_ORDER, None)
    assert not np.any(run.mode[after] == 2), f'MOVING after the refusal {message!r}'  # MOVING
    assert not np.any(run.mode == 4), f'FAULT after the refusal {message!r}: {run.faults}'
    drift = np.max(np.abs(run.q_true[after] - run.q_true[K_ORDER]))
    assert drift < STILL, f'the joints moved {drift:.3g} rad after the refusal {message!r}'


def check_executed(run, target: tuple[float, ...], space: int, message: str) -> None:
    """An accepted move runs to its end within every limit and ends on its target."""
    assert run.faults == (), (message, run.faults)
    assert not np.any(run.mode == 4), message  # FAULT
    assert run.mode[-1] == 3, (message, run.mode[-1])  # HOLDING at the end
    q = run.q_true
    assert np.all(np.isfinite(q)), message
    over = np.maximum(JOINT_LIMITS[:, 0] - q, q - JOINT_LIMITS[:, 1]).max()
    assert over <= JOINT_TOLERANCE, f'a joint {over:.4f} rad beyond its range: {message}'
    speed = np.abs(np.diff(q, axis=0)).max() / DT
    assert speed <= MOTORS.peak_speed, f'joint speed {speed:.2f} rad/s: {message}'
    volts = np.abs(run.voltage).max()
    assert volts <= MOTORS.voltage_limit + 1e-12, f'{volts:.3f} V: {message}'
    torque = MOTORS.amplifier_gain * volts
    assert torque <= MOTORS.peak_torque + 1e-9, f'{torque:.2f} N m: {message}'
    x = run.x_true
    outside = (np.abs(x[:, :3] - CENTER) - H).max()
    assert outside <= CUBE_TOLERANCE, f'the nacelle {outside * 1e3:.2f} mm outside the cube'
    assert (np.abs(x[:, 3]) - THETA).max() <= THETA_TOLERANCE, message
    if space == 0:
        np.testing.assert_allclose(run.x_desired[-1], target, atol=1e-9, err_msg=message)
    else:
        np.testing.assert_allclose(run.q_desired[-1], target, atol=1e-9, err_msg=message)


# --------------------------------------------------------------------------- the tests
@settings(
    max_examples=60,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
@given(move_requests())
@example(((0.15, 0.0, -0.55, math.pi / 4), 0, 0.0))  # fastest, to the cube and theta edge
@example(((0.0, 0.0, -0.35, 0.0), 0, 1e6))  # a huge duration, once tabulated
@example(((0.0, 0.0, -0.35, 0.0), 0, 1e-300))  # a tiny one
@example(((0.0, 0.0, -0.35, 0.0), 0, 0.0))  # the fastest
@example(((0.0, 0.0, -0.35, 0.0), 1, 0.0))  # a pose given as joints
@example((tuple(float(v) for v in NEAR_SINGULAR[0]), 0, 0.0))
def test_each_request_is_executed_within_the_limits_or_refused(request_):
    target, space, duration = request_
    run_request(target, space, duration)


@settings(
    max_examples=15,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(move_requests())
def test_a_disabled_controller_refuses_everything(request_):
    target, space, duration = request_
    run = simulate([move(T_ORDER, target, space, duration)], T_ORDER + AFTER_REFUSAL)
    reply = run.replies[-1]
    assert not reply.accepted
    assert reply.message.startswith('disabled'), reply.message
    check_refusal(run, reply.message)


@pytest.mark.parametrize('space', [0, 1, 2, 255, -1, 256])
def test_every_space_value(space):
    """0 and 1 are the spaces; every other value is refused, naming the valid ones."""
    target = START_POSE if space != 1 else tuple(float(v) for v in START_Q + 0.05)
    run = simulate([enable(T_ENABLE), move(T_ORDER, target, space, 0.0)], T_ORDER + 0.3)
    reply = run.replies[-1]
    if space in (0, 1):
        assert reply.accepted, reply.message
    else:
        assert not reply.accepted
        assert 'unknown space' in reply.message, reply.message
        assert 'CARTESIAN' in reply.message
        assert 'JOINT' in reply.message
        check_refusal(run, reply.message)


@pytest.mark.parametrize(
    ('duration', 'words'),
    [
        (math.nan, 'not finite'),
        (math.inf, 'not finite'),
        (-1.0, 'negative'),
        (MAX_DURATION * 2, 'longest move'),
        (1e300, 'longest move'),
        (1e-300, 'minimum feasible duration'),
    ],
)
def test_durations_refused_with_their_reason(duration, words):
    run = simulate(
        [enable(T_ENABLE), move(T_ORDER, (0.0, 0.0, -0.35, 0.0), 0, duration)],
        T_ORDER + AFTER_REFUSAL,
    )
    reply = run.replies[-1]
    assert not reply.accepted
    assert words in reply.message, reply.message
    check_refusal(run, reply.message)
