"""Faults injected into the live graph, on the realtime clock with the shipped config.

Each test kills, stops or floods a real process of a running graph (drive, controller,
recorder) and checks the outcome from the messages the graph published: what reacted, how,
and how long it took, measured from the messages' own stamps (never from this process's
sleeps). Every reaction time is printed (``pytest -s`` or ``-rA`` shows it). A bound is
asserted only where the config states one, with the allowance each test names for a
process that the machine did not schedule in time: a 2-core virtual machine shared with
other work holds a CPU for several milliseconds now and then, and for tens of milliseconds
under disk load. When the graph faults before anything was injected, the test fails, unless
the machine's own stall explains that fault (:mod:`machine`): then it is skipped, with the
stall and the fault in its reason (``pytest -rs`` lists them).

The last test checks the domain isolation of the graph tests themselves: a domain with
someone else's nodes on it is passed over.
"""

from __future__ import annotations

import itertools
import math
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from drive_clock import first_past, ns, since_arrival_ns
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_srvs.srv import SetBool
from test_bags import GRAPH_TOPICS, assert_interoperable, stop_recorder

from h4_bringup.processes import DOMAIN_RANGE, NodeProcess, executable, ros_environment
from h4_control.analysis.bag_series import read_bag
from h4_control.analysis.loss import message_loss
from h4_control.ros.nodes.drive import max_step_ns
from h4_interfaces.msg import ControllerState, DriveCommand, EncoderCounts, LoopStats
from h4_interfaces.srv import GetState, Move
from harness import GraphError, allocate_quiet_domain, domain_occupants

pytestmark = pytest.mark.graph

CONFIG = Path(__file__).resolve().parents[2] / 'config'


def _params(name: str) -> dict:
    with (CONFIG / f'{name}.yaml').open() as f:
        return yaml.safe_load(f)[f'/h4/{name}']['ros__parameters']


CONTROLLER = _params('controller')
DRIVE = _params('drive')
with (CONFIG / 'h4.yaml').open() as _f:
    ROBOT = yaml.safe_load(_f)
PERIOD_NS = round(1e9 / CONTROLLER['rate'])  # the controller's and the drive's period
assert round(1e9 / DRIVE['rate']) == PERIOD_NS
STALE_LIMIT = CONTROLLER['stale_limit']  # cycles
WATCHDOG_NS = round(DRIVE['watchdog_timeout'] * 1e9)
FOLLOWING_LIMIT = CONTROLLER['following_error_limit']  # rad
VOLTAGE_LIMIT = CONTROLLER['voltage_limit']  # V
PEAK_SPEED = ROBOT['motors']['peak_speed']  # rad/s
RAD_PER_COUNT = 2.0 * math.pi / ROBOT['motors']['encoder_counts_per_rev']
JOINT_LIMITS = np.array(ROBOT['motors']['joint_limits'])  # rad, (4, 2)
AMPLIFIER_GAIN = ROBOT['motors']['amplifier_gain']  # N m / V

CLOCK_TOLERANCE_NS = 100_000
"""The drive stamps its samples on CLOCK_MONOTONIC converted to the system clock once at its
start; the middleware's receive times are read from the system clock (ns)."""
DELIVERY_ALLOWANCE_NS = 5_000_000
"""Scheduling allowance (ns) for a sample or command to reach the process that reads it:
the reader's thread may be descheduled for a few ms on this shared machine."""

TORQUE_ON = EncoderCounts.STATUS_ENABLED
SERVICES = [('/h4/move', Move), ('/h4/enable', SetBool), ('/h4/get_state', GetState)]
START = [0.0, 0.0, -0.300, 0.0]
FAR = [0.1, 0.1, -0.5, 0.5]  # a long move through the cube
FAR_DURATION = 1.0  # s: slow enough to be mid-move for most of a second


# --- helpers -----------------------------------------------------------------------------
def decoded(raw: list[bytes], msg_type: type) -> list:
    """The messages of a raw ``collect`` list."""
    return [deserialize_message(data, msg_type) for data in list(raw)]


def catch_up(graph, raw: list[bytes], msg_type: type, done, what: str) -> None:
    """Spin until the newest message of a raw ``collect`` list satisfies ``done`` (this
    process takes the 1 kHz topics as it spins, and may be behind the graph)."""
    graph.spin_until(
        every(0.05, lambda: bool(raw) and done(deserialize_message(raw[-1], msg_type))),
        30.0,
        what,
    )


def quiet(graph, raw: list[bytes], seconds: float, what: str) -> None:
    """Spin until nothing was added to ``raw`` for ``seconds`` (s): its publisher is gone."""
    seen = [len(raw), time.monotonic()]

    def done() -> bool:
        if len(raw) != seen[0]:
            seen[:] = [len(raw), time.monotonic()]
        return time.monotonic() - seen[1] >= seconds

    graph.spin_until(done, 30.0, what)


