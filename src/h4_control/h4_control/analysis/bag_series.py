"""Reading a recorded h4 run: the bag's topics as numpy arrays, one series per message type.

:func:`read_bag` opens a rosbag2 bag (MCAP or SQLite, any directory ``ros2 bag`` or the
``recorder`` node wrote; :func:`~.bagdir.open_bag` says what is wrong with one that is not
whole) and returns the ControllerState, EncoderCounts, DriveCommand and LoopStats series it
finds; a topic the bag lacks gives ``None``. The message definitions are the ones the bag
embeds. MCAP bags are decoded in bulk (:mod:`.cdr`): no Python call per message.

Times: ``t`` (s) is each message's header stamp (the publisher's clock; the bag's log time
where a stamp is zero), counted from a single origin ``t0_ns`` shared by every series: the
first ControllerState stamp when there is one, else the earliest stamp of the bag.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

from h4_control.errors import BagError, EmptyBagError, MissingTopicError
from h4_control.interfaces import LOOP_STATS_FIGURES, STATE_ROW_NAMES
from h4_control.recording.bagdir import BagDirectory, open_bag
from h4_control.recording.cdr import decode_fixed, fixed_layout
from h4_control.recording.mcap_reader import McapFile
from h4_control.recording.writer import PUBLISHER_SEQUENCE_KEY

if TYPE_CHECKING:
    from collections.abc import Mapping

    from rosbags.typesys.store import Typestore

    from h4_control.recording.mcap_reader import ChannelRecords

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
    """``/h4/state`` (ControllerState), N samples; rows in stamp order.

    The (N, 4) fields from ``q`` to ``voltage`` are the controller's state rows
    (:data:`h4_control.interfaces.STATE_ROWS`: same names, order and units).
    """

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
    # (N,) uint64: the cycle the trajectory was read at, the robot's time (it waits while the
    # realtime drive stalls); a bag recorded before the field existed gives ``cycle``.
    trajectory_cycle: np.ndarray | None = None


class EncoderSeries(NamedTuple):
    """``/h4/drive/encoders`` (EncoderCounts)."""

    t: FloatArray  # (N,) s from t0
    seq: np.ndarray  # (N,) uint64
    counts: np.ndarray  # (N, 4) int64, 654000 per revolution
    command_seq: np.ndarray  # (N,) uint64
    status: np.ndarray  # (N,) uint8, EncoderCounts.STATUS_* bits
    vacuum: np.ndarray  # (N,) bool, the gripper's vacuum as the drive applied it


class CommandSeries(NamedTuple):
    """``/h4/drive/command`` (DriveCommand)."""

    t: FloatArray  # (N,) s from t0
    seq: np.ndarray  # (N,) uint64
    voltage: FloatArray  # (N, 4) V
    enable: np.ndarray  # (N,) bool
    vacuum: np.ndarray  # (N,) bool, the gripper's vacuum output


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
    files: tuple[Path, ...] = ()  # the storage files read
    # Topic -> the publisher's sequence number of each message of its series (same order),
    # for the topics whose single publisher numbered them (see .loss); empty otherwise.
    publisher_sequence: Mapping[str, np.ndarray] | None = None


# Per topic: the expected type and the fields of its series (name -> dtype), in order.
_FIELDS: dict[str, tuple[str, dict[str, Any]]] = {
    STATE_TOPIC: (
        STATE_TYPE,
        {
            'cycle': np.uint64,
            'mode': np.uint8,
            **dict.fromkeys(STATE_ROW_NAMES, np.float64),
            'lateness': np.float64,
            'compute_time': np.float64,
            'trajectory_cycle': np.uint64,
        },
    ),
    ENCODERS_TOPIC: (
        ENCODERS_TYPE,
        {
            'seq': np.uint64,
            'counts': np.int64,
            'command_seq': np.uint64,
            'status': np.uint8,
            'vacuum': bool,
        },
    ),
    COMMAND_TOPIC: (
        COMMAND_TYPE,
        {'seq': np.uint64, 'voltage': np.float64, 'enable': bool, 'vacuum': bool},
    ),
    LOOP_STATS_TOPIC: (
        LOOP_STATS_TYPE,
        {
            'cycles': np.uint64,
            'overruns': np.uint64,
            **dict.fromkeys(LOOP_STATS_FIGURES, np.float64),
        },
    ),
}
_MATRIX_FIELDS = frozenset({*STATE_ROW_NAMES, 'counts'})
# Fields added to a message after bags were recorded with it: read as this value from an
# older bag, whose message definition does not have them.
_LATER_FIELDS: Mapping[str, Any] = {'vacuum': False}
# Fields added later that an older bag reads as a copy of another field of its message.
_LATER_COPIES: Mapping[str, str] = {'trajectory_cycle': 'cycle'}
_SERIES = {
    STATE_TOPIC: StateSeries,
    ENCODERS_TOPIC: EncoderSeries,
    COMMAND_TOPIC: CommandSeries,
    LOOP_STATS_TOPIC: LoopStatsSeries,
}


class _Part(NamedTuple):
    """Messages of one topic from one file: stamps (or log times), log times, columns."""

    stamp_ns: np.ndarray  # (N,) int64
    columns: dict[str, np.ndarray]
    sequence: np.ndarray | None = None  # (N,) uint32, the MCAP sequence numbers


def _columns_from_records(records: np.ndarray, fields: Mapping[str, Any]) -> dict[str, np.ndarray]:
    names = records.dtype.names or ()
    out = {}
    for f, dt in fields.items():
        if f not in names and f in _LATER_COPIES:
            out[f] = np.asarray(records[_LATER_COPIES[f]], dtype=dt)
        elif f not in names and f in _LATER_FIELDS:
            out[f] = np.full(records.shape[0], _LATER_FIELDS[f], dtype=dt)
        else:
            out[f] = np.asarray(records[f], dtype=dt)
    return out


def _columns_from_messages(msgs: list[Any], fields: Mapping[str, Any]) -> dict[str, np.ndarray]:
    out = {}
    for f, dt in fields.items():
        if f in _MATRIX_FIELDS:
            out[f] = (
                np.stack([np.asarray(getattr(m, f), dtype=dt) for m in msgs])
                if msgs
                else np.zeros((0, 4), dtype=dt)
            )
        elif f in _LATER_FIELDS:
            out[f] = np.array([getattr(m, f, _LATER_FIELDS[f]) for m in msgs], dtype=dt)
        elif f in _LATER_COPIES:
            copy = _LATER_COPIES[f]
            out[f] = np.array([getattr(m, f, getattr(m, copy)) for m in msgs], dtype=dt)
        else:
            out[f] = np.array([getattr(m, f) for m in msgs], dtype=dt)
    return out


def _stamps(sec: np.ndarray, nanosec: np.ndarray, log_ns: np.ndarray) -> np.ndarray:
    """Header stamps (ns since the epoch), the log time where a stamp is zero."""
    stamp = sec.astype(np.int64) * 1_000_000_000 + nanosec.astype(np.int64)
    return np.where(stamp != 0, stamp, log_ns.astype(np.int64))


def _check_type(path: Path, topic: str, msgtype: str) -> None:
    expected = _FIELDS[topic][0]
    if msgtype != expected:
        msg = f'{topic} in {path} has type {msgtype}, expected {expected}'
        raise BagError(msg)


@functools.lru_cache(maxsize=64)
def _parsed_definition(name: str, text: bytes) -> dict[str, Any]:
    """The types of a ``ros2msg`` schema (parsed once per definition: parsing is slow)."""
    from rosbags.typesys import get_types_from_msg

    return dict(get_types_from_msg(text.decode(), name))


def _read_mcap(
    bag: BagDirectory,
) -> tuple[dict[str, list[_Part]], dict[str, tuple[str, int]], int, int]:
    """The h4 topics of an MCAP bag, decoded in bulk where the type has a fixed layout."""
    from rosbags.typesys import Stores, get_typestore

    parts: dict[str, list[_Part]] = {t: [] for t in _FIELDS}
    topics: dict[str, tuple[str, int]] = {}
    start, end = 2**63, 0
    for file in bag.files:
        with McapFile(file) as mcap:
            counts = mcap.counts()
            stats = mcap.statistics
            if stats is not None and stats.message_count:
                start = min(start, stats.message_start_time)
                end = max(end, stats.message_end_time)
            wanted: dict[int, str] = {}
            for cid, channel in mcap.channels.items():
                schema = mcap.schemas.get(channel.schema_id)
                msgtype = schema.name if schema is not None else '?'
                old = topics.get(channel.topic, (msgtype, 0))
                topics[channel.topic] = (old[0], old[1] + counts.get(cid, 0))
                if channel.topic in _FIELDS:
                    _check_type(bag.path, channel.topic, msgtype)
                    wanted[cid] = channel.topic
            if not wanted:
                continue
            typestore = get_typestore(Stores.EMPTY)
            for cid in wanted:
                schema = mcap.schemas[mcap.channels[cid].schema_id]
                typestore.register(_parsed_definition(schema.name, schema.data))
            for cid, found in mcap.channel_records(wanted).items():
                topic = wanted[cid]
                msgtype, fields = _FIELDS[topic]
                parts[topic].append(_decode(typestore, msgtype, fields, found))
    return parts, topics, (start if end else 0), end


def _decode(
    typestore: Typestore, msgtype: str, fields: Mapping[str, Any], found: ChannelRecords
) -> _Part:
    """Decode one channel's messages: in bulk (fixed layout), else one by one (rosbags)."""
    layout = fixed_layout(typestore, msgtype)
    records = None
    if layout is not None and isinstance(found.data, np.ndarray):
        records = decode_fixed(found.data, layout)
    if records is not None:
        stamp = _stamps(records['stamp.sec'], records['stamp.nanosec'], found.log_time)
        return _Part(stamp, _columns_from_records(records, fields), found.sequence)
    rows = found.data if isinstance(found.data, list) else [bytes(r) for r in found.data]
    msgs: list[Any] = [typestore.deserialize_cdr(raw, msgtype) for raw in rows]
    sec = np.array([m.stamp.sec for m in msgs], dtype=np.int64)
    nsec = np.array([m.stamp.nanosec for m in msgs], dtype=np.int64)
    return _Part(
        _stamps(sec, nsec, found.log_time), _columns_from_messages(msgs, fields), found.sequence
    )


