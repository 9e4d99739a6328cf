"""Benchmark of the recorder starved of CPU: the graph, four busy processes and a disk writer.

The drive and the controller (shipped ``config/*.yaml``) run random moves back to back while
the recorder records every topic; beside them four CPU-bound processes
(``python -c 'while 1: pass'``) and a ``dd`` writing zeros to a file (``conv=fsync``, again and
again) load the two CPUs and the disk for ``--seconds``. Then the recorder is stopped and the
bag is checked: messages lost per topic (:mod:`h4_control.analysis.loss`: by ``seq`` and by the
publishers' DDS sequence numbers), the recorder's own view (longest time between two takes,
reader queues found full, DDS sequence gaps), its CPU share, and the load averages.

``--py-spy``: also ``py-spy dump`` the recorder every few seconds of the load (its threads'
stacks, written to ``--py-spy-out``), to see where a take waits.

Usage (inside the environment, one live graph at a time)::

    flock /tmp/h4-graph.lock tools/with_env python test/benchmarks/bench_recorder_load.py \
        [--seconds 60] [--hogs 4] [--no-dd] [--py-spy]
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'graph'))

from bench_bags import GraphBench, cpu_seconds, start_recorder

from h4_bringup.processes import allocate_domain
from h4_control.analysis.bag_series import read_bag
from h4_control.analysis.loss import message_loss
from h4_control.recording.bagdir import open_bag
from harness import Graph


def load(seconds_dd: Path | None, hogs: int) -> list[subprocess.Popen[bytes]]:
    """Start the busy processes (and the disk writer); return them."""
    procs = [
        subprocess.Popen([sys.executable, '-c', 'while 1: pass'], stdin=subprocess.DEVNULL)
        for _ in range(hogs)
    ]
    if seconds_dd is not None:
        script = (
            f'while :; do dd if=/dev/zero of={seconds_dd} bs=1M count=256 conv=fsync '
            f'status=none; rm -f {seconds_dd}; done'
        )
        procs.append(subprocess.Popen(['bash', '-c', script], start_new_session=True))
    return procs


def stop(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.args[0] == 'bash':
            os.killpg(p.pid, signal.SIGTERM)  # the loop and its dd, by their group (ours)
        else:
            p.terminate()
    for p in procs:
        p.wait(10.0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--seconds', type=float, default=60.0, help='s under load')
    ap.add_argument('--hogs', type=int, default=4, help='CPU-bound processes')
    ap.add_argument('--no-dd', action='store_true', help='no disk writer')
    ap.add_argument('--py-spy', action='store_true', help='dump the recorder with py-spy')
    ap.add_argument('--py-spy-out', default='/tmp/h4-recorder-py-spy.txt')
    ap.add_argument('--param', action='append', default=[], help='recorder parameter k=v')
    args = ap.parse_args()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    lease = allocate_domain()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    tmp = Path(tempfile.mkdtemp(prefix='h4-bench-load-'))
    g = Graph(lease.domain_id, tmp)
    bench = GraphBench(g)
    rng = np.random.default_rng(3)
    params = {}
    for kv in args.param:
        k, v = kv.split('=', 1)
        params[k] = type_of(v)
    procs: list[subprocess.Popen[bytes]] = []
    print(f'recorder under load: {args.hogs} busy processes, dd: {not args.no_dd}', flush=True)
    print(f'  load average before: {fmt_load()}', flush=True)
    try:
        bench.start()
        bench.moves(2.0, rng)
        bag = tmp / 'load'
        import bench_bags

        bench_bags.RECORDER.update(params)
        rec = start_recorder(g, bag, 'recorder-load')
        procs = load(None if args.no_dd else tmp / 'dd.bin', args.hogs)
        cpu0, t0 = cpu_seconds(rec.pid), time.monotonic()
        dumps = []
        end = t0 + args.seconds
        while time.monotonic() < end:
            bench.moves(min(5.0, end - time.monotonic()), rng)
            if args.py_spy:
                out = subprocess.run(
                    ['py-spy', 'dump', '--nonblocking', '--pid', str(rec.pid)],
                    capture_output=True,
                    text=True,
                )
                dumps.append(f'--- t={time.monotonic() - t0:.0f} s\n{out.stdout}{out.stderr}')
        share = (cpu_seconds(rec.pid) - cpu0) / (time.monotonic() - t0)
        print(f'  load average under load: {fmt_load()}', flush=True)
        stop(procs)
        procs = []
        rec.stopped = True
        rec.signal(signal.SIGINT)
        rec.wait(60.0)
        if dumps:
            Path(args.py_spy_out).write_text('\n'.join(dumps))
            print(f'  py-spy dumps: {args.py_spy_out}')
        custom = open_bag(bag).info.custom_data
        print(
            f'  recorder: CPU {share * 100:.1f} % of one CPU; longest time between two takes '
            f'{custom.get("longest_take_gap", "?")} '
            f'({custom.get("longest_take_gap_parts", "?")}); late takes: '
            f'{custom.get("late_takes", "?")}; reader queue full: '
            f'{custom.get("reader_queue_full", "never")}; DDS sequence gaps: '
            f'{custom.get("dds_sequence_gaps", "none")}; priorities: '
            f'{custom.get("priorities", "the default policy")}'
        )
        total_lost = 0
        for loss in message_loss(read_bag(bag)):
            total_lost += loss.lost or 0
            print(
                f'  {loss.topic}: {loss.lost} lost of {loss.published} published '
                f'({loss.received} recorded, {loss.skipped} skipped by overruns, '
                f'{loss.gaps} gaps, by {loss.method})'
            )
        print(f'  faults during the moves: {bench.faults}; messages lost in all: {total_lost}')
        print(f'  load average after: {fmt_load()}')
    finally:
        stop(procs)
        g.stop_all()
        g.close()
        lease.release()
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def fmt_load() -> str:
    return ' '.join(f'{x:.2f}' for x in os.getloadavg())


def type_of(value: str) -> int | float | str:
    for cast in (int, float):
        try:
            return cast(value)
        except ValueError:
            pass
    return value


if __name__ == '__main__':
    raise SystemExit(main())
