"""Benchmark of bags: write capacity, read speed, replay timing, the recorder's cost, SIGKILL.

Prints figures, asserts nothing about time. In one run, on this machine:

1. **write capacity** of the recorder's write path (:class:`BagSink` and its writer thread,
   the crash-safety setting on: chunks written at least every 25 ms): the graph's message mix
   (ControllerState, EncoderCounts, DriveCommand at 1 kHz, JointState and PoseStamped at
   100 Hz, LoopStats and DiagnosticArray at 1 Hz) handed over in batches of 10 per topic as the
   recorder takes them, as fast as it goes: messages per second and the multiple of the graph's
   load (3,202 msg/s). Also with 16 KiB chunks, the size a 25 ms flush period gives at the
   graph's rate (what the small chunks cost), and the CPU the writer uses at the graph's own
   rate, with the 25 ms flush, a 50 ms one and none;
2. **read speed** of the analysis (``read_bag`` on a synthetic ``--bag-seconds`` run of every
   topic), and the time ``h4 analyze`` takes on it (read, moves, figures, summaries);
3. **replay timing**: ``h4 play`` of that run into a recorder, the timing error it reports
   (publish time minus due time, p50, p99, max);
4. **the graph** (drive and controller with the shipped ``config/*.yaml``, random moves back
   to back): the controller's lateness p99 and overruns (``/h4/loop_stats``) without the
   recorder, with it (``--seconds``, the loss run: every sequence number checked with
   :mod:`h4_control.analysis.loss`), and without it again; the recorder's CPU share;
5. **SIGKILL**: ``--kills`` times, a recorder killed after 3 s, ``h4 bag recover``, and how
   much was lost: the time between the newest message on disk and the kill (ms), and the bytes
   ``recover`` discarded.

Usage (inside the environment, e.g. ``tools/with_env``)::

    python test/benchmarks/bench_bags.py [--seconds 60] [--bag-seconds 60] [--kills 5]
                                         [--skip-graph] [--json PATH]
"""

from __future__ import annotations

import argparse
import math
import os
import re
import shutil
import signal
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'graph'))

from report_figures import Figures
from std_srvs.srv import SetBool

from h4_bringup.processes import NodeProcess, allocate_domain, executable, ros_environment
from h4_control.analysis.bag_series import read_bag
from h4_control.analysis.loss import message_loss
from h4_control.analysis.report import analyze, write_report
from h4_control.analysis.synthetic import TOPICS, write_synthetic_run
from h4_control.recording.bagdir import open_bag
from h4_control.recording.mcap_reader import McapFile
from h4_control.recording.recover import recover_bag
from h4_control.recording.typestore import h4_typestore, message_definition
from h4_control.recording.writer import BagSink
from h4_interfaces.msg import ControllerState, EncoderCounts, LoopStats
from h4_interfaces.srv import GetState, Move
from harness import Graph

GRAPH_RATES = {
    '/h4/state': 1000,
    '/h4/state_100hz': 100,
    '/h4/drive/command': 1000,
    '/h4/drive/encoders': 1000,
    '/joint_states': 100,
    '/h4/nacelle_pose': 100,
    '/h4/loop_stats': 1,
    '/diagnostics': 1,
}
GRAPH_LOAD = sum(GRAPH_RATES.values())  # msg/s the recorder records from the graph
rows: list[tuple[str, str]] = []
RECORDER: dict[str, Any] = {}  # recorder parameters of the graph phases (--niceness)


FIGURES = Figures('bench_bags')


def report(
    name: str,
    value: str,
    number: float = math.nan,
    unit: str = '',
    goal: float | None = None,
    op: str = '<=',
) -> None:
    """Print one figure (``value``, the text) and keep it; ``number`` for the JSON output."""
    rows.append((name, value))
    FIGURES.add(name, number, unit, goal, op, note=value)
    print(f'  {name}: {value}', flush=True)


# --- 1. write capacity -------------------------------------------------------------------
def sample_messages(seconds: float = 1.0) -> dict[str, list[bytes]]:
    """One synthetic second of each topic's real CDR bytes, by topic."""
    with tempfile.TemporaryDirectory() as tmp:
        run = write_synthetic_run(Path(tmp) / 'm', duration=max(seconds, 1.0))
        out: dict[str, list[bytes]] = {}
        with McapFile(run.path / 'm_0.mcap') as f:
            for cid, _lt, _pt, data in f.messages():
                out.setdefault(f.channels[cid].topic, []).append(data)
    return out


