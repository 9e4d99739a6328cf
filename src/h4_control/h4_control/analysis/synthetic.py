"""A synthetic h4 run written as a bag: every topic of the graph at its rate, with known moves.

:func:`write_synthetic_run` writes, through the recorder's own
:class:`~h4_control.recording.BagSink`, the paper's typical move there and back with a known
tracking error, optionally with overruns, dropped messages and a move ended by a fault or a
stop; ``python -m h4_control.analysis.synthetic OUT [SECONDS]`` writes one. What it holds:
``doc/analysis.md`` (A synthetic run).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from h4_control.analysis.moves import PAPER_TYPICAL_MOVE
from h4_control.recording.cdr import encode_fixed, fixed_layout
from h4_control.recording.typestore import h4_typestore, message_definition, new_message
from h4_control.recording.writer import DEFAULT_FLUSH_PERIOD, PUBLISHER_SEQUENCE_KEY, BagSink

if TYPE_CHECKING:
    from collections.abc import Iterable, Mapping

__all__ = [
    "BRAKE_TIME",
    "POSITION_ERROR",
    "T0_NS",
    "TOPICS",
    "Ending",
    "SyntheticRun",
    "write_synthetic_run",
]

T0_NS = 1_700_000_000_000_000_000  # ns since the epoch, the run's first deadline
POSITION_ERROR = 0.004  # m, tracking error at mid-move
THETA_ERROR = math.radians(0.5)  # rad
STATE, COMMAND, ENCODERS = ('/h4/state', '/h4/drive/command', '/h4/drive/encoders')
TOPICS: dict[str, str] = {
    STATE: 'h4_interfaces/msg/ControllerState',
    COMMAND: 'h4_interfaces/msg/DriveCommand',
    ENCODERS: 'h4_interfaces/msg/EncoderCounts',
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/h4/nacelle_pose': 'geometry_msgs/msg/PoseStamped',
    '/h4/loop_stats': 'h4_interfaces/msg/LoopStats',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
_JOINTS = np.array(
    [[1.0, 0.2, -2.0, 0.1], [-1.0, 0.3, -2.0, 0.1], [0.2, 1.0, -2.0, -0.1], [0.2, -1.0, -2.0, 0.3]]
)
_ERROR_DIRECTION = np.array([2.0, -1.0, 2.0]) / 3.0
BRAKE_TIME = 0.04  # s, the brake of a stop order, from the move's velocity to rest
FAULT_STATUS = 4  # EncoderCounts.STATUS_OVERTRAVEL, the drive's bits after a fault


class Ending(NamedTuple):
    """An early end of the move in progress at ``t`` (s): ``"fault"`` or ``"stop"``."""

    kind: str
    t: float


class SyntheticRun(NamedTuple):
    """What :func:`write_synthetic_run` wrote."""

    path: Path
    counts: dict[str, int]  # messages written per topic
    published: dict[str, int]  # messages "published" per topic (before any drop)
    skipped: int  # controller deadlines skipped (numbers never published)
    moves: int  # moves started


def _poses(
    t: np.ndarray, move_every: float, ending: Ending | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Desired pose, error and mode at times ``t`` (s): typical moves there and back."""
    a, b = np.array(PAPER_TYPICAL_MOVE.start), np.array(PAPER_TYPICAL_MOVE.end)
    dur = PAPER_TYPICAL_MOVE.duration
    k = np.floor((t - 0.3) / move_every).astype(np.int64)
    tau = np.where(k >= 0, (t - 0.3 - k * move_every) / dur, -1.0)
    frm = np.where((k % 2 == 0)[:, None], a, b)
    to = np.where((k % 2 == 0)[:, None], b, a)
    s = np.clip(tau, 0.0, 1.0)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    x_d = np.where((k >= 0)[:, None], frm + s[:, None] * (to - frm), a)
    moving = (tau >= 0.0) & (tau < 1.0)
    bump = np.where(moving, np.sin(np.pi * np.clip(tau, 0.0, 1.0)) ** 2, 0.0)
    err = np.zeros_like(x_d)
    err[:, :3] = bump[:, None] * POSITION_ERROR * _ERROR_DIRECTION
    err[:, 3] = bump * THETA_ERROR
    mode = np.where(moving, 2, np.where(k >= 0, 3, 1)).astype(np.uint8)
    if ending is not None:
        _end_early(t, move_every, ending, x_d, err, mode)
    return x_d, err, mode