def receiving(graph, *raws: list) -> None:
    """Spin until every one of ``raws`` has messages (this process's subscriptions matched)."""
    graph.spin_until(lambda: all(raws), 30.0, 'the first messages of each subscription')


def start_graph(graph, parameters: dict | None = None):
    """Drive and controller with the shipped parameter files; encoder samples flowing.

    ``parameters`` are given to both nodes on top of the files (e.g. the lockstep clock).
    """
    if (parameters or {}).get('clock', 'realtime') == 'realtime':
        graph.watch_machine()  # to tell the machine's stalls from the graph's faults
    drive = graph.start('h4_control', 'drive', params_file='drive.yaml', parameters=parameters)
    controller = graph.start(
        'h4_control', 'controller', params_file='controller.yaml', parameters=parameters
    )
    graph.wait_for_services(SERVICES, timeout=30.0)
    graph.spin_until(
        every(0.02, lambda: all(math.isfinite(v) for v in get_state(graph).state.q)),
        30.0,
        'encoder samples at the controller',
    )
    return drive, controller


def get_state(graph) -> GetState.Response:
    return graph.call(GetState, '/h4/get_state', GetState.Request(), resend=2.0)


def every(seconds: float, check):
    """``check`` evaluated at most every ``seconds`` (s), False in between (a spin wakes at
    each message of a 1 kHz topic; a query per wake-up would load the controller)."""
    due = [0.0]

    def throttled() -> bool:
        now = time.monotonic()
        if now < due[0]:
            return False
        due[0] = now + seconds
        return check()

    return throttled


def wait_mode(graph, modes, timeout=10.0) -> GetState.Response:
    box = {}

    def done():
        box['s'] = get_state(graph)
        return box['s'].state.mode in modes

    try:
        graph.spin_until(every(0.02, done), timeout, f'controller mode in {modes}')
    except GraphError as err:
        last = box.get('s')
        seen = f'; last mode {last.state.mode}, faults {list(last.faults)}' if last else ''
        raise GraphError(f'{err}{seen}') from None
    return box['s']


def enable(graph) -> None:
    reply = graph.call(SetBool, '/h4/enable', SetBool.Request(data=True))
    assert reply.success, reply.message
    wait_mode(graph, (ControllerState.MODE_IDLE, ControllerState.MODE_HOLDING))


def move(graph, target, duration=0.0, space=Move.Request.SPACE_CARTESIAN) -> Move.Response:
    request = Move.Request(target=list(target), space=space, duration=duration)
    return graph.call(Move, '/h4/move', request)


def pause(graph, seconds: float) -> None:
    until = time.monotonic() + seconds
    graph.spin_until(lambda: time.monotonic() > until, seconds + 5.0, f'{seconds:g} s passing')


def at_start_then_far(graph) -> None:
    """Enable, move to START, start the long move and return while it is under way.

    When the graph faults before that and the machine stalled a CPU long enough to explain it,
    the test is skipped (see :mod:`machine`); otherwise it fails.
    """
    with graph.unless_the_machine_stalled('before the injection'):
        enable(graph)
        reply = move(graph, START)
        assert reply.accepted, reply.message
        wait_mode(graph, (ControllerState.MODE_HOLDING,))
        reply = move(graph, FAR, FAR_DURATION)
        assert reply.accepted, reply.message
        wait_mode(graph, (ControllerState.MODE_MOVING,))
        pause(graph, 0.25)  # well inside the move: the joints at speed
        now = get_state(graph)
        assert now.state.mode == ControllerState.MODE_MOVING, (
            f'the graph left the move before the fault was injected: mode {now.state.mode},'
            f' {list(now.faults)}; loop lateness max {now.loop_stats.lateness_max * 1e3:.1f} ms,'
            f' {now.loop_stats.overruns} overruns'
        )


def kill(proc: NodeProcess) -> int:
    """SIGKILL ``proc`` (its exit by that signal is then expected); return the kill time (ns)."""
    proc.expected_status = -signal.SIGKILL
    proc.stopped = True  # its exit is expected from now on
    killed_ns = time.time_ns()
    proc.signal(signal.SIGKILL)
    assert proc.wait(10.0) == -signal.SIGKILL
    return killed_ns


def woke_ns(state) -> int:
    """When a controller cycle ran (ns): its state is stamped with the deadline, and
    ``lateness`` (s) after it the cycle woke."""
    return ns(state.stamp) + round(state.lateness * 1e9)


def after_cycle(raw: list, cycle: int) -> list:
    """The states of ``raw`` (serialized) from controller cycles after ``cycle``."""
    return [s for s in decoded(raw, ControllerState) if s.cycle > cycle]


