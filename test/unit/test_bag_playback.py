"""The player's core without ROS: options, order, timeline, playing, timing statistics, QoS."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from h4_control import errors
from h4_control.analysis.playback import (
    MIN_DEPTH,
    Playback,
    PlayOptions,
    Timeline,
    TimingStats,
    bag_messages,
    check_options,
    playback_qos,
)
from h4_control.analysis.synthetic import T0_NS, TOPICS, write_synthetic_run
from h4_control.recording.bagdir import open_bag
from h4_control.recording.mcap_reader import McapFile


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'run'
    write_synthetic_run(path, duration=1.0, chunk_size=8 * 1024)
    return open_bag(path)


def qos(reliability, durability, depth=10):
    never = QosTime(0x7FFFFFFF, 0xFFFFFFFF)
    return Qos(
        QosHistory.KEEP_LAST,
        depth,
        reliability,
        durability,
        never,
        never,
        QosLiveliness.AUTOMATIC,
        never,
        False,
    )


def test_messages_come_in_log_time_order_across_chunks(bag):
    with McapFile(bag.files[0]) as f:
        assert len(f.chunk_indexes) > 10
    got = list(bag_messages(bag, list(TOPICS)))
    times = [t for _, t, _ in got]
    assert times == sorted(times)
    assert len(got) == bag.info.message_count
    assert {topic for topic, _, _ in got} == set(TOPICS)
    late = list(bag_messages(bag, ['/h4/state'], start_ns=T0_NS + 500_000_000))
    assert len(late) == 500
    assert all(topic == '/h4/state' for topic, _, _ in late)


def test_options_are_checked_against_the_bag(bag):
    assert check_options(PlayOptions(), bag) == tuple(t.name for t in bag.info.topics)
    assert check_options(PlayOptions(topics=('/diagnostics', '/h4/state')), bag) == (
        '/h4/state',
        '/diagnostics',
    )
    bad = [
        (PlayOptions(rate=0.0), 'rate 0.0: must be a positive factor'),
        (PlayOptions(rate=float('nan')), 'rate nan'),
        (PlayOptions(start_offset=-1.0), r'start offset -1.0 s: must be >= 0 s'),
        (PlayOptions(start_offset=5.0), r'past the end of the bag \(1\.000 s long\)'),
        (PlayOptions(delay=-0.1), 'delay'),
        (PlayOptions(clock=-40.0), 'clock rate -40.0 Hz'),
        (PlayOptions(topics=('/nope',)), r'topic\(s\) /nope not in'),
    ]
    for options, message in bad:
        with pytest.raises(errors.PlaybackError, match=message):
            check_options(options, bag)


def test_the_timeline_scales_bag_time_by_the_rate():
    tl = Timeline(wall_0=10_000, bag_0=T0_NS, rate=0.5)
    assert tl.due(T0_NS) == 10_000
    assert tl.due(T0_NS + 1_000) == 12_000  # half speed: twice as long
    assert tl.bag_time(12_000) == T0_NS + 1_000
    assert tl.bag_time(0) == T0_NS  # never before the start


def test_timing_statistics_are_exact_then_sampled():
    stats = TimingStats(capacity=1000)
    assert stats.summary().count == 0
    for k in range(100):
        stats.add(k * 1000)
    s = stats.summary()
    assert s.count == 100
    assert s.p50 == pytest.approx(49.5e-6)
    assert s.p99 == pytest.approx(np.percentile(np.arange(100) * 1e-6, 99))
    assert s.max == pytest.approx(99e-6)
    for _ in range(5000):
        stats.add(1000)
    stats.add(10_000_000)
    s = stats.summary()
    assert s.count == 5101
    assert s.max == pytest.approx(0.01)
    assert s.p50 == pytest.approx(1e-6)


def test_playback_keeps_reliability_and_durability_with_a_deep_history():
    rel, be = QosReliability.RELIABLE, QosReliability.BEST_EFFORT
    vol, tl = QosDurability.VOLATILE, QosDurability.TRANSIENT_LOCAL
    assert playback_qos([qos(rel, vol)]) == (True, False, MIN_DEPTH)
    assert playback_qos([qos(rel, tl, 5000)]) == (True, True, 5000)
    assert playback_qos([qos(rel, tl), qos(be, vol)]) == (False, False, MIN_DEPTH)


def test_playback_publishes_every_message_in_order_on_the_timeline(bag):
    got: list[tuple[str, bytes]] = []
    publish = {t: (lambda data, t=t: got.append((t, data))) for t in TOPICS}
    playback = Playback(bag, PlayOptions(rate=50.0), publish, threading.Event())
    assert playback.clock_ns() == bag.info.starting_time  # before playing: the bag's start
    assert playback.play()
    assert playback.finished
    assert playback.error is None
    expected = [(t, data) for t, _, data in bag_messages(bag, list(TOPICS))]
    assert got == expected
    assert playback.played == len(expected) == playback.stats.count
    assert playback.clock_ns() == bag.info.end_time  # the clock stops at the last message
    report = playback.report('h4 play', len(TOPICS))
    assert report.startswith(f'h4 play: played {len(expected)} messages of {len(TOPICS)} topics')
    assert '(rate 50); timing error (publish minus due): p50 ' in report
    assert report.endswith('% more than 1 ms late')


def test_playback_starts_at_the_offset_and_stops_when_asked(bag):
    stop = threading.Event()
    got: list[str] = []

    def publish(_data: bytes) -> None:
        got.append('x')
        if len(got) == 10:
            stop.set()

    options = PlayOptions(rate=1.0, start_offset=0.5)
    playback = Playback(bag, options, dict.fromkeys(TOPICS, publish), stop)
    assert playback.bag_0 == bag.info.starting_time + 500_000_000
    assert not playback.play()
    assert not playback.finished
    # the messages already due go out; the next sleep sees the stop
    assert 10 <= len(got) == playback.played < bag.info.message_count // 2
    assert playback.report('h4 play', 1).startswith(f'h4 play: stopped after {len(got)} messages')


def test_the_play_command_refuses_bad_arguments_before_starting_ros(bag, tmp_path, capsys):
    from h4_control.operator.cli import main as h4_main

    assert h4_main(['play', str(tmp_path / 'nope')]) == 1
    assert 'not found' in capsys.readouterr().err
    assert h4_main(['play', str(bag.path), '--rate', '0']) == 1
    assert 'rate 0.0: must be a positive factor' in capsys.readouterr().err
    assert h4_main(['play', str(bag.path), '--topics', '/nope']) == 1
    assert '/nope not in' in capsys.readouterr().err
    assert h4_main(['play']) == 2
    assert h4_main(['play', '--help']) == 0
    out = capsys.readouterr().out
    for option in (
        '--rate',
        '--loop',
        '--topics',
        '--start-offset',
        '--clock',
        '--delay',
        '--wait-for-subscribers',
    ):
        assert option in out
    assert '(s, default 0)' in out  # the command line says its units
