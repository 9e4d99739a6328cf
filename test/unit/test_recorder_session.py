"""The recorder's session without ROS: takes, DDS sequence gaps, full queues, one bag at a time."""

from __future__ import annotations

import threading
from datetime import UTC, datetime
from pathlib import Path

import pytest

pytest.importorskip('rosbags')

from h4_control.errors import RecordingError
from h4_control.recording.bagdir import bag_name_problem, default_output, open_bag
from h4_control.recording.session import (
    PARAMETERS,
    QOS_DEPTH,
    OpenBag,
    Session,
    TopicRecord,
    check_parameters,
)
from h4_control.recording.typestore import h4_typestore, message_definition, new_message
from h4_control.recording.writer import PUBLISHER_SEQUENCE_KEY, BagSink, TopicSelection

ENC = 'h4_interfaces/msg/EncoderCounts'
T0 = 1_700_000_000_000_000_000


class FakeHandle:
    """An rclpy subscription handle: ``take_message`` pops what was queued, then None."""

    def __init__(self) -> None:
        self.queue: list[tuple[bytes, dict[str, int]]] = []
        self.fail: Exception | None = None

    def __enter__(self) -> FakeHandle:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def take_message(self, _msg_type: type, raw: bool):
        assert raw
        if self.fail is not None:
            raise self.fail
        return self.queue.pop(0) if self.queue else None


class FakeSubscription:
    def __init__(self) -> None:
        self.handle = FakeHandle()
        self.msg_type = object

    def send(self, data: bytes, seq: int, received: int) -> None:
        info = {
            'received_timestamp': received,
            'source_timestamp': received - 100,
            'publication_sequence_number': seq,
        }
        self.handle.queue.append((data, info))


class Lines:
    """A logger that keeps its lines."""

    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, message: str, /) -> None:
        self.lines.append(('info', message))

    def warning(self, message: str, /) -> None:
        self.lines.append(('warning', message))

    def error(self, message: str, /) -> None:
        self.lines.append(('error', message))


@pytest.fixture(scope='module')
def typestore():
    return h4_typestore()


@pytest.fixture
def record(typestore):
    msgdef, type_hash = message_definition(typestore, ENC)
    return TopicRecord(ENC, msgdef, type_hash, (), True)


def _cdr(typestore, seq):
    msg = new_message(typestore, ENC, seq=seq)
    return bytes(typestore.serialize_cdr(msg, ENC))


def session(log=None):
    return Session(TopicSelection(['/h4/*']), 0.025, '/h4/recorder', log or Lines())


def test_gaps_are_counted_by_sequence_number_until_the_numbers_go_back(tmp_path, record):
    bag = OpenBag(BagSink(tmp_path / 'run'))
    bag.add_topic('/h4/enc', record)
    assert bag.dds_last == {'/h4/enc': -1}
    assert bag.dds_gaps == {'/h4/enc': 0}
    bag.count_gaps('/h4/enc', [5, 6, 8, 9])  # the first number is where counting starts
    bag.count_gaps('/h4/enc', [12])
    assert bag.dds_gaps == {'/h4/enc': 3}
    assert bag.dds_last == {'/h4/enc': 12}
    bag.count_gaps('/h4/enc', [13, 3])  # a new publisher: the topic is no longer followed
    assert bag.dds_gaps == {}
    assert bag.dds_last == {}
    bag.sink.close()


def test_a_topic_with_several_publishers_is_not_followed(tmp_path, record):
    bag = OpenBag(BagSink(tmp_path / 'run'))
    bag.add_topic('/h4/enc', record._replace(single_publisher=False))
    assert bag.dds_last == {}
    assert bag.dds_gaps == {}
    bag.sink.close()


def test_a_session_takes_into_one_bag_and_reports_the_gaps(tmp_path, typestore, record):
    log = Lines()
    s = session(log)
    assert s.status() == (False, 'idle; no bag recorded yet')
    sub = FakeSubscription()
    sub.send(_cdr(typestore, 0), 1, T0)  # before the start: taken and dropped
    assert s.add('/h4/enc', record, sub)
    text = s.start(tmp_path / 'run')
    assert text == f'recording to {tmp_path / "run"}/ (MCAP): /h4/*'
    assert not sub.handle.queue
    with pytest.raises(RecordingError, match='already recording'):
        s.start(tmp_path / 'other')
    for seq in (2, 3, 5, 6):  # 4 never arrives
        sub.send(_cdr(typestore, seq), seq, T0 + seq)
    with s.lock:
        s.take_all()
    recording, status = s.status()
    assert recording
    assert status.startswith(f'recording to {tmp_path / "run"}/ for ')
    assert '1 topics, 4 messages received' in status
    summary = s.stop(' on request')
    assert s.bag is None
    assert s.last_closed == summary
    assert summary.startswith(f'bag {tmp_path / "run"}/ closed on request: 4 messages received')
    assert ('info', summary) in log.lines
    assert any('1 never received (DDS sequence gaps)' in line for _, line in log.lines)
    assert s.stop() == ''  # nothing to stop
    custom = open_bag(tmp_path / 'run').info.custom_data
    assert custom['recorded_by'] == '/h4/recorder'
    assert custom['dds_sequence_gaps'] == '/h4/enc=1'
    assert custom[PUBLISHER_SEQUENCE_KEY] == '/h4/enc'
    assert custom['flush_period'] == '0.025 s'
    assert 'reader_queue_full' not in custom