def is_zero(command) -> bool:
    return not command.enable and not any(command.voltage)


# --- the drive dies ----------------------------------------------------------------------
def test_controller_faults_with_a_zero_command_when_the_drive_is_killed(graph):
    drive, _controller = start_graph(graph)
    encoders = graph.collect(EncoderCounts, '/h4/drive/encoders', qos=5000, raw=True)
    states = graph.collect(ControllerState, '/h4/state', qos=5000, raw=True)
    commands = graph.collect(DriveCommand, '/h4/drive/command', qos=5000, raw=True)
    receiving(graph, encoders, states, commands)
    at_start_then_far(graph)
    kill(drive)
    faulted = wait_mode(graph, (ControllerState.MODE_FAULT,), timeout=5.0)
    assert any('stale' in f for f in faulted.faults), list(faulted.faults)
    end = faulted.state.cycle + 100
    catch_up(graph, states, ControllerState, lambda m: m.cycle >= end, 'the states')
    catch_up(graph, commands, DriveCommand, lambda m: m.seq >= end, 'the commands')
    quiet(graph, encoders, 0.5, 'the last encoder samples')

    last_sample = max(ns(s.stamp) for s in decoded(encoders, EncoderCounts))
    states = decoded(states, ControllerState)
    first_fault = next(s for s in states if s.mode == ControllerState.MODE_FAULT)
    fault_ns = ns(first_fault.stamp)
    assert fault_ns > last_sample, (
        f'the controller faulted before the drive was killed: {list(faulted.faults)}'
    )
    before = [s for s in states if s.cycle < first_fault.cycle]
    assert before[-1].mode == ControllerState.MODE_MOVING, (  # it faulted mid-move
        f'mode {before[-1].mode} before the fault at cycle {first_fault.cycle}:'
        f' {list(faulted.faults)}'
    )
    # The cycle that took the last sample: the first of the final run of equal q.
    final_q = list(first_fault.q)
    took = next((s for s in before if list(s.q) == final_q), None)
    assert took is not None, 'no state of the move has the q of the last sample'
    ran = sum(1 for s in states if took.cycle < s.cycle <= first_fault.cycle)
    skipped = (first_fault.cycle - took.cycle) - ran
    reaction = fault_ns - last_sample
    took_ns = woke_ns(took)
    print(
        f'drive killed mid-move: FAULT {reaction / 1e6:.2f} ms after the last encoder sample'
        f' (taken {(took_ns - last_sample) / 1e6:.2f} ms after its stamp by the cycle that'
        f' woke {took.lateness * 1e3:.2f} ms late, then {ran} cycles run and {skipped}'
        f' deadlines skipped by the controller); stale limit {STALE_LIMIT} cycles'
    )
    # The stale rule, on the controller's own clock: the fault comes in the first cycle run
    # with more than stale_limit cycles since the last sample (a stall counts as one), and
    # that sample was taken by a cycle that ran after the drive had stamped it.
    assert took_ns > last_sample - CLOCK_TOLERANCE_NS
    assert ran <= STALE_LIMIT + 1, (ran, skipped)
    stale = f'no new sample for {STALE_LIMIT + 1} cycles'
    assert any(stale in f for f in faulted.faults), list(faulted.faults)
    # The fault cycle's command, and every one after it, is zero with the amplifiers off.
    assert not any(first_fault.voltage)
    commands = decoded(commands, DriveCommand)
    after = [c for c in commands if ns(c.stamp) >= fault_ns]
    assert after
    assert ns(after[0].stamp) == fault_ns
    assert all(is_zero(c) for c in after)
    assert all(not any(s.voltage) for s in states if s.cycle >= first_fault.cycle)


