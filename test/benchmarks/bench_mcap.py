"""Benchmark of the MCAP format code: the hand-written writer and reader against the mcap library.

Offline (no nodes). On the graph's own message mix (ControllerState, EncoderCounts,
DriveCommand at 1 kHz, JointState and PoseStamped at 100 Hz, LoopStats and DiagnosticArray at
1 Hz: 3,202 msg/s; real CDR bytes from a synthetic run), handed over in batches of 10 per
1 kHz topic as the recorder takes them and flushed every 25 ms of recorded time (the
crash-safety deadline), side by side in one run:

- **write capacity** (msg/s, and the multiple of the graph's rate) of the hand writer (the
  ``recording/mcapfile.py`` of revision ``--hand-rev``, read from git), of the recorder's
  writer (:class:`~h4_control.recording.mcap_writer.McapWriter`, the mcap library's
  ``Writer`` inside) and of the library's ``Writer`` called bare;
- **read speed** (msg/s) of one file written by the library: the hand reader (messages in
  log-time order, and a channel at once), ``make_reader(...).iter_messages``, ``StreamReader``
  record by record, and :meth:`~h4_control.recording.mcap_reader.McapFile.channel_records`.

Usage (inside the environment, e.g. ``tools/with_env``)::

    python test/benchmarks/bench_mcap.py [--seconds 20] [--hand-rev e18e739]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import ModuleType
from typing import Any

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from h4_control.analysis.synthetic import TOPICS, write_synthetic_run
from h4_control.recording.mcap_reader import McapFile
from h4_control.recording.mcap_writer import McapWriter
from h4_control.recording.typestore import h4_typestore, message_definition

ROOT = Path(__file__).resolve().parents[2]
RATES = {
    '/h4/state': 1000,
    '/h4/drive/command': 1000,
    '/h4/drive/encoders': 1000,
    '/joint_states': 100,
    '/h4/nacelle_pose': 100,
    '/h4/loop_stats': 1,
    '/diagnostics': 1,
}
LOAD = sum(RATES.values())
FLUSH_NS = 25_000_000  # the recorder's deadline, in recorded time


def hand_module(rev: str) -> ModuleType:
    """The hand-written ``mcapfile`` module of git revision ``rev``."""
    text = subprocess.run(
        ['git', 'show', f'{rev}:src/h4_control/h4_control/recording/mcapfile.py'],
        cwd=ROOT,
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    path = Path(tempfile.mkdtemp()) / 'hand_mcapfile.py'
    path.write_text(text)
    spec = importlib.util.spec_from_file_location('hand_mcapfile', path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules['hand_mcapfile'] = module
    spec.loader.exec_module(module)
    return module


def samples() -> dict[str, list[bytes]]:
    """One synthetic second of each topic's CDR bytes."""
    with tempfile.TemporaryDirectory() as tmp:
        run = write_synthetic_run(Path(tmp) / 'm', duration=1.0)
        out: dict[str, list[bytes]] = {}
        with (run.path / 'm_0.mcap').open('rb') as f:
            for _s, channel, m in make_reader(f).iter_messages():
                out.setdefault(channel.topic, []).append(m.data)
    return out


