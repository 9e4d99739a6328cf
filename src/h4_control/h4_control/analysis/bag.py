"""Reading a recorded h4 run: the bag's topics as numpy arrays, one series per message type.

:func:`read_bag` opens a rosbag2 bag (MCAP or SQLite, any directory ``ros2 bag`` or the
``recorder`` node wrote) with rosbags' :class:`~rosbags.highlevel.AnyReader`, which registers
the message definitions the bag embeds, and returns the ControllerState, EncoderCounts,
DriveCommand and LoopStats series it finds; a topic the bag lacks gives ``None``.

Times: ``t`` (s) is each message's header stamp (the publisher's clock; the bag's log time
where a stamp is zero), counted from a single origin ``t0_ns`` shared by every series: the
first ControllerState stamp when there is one, else the earliest stamp of the bag.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from h4_control.analysis.errors import BagError, MissingTopicError

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping

__all__ = [
    "BagData",
    "CommandSeries",
    "EncoderSeries",
    "LoopStatsSeries",
    "StateSeries",
    "read_bag",
    "require_state",
]

STATE_TOPIC = '/h4/state'
ENCODERS_TOPIC = '/h4/drive/encoders'
COMMAND_TOPIC = '/h4/drive/command'
LOOP_STATS_TOPIC = '/h4/loop_stats'

STATE_TYPE = 'h4_interfaces/msg/ControllerState'
ENCODERS_TYPE = 'h4_interfaces/msg/EncoderCounts'
COMMAND_TYPE = 'h4_interfaces/msg/DriveCommand'
LOOP_STATS_TYPE = 'h4_interfaces/msg/LoopStats'

FloatArray = np.ndarray  # float64 arrays: (N,) or (N, 4)


class StateSeries(NamedTuple):
    """``/h4/state`` (ControllerState), N samples; rows in stamp order."""

    t: FloatArray  # (N,) s from t0
    cycle: np.ndarray  # (N,) uint64
    mode: np.ndarray  # (N,) uint8, ControllerState.MODE_*
    q: FloatArray  # (N, 4) rad, measured
    q_desired: FloatArray  # (N, 4) rad
    qd: FloatArray  # (N, 4) rad/s, estimated
    qd_desired: FloatArray  # (N, 4) rad/s
    x: FloatArray  # (N, 4) x, y, z (m), theta (rad), from FK of the measured q
    x_desired: FloatArray  # (N, 4) m, m, m, rad
    voltage: FloatArray  # (N, 4) V
    lateness: FloatArray  # (N,) s
    compute_time: FloatArray  # (N,) s


class EncoderSeries(NamedTuple):
    """``/h4/drive/encoders`` (EncoderCounts)."""

    t: FloatArray  # (N,) s from t0
    seq: np.ndarray  # (N,) uint64
    counts: np.ndarray  # (N, 4) int64, 654000 per revolution
    command_seq: np.ndarray  # (N,) uint64
    status: np.ndarray  # (N,) uint8, EncoderCounts.STATUS_* bits


class CommandSeries(NamedTuple):
    """``/h4/drive/command`` (DriveCommand)."""

    t: FloatArray  # (N,) s from t0
    seq: np.ndarray  # (N,) uint64
    voltage: FloatArray  # (N, 4) V
    enable: np.ndarray  # (N,) bool


class LoopStatsSeries(NamedTuple):
    """``/h4/loop_stats`` (LoopStats), one sample per window (1 Hz)."""

    t: FloatArray  # (N,) s from t0
    cycles: np.ndarray  # (N,) uint64
    overruns: np.ndarray  # (N,) uint64
    period: FloatArray  # (N,) s, target
    lateness_p50: FloatArray  # (N,) s
    lateness_p99: FloatArray  # (N,) s
    lateness_max: FloatArray  # (N,) s
    compute_p50: FloatArray  # (N,) s
    compute_p99: FloatArray  # (N,) s
    compute_max: FloatArray  # (N,) s


class BagData(NamedTuple):
    """What :func:`read_bag` found in a bag."""

    path: Path
    t0_ns: int  # ns since the epoch, origin of every ``t``
    duration: float  # s, first to last message of the bag (log times)
    topics: Mapping[str, tuple[str, int]]  # topic -> (type, message count), every topic
    state: StateSeries | None
    encoders: EncoderSeries | None
    commands: CommandSeries | None
    loop_stats: LoopStatsSeries | None


def _stamp_ns(msg: Any) -> int:
    return int(msg.stamp.sec) * 1_000_000_000 + int(msg.stamp.nanosec)


def _vec(msgs: list[Any], field: str, dtype: Any = np.float64) -> np.ndarray:
    return np.array([getattr(m, field) for m in msgs], dtype=dtype)


def _mat(msgs: list[Any], field: str, dtype: Any = np.float64) -> np.ndarray:
    if not msgs:
        return np.zeros((0, 4), dtype=dtype)
    return np.stack([np.asarray(getattr(m, field), dtype=dtype) for m in msgs])


_BUILDERS: dict[str, tuple[str, Callable[[list[Any]], dict[str, np.ndarray]]]] = {
    STATE_TOPIC: (
        STATE_TYPE,
        lambda m: {
            'cycle': _vec(m, 'cycle', np.uint64),
            'mode': _vec(m, 'mode', np.uint8),
            **{f: _mat(m, f) for f in ('q', 'q_desired', 'qd', 'qd_desired', 'x',
                                       'x_desired', 'voltage')},
            'lateness': _vec(m, 'lateness'),
            'compute_time': _vec(m, 'compute_time'),
        },
    ),
    ENCODERS_TOPIC: (
        ENCODERS_TYPE,
        lambda m: {
            'seq': _vec(m, 'seq', np.uint64),
            'counts': _mat(m, 'counts', np.int64),
            'command_seq': _vec(m, 'command_seq', np.uint64),
            'status': _vec(m, 'status', np.uint8),
        },
    ),
    COMMAND_TOPIC: (
        COMMAND_TYPE,
        lambda m: {
            'seq': _vec(m, 'seq', np.uint64),
            'voltage': _mat(m, 'voltage'),
            'enable': _vec(m, 'enable', bool),
        },
    ),
    LOOP_STATS_TOPIC: (
        LOOP_STATS_TYPE,
        lambda m: {
            'cycles': _vec(m, 'cycles', np.uint64),
            'overruns': _vec(m, 'overruns', np.uint64),
            **{f: _vec(m, f) for f in ('period', 'lateness_p50', 'lateness_p99',
                                       'lateness_max', 'compute_p50', 'compute_p99',
                                       'compute_max')},
        },
    ),
}
_SERIES = {
    STATE_TOPIC: StateSeries,
    ENCODERS_TOPIC: EncoderSeries,
    COMMAND_TOPIC: CommandSeries,
    LOOP_STATS_TOPIC: LoopStatsSeries,
}


def read_bag(path: Path | str) -> BagData:
    """Read the h4 topics of a bag into numpy arrays.

    Args:
        path: the bag directory (``metadata.yaml`` and its storage files).

    Returns:
        The series of each h4 topic present (None for an absent one) and the bag's topics.

    Raises:
        BagError: ``path`` is not a directory, not a rosbag2 bag, or cannot be decoded; a
            known topic recorded with an unexpected message type.
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    path = Path(path)
    if not path.exists():
        msg = f'bag {str(path)!r} not found'
        raise BagError(msg)
    if not path.is_dir() or not (path / 'metadata.yaml').is_file():
        msg = f'{str(path)!r} is not a rosbag2 bag (a directory with metadata.yaml)'
        raise BagError(msg)

    collected: dict[str, list[tuple[int, Any]]] = {t: [] for t in _BUILDERS}
    try:
        with AnyReader([path]) as reader:
            topics = {name: (info.msgtype or '?', info.msgcount)
                      for name, info in reader.topics.items()}
            for topic, (msgtype, _) in topics.items():
                if topic in _BUILDERS and msgtype != _BUILDERS[topic][0]:
                    msg = (f'{topic} in {path} has type {msgtype}, '
                           f'expected {_BUILDERS[topic][0]}')
                    raise BagError(msg)
            wanted = [c for c in reader.connections if c.topic in _BUILDERS]
            for connection, log_ns, raw in reader.messages(connections=wanted):
                msg_obj = reader.deserialize(raw, connection.msgtype)
                stamp = _stamp_ns(msg_obj)
                collected[connection.topic].append((stamp or log_ns, msg_obj))
            duration = reader.duration * 1e-9 if reader.message_count else 0.0
            bag_start = reader.start_time if reader.message_count else 0
    except (AnyReaderError, ReaderError) as err:
        msg = f'cannot read the bag {str(path)!r}: {err}'
        raise BagError(msg) from None

    for items in collected.values():
        items.sort(key=lambda item: item[0])
    firsts = [items[0][0] for items in collected.values() if items]
    if collected[STATE_TOPIC]:
        t0_ns = collected[STATE_TOPIC][0][0]
    else:
        t0_ns = min(firsts) if firsts else bag_start

    series: dict[str, Any] = {}
    for topic, items in collected.items():
        if not items and topic not in topics:
            series[topic] = None
            continue
        msgs = [m for _, m in items]
        t = (np.array([s for s, _ in items], dtype=np.int64) - t0_ns) * 1e-9
        series[topic] = _SERIES[topic](t=t, **_BUILDERS[topic][1](msgs))
    return BagData(
        path=path,
        t0_ns=int(t0_ns),
        duration=duration,
        topics=topics,
        state=series[STATE_TOPIC],
        encoders=series[ENCODERS_TOPIC],
        commands=series[COMMAND_TOPIC],
        loop_stats=series[LOOP_STATS_TOPIC],
    )


def require_state(data: BagData) -> StateSeries:
    """Return the ControllerState series of ``data``.

    Raises:
        MissingTopicError: the bag has no ``/h4/state`` messages.
    """
    if data.state is None or data.state.t.size == 0:
        present = ', '.join(sorted(data.topics)) or 'no topics'
        msg = (f'bag {data.path} has no {STATE_TOPIC} messages ({present}): record the '
               f'controller with `ros2 run h4_control recorder` while it runs')
        raise MissingTopicError(msg)
    return data.state