def write_capacity(
    samples: dict[str, list[bytes]],
    seconds: float,
    flush_period: float,
    chunk_size: int,
    batch: int = 10,
) -> tuple[float, float]:
    """Messages per second through BagSink, and MiB per second, as fast as it goes."""
    ts = h4_typestore()
    with tempfile.TemporaryDirectory() as tmp:
        sink = BagSink(Path(tmp) / 'cap', flush_period=flush_period, chunk_size=chunk_size)
        for topic, msgtype in TOPICS.items():
            sink.add_topic(topic, msgtype, *message_definition(ts, msgtype))
        # Batches in the proportions of the graph: 10 per 1 kHz topic per 10 ms.
        plan = [(t, samples[t][:batch]) for t in GRAPH_RATES if GRAPH_RATES[t] >= 1000]
        slow = [(t, samples[t][:1]) for t in GRAPH_RATES if GRAPH_RATES[t] < 1000 and t in samples]
        n = 0
        log = 1_700_000_000_000_000_000
        t0 = time.perf_counter()
        end = t0 + seconds
        k = 0
        while time.perf_counter() < end:
            for topic, datas in plan:
                sink.put_many(topic, datas, [log + i for i in range(len(datas))])
                n += len(datas)
            if k % 10 == 0:
                for topic, datas in slow:
                    sink.put_many(topic, datas, [log])
                    n += 1
            log += 10_000_000
            k += 1
        rep = sink.close()
        wall = time.perf_counter() - t0
        assert rep.complete, rep
        assert rep.written == n, rep
        size = sum(f.stat().st_size for f in (Path(tmp) / 'cap').glob('*.mcap'))
    return n / wall, size / wall / 2**20


def paced_cost(samples: dict[str, list[bytes]], seconds: float, flush_period: float) -> dict:
    """CPU share and bytes per message of BagSink fed at the graph's rate for ``seconds``."""
    ts = h4_typestore()
    with tempfile.TemporaryDirectory() as tmp:
        sink = BagSink(Path(tmp) / 'paced', flush_period=flush_period)
        for topic, msgtype in TOPICS.items():
            sink.add_topic(topic, msgtype, *message_definition(ts, msgtype))
        cpu0, t0 = time.process_time(), time.monotonic()
        n = 0
        k = 0
        while time.monotonic() < t0 + seconds:
            now = time.time_ns()
            for topic, rate in GRAPH_RATES.items():
                count = rate // 100 if rate >= 100 else int(k % 100 == 0)
                if count:
                    sink.put_many(topic, samples[topic][:count], [now] * count)
                    n += count
            k += 1
            time.sleep(max(t0 + k * 0.01 - time.monotonic(), 0.0))
        rep = sink.close()
        cpu, wall = time.process_time() - cpu0, time.monotonic() - t0
        size = sum(f.stat().st_size for f in (Path(tmp) / 'paced').glob('*.mcap'))
    return {'cpu': cpu / wall, 'chunks': rep.chunks, 'bytes_per_msg': size / n, 'n': n}


# --- 2. read speed -------------------------------------------------------------------------
def read_speed(bag: Path) -> None:
    info = McapFile(next(bag.glob('*.mcap')))
    total = info.message_count
    fast = sum(
        n
        for cid, n in info.counts().items()
        if info.channels[cid].topic
        in ('/h4/state', '/h4/drive/command', '/h4/drive/encoders', '/h4/loop_stats')
    )
    info.close()
    best = math.inf
    for _ in range(3):
        t0 = time.perf_counter()
        data = read_bag(bag)
        best = min(best, time.perf_counter() - t0)
    report(
        'read_bag, whole bag',
        f'{total / best:,.0f} msg/s ({total:,} messages in '
        f'{best:.3f} s; {fast / best:,.0f} msg/s of the 4 topics it decodes) [goal >= '
        f'200,000 msg/s]',
        total / best,
        'msg/s',
        200_000,
        '>=',
    )
    t0 = time.perf_counter()
    data = read_bag(bag)
    analysis = analyze(data)
    t1 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        write_report(analysis, tmp)
    t2 = time.perf_counter()
    report(
        f'h4 analyze of a {data.duration:.0f} s bag',
        f'{t2 - t0:.2f} s (read and moves '
        f'{t1 - t0:.2f} s, figures and summaries {t2 - t1:.2f} s; {len(analysis.moves)} moves)',
        t2 - t0,
        's',
    )