def plan(data: dict[str, list[bytes]], seconds: float) -> list[tuple[str, list[bytes], list[int]]]:
    """The takes of ``seconds`` of the graph: every 10 ms, a batch per topic that has one."""
    out = []
    t0 = 1_700_000_000_000_000_000
    for k in range(int(seconds * 100)):
        now = t0 + k * 10_000_000
        for topic, rate in RATES.items():
            n = rate // 100 if rate >= 100 else (1 if k % (100 // rate) == 0 else 0)
            if n:
                src = data[topic]
                out.append((topic, src[:n], [now + i * 1_000_000 // max(n, 1) for i in range(n)]))
    return out


def write_with(kind: str, path: Path, takes: list[Any], hand: ModuleType) -> float:
    """Seconds to write ``takes`` with one writer, a flush every 25 ms of recorded time."""
    ts = h4_typestore()
    t0 = time.perf_counter()
    if kind == 'bare':
        fh = path.open('wb')
        w: Any = Writer(fh, compression=CompressionType.NONE)
        w.start('ros2', 'bench')
        ids = {}
        for topic, msgtype in TOPICS.items():
            text, _hash = message_definition(ts, msgtype)
            sid = w.register_schema(msgtype, 'ros2msg', text.encode())
            ids[topic] = w.register_channel(topic, 'cdr', sid)
    else:
        cls = hand.McapWriter if kind == 'hand' else McapWriter
        w = cls(path, flush_period=0.0)
        ids = {}
        for topic, msgtype in TOPICS.items():
            text, _hash = message_definition(ts, msgtype)
            sid = w.add_schema(msgtype, 'ros2msg', text.encode())
            ids[topic] = w.add_channel(sid, topic, 'cdr', {})
    last_flush = takes[0][2][0]
    seq = 0
    for topic, datas, logs in takes:
        if kind == 'bare':
            cid = ids[topic]
            for d, lt in zip(datas, logs, strict=True):
                seq += 1
                w.add_message(cid, lt, d, lt, seq)
        else:
            w.write_many(ids[topic], datas, logs, logs)
        if logs[0] - last_flush >= FLUSH_NS:
            w.flush()
            last_flush = logs[0]
    if kind == 'bare':
        w.finish()
        fh.close()
    else:
        w.close()
    return time.perf_counter() - t0


def timed(fn: Any) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=20.0, help='recorded seconds per writer')
    ap.add_argument('--hand-rev', default='e18e739', help='git revision of the hand writer')
    args = ap.parse_args()
    hand = hand_module(args.hand_rev)
    takes = plan(samples(), args.seconds)
    n = sum(len(d) for _t, d, _l in takes)
    print(f'MCAP format benchmark: {n} messages ({args.seconds:g} s of the graph, {LOAD} msg/s)')
    print(f'  load average: {" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    with tempfile.TemporaryDirectory() as tmp:
        files = {}
        for kind, label in (
            ('hand', 'hand writer (mcapfile.McapWriter)'),
            ('glue', 'recorder writer (mcap_writer.McapWriter on mcap Writer)'),
            ('bare', 'mcap.writer.Writer called bare'),
        ):
            path = Path(tmp) / f'{kind}.mcap'
            best = min(write_with(kind, path.with_suffix(f'.{k}'), takes, hand) for k in range(3))
            path.with_suffix('.0').rename(path)
            files[kind] = path
            rate = n / best
            print(
                f'  write  {label}: {rate:,.0f} msg/s = {rate / LOAD:.0f}x the graph'
                f' ({path.stat().st_size / 1e6:.1f} MB)'
            )
        path = files['glue']
        wanted_topic = '/h4/drive/encoders'
        with McapFile(path) as f:
            cid = next(c for c, ch in f.channels.items() if ch.topic == wanted_topic)
        reads = {
            'hand reader, messages in log-time order': lambda: sum(
                1 for _ in hand.McapFile(path).messages()
            ),
            'hand reader, channel_records (one 1 kHz topic)': lambda: len(
                hand.McapFile(path).channel_records([cid])[cid].log_time
            ),
            'make_reader(...).iter_messages, log-time order': lambda: sum(
                1 for _ in make_reader(path.open('rb')).iter_messages()
            ),
            'StreamReader(...).records, file order': lambda: sum(
                1 for _ in StreamReader(path.open('rb')).records
            ),
            'mcap_reader.McapFile.messages (make_reader inside)': lambda: sum(
                1 for _ in McapFile(path).messages()
            ),
            'mcap_reader.McapFile.channel_records (numpy, one 1 kHz topic)': lambda: len(
                McapFile(path).channel_records([cid])[cid].log_time
            ),
        }
        for label, fn in reads.items():
            best, count = min(timed(fn) for _ in range(3))
            print(f'  read   {label}: {count / best:,.0f} msg/s ({count} in {best * 1e3:.0f} ms)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
