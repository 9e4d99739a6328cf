"""Bags over real DDS: nothing lost at full rate, SIGKILL then recover, replay, interop."""

from __future__ import annotations

import math
import re
import signal
import time
from collections import Counter

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosbags.highlevel import AnyReader, AnyReaderError
from rosgraph_msgs.msg import Clock
from std_srvs.srv import SetBool

from h4_bringup.processes import NodeProcess, executable, ros_environment
from h4_control.analysis.analyze_command import main as analyze_main
from h4_control.analysis.bag_command import main as bag_main
from h4_control.analysis.bag_series import read_bag
from h4_control.analysis.loss import message_loss
from h4_control.analysis.report import analyze, moves_table, summary
from h4_control.analysis.synthetic import TOPICS, write_synthetic_run
from h4_control.errors import IncompleteBagError
from h4_control.recording.bagdir import open_bag
from h4_control.recording.mcap_reader import McapFile
from h4_interfaces.msg import ControllerState, EncoderCounts
from h4_interfaces.srv import GetState, Move
from harness import GraphError

pytestmark = pytest.mark.graph

GRAPH_TOPICS = [
    '/h4/state',
    '/h4/state_100hz',
    '/h4/drive/command',
    '/h4/drive/encoders',
    '/h4/loop_stats',
    '/joint_states',
    '/h4/nacelle_pose',
    '/diagnostics',
]
FAST = ('/h4/drive/encoders', '/h4/drive/command', '/h4/state')


# --- helpers -----------------------------------------------------------------------------
def start_graph(graph):
    """Drive and controller with the shipped parameter files, samples flowing."""
    graph.start('h4_control', 'drive', params_file='drive.yaml')
    graph.start('h4_control', 'controller', params_file='controller.yaml')
    graph.wait_for_services([('/h4/move', Move), ('/h4/get_state', GetState)], timeout=30.0)
    graph.wait_for_topics(['/h4/state', '/h4/drive/encoders'], timeout=30.0)
    graph.spin_until(
        lambda: bool(np.all(np.isfinite(get_state(graph).state.q))),
        30.0,
        'encoder samples at the controller',
    )


def get_state(graph):
    return graph.call(GetState, '/h4/get_state', GetState.Request(), resend=2.0)


def start_recorder(graph, bag, topics=GRAPH_TOPICS, **parameters):
    """A recorder on ``bag``, waited for until it says it records every topic of ``topics``."""
    rec = graph.start('h4_control', 'recorder', parameters={'output': str(bag), **parameters})
    missing = list(topics)

    def subscribed():
        log = rec.log()
        missing[:] = [t for t in topics if f'recording {t} ' not in log]
        return not missing

    try:
        graph.spin_until(subscribed, 30.0, 'the recorder subscribing to every topic')
    except GraphError as err:
        raise GraphError(f'{err}: not to {", ".join(missing)}') from None
    return rec


def stop_recorder(rec):
    rec.stopped = True  # its exit is expected from now on
    rec.signal(signal.SIGINT)
    assert rec.wait(30.0) == 0, rec.log()
    log = rec.log()
    assert 'Traceback' not in log
    counts = {
        m[1]: (int(m[2]), int(m[3]))
        for m in re.finditer(r'(/\S+)\s+(\d+) received\s+(\d+) written', log)
    }
    assert counts, log
    assert all(received == written for received, written in counts.values()), counts
    return counts


def random_moves(graph, seconds, seed=0):
    """Random feasible Cartesian moves (fastest within the limits), back to back."""
    enabled = graph.call(SetBool, '/h4/enable', SetBool.Request(data=True))
    assert enabled.success, enabled.message
    rng = np.random.default_rng(seed)
    centre = np.array([0.0, 0.0, -0.4, 0.0])
    span = np.array([0.08, 0.08, 0.08, math.radians(25.0)])
    accepted = 0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        target = (centre + rng.uniform(-1.0, 1.0, 4) * span).tolist()
        response = graph.call(Move, '/h4/move', Move.Request(target=target, space=0, duration=0.0))
        accepted += bool(response.accepted)
        graph.spin_until(
            lambda: get_state(graph).state.mode != ControllerState.MODE_MOVING,
            10.0,
            'the move to end',
        )
    return accepted


def start_player(graph, *args, label='player'):
    """``ros2 run h4_control player ARGS`` on the graph's domain (stopped at teardown)."""
    proc = NodeProcess(
        name=label,
        argv=[str(executable('h4_control', 'player')), *map(str, args)],
        log_path=graph.log_dir / f'{label}.log',
        env=ros_environment(graph.domain_id),
    ).start()
    graph.processes.append(proc)
    return proc