# --- 3. replay timing ----------------------------------------------------------------------
def _microseconds(text: str) -> float:
    """``'12.5 µs'``, ``'1.2 ms'`` or ``'0.1 s'`` in µs."""
    number, unit = text.split()
    return float(number) * {'µs': 1.0, 'us': 1.0, 'ms': 1e3, 's': 1e6}[unit]


def replay_timing(bag: Path, rate: float = 1.0) -> None:
    lease = allocate_domain()
    tmp = Path(tempfile.mkdtemp(prefix='h4-bench-play-'))
    try:
        graph = Graph(lease.domain_id, tmp)
        graph.start('h4_control', 'recorder', parameters={'output': str(tmp / 'again')})
        player = NodeProcess(
            name='player',
            argv=[
                str(executable('h4_control', 'player')),
                str(bag),
                '--wait-for-subscribers',
                '--delay',
                '1',
                '--rate',
                str(rate),
            ],
            log_path=tmp / 'player.log',
            env=ros_environment(lease.domain_id),
        ).start()
        graph.processes.append(player)
        player.wait(600.0)
        m = re.search(
            r'played (\d+) messages .*p50 ([\d.]+ \S+), p99 ([\d.]+ \S+), '
            r'max ([\d.]+ [µm]?s); ([\d.]+ %) more than 1 ms late',
            player.log(),
        )
        graph.stop_all()
        graph.close()
        if m is None:
            report('replay timing', f'player failed: {player.log()[-500:]}')
            return
        again = sum(1 for _ in McapFile(next((tmp / 'again').glob('*.mcap'))).messages())
        report(
            f'replay timing error (publish - due), rate {rate:g}',
            f'p50 {m[2]}, p99 {m[3]}, max {m[4]}, {m[5]} more than 1 ms late, over '
            f'{int(m[1]):,} messages ({again:,} recorded again)',
            _microseconds(m[3]),
            'us',
        )
    finally:
        lease.release()
        shutil.rmtree(tmp, ignore_errors=True)


# --- 4./5. the graph -----------------------------------------------------------------------
def cpu_seconds(pid: int) -> float:
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class GraphBench:
    """Drive + controller, random moves in a background loop, LoopStats collected."""

    def __init__(self, graph: Graph) -> None:
        self.g = graph
        self.stats: list[LoopStats] = []
        graph.node.create_subscription(LoopStats, '/h4/loop_stats', self.stats.append, 100)
        self.faults = 0

    def state(self) -> GetState.Response:
        return self.g.call(GetState, '/h4/get_state', GetState.Request(), resend=2.0)

    def start(self) -> None:
        self.g.start('h4_control', 'drive', params_file='drive.yaml')
        self.g.start('h4_control', 'controller', params_file='controller.yaml')
        self.g.wait_for_services([('/h4/get_state', GetState), ('/h4/move', Move)], 60.0)
        self.g.spin_until(lambda: bool(np.all(np.isfinite(self.state().state.q))), 60.0, 'samples')
        self.enable()

    def enable(self) -> None:
        self.g.call(SetBool, '/h4/enable', SetBool.Request(data=True))

    def moves(self, seconds: float, rng: np.random.Generator) -> int:
        centre = np.array([0.0, 0.0, -0.4, 0.0])
        span = np.array([0.08, 0.08, 0.08, math.radians(25.0)])
        done = 0
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            target = (centre + rng.uniform(-1.0, 1.0, 4) * span).tolist()
            self.g.call(Move, '/h4/move', Move.Request(target=target, space=0, duration=0.0))
            self.g.spin_until(
                lambda: self.state().state.mode != ControllerState.MODE_MOVING,
                15.0,
                'the move to end',
            )
            if self.state().state.mode == ControllerState.MODE_FAULT:
                self.faults += 1
                self.enable()
            done += 1
        return done

    def window(self, since: int) -> dict[str, float]:
        s = self.stats[since:]
        if len(s) < 2:
            return {}
        return {
            'p99_median': float(np.median([m.lateness_p99 for m in s])),
            'p99_max': float(max(m.lateness_p99 for m in s)),
            'max': float(max(m.lateness_max for m in s)),
            'overruns': int(s[-1].overruns - s[0].overruns),
            'cycles': int(s[-1].cycles - s[0].cycles),
        }