def _end_early(
    t: np.ndarray,
    move_every: float,
    ending: Ending,
    x_d: np.ndarray,
    err: np.ndarray,
    mode: np.ndarray,
) -> None:
    """End the move in progress at ``ending.t`` early; hold still afterwards (in place)."""
    a, b = np.array(PAPER_TYPICAL_MOVE.start), np.array(PAPER_TYPICAL_MOVE.end)
    dur = PAPER_TYPICAL_MOVE.duration
    k = math.floor((ending.t - 0.3) / move_every)
    tau = (ending.t - 0.3 - k * move_every) / dur
    if k < 0 or not 0.0 < tau < 1.0:
        msg = f'no move in progress at {ending.t} s to end early'
        raise ValueError(msg)
    frm, to = (a, b) if k % 2 == 0 else (b, a)
    delta = to - frm
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    bump = math.sin(math.pi * tau) ** 2
    e0 = np.zeros(4)
    e0[:3] = bump * POSITION_ERROR * _ERROR_DIRECTION
    e0[3] = bump * THETA_ERROR
    x0 = frm + s * delta
    late = t >= ending.t
    if ending.kind == 'fault':
        x_d[late] = x0 + e0  # the measured pose, where the robot stopped
        err[late] = 0.0
        mode[late] = 4  # FAULT
        return
    if ending.kind != 'stop':
        msg = f'unknown early end {ending.kind!r}: "fault" or "stop"'
        raise ValueError(msg)
    # Brake: velocity v0 h00 + a0 T h10 (cubic Hermite to rest), integrated in closed form.
    v0 = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / dur * delta
    a0 = (60 * tau - 180 * tau**2 + 120 * tau**3) / dur**2 * delta
    T = BRAKE_TIME
    u = np.clip((t[late] - ending.t) / T, 0.0, 1.0)[:, None]
    h00 = u**4 / 2 - u**3 + u
    h10 = u**4 / 4 - 2 * u**3 / 3 + u**2 / 2
    x_d[late] = x0 + T * (v0 * h00 + a0 * T * h10)
    err[late] = e0 * (1.0 - (10 * u**3 - 15 * u**4 + 6 * u**5))
    mode[late] = np.where(u[:, 0] < 1.0, 5, 3)  # STOPPING while braking, then HOLDING