# --- the controller dies -----------------------------------------------------------------
def test_drive_takes_the_torque_off_and_brakes_when_the_controller_is_killed(graph):
    _drive, controller = start_graph(graph)
    raw = graph.collect(EncoderCounts, '/h4/drive/encoders', qos=5000, raw=True)
    receiving(graph, raw)
    at_start_then_far(graph)
    kill(controller)
    graph.spin_until(
        lambda: len(raw) > 10 and not deserialize_message(raw[-1], EncoderCounts).status & 1,
        5.0,
        'the torque off after the controller was killed',
    )
    pause(graph, 0.5)  # half a second of braked samples
    now = time.time_ns()
    catch_up(graph, raw, EncoderCounts, lambda m: ns(m.stamp) >= now, 'the encoder samples')
    samples = sorted(decoded(raw, EncoderCounts), key=lambda s: s.seq)
    assert np.all(np.diff([s.seq for s in samples]) == 1), 'this process lost samples'

    last_received = max(ns(s.command_received) for s in samples)
    moving = [s for s in samples if ns(s.command_received) == last_received]
    assert moving[0].status & TORQUE_ON  # the last command found the torque on: mid-move
    off = next(s for s in samples if ns(s.stamp) > last_received and not s.status & TORQUE_ON)
    reaction = ns(off.stamp) - last_received
    # On the drive's own clock (which pauses the simulated robot while the simulator itself
    # stalls) the torque goes off in the first sample past the watchdog, to the cycle.
    elapsed = since_arrival_ns(samples, last_received, PERIOD_NS)
    expiry = first_past(elapsed, WATCHDOG_NS)
    q_last = np.array(moving[0].counts) * RAD_PER_COUNT
    q_off = np.array(off.counts) * RAD_PER_COUNT
    print(
        f'controller killed mid-move: torque off {reaction / 1e6:.2f} ms after the last'
        f' command arrived, {elapsed[samples.index(off)] / 1e6:.2f} ms of them on the drive\'s'
        f' clock (the rest the simulator stalled); watchdog {WATCHDOG_NS / 1e6:g} ms; largest'
        f' joint travel on the last command {np.abs(q_off - q_last).max():.4f} rad'
    )
    assert off.status & EncoderCounts.STATUS_WATCHDOG, off.status
    assert off.seq == samples[expiry].seq, (off.seq, samples[expiry].seq, elapsed[expiry])
    # The brakes hold: every later sample has the counts of the first one torque-off.
    later = [s for s in samples if s.seq >= off.seq]
    assert len(later) > 300
    assert all(list(s.counts) == list(off.counts) for s in later)
    assert all(not s.status & TORQUE_ON for s in later)
    # No over-travel: the status never said so and the joints stayed within their range.
    assert not any(s.status & EncoderCounts.STATUS_OVERTRAVEL for s in samples)
    q = np.array([s.counts for s in samples]) * RAD_PER_COUNT
    assert np.all(q >= JOINT_LIMITS[:, 0])
    assert np.all(q <= JOINT_LIMITS[:, 1])


# --- the drive stalls --------------------------------------------------------------------
def test_a_drive_stopped_for_50_ms_faults_cleanly_or_rides_through(graph):
    drive, _controller = start_graph(graph)
    raw_enc = graph.collect(EncoderCounts, '/h4/drive/encoders', qos=5000, raw=True)
    raw_states = graph.collect(ControllerState, '/h4/state', qos=5000, raw=True)
    raw_cmd = graph.collect(DriveCommand, '/h4/drive/command', qos=5000, raw=True)
    receiving(graph, raw_enc, raw_states, raw_cmd)
    at_start_then_far(graph)
    stopped_ns = time.time_ns()
    drive.signal(signal.SIGSTOP)
    time.sleep(0.050)
    drive.signal(signal.SIGCONT)  # at least 50 ms after stopped_ns
    pause(graph, 0.2)
    final = wait_mode(
        graph, (ControllerState.MODE_HOLDING, ControllerState.MODE_FAULT), timeout=10.0
    )
    pause(graph, 0.3)
    now, end = time.time_ns(), final.state.cycle + 300
    catch_up(graph, raw_enc, EncoderCounts, lambda m: ns(m.stamp) >= now, 'the samples')
    catch_up(graph, raw_states, ControllerState, lambda m: m.cycle >= end, 'the states')
    catch_up(graph, raw_cmd, DriveCommand, lambda m: m.seq >= end, 'the commands')

    samples = sorted(decoded(raw_enc, EncoderCounts), key=lambda s: s.seq)
    assert np.all(np.diff([s.seq for s in samples]) == 1), 'this process lost samples'
    # The first sample the drive took after SIGCONT, and the last one before SIGSTOP: the
    # drive's stamps show the whole stop (a stalled cycle is stamped when it runs).
    gap_at = next(i for i, s in enumerate(samples) if ns(s.stamp) >= stopped_ns + 50_000_000) - 1
    last_before, first_after = samples[gap_at], samples[gap_at + 1]
    stall = ns(first_after.stamp) - ns(last_before.stamp)
    assert ns(last_before.stamp) <= stopped_ns + DELIVERY_ALLOWANCE_NS
    assert stall >= 50_000_000 - DELIVERY_ALLOWANCE_NS
    # No lurch at the drive: no sample moved a joint farther than the peak speed allows
    # over the drive's step (one period: the robot pauses while the simulator stalls); an
    # applied command is never from the future of the sample that reports it.
    q = np.array([s.counts for s in samples]) * RAD_PER_COUNT
    jump = np.abs(np.diff(q, axis=0)).max()
    assert jump <= PEAK_SPEED * max_step_ns(PERIOD_NS) * 1e-9 + RAD_PER_COUNT
    assert all(ns(s.command_received) <= ns(s.stamp) + CLOCK_TOLERANCE_NS for s in samples)

    states = decoded(raw_states, ControllerState)
    commands = decoded(raw_cmd, DriveCommand)
    fault = next((s for s in states if s.mode == ControllerState.MODE_FAULT), None)
    # Without new samples the controller computes nothing new: from the cycle that took the
    # last sample before the stop to the one that took the first after it, it repeats that
    # cycle's command until it faults (then zero). Those cycles run from the first state that
    # reports the last sample's q (a state's q is the measured q of the last sample taken) to
    # the next state with another q; the commands in between count even where this process
    # missed some of the states (they come on their own topic). The last sample the
    # controller took before the stop is the one of its last state in the delivery allowance
    # after it: a sample stamped before the stop may be published only after SIGCONT (the
    # drive stopped between its stamp and its publication), and the cycle that takes it is
    # after the stop.
    stalled = [s for s in states if woke_ns(s) < stopped_ns + DELIVERY_ALLOWANCE_NS][-1]
    took = next(i for i, s in enumerate(states) if list(s.q) == list(stalled.q))
    moved = next((s for s in states[took:] if list(s.q) != list(stalled.q)), None)
    end = moved.cycle if moved is not None else math.inf
    during = [c for c in commands if states[took].cycle <= c.seq < end]
    assert len(during) > 1
    assert len({tuple(c.voltage) for c in during if not is_zero(c)}) <= 1
    assert all(abs(v) <= VOLTAGE_LIMIT for c in commands for v in c.voltage)
    if fault is not None:
        reaction = ns(fault.stamp) - ns(last_before.stamp)
        off = next(s for s in samples[gap_at + 1 :] if not s.status & TORQUE_ON)
        print(
            f'drive stopped {stall / 1e6:.1f} ms: clean FAULT ({list(final.faults)})'
            f' {reaction / 1e6:.2f} ms after its last sample; its torque off'
            f' {(ns(off.stamp) - ns(first_after.stamp)) / 1e6:.2f} ms after it resumed;'
            f' largest joint step {jump:.5f} rad'
        )
        assert final.state.mode == ControllerState.MODE_FAULT
        assert any('stale' in f for f in final.faults), list(final.faults)
        assert all(is_zero(c) for c in commands if ns(c.stamp) >= ns(fault.stamp))
        braked = [s for s in samples if s.seq >= off.seq]
        assert all(list(s.counts) == list(off.counts) for s in braked)
        assert not any(s.status & EncoderCounts.STATUS_OVERTRAVEL for s in samples)
    else:
        error = max(
            np.abs(np.array(s.q_desired) - np.array(s.q)).max()
            for s in states
            if s.mode == ControllerState.MODE_MOVING
        )
        print(
            f'drive stopped {stall / 1e6:.1f} ms: rode through, largest following error'
            f' {error:.4f} rad, largest joint step {jump:.5f} rad'
        )
        assert final.state.mode == ControllerState.MODE_HOLDING
        assert error <= FOLLOWING_LIMIT