def drain(sub: Any) -> list[tuple[int, int]]:
    """(seq, stamp ns) of every EncoderCounts waiting on a polled subscription."""
    out = []
    with sub.handle:
        while (taken := sub.handle.take_message(sub.msg_type, False)) is not None:
            m = taken[0]
            out.append((m.seq, m.stamp.sec * 10**9 + m.stamp.nanosec))
    return out


def start_recorder(g: Graph, bag: Path, label: str) -> NodeProcess:
    rec = g.start(
        'h4_control', 'recorder', parameters={'output': str(bag), **RECORDER}, label=label
    )
    topics = list(GRAPH_RATES)
    g.spin_until(
        lambda: all(f'recording {t} ' in rec.log() for t in topics),
        60.0,
        'the recorder subscribing to every topic',
    )
    return rec


def phase_line(name: str, w: dict[str, float], extra: str = '') -> None:
    if not w:
        report(name, 'no LoopStats')
        return
    report(
        name,
        f'lateness p99 {w["p99_median"] * 1e6:.0f} µs (median of 1 s windows; worst '
        f'window {w["p99_max"] * 1e6:.0f} µs, max {w["max"] * 1e3:.1f} ms), overruns '
        f'{w["overruns"]} of {w["cycles"] + w["overruns"]} deadlines{extra}',
        w['p99_median'] * 1e6,
        'us',
    )


def graph_benchmark(seconds: float, kills: int) -> None:
    lease = allocate_domain()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    tmp = Path(tempfile.mkdtemp(prefix='h4-bench-bags-'))
    g = Graph(lease.domain_id, tmp)
    bench = GraphBench(g)
    rng = np.random.default_rng(7)
    try:
        bench.start()
        bench.moves(3.0, rng)  # warm up
        mark = len(bench.stats)
        n = bench.moves(seconds / 2, rng)
        phase_line(f'controller, no recorder ({seconds / 2:.0f} s, {n} moves)', bench.window(mark))

        bag = tmp / 'loss'
        rec = start_recorder(g, bag, 'recorder-loss')
        mark, cpu0, t0 = len(bench.stats), cpu_seconds(rec.pid), time.monotonic()
        n = bench.moves(seconds, rng)
        share = (cpu_seconds(rec.pid) - cpu0) / (time.monotonic() - t0)
        w = bench.window(mark)
        rec.stopped = True
        rec.signal(signal.SIGINT)
        rec.wait(60.0)
        phase_line(
            f'controller, recorder on ({seconds:.0f} s, {n} moves)',
            w,
            f'; recorder CPU {share * 100:.1f} % of one CPU',
        )
        data = read_bag(bag)
        custom = open_bag(bag).info.custom_data
        report(
            'loss run, the recorder\'s own view',
            f'longest time between two takes {custom.get("longest_take_gap", "?")}; reader '
            f'queue full: {custom.get("reader_queue_full", "never")}; DDS sequence gaps: '
            f'{custom.get("dds_sequence_gaps", "none")}',
        )
        for loss in message_loss(data):
            report(
                f'loss run, {loss.topic}',
                f'{loss.lost} lost of {loss.published:,} published in the window checked '
                f'({loss.received:,} recorded, {loss.skipped} numbers skipped by overruns, '
                f'{loss.duplicates} duplicates)'
                if loss.published is not None
                else f'{loss.received} recorded, {loss.gaps} gaps (no LoopStats window)',
                math.nan if loss.lost is None else loss.lost,
                'messages',
                0.0,
            )

        mark = len(bench.stats)
        n = bench.moves(seconds / 2, rng)
        phase_line(
            f'controller, no recorder again ({seconds / 2:.0f} s, {n} moves)', bench.window(mark)
        )
        report('faults during the moves (re-enabled)', str(bench.faults), bench.faults, '', 0)

        # The drive's samples as this process receives them: taken after each kill.
        samples = g.polled(EncoderCounts, '/h4/drive/encoders', depth=10_000)
        lost_ms, missing, discarded = [], [], []
        for k in range(kills):
            bag = tmp / f'kill{k}'
            rec = start_recorder(g, bag, f'recorder-kill{k}')
            bench.moves(3.0, rng)
            killed = time.time_ns()
            rec.stopped = True
            rec.expected_status = -signal.SIGKILL
            rec.signal(signal.SIGKILL)
            rec.wait(10.0)
            settle = time.monotonic() + 1.0
            g.spin_until(lambda until=settle: time.monotonic() > until, 5.0, 'the last samples')
            (f,) = recover_bag(bag).files
            if not f.messages:
                report(f'SIGKILL trial {k}', f'nothing on disk: {rec.log()[-800:]}')
                continue
            lost_ms.append((killed - f.end_ns) * 1e-6)  # newest receive time on disk
            sent = max(seq for seq, stamp in drain(samples) if stamp <= killed)
            enc = read_bag(bag).encoders
            missing.append(max(sent - int(enc.seq.max()), 0) if enc is not None else sent)
            discarded.append(f.discarded_bytes)
        if lost_ms:
            report(
                f'SIGKILL, {len(lost_ms)} times after 3 s of moves',
                f'encoder samples published before the kill and not on disk: '
                f'{np.median(missing):.0f} (median), {max(missing)} (worst), i.e. ms at 1 kHz; '
                f'newest message on disk {np.median(lost_ms):.0f} ms (median), '
                f'{max(lost_ms):.0f} ms (worst) before the kill; recover discarded at most '
                f'{max(discarded)} bytes [goal <= 100 ms]',
                max(lost_ms),
                'ms',
                100.0,
            )
    finally:
        g.stop_all()
        g.close()
        lease.release()
        shutil.rmtree(tmp, ignore_errors=True)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument(
        '--seconds',
        type=float,
        default=60.0,
        help='s of the loss run with the recorder (the other phases: half)',
    )
    parser.add_argument(
        '--bag-seconds',
        type=float,
        default=60.0,
        help='s of the synthetic bag for the read and replay figures',
    )
    parser.add_argument(
        '--capacity-seconds', type=float, default=5.0, help='s of each write-capacity measurement'
    )
    parser.add_argument('--kills', type=int, default=5, help='SIGKILL trials')
    parser.add_argument('--skip-graph', action='store_true', help='no live graph phases')
    parser.add_argument(
        '--niceness',
        type=int,
        default=None,
        help="the recorder's niceness in the graph phases (default: its own)",
    )
    parser.add_argument('--skip-offline', action='store_true', help='only the live graph phases')
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args()
    if args.niceness is not None:
        RECORDER['niceness'] = args.niceness
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    print(
        f'bench_bags on {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.1f}; the graph '
        f'records {GRAPH_LOAD:,} msg/s',
        flush=True,
    )

    if not args.skip_offline:
        offline(args)
    if not args.skip_graph:
        print(
            '4./5. the live graph'
            + (f' (recorder niceness {args.niceness})' if args.niceness is not None else ''),
            flush=True,
        )
        graph_benchmark(args.seconds, args.kills)

    print('\n| figure | value |\n|---|---|')
    for name, value in rows:
        print(f'| {name} | {value} |')
    FIGURES.write(args.json)
    return 0


