"""Benchmark of the drive node: its encoder publish period over a run, as received.

Starts ``ros2 run h4_control drive`` (the params file of config/) on a domain of its own,
takes every ``/h4/drive/encoders`` sample for ``--seconds`` (30 s by default) with the
middleware's receive time, and prints the period between samples (from the drive's stamps,
which are its deadlines, and as received here), the samples missing by ``seq``, and the
drive's own loop statistics from ``/diagnostics``. Prints figures; asserts nothing.

Usage (inside the environment):
``python test/benchmarks/bench_drive_node.py [--seconds 30] [--json PATH]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'graph'))

from diagnostic_msgs.msg import DiagnosticArray
from report_figures import Figures

from h4_bringup.processes import allocate_domain
from h4_interfaces.msg import EncoderCounts
from harness import Graph


def percentiles(values: np.ndarray) -> str:
    """p50, p99 and max of ``values`` (s), in µs."""
    p50, p99 = np.percentile(values, [50, 99])
    return f'p50 {p50 * 1e6:8.1f}  p99 {p99 * 1e6:8.1f}  max {values.max() * 1e6:9.1f} us'


def main() -> None:
    """Run the benchmark and print its figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=30.0)
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args = parser.parse_args()
    figures = Figures('bench_drive_node')
    lease = allocate_domain()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    graph = Graph(lease.domain_id, Path(tempfile.mkdtemp(prefix='h4-bench-')))
    try:
        graph.start('h4_control', 'drive', params_file='drive.yaml')
        graph.wait_for_topics(['/h4/drive/encoders'])
        diagnostics = graph.collect(DiagnosticArray, '/diagnostics')
        sub = graph.polled(EncoderCounts, '/h4/drive/encoders', depth=5000)
        seq, stamp, received = [], [], []
        end = time.monotonic() + args.seconds
        while time.monotonic() < end:
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, False)) is not None:
                    msg, info = taken
                    seq.append(msg.seq)
                    stamp.append(msg.stamp.sec + msg.stamp.nanosec * 1e-9)
                    received.append(info['received_timestamp'] * 1e-9)
            graph.executor.spin_once(timeout_sec=0.002)
        seq_a = np.array(seq)
        print(
            f'drive node, {args.seconds:g} s, {len(seq)} samples received'
            f' (nominal {args.seconds * 1000:.0f})'
        )
        print(f'  period by the drive stamps:  {percentiles(np.diff(stamp))}')
        print(f'  period as received here:     {percentiles(np.diff(received))}')
        print(
            f'  samples missing by seq: {int(seq_a[-1] - seq_a[0] + 1 - len(seq_a))}'
            ' (cycles the drive skipped, or lost on the way)'
        )
        period = np.diff(stamp)
        arrival = np.diff(received)
        missing = int(seq_a[-1] - seq_a[0] + 1 - len(seq_a))
        figures.add('encoder period p50, drive stamps', np.percentile(period, 50) * 1e6, 'us')
        figures.add('encoder period p99, drive stamps', np.percentile(period, 99) * 1e6, 'us')
        figures.add('encoder period p99, as received', np.percentile(arrival, 99) * 1e6, 'us')
        figures.add('encoder period max, as received', arrival.max() * 1e6, 'us')
        figures.add(f'samples missing by seq in {args.seconds:g} s', missing, '')
        if diagnostics:
            values = {kv.key: kv.value for kv in diagnostics[-1].status[0].values}
            print(
                f"  drive loop: {values.get('cycles')} cycles, {values.get('overruns')}"
                f" overruns, lateness p99 {float(values['lateness p99 (s)']) * 1e6:.1f} us,"
                f" compute p99 {float(values['compute p99 (s)']) * 1e6:.1f} us"
            )
            figures.add('drive loop overruns', float(values.get('overruns', 'nan')), '')
        figures.write(args.json)
    finally:
        graph.stop_all()
        graph.close()
        lease.release()


if __name__ == '__main__':
    main()