# --- the recorder restarts ---------------------------------------------------------------
def random_moves(graph, seconds: float, rng: np.random.Generator) -> int:
    """Random feasible moves, back to back, for ``seconds``; return how many were accepted."""
    centre = np.array([0.0, 0.0, -0.4, 0.0])
    span = np.array([0.08, 0.08, 0.08, math.radians(25.0)])
    accepted = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        accepted += move(graph, (centre + rng.uniform(-1.0, 1.0, 4) * span).tolist()).accepted
        now = wait_mode(graph, (ControllerState.MODE_HOLDING, ControllerState.MODE_FAULT))
        if now.state.mode == ControllerState.MODE_FAULT:
            print(f'moves ended by a fault: {list(now.faults)}')
            break
    return accepted


def assert_complete(bag: Path) -> dict:
    """The bag is finished, read by rosbags and mcap, and lost nothing; return its data."""
    assert (bag / 'metadata.yaml').is_file()
    assert_interoperable(bag, strict=True)
    data = read_bag(bag)
    for loss in message_loss(data):
        assert loss.lost == 0, loss
        assert loss.duplicates == 0, loss
    assert data.encoders is not None
    assert np.all(np.diff(data.encoders.seq) == 1)
    return data


def start_recorder(graph, bag: Path, label: str) -> NodeProcess:
    """A recorder on ``bag``, waited for until it records every topic of the graph."""
    rec = graph.start('h4_control', 'recorder', parameters={'output': str(bag)}, label=label)
    graph.spin_until(
        every(0.05, lambda: all(f'recording {t} ' in rec.log() for t in GRAPH_TOPICS)),
        30.0,
        f'{label} subscribing to every topic',
    )
    return rec