def offline(args: argparse.Namespace) -> None:
    """Sections 1 to 3: no live graph."""
    print('1. write capacity (BagSink, batches of 10 per topic)', flush=True)
    samples = sample_messages()
    for label, flush, chunk in (
        ('25 ms flush, 1 MiB chunks (the recorder)', 0.025, 1 << 20),
        ('25 ms flush, chunks forced to 16 KiB (the cost per chunk)', 0.025, 16 * 1024),
        ('no flush period, 1 MiB chunks', 0.0, 1 << 20),
    ):
        rate, mib = write_capacity(samples, args.capacity_seconds, flush, chunk)
        report(
            f'write capacity, {label}',
            f'{rate:,.0f} msg/s = {rate / GRAPH_LOAD:.0f}x the '
            f'graph ({mib:.1f} MiB/s) [goal >= 20x]',
            rate / GRAPH_LOAD,
            'x the graph',
            20.0,
            '>=',
        )
    for flush in (0.025, 0.05, 0.0):
        c = paced_cost(samples, 5.0, flush)
        report(
            f'at the graph rate, flush {flush * 1e3:.0f} ms',
            f'{c["cpu"] * 100:.1f} % of one CPU for the sink, {c["chunks"]} chunks in 5 s, '
            f'{c["bytes_per_msg"]:.0f} bytes per message on disk',
            c['cpu'] * 100,
            '%',
        )

    with tempfile.TemporaryDirectory() as tmp:
        print(f'2. read speed ({args.bag_seconds:.0f} s synthetic run)', flush=True)
        bag = write_synthetic_run(Path(tmp) / 'run', duration=args.bag_seconds).path
        read_speed(bag)
        print('3. replay timing', flush=True)
        replay_timing(bag)


if __name__ == '__main__':
    raise SystemExit(main())