def test_a_full_reader_queue_is_counted_and_said(tmp_path, typestore, record):
    log = Lines()
    s = session(log)
    sub = FakeSubscription()
    s.add('/h4/enc', record._replace(single_publisher=False), sub)
    s.start(tmp_path / 'run')
    data = _cdr(typestore, 0)
    for k in range(QOS_DEPTH):
        sub.send(data, k + 1, T0 + k)
    with s.lock:
        s.take_all()
    s.stop()
    assert s.bag is None
    assert open_bag(tmp_path / 'run').info.custom_data['reader_queue_full'] == '/h4/enc=1'
    assert any(level == 'warning' and 'was full at 1 take(s)' in t for level, t in log.lines)


def test_the_take_loop_takes_until_stopped_and_times_the_takes(tmp_path, typestore, record):
    s = session()
    sub = FakeSubscription()
    s.add('/h4/enc', record, sub)
    s.start(tmp_path / 'run')
    stop = threading.Event()
    failures: list[Exception] = []
    taker = threading.Thread(target=s.take_loop, args=(stop, failures.append))
    taker.start()
    sub.send(_cdr(typestore, 1), 1, T0)
    for _ in range(200):  # 2 s at most
        if not sub.handle.queue and s.bag is not None and s.bag.longest_take_gap > 0.0:
            break
        stop.wait(0.01)
    stop.set()
    taker.join(2.0)
    assert not taker.is_alive()
    assert not failures
    assert s.bag is not None
    assert s.bag.longest_take_gap > 0.0
    assert s.bag.sink.counts()[0] == 1
    s.stop()


def test_a_failed_take_ends_the_loop_and_is_reported(tmp_path, record):
    s = session()
    sub = FakeSubscription()
    sub.handle.fail = RuntimeError('context gone')
    s.add('/h4/enc', record, sub)
    failures: list[Exception] = []
    s.take_loop(threading.Event(), failures.append)  # returns at the first take
    assert [str(f) for f in failures] == ['context gone']


def test_a_closed_session_takes_no_new_subscription(tmp_path, record):
    s = session()
    s.closed = True
    assert not s.add('/h4/enc', record, FakeSubscription())
    assert s.subscriptions == {}
    assert s.topics == {}
    s.take_loop(threading.Event(), pytest.fail)  # returns at once


def test_progress_is_said_every_period_while_recording(tmp_path, record):
    s = session()
    assert s.progress() is None  # not yet a period, and no bag
    s._last_progress -= 20.0
    assert s.progress() is None  # no bag: the period is not used up
    s.start(tmp_path / 'run')
    assert s.progress() == '0 topics: 0 messages received, 0 written, 0 queued'
    assert s.progress() is None
    s.stop()


def test_recorder_parameters_out_of_range_are_refused():
    p = {name: default for name, default, _ in PARAMETERS}
    check_parameters(p)
    for name, value, match in (
        ('flush_period', -1.0, 'flush_period -1.0 s'),
        ('flush_period', float('nan'), 'flush_period nan s'),
        ('max_duration', float('inf'), 'max_duration inf s'),
        ('niceness', 20, 'niceness 20: must be in 0..19'),
        ('rt_priority', 99, 'rt_priority 99: must be in 0..98'),
    ):
        with pytest.raises(RecordingError, match=match):
            check_parameters({**p, name: value})


def test_bag_names_and_the_default_bag():
    assert default_output(datetime(2024, 5, 6, 7, 8, 9, tzinfo=UTC)) == Path(
        'bags/20240506T070809Z'
    )
    assert bag_name_problem('run_1+2') is None
    for bad in ('a\\b', '.hidden', '-x', 'a b', 'a..b', 'tab\there'):
        assert bag_name_problem(bad) is not None, bad