def test_the_recorder_stopped_and_restarted_leaves_two_complete_bags(graph, tmp_path):
    start_graph(graph)
    raw = graph.collect(EncoderCounts, '/h4/drive/encoders', qos=5000, raw=True)
    receiving(graph, raw)
    assert graph.call(SetBool, '/h4/enable', SetBool.Request(data=True)).success
    rng = np.random.default_rng(13)
    first, second = tmp_path / 'first', tmp_path / 'second'
    rec = start_recorder(graph, first, 'recorder-1')
    moves = [random_moves(graph, 3.0, rng)]  # what is recorded matters here, not the moves
    stopped_ns = time.time_ns()
    counts_first = stop_recorder(rec)
    rec = start_recorder(graph, second, 'recorder-2')
    restarted_ns = time.time_ns()
    moves.append(random_moves(graph, 3.0, rng))
    counts_second = stop_recorder(rec)
    assert set(counts_first) == set(counts_second) == set(GRAPH_TOPICS)

    a, b = assert_complete(first), assert_complete(second)
    samples = decoded(raw, EncoderCounts)
    sent = max(s.seq for s in samples if ns(s.stamp) <= stopped_ns - DELIVERY_ALLOWANCE_NS)
    print(
        f'recorder restarted: {len(a.encoders.seq)} then {len(b.encoders.seq)} encoder samples,'
        f' none lost in either; the first bag ends {int(a.encoders.seq[-1]) - sent} samples'
        f' after the last one sent {DELIVERY_ALLOWANCE_NS / 1e6:g} ms before its SIGINT; the'
        f' second starts {int(b.encoders.seq[0] - a.encoders.seq[-1]) - 1} samples later'
        f' (SIGINT to subscribed again: {(restarted_ns - stopped_ns) / 1e6:.0f} ms);'
        f' moves accepted while recording: {moves}'
    )
    # The first bag holds every sample published up to its stop; the second starts after.
    assert a.encoders.seq[-1] >= sent
    assert b.encoders.seq[0] > a.encoders.seq[-1]