def _read_rosbags(
    bag: BagDirectory,
) -> tuple[dict[str, list[_Part]], dict[str, tuple[str, int]], int, int]:
    """The h4 topics of any bag rosbags reads (SQLite 3 storage), one message at a time."""
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.rosbag2 import ReaderError

    collected: dict[str, list[tuple[int, Any]]] = {t: [] for t in _FIELDS}
    try:
        with AnyReader([bag.path]) as reader:
            topics = {
                name: (info.msgtype or '?', info.msgcount) for name, info in reader.topics.items()
            }
            for topic, (msgtype, _) in topics.items():
                if topic in _FIELDS:
                    _check_type(bag.path, topic, msgtype)
            wanted = [c for c in reader.connections if c.topic in _FIELDS]
            for connection, log_ns, raw in reader.messages(connections=wanted):
                collected[connection.topic].append(
                    (log_ns, reader.deserialize(raw, connection.msgtype))
                )
            start = reader.start_time if reader.message_count else 0
            end = reader.end_time - 1 if reader.message_count else 0
    except (AnyReaderError, ReaderError) as err:
        msg = f'cannot read the bag {str(bag.path)!r}: {err}'
        raise BagError(msg) from None
    parts: dict[str, list[_Part]] = {}
    for topic, items in collected.items():
        msgs = [m for _, m in items]
        log = np.array([t for t, _ in items], dtype=np.int64)
        sec = np.array([m.stamp.sec for m in msgs], dtype=np.int64)
        nsec = np.array([m.stamp.nanosec for m in msgs], dtype=np.int64)
        parts[topic] = [
            _Part(_stamps(sec, nsec, log), _columns_from_messages(msgs, _FIELDS[topic][1]))
        ]
    return parts, topics, start, end