def fastcdr_padding(reader, connection, raw):
    """Whether rosbags refuses ``raw`` only for Fast-CDR's padding after an empty sequence.

    Fast-CDR aligns an empty sequence of 8-byte numbers at the end of a message (such as a
    JointState without efforts) to 8 bytes, 4 zero bytes more than rosbags 0.11.9 accepts.
    """
    msgdef = reader.typestore.get_msgdef(connection.msgtype)
    _msg, pos = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, reader.typestore)
    tail = raw[4 + pos :]
    return 3 < len(tail) <= 7 and not any(tail)


def assert_interoperable(bag, *, strict=False):
    """rosbags (types from the bag) and mcap + mcap_ros2 decode every message; the counts
    of both equal metadata.yaml's. Return the counts and the messages rosbags refused only
    for Fast-CDR's padding (an error when ``strict``)."""
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {
        t['topic_metadata']['name']: t['message_count'] for t in meta['topics_with_message_count']
    }
    assert meta['message_count'] == sum(counts.values())
    assert meta['ros_distro'] == 'jazzy'
    by_rosbags: Counter[str] = Counter()
    padded: Counter[str] = Counter()
    with AnyReader([bag]) as reader:
        for connection, _t, raw in reader.messages():
            try:
                reader.deserialize(raw, connection.msgtype)
            except AnyReaderError:
                assert fastcdr_padding(reader, connection, raw), connection.topic
                padded[connection.topic] += 1
            by_rosbags[connection.topic] += 1
    by_mcap = Counter()
    for name in meta['relative_file_paths']:
        with (bag / name).open('rb') as fh:
            reader = make_reader(fh, validate_crcs=True, decoder_factories=[DecoderFactory()])
            for _schema, channel, _msg, decoded in reader.iter_decoded_messages():
                assert decoded is not None
                by_mcap[channel.topic] += 1
    expected = {t: n for t, n in counts.items() if n}
    assert dict(by_rosbags) == expected
    assert dict(by_mcap) == expected
    if padded:
        text = ', '.join(f'{n} of {counts[t]} on {t}' for t, n in padded.items())
        assert not strict, f'rosbags refuses {text} (Fast-CDR padding after an empty sequence)'
        print(f'rosbags refuses {text} (Fast-CDR padding after an empty sequence)')
    return counts


CYCLE_NS = 1_000_000  # the graph's period: the synthetic run's messages of one cycle


def messages_by_topic(bag):
    """{topic: [CDR bytes, ...]} in log-time order, and the topics in the bag's global order."""
    out: dict[str, list[bytes]] = {}
    order = []
    for file in sorted(bag.glob('*.mcap')):
        with McapFile(file) as f:
            for cid, _log, _pub, data in f.messages():
                topic = f.channels[cid].topic
                out.setdefault(topic, []).append(data)
                order.append(topic)
    return out, order


def log_times_by_topic(bag):
    """{topic: [log time (ns), ...]} in the bag's order."""
    out: dict[str, list[int]] = {}
    for file in sorted(bag.glob('*.mcap')):
        with McapFile(file) as f:
            for cid, log, _pub, _data in f.messages():
                out.setdefault(f.channels[cid].topic, []).append(log)
    return out


def original_times_in_order(order, times):
    """The original log time of each message of a replay, in the replay's order.

    ``order`` is the replay's topics in its global order, ``times`` the original bag's log
    times per topic: the k-th message of a topic in the replay is the k-th of the original
    (the per-topic equality is checked on its own).
    """
    seen: dict[str, int] = {}
    out = []
    for topic in order:
        k = seen.get(topic, 0)
        seen[topic] = k + 1
        out.append(times[topic][k])
    return out


# --- tests -------------------------------------------------------------------------------
def test_the_graph_is_recorded_at_full_rate_with_nothing_lost(graph, tmp_path):
    """12 s of the graph with moves: every sequence number the publishers sent is in the bag."""
    bag = tmp_path / 'bag'
    start_graph(graph)
    rec = start_recorder(graph, bag)
    moves = random_moves(graph, 10.0)
    counts = stop_recorder(rec)
    assert set(counts) == set(GRAPH_TOPICS)

    data = read_bag(bag)
    losses = {loss.topic: loss for loss in message_loss(data)}
    for topic in FAST:
        loss = losses[topic]
        print(
            f'{topic}: {loss.received} recorded, window {loss.window}, {loss.published} '
            f'published there, {loss.skipped} numbers skipped by overruns, {loss.lost} lost'
        )
        assert loss.method == ('seq' if topic == '/h4/drive/encoders' else 'publisher'), loss
        assert loss.published > 5000, loss
        assert loss.lost == 0, loss
        assert loss.duplicates == 0, loss
    assert losses['/h4/drive/encoders'].gaps == 0
    assert len(analyze(data).moves) >= min(moves, 3)
    assert_interoperable(bag)