# --- a flood of Move requests --------------------------------------------------------------
def flood_requests(rng: np.random.Generator, n: int) -> list[Move.Request]:
    """``n`` Move requests: feasible targets and every kind of refusal, shuffled."""
    centre = np.array([0.0, 0.0, -0.4, 0.0])
    span = np.array([0.1, 0.1, 0.1, math.radians(30.0)])
    cartesian, joint = Move.Request.SPACE_CARTESIAN, Move.Request.SPACE_JOINT
    bad = [
        ([math.nan, 0.0, -0.4, 0.0], cartesian, 0.0),
        ([math.inf, 0.0, -0.4, 0.0], cartesian, 0.0),
        ([0.0, 0.0, -0.4, 0.0], 7, 0.0),
        ([0.0, 0.0, -0.4, 0.0], cartesian, -1.0),
        ([0.0, 0.0, -0.4, 0.0], cartesian, math.nan),
        ([0.3, 0.0, -0.4, 0.0], cartesian, 0.0),
        ([0.0, 0.0, -0.4, 1.2], cartesian, 0.0),
        ([0.1, 0.1, -0.5, 0.5], cartesian, 0.005),
        ([5.0, 5.0, 5.0, 5.0], joint, 0.0),
        ([1e300, -1e300, 0.0, 0.0], cartesian, 1e300),
    ]
    requests = []
    for k in range(n):
        if k % 3 == 0:
            target, space, duration = bad[(k // 3) % len(bad)]
        else:
            target = (centre + rng.uniform(-1.0, 1.0, 4) * span).tolist()
            space, duration = cartesian, float(rng.choice([0.0, 0.3, 0.6]))
        requests.append(Move.Request(target=list(target), space=space, duration=duration))
    return requests


def test_a_thousand_move_requests_while_moving_are_all_answered(graph):
    # On the lockstep clock: this test is about the answers and what moves. On the realtime
    # clock the plans of a flood share the GIL with the 1 kHz loop and the move under way
    # faults (following error, stale samples) on this 2-core machine; the loop's lateness
    # printed below is measured, not asserted.
    start_graph(graph, {'clock': 'lockstep'})
    stats = graph.collect(LoopStats, '/h4/loop_stats')
    raw_states = graph.collect(ControllerState, '/h4/state', qos=5000, raw=True)
    receiving(graph, raw_states)
    enable(graph)
    reply = move(graph, START)
    assert reply.accepted, reply.message
    wait_mode(graph, (ControllerState.MODE_HOLDING,))
    graph.spin_until(lambda: len(stats) >= 3, 10.0, 'three LoopStats before')
    before = stats[-1].lateness_p99
    first = move(graph, FAR, FAR_DURATION)
    assert first.accepted, first.message
    far_cycle = wait_mode(graph, (ControllerState.MODE_MOVING,)).state.cycle
    flood_start = len(stats)

    requests = flood_requests(np.random.default_rng(5), 1000)
    client = graph.client(Move, '/h4/move')  # the one already matched with the server
    in_flight: list[tuple[Move.Request, object]] = []
    answers: list[tuple[Move.Request, Move.Response]] = []
    next_request = 0
    deadline = time.monotonic() + 300.0
    started = time.monotonic()
    while len(answers) < len(requests):
        assert time.monotonic() < deadline, f'{len(answers)} answers after 300 s'
        while next_request < len(requests) and len(in_flight) < 8:
            request = requests[next_request]
            in_flight.append((request, client.call_async(request)))
            next_request += 1
        graph.executor.spin_once(timeout_sec=0.01)
        for request, future in [f for f in in_flight if f[1].done()]:
            answers.append((request, future.result()))
            in_flight.remove((request, future))
    flood_seconds = time.monotonic() - started
    final = wait_mode(graph, (ControllerState.MODE_HOLDING, ControllerState.MODE_FAULT), 20.0)
    graph.spin_until(lambda: len(stats) >= flood_start + 2, 10.0, 'LoopStats after the flood')
    end = final.state.cycle + 100
    catch_up(graph, raw_states, ControllerState, lambda m: m.cycle >= end, 'the states')
    during = [s.lateness_p99 for s in stats[flood_start:]]

    accepted = [(q, r) for q, r in answers if r.accepted]
    refused = [(q, r) for q, r in answers if not r.accepted]
    reasons: dict[str, int] = {}
    for _q, r in refused:
        word = r.message.split(':')[0].split(' ')[0]
        reasons[word] = reasons.get(word, 0) + 1
    print(
        f'{len(answers)} Move requests in {flood_seconds:.1f} s (8 in flight):'
        f' {len(accepted)} accepted, refused {reasons}; controller lateness p99'
        f' {before * 1e6:.0f} us before, {max(during) * 1e6:.0f} us at worst during'
        f' ({", ".join(f"{v * 1e6:.0f}" for v in during)} us)'
    )
    assert len(answers) == len(requests)
    assert all(r.message for _q, r in refused)
    assert final.state.mode == ControllerState.MODE_HOLDING, list(final.faults)
    states = decoded(raw_states, ControllerState)
    assert not any(s.mode == ControllerState.MODE_FAULT for s in states)
    # Nothing moves that was refused: the moves the loop ran are the long one and then
    # exactly the accepted ones, in order, each ending at its target.
    ends = []
    for prev, cur in itertools.pairwise(s for s in states if s.cycle >= far_cycle):
        if prev.mode == ControllerState.MODE_MOVING and cur.mode != ControllerState.MODE_MOVING:
            ends.append(list(cur.x_desired))
    expected = [FAR] + [list(q.target) for q, _r in accepted]
    assert len(ends) == len(expected), (len(ends), len(expected))
    np.testing.assert_allclose(ends, expected, atol=1e-6)


# --- honest state after a fault ----------------------------------------------------------
def test_state_is_measured_in_fault_and_after_a_new_drive(graph):
    drive, _controller = start_graph(graph)
    at_start_then_far(graph)
    kill(drive)
    faulted = wait_mode(graph, (ControllerState.MODE_FAULT,), timeout=5.0)
    assert not any(faulted.state.voltage)
    graph.processes.remove(drive)  # its exit was checked by kill()
    graph.start('h4_control', 'drive', params_file='drive.yaml', label='drive-2')
    states = graph.collect(ControllerState, '/h4/state', qos=5000, raw=True)
    joints = graph.collect(JointState, '/joint_states', qos=500)
    echoes = graph.polled(EncoderCounts, '/h4/drive/encoders', 1)
    # A new drive, at rest: in FAULT, the state is what its encoders say. Measured once the
    # new drive has met every process it sends to (the controller and this one) and hears the
    # controller: a process's first send to another opens that one's shared-memory port, which
    # can stop it for 333 ms (doc/realtime.md), and that is not what this test is about.
    first: dict[str, GetState.Response] = {}

    def commands_heard() -> bool:
        taken = echoes.handle.take_message(echoes.msg_type, False)
        return taken is not None and taken[0].command_seq > 0

    def measured() -> bool:
        first['s'] = get_state(graph)
        return all(math.isfinite(v) for v in first['s'].state.qd)

    graph.spin_until(
        every(0.02, commands_heard),
        30.0,
        "the new drive's samples here, and it hearing the controller",
    )
    graph.spin_until(
        every(0.05, measured), 30.0, 'samples of the new drive at the controller (a finite qd)'
    )
    since, measured_from = time.monotonic_ns(), first['s'].state.cycle
    pause(graph, 0.3)
    end = get_state(graph).state.cycle
    catch_up(graph, states, ControllerState, lambda m: m.cycle >= end, 'the states')
    noise = 2.5 * RAD_PER_COUNT / (PERIOD_NS * 1e-9)  # rad/s: a count or two per sample
    standing = get_state(graph)
    assert standing.state.mode == ControllerState.MODE_FAULT
    recent = after_cycle(states, max(end - 200, measured_from))  # the last 200 cycles
    if not np.all(np.isfinite([s.qd for s in recent])):  # samples stale again
        graph.skip_if_the_machine_stalled(since, 'the new drive\'s samples went stale')
    assert all(s.mode == ControllerState.MODE_FAULT for s in recent)
    assert np.abs([s.qd for s in recent]).max() <= noise
    assert not np.any([s.voltage for s in recent])
    assert np.abs(standing.state.qd).max() <= noise
    assert not any(standing.state.voltage)
    assert np.abs([j.velocity for j in joints[-20:]]).max() <= noise
    assert not np.any([j.effort for j in joints[-20:]])

    # Cleared: enabled again, standing where the new drive holds the robot (the enable is
    # checked against the drive's echo of the commands, which the new drive hears: above).
    with graph.unless_the_machine_stalled('enabled again') as since:
        enable(graph)
    enabled_at = get_state(graph).state.cycle  # enabled by then
    pause(graph, 0.5)
    idle = get_state(graph)
    end = idle.state.cycle
    catch_up(graph, states, ControllerState, lambda m: m.cycle >= end, 'the states')
    if idle.state.mode != ControllerState.MODE_IDLE:
        graph.skip_if_the_machine_stalled(since, f'enabled again, then {list(idle.faults)}')
    assert idle.state.mode == ControllerState.MODE_IDLE, list(idle.faults)
    recent = after_cycle(states, max(end - 200, enabled_at))
    qd = np.abs([s.qd for s in recent]).max()
    print(
        f'after a new drive: |qd| at most {qd:.4f} rad/s standing enabled,'
        f' {np.abs(standing.state.qd).max():.4f} rad/s in FAULT (noise bound {noise:.4f})'
    )
    assert qd <= noise
    assert np.abs(idle.state.qd).max() <= noise
    assert np.abs([j.velocity for j in joints[-20:]]).max() <= noise
    # /joint_states' effort is the commanded torque of the same cycle.
    voltage = {ns(s.stamp): np.array(s.voltage) for s in decoded(states, ControllerState)}
    matched = [j for j in joints if ns(j.header.stamp) in voltage][-20:]
    assert matched
    for j in matched:
        np.testing.assert_allclose(j.effort, voltage[ns(j.header.stamp)] * AMPLIFIER_GAIN)


# --- domain isolation --------------------------------------------------------------------
ANNOUNCEMENT_WINDOW = 3.5  # s: Fast DDS's participant announcement period (3 s) + margin


def test_a_domain_with_someone_elses_nodes_is_passed_over(tmp_path):
    # A user's graph, started without the lock file, on a domain that is free now: a
    # heartbeat with the default discovery range (SUBNET), on the highest free id.
    lease, _ = allocate_quiet_domain(reversed(DOMAIN_RANGE))
    busy = lease.domain_id
    env = ros_environment(busy)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    user = NodeProcess(
        name='user-heartbeat',
        argv=[str(executable('h4_control', 'heartbeat'))],
        log_path=tmp_path / 'user-heartbeat.log',
        env=env,
    ).start()
    try:
        deadline = time.monotonic() + 30.0
        while not any('heartbeat' in seen for seen in domain_occupants(busy)):
            assert user.running(), user.log()
            assert time.monotonic() < deadline, 'the heartbeat never appeared'
        others = [d for d in reversed(DOMAIN_RANGE) if d != busy]
        lease.release()
        t0 = time.monotonic()
        # Listened to for one announcement period of Fast DDS (3 s) and a margin: a probe that
        # misses the first exchange hears the heartbeat's next periodic announcement.
        taken, skipped = allocate_quiet_domain([busy, *others], window=ANNOUNCEMENT_WINDOW)
        took = time.monotonic() - t0
        taken.release()
        print(
            f'domain {busy} (a heartbeat on it, no lock) passed over in favour of'
            f' {taken.domain_id} after {took:.2f} s; seen there: {skipped[0].occupants}'
        )
        assert taken.domain_id != busy
        assert skipped[0].domain_id == busy
        # Whatever discovery showed first (the node, its heartbeat topic, or the /rosout and
        # /parameter_events endpoints every node has), it is the user's node and nothing else.
        assert skipped[0].occupants
        assert all(
            'heartbeat' in seen or seen in ('topic /rosout', 'topic /parameter_events')
            for seen in skipped[0].occupants
        ), skipped[0].occupants
    finally:
        assert user.stop() == 0, user.log()
    # Once the user's graph has gone, the domain is taken again.
    again, skipped = allocate_quiet_domain([busy])
    again.release()
    assert again.domain_id == busy
    assert skipped == []