def read_bag(path: Path | str) -> BagData:
    """Read the h4 topics of a bag into numpy arrays.

    MCAP bags are read with :class:`~h4_control.recording.mcap_reader.McapFile` and their
    fixed-size messages decoded in bulk (:mod:`.cdr`, with the definitions the bag embeds);
    other storage (SQLite 3) through rosbags' ``AnyReader``. Both give the same arrays.

    Args:
        path: the bag directory (``metadata.yaml`` and its storage files).

    Returns:
        The series of each h4 topic present (None for an absent one) and the bag's topics.

    Raises:
        BagError: ``path`` is not a directory, not a rosbag2 bag, or cannot be decoded; a
            known topic recorded with an unexpected message type.
        IncompleteBagError: the recording did not finish (no metadata, a file cut short):
            the message says to run ``h4 bag recover``.
    """
    bag = open_bag(path)
    numbered = set(bag.info.custom_data.get(PUBLISHER_SEQUENCE_KEY, '').split())
    if bag.info.storage_identifier == 'mcap':
        parts, topics, start, end = _read_mcap(bag)
    else:
        parts, topics, start, end = _read_rosbags(bag)

    joined: dict[str, _Part] = {}
    for topic, found in parts.items():
        if not found:
            continue
        stamp = np.concatenate([p.stamp_ns for p in found])
        order = np.argsort(stamp, kind='stable')
        columns = {
            f: np.concatenate([p.columns[f] for p in found])[order] for f in found[0].columns
        }
        sequence = None
        if len(found) == 1 and found[0].sequence is not None:  # one file: one publisher run
            sequence = found[0].sequence[order]
        joined[topic] = _Part(stamp[order], columns, sequence)
    if STATE_TOPIC in joined and joined[STATE_TOPIC].stamp_ns.size:
        t0_ns = int(joined[STATE_TOPIC].stamp_ns[0])
    else:
        firsts = [int(p.stamp_ns[0]) for p in joined.values() if p.stamp_ns.size]
        t0_ns = min(firsts) if firsts else start

    series: dict[str, Any] = {}
    for topic in _FIELDS:
        part = joined.get(topic)
        if part is None:
            series[topic] = (
                None
                if topic not in topics
                else _SERIES[topic](t=np.zeros(0), **_columns_from_messages([], _FIELDS[topic][1]))
            )
            continue
        t = (part.stamp_ns - t0_ns) * 1e-9
        series[topic] = _SERIES[topic](t=t, **part.columns)
    return BagData(
        path=bag.path,
        t0_ns=int(t0_ns),
        duration=(end - start) * 1e-9 if end else 0.0,
        topics=topics,
        state=series[STATE_TOPIC],
        encoders=series[ENCODERS_TOPIC],
        commands=series[COMMAND_TOPIC],
        loop_stats=series[LOOP_STATS_TOPIC],
        files=bag.files,
        publisher_sequence={
            topic: part.sequence
            for topic, part in joined.items()
            if part.sequence is not None and topic in numbered
        },
    )


def require_state(data: BagData) -> StateSeries:
    """Return the ControllerState series of ``data``.

    Raises:
        EmptyBagError: the bag holds no message at all.
        MissingTopicError: the bag has no ``/h4/state`` messages.
    """
    if not any(n for _, n in data.topics.values()):
        files = ', '.join(str(f) for f in data.files) or str(data.path)
        msg = (
            f'bag {data.path} is empty: {files} holds no messages '
            f'({len(data.topics)} topic(s) declared): the recording stopped before anything '
            'was published; record again while the graph runs'
        )
        raise EmptyBagError(msg)
    if data.state is None or data.state.t.size == 0:
        present = ', '.join(sorted(data.topics)) or 'no topics'
        msg = (
            f'bag {data.path} has no {STATE_TOPIC} messages ({present}): record the '
            f'controller with `ros2 run h4_control recorder` while it runs'
        )
        raise MissingTopicError(msg)
    return data.state