def test_sigkill_loses_at_most_the_last_flush_and_recover_rebuilds_the_bag(graph, tmp_path, capsys):
    bag = tmp_path / 'bag'
    start_graph(graph)
    # The drive's samples as this process receives them, taken after the kill.
    samples = graph.polled(EncoderCounts, '/h4/drive/encoders', depth=20_000)
    rec = start_recorder(graph, bag)
    deadline = time.monotonic() + 4.0
    graph.spin_until(lambda: time.monotonic() > deadline, 10.0, 'recording')
    killed_ns = time.time_ns()
    rec.stopped = True  # its end is expected
    rec.expected_status = -signal.SIGKILL
    rec.signal(signal.SIGKILL)
    assert rec.wait(10.0) == -signal.SIGKILL
    settle = time.monotonic() + 1.0  # let the samples sent before the kill reach this node
    graph.spin_until(lambda: time.monotonic() > settle, 5.0, 'the last samples')

    # The unfinished bag: every tool names the file and says what to do.
    assert not (bag / 'metadata.yaml').exists()
    with pytest.raises(IncompleteBagError, match='h4 bag recover'):
        open_bag(bag)
    assert bag_main(['info', str(bag)]) == 1
    assert analyze_main([str(bag)]) == 1
    err = capsys.readouterr().err
    assert err.count(f'run `h4 bag recover {bag}`') == 2

    size = (bag / 'bag_0.mcap').stat().st_size
    assert bag_main(['recover', str(bag)]) == 0
    out = capsys.readouterr().out
    print(out)
    counts = assert_interoperable(bag)
    assert counts['/h4/drive/encoders'] > 1000

    data = read_bag(bag)
    enc = {loss.topic: loss for loss in message_loss(data)}['/h4/drive/encoders']
    print(f'encoder samples lost while recording (not the kill): {enc.lost} of {enc.published}')
    with McapFile(bag / 'bag_0.mcap') as f:
        cid = next(c for c, ch in f.channels.items() if ch.topic == '/h4/drive/encoders')
        last_log = int(f.channel_records([cid])[cid].log_time.max())
    last_seq = int(data.encoders.seq.max())
    seen = []  # (seq, stamp ns)
    with samples.handle:
        while (taken := samples.handle.take_message(samples.msg_type, False)) is not None:
            seen.append((taken[0].seq, taken[0].stamp.sec * 10**9 + taken[0].stamp.nanosec))
    sent_before_kill = max(s for s, stamp in seen if stamp <= killed_ns)  # the drive's count
    lost_ms = (killed_ns - last_log) * 1e-6
    discarded = int(re.search(r'discarded (\d+) bytes', out)[1])
    print(
        f'SIGKILL: newest sample on disk {lost_ms:.1f} ms before the kill; '
        f'{max(sent_before_kill - last_seq, 0)} encoder samples sent before the kill are '
        f'missing; {discarded} of {size} bytes discarded by recover'
    )
    assert 0.0 <= lost_ms < 1000.0  # sanity only: bench_bags.py measures the distribution


def test_a_replay_recorded_again_is_the_same_bag(graph, tmp_path):
    """Same messages, same order, same analysis; the player exits 0 and says how it did."""
    src = write_synthetic_run(tmp_path / 'src', duration=3.0).path
    again = tmp_path / 'again'
    rec = graph.start('h4_control', 'recorder', parameters={'output': str(again)})
    player = start_player(graph, src, '--wait-for-subscribers', '--delay', 1.0)
    player.stopped = True  # it ends by itself
    assert player.wait(60.0) == 0, player.log()
    log = player.log()
    total = sum(1 for _ in McapFile(src / 'src_0.mcap').messages())
    assert re.search(rf'played {total} messages of {len(TOPICS)} topics', log), log
    assert re.search(r'timing error \(publish minus due\): p50 [\d.]+ (µs|ms), p99', log), log
    print(log.splitlines()[-1])
    counts = stop_recorder(rec)
    assert set(counts) == set(TOPICS)

    original, original_order = messages_by_topic(src)
    replayed, replayed_order = messages_by_topic(again)
    for topic in TOPICS:
        assert replayed[topic] == original[topic], topic
    # Across topics the replay keeps the order of the cycles. Within one cycle the messages of
    # different topics (logged 10-50 us apart) are published back to back and the recorder
    # takes them from two readers, so either may come first: DDS orders per writer only.
    assert len(replayed_order) == len(original_order)
    played = original_times_in_order(replayed_order, log_times_by_topic(src))
    earlier = np.maximum.accumulate(np.asarray(played))
    behind = earlier - np.asarray(played)
    assert behind.max() < CYCLE_NS, f'a message replayed after one logged {behind.max()} ns later'
    assert_interoperable(again)

    a, b = analyze(read_bag(src)), analyze(read_bag(again))
    assert moves_table(b.moves) == moves_table(a.moves)
    assert summary(b)['moves'] == summary(a)['moves']
    assert summary(b)['loop'] == summary(a)['loop']