def write_synthetic_run(
    path: Path | str,
    *,
    duration: float = 2.0,
    move_every: float = 1.0,
    overruns: Mapping[int, int] | None = None,
    drop: Mapping[str, Iterable[int]] | None = None,
    flush_period: float = DEFAULT_FLUSH_PERIOD,
    chunk_size: int = 16 * 1024,
    publisher_sequence: bool = True,
    seed: int = 1,
    ending: Ending | None = None,
) -> SyntheticRun:
    """Write a synthetic run of ``duration`` s to the new bag directory ``path``.

    Args:
        path: the bag directory to create.
        duration: length of the run (s).
        move_every: a typical move starts every this many seconds, from 0.3 s (s).
        overruns: deadline index -> deadlines the controller skips right after it.
        drop: topic -> indexes (in publication order) of messages left out of the bag.
        flush_period: the sink's flush period (s).
        chunk_size: the sink's chunk size (bytes); the default, 16 KiB, is about 25 ms of
            the graph's traffic, the chunks a recorder with a 25 ms flush period writes.
        publisher_sequence: give each message its publisher's sequence number (1, 2, ... in
            publication order, dropped ones included) as the recorder does, and name the
            topics in ``custom_data``; False: the bag's own count, as other writers do.
        seed: of the random loop lateness.
        ending: end the move in progress at that time early (a fault or a stop order).

    Returns:
        The path and the counts.
    """
    rng = np.random.default_rng(seed)
    ts = h4_typestore()
    n = round(duration * 1000)
    skip = np.zeros(n + 1, dtype=np.int64)
    for d, count in (overruns or {}).items():
        if 0 <= d < n:
            skip[d + 1] += count
    # Deadline index of each cycle run: cycle k runs at k + overruns before it.
    deadlines = np.arange(n) + np.cumsum(skip[:n])
    deadlines = deadlines[deadlines < n]
    m = deadlines.size
    t = deadlines * 1e-3
    stamp_ns = T0_NS + deadlines * 1_000_000
    x_d, err, mode = _poses(t, move_every, ending)
    x = x_d + err
    q_d = x_d @ _JOINTS.T
    q = x @ _JOINTS.T
    lateness = rng.uniform(5e-6, 80e-6, m)
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)

    def fixed(msgtype: str, **fields: np.ndarray) -> list[bytes]:
        layout = fixed_layout(ts, msgtype)
        assert layout is not None
        assert layout.names is not None
        assert layout.fields is not None
        names = [k for k in layout.names if k != '_cdr_header']
        rec = np.zeros(
            len(next(iter(fields.values()))), dtype=[(k, layout.fields[k][0]) for k in names]
        )
        for key, value in fields.items():
            rec[key] = value
        rows = encode_fixed(rec, layout)
        return [row.tobytes() for row in rows]

    msgs: dict[str, list[bytes]] = {}
    logs: dict[str, np.ndarray] = {}
    msgs[STATE] = fixed(
        TOPICS[STATE],
        **{
            'stamp.sec': sec,
            'stamp.nanosec': nsec,
            'cycle': deadlines,
            'trajectory_cycle': deadlines,
            'mode': mode,
            'q': q,
            'q_desired': q_d,
            'x': x,
            'x_desired': x_d,
            'voltage': (x - x_d) @ _JOINTS.T * 50,
            'lateness': lateness,
            'compute_time': np.full(m, 60e-6),
        },
    )
    logs[STATE] = stamp_ns + 150_000
    msgs[COMMAND] = fixed(
        TOPICS[COMMAND],
        **{
            'stamp.sec': sec,
            'stamp.nanosec': nsec,
            'seq': deadlines,
            'voltage': (x - x_d) @ _JOINTS.T * 50,
            'enable': np.ones(m, dtype=bool),
        },
    )
    logs[COMMAND] = stamp_ns + 140_000
    drive = np.arange(n)
    d_ns = T0_NS + drive * 1_000_000
    d_sec, d_nsec = np.divmod(d_ns, 1_000_000_000)
    t_all = drive * 1e-3
    xa_d, erra, _ = _poses(t_all, move_every, ending)
    status = np.ones(n, dtype=np.uint8)  # ENABLED
    if ending is not None and ending.kind == 'fault':
        status[t_all >= ending.t - 1e-3] = FAULT_STATUS  # seen by the controller's last cycle
    counts = np.round((xa_d + erra) @ _JOINTS.T * 654_000 / (2 * math.pi)).astype(np.int64)
    msgs[ENCODERS] = fixed(
        TOPICS[ENCODERS],
        **{
            'stamp.sec': d_sec,
            'stamp.nanosec': d_nsec,
            'seq': drive,
            'counts': counts,
            'command_seq': np.maximum(drive - 1, 0),
            'command_received.sec': d_sec,
            'command_received.nanosec': d_nsec,
            'status': status,
        },
    )
    logs[ENCODERS] = d_ns + 100_000

    def serialize(msgtype: str, msg: object) -> bytes:
        return bytes(ts.serialize_cdr(msg, msgtype))

    def time_msg(ns: int) -> object:
        return new_message(
            ts,
            'builtin_interfaces/msg/Time',
            sec=int(ns // 1_000_000_000),
            nanosec=int(ns % 1_000_000_000),
        )

    fb = np.flatnonzero(deadlines % 10 == 0)
    msgs['/joint_states'], msgs['/h4/nacelle_pose'] = [], []
    for i in fb.tolist():
        header = new_message(
            ts, 'std_msgs/msg/Header', stamp=time_msg(int(stamp_ns[i])), frame_id=''
        )
        msgs['/joint_states'].append(
            serialize(
                TOPICS['/joint_states'],
                new_message(
                    ts,
                    TOPICS['/joint_states'],
                    header=header,
                    name=['q1', 'q2', 'q3', 'q4'],
                    position=q[i].astype(np.float64),
                    velocity=np.zeros(4),
                    effort=np.zeros(0),
                ),
            )
        )
        pose_header = new_message(
            ts, 'std_msgs/msg/Header', stamp=time_msg(int(stamp_ns[i])), frame_id='h4_base'
        )
        pose = new_message(ts, 'geometry_msgs/msg/Pose')
        pose.position.x, pose.position.y, pose.position.z = (float(v) for v in x[i, :3])
        pose.orientation.z = math.sin(x[i, 3] / 2)
        pose.orientation.w = math.cos(x[i, 3] / 2)
        msgs['/h4/nacelle_pose'].append(
            serialize(
                TOPICS['/h4/nacelle_pose'],
                new_message(ts, TOPICS['/h4/nacelle_pose'], header=pose_header, pose=pose),
            )
        )
    logs['/joint_states'] = stamp_ns[fb] + 300_000
    logs['/h4/nacelle_pose'] = stamp_ns[fb] + 320_000

    seconds = np.arange(1, math.floor(duration) + 1) * 1000  # deadline index of each window
    ran = np.searchsorted(deadlines, seconds)  # cycles run before it
    stats_ns = T0_NS + seconds * 1_000_000 - 500_000
    msgs['/h4/loop_stats'] = []
    for k, ns in enumerate(stats_ns.tolist()):
        stats = new_message(
            ts,
            TOPICS['/h4/loop_stats'],
            stamp=time_msg(int(ns)),
            cycles=int(ran[k]),
            overruns=int(seconds[k] - ran[k]),
            period=1e-3,
            lateness_p50=3e-5,
            lateness_p99=7e-5,
            lateness_max=8e-5,
            compute_p50=6e-5,
            compute_p99=6e-5,
            compute_max=6e-5,
        )
        msgs['/h4/loop_stats'].append(serialize(TOPICS['/h4/loop_stats'], stats))
    logs['/h4/loop_stats'] = stats_ns + 200_000
    msgs['/diagnostics'] = []
    for ns in stats_ns.tolist():
        status = new_message(
            ts,
            'diagnostic_msgs/msg/DiagnosticStatus',
            name='/h4/controller',
            message='synthetic',
            hardware_id='h4 controller',
            values=[new_message(ts, 'diagnostic_msgs/msg/KeyValue', key='mode', value='HOLDING')],
        )
        header = new_message(ts, 'std_msgs/msg/Header', stamp=time_msg(int(ns)), frame_id='')
        msgs['/diagnostics'].append(
            serialize(
                TOPICS['/diagnostics'],
                new_message(ts, TOPICS['/diagnostics'], header=header, status=[status]),
            )
        )
    logs['/diagnostics'] = stats_ns + 250_000

    published = {topic: len(items) for topic, items in msgs.items()}
    seqs = {topic: np.arange(1, len(items) + 1) for topic, items in msgs.items()}
    for topic, indexes in (drop or {}).items():
        keep = np.ones(len(msgs[topic]), dtype=bool)
        keep[np.asarray(list(indexes), dtype=np.int64)] = False
        msgs[topic] = [d for d, k in zip(msgs[topic], keep, strict=True) if k]
        logs[topic] = logs[topic][keep]
        seqs[topic] = seqs[topic][keep]

    custom = {'synthetic': 'h4 run'}
    if publisher_sequence:
        custom[PUBLISHER_SEQUENCE_KEY] = ' '.join(sorted(TOPICS))
    sink = BagSink(path, flush_period=flush_period, chunk_size=chunk_size, custom_data=custom)
    for topic, msgtype in TOPICS.items():
        sink.add_topic(topic, msgtype, *message_definition(ts, msgtype))
    # Hand the messages over in 10 ms batches per topic, as the recorder takes them.
    edges = T0_NS + np.arange(0, n + 11, 10) * 1_000_000
    cuts = {topic: np.searchsorted(logs[topic], edges) for topic in msgs}
    for w in range(edges.size - 1):
        for topic in msgs:
            lo, hi = int(cuts[topic][w]), int(cuts[topic][w + 1])
            if hi > lo:
                sink.put_many(
                    topic,
                    msgs[topic][lo:hi],
                    logs[topic][lo:hi].tolist(),
                    sequences=seqs[topic][lo:hi].tolist() if publisher_sequence else None,
                )
    report = sink.close()
    if not report.complete:
        msg = f'synthetic run {path}: {report.error}'
        raise RuntimeError(msg)
    moves = int(np.count_nonzero(np.diff(np.concatenate(([0], (mode == 2).astype(int)))) == 1))
    return SyntheticRun(
        Path(path), {t.topic: t.written for t in report.topics}, published, int(n - m), moves
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m h4_control.analysis.synthetic OUT [SECONDS]``: write a synthetic run."""
    args = sys.argv[1:] if argv is None else argv
    if not args:
        print('usage: python -m h4_control.analysis.synthetic OUT [SECONDS]', file=sys.stderr)
        return 2
    run = write_synthetic_run(args[0], duration=float(args[1]) if len(args) > 1 else 2.0)
    print(f'{run.path}: {sum(run.counts.values())} messages, {run.moves} moves')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