def test_play_options_topics_offset_rate_clock_and_ctrl_c(graph, tmp_path):
    src = write_synthetic_run(tmp_path / 'src', duration=3.0).path
    start_ns = open_bag(src).info.starting_time
    end_ns = open_bag(src).info.end_time
    clock: list[int] = []
    graph.node.create_subscription(
        Clock, '/clock', lambda m: clock.append(m.clock.sec * 10**9 + m.clock.nanosec), 10
    )
    # A node on use_sim_time follows the player's /clock.
    sim = Node(
        'sim_time_user',
        namespace='test',
        context=graph.context,
        parameter_overrides=[Parameter('use_sim_time', Parameter.Type.BOOL, True)],
    )
    graph.executor.add_node(sim)
    sim_times: list[int] = []
    sim.create_timer(0.1, lambda: sim_times.append(sim.get_clock().now().nanoseconds))

    # --topics, --start-offset and --rate, recorded again.
    again = tmp_path / 'again'
    rec = graph.start('h4_control', 'recorder', parameters={'output': str(again)})
    player = start_player(
        graph,
        src,
        '--topics',
        '/h4/state',
        '/h4/loop_stats',
        '--start-offset',
        1.0,
        '--rate',
        2.0,
        '--wait-for-subscribers',
        '--delay',
        1.0,
        '--clock',
        100.0,
        label='player-options',
    )
    player.stopped = True  # it ends by itself
    graph.spin_until(lambda: player.popen.poll() is not None, 60.0, 'the player to finish')
    assert player.wait(1.0) == 0, player.log()
    stop_recorder(rec)
    got, _ = messages_by_topic(again)
    assert set(got) == {'/h4/state', '/h4/loop_stats'}
    original, _ = messages_by_topic(src)
    assert got['/h4/state'] == original['/h4/state'][-2000:]  # the last 2 s of 3 s
    with McapFile(again / 'again_0.mcap') as f:
        cid = next(c for c, ch in f.channels.items() if ch.topic == '/h4/state')
        log_times = f.channel_records([cid])[cid].log_time
    span = (int(log_times.max()) - int(log_times.min())) * 1e-9
    assert 0.7 < span < 1.5  # 2 s of bag at rate 2 (generous: this machine stalls)
    assert len(clock) > 20
    assert all(start_ns + 10**9 <= t <= end_ns for t in clock)  # from the offset to the end
    assert clock == sorted(clock)
    bag_times = [t for t in sim_times if t]
    assert bag_times, 'the use_sim_time node never saw the bag time'
    assert all(start_ns + 10**9 <= t <= end_ns for t in bag_times)
    graph.executor.remove_node(sim)
    sim.destroy_node()

    # --loop until Ctrl-C: exit 0, no traceback, the timing line.
    looping = start_player(graph, src, '--loop', '--rate', 4.0, label='player-loop')
    graph.spin_until(lambda: 'playing' in looping.log(), 30.0, 'the player to start')
    time.sleep(2.0)
    looping.signal(signal.SIGINT)
    assert looping.wait(15.0) == 0, looping.log()
    log = looping.log()
    assert 'Traceback' not in log
    assert re.search(r'stopped after \d+ messages', log), log


def test_a_recording_of_the_graph_is_read_by_rosbags_and_mcap(graph, tmp_path):
    """Every message of every topic decoded by both readers, counts as in metadata.yaml."""
    bag = tmp_path / 'bag'
    start_graph(graph)
    rec = start_recorder(graph, bag)
    random_moves(graph, 3.0, seed=3)
    stop_recorder(rec)
    counts = assert_interoperable(bag, strict=True)
    assert set(counts) == set(GRAPH_TOPICS)
