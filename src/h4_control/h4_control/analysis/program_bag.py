"""An offline program run written as a bag, for ``h4 analyze`` to cut into cycles and legs.

:func:`write_program_bag` writes the per-cycle arrays of
:func:`h4_control.program_simulation.simulate_program` as ``/h4/state``,
``/h4/drive/command`` and ``/h4/drive/encoders`` (1 kHz, the vacuum of each command and its
echo one cycle later), through the recorder's own :class:`~h4_control.recording.BagSink`.
``python -m h4_control.analysis.program_bag OUT [--count N] [--dwell S]`` writes the
standard cycle's.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from h4_control.recording.cdr import encode_fixed, fixed_layout
from h4_control.recording.typestore import h4_typestore, message_definition
from h4_control.recording.writer import BagSink

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rosbags.typesys.store import Typestore

    from h4_control.program_simulation import ProgramRun

__all__ = ["T0_NS", "main", "write_program_bag"]

T0_NS = 1_700_000_000_000_000_000  # ns since the epoch, cycle 0's stamp
COUNTS_PER_REV = 654_000
_TOPICS = {
    '/h4/state': 'h4_interfaces/msg/ControllerState',
    '/h4/drive/command': 'h4_interfaces/msg/DriveCommand',
    '/h4/drive/encoders': 'h4_interfaces/msg/EncoderCounts',
}


def _fixed(ts: Typestore, msgtype: str, n: int, fields: dict[str, np.ndarray]) -> list[bytes]:
    """``n`` messages of a fixed-layout type, from columns (the others zero)."""
    layout = fixed_layout(ts, msgtype)
    if layout is None or layout.names is None or layout.fields is None:
        msg = f'{msgtype} has no fixed layout'
        raise RuntimeError(msg)
    names = [k for k in layout.names if k != '_cdr_header']
    rec = np.zeros(n, dtype=[(k, layout.fields[k][0]) for k in names])
    for key, value in fields.items():
        if key in names:
            rec[key] = value
    return [row.tobytes() for row in encode_fixed(rec, layout)]


def write_program_bag(path: Path | str, run: ProgramRun) -> Path:
    """Write the offline run ``run`` to the new bag directory ``path``; return the path.

    Raises:
        RuntimeError: the bag could not be written whole.
    """
    r = run.result
    ts = h4_typestore()
    n = r.t.size
    k = np.arange(n, dtype=np.int64)
    stamp_ns = T0_NS + k * 1_000_000
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    stamps = {'stamp.sec': sec, 'stamp.nanosec': nsec}
    vacuum = np.asarray(run.vacuum, dtype=bool)
    applied = np.concatenate(([False], vacuum[:-1]))  # the drive applies it a cycle later
    msgs = {
        '/h4/state': _fixed(
            ts,
            _TOPICS['/h4/state'],
            n,
            {
                **stamps,
                'cycle': k,
                'trajectory_cycle': k,
                'mode': r.mode,
                'q': r.q,
                'q_desired': r.q_desired,
                'qd': r.qd,
                'qd_desired': r.qd_desired,
                'x': r.x,
                'x_desired': r.x_desired,
                'voltage': r.voltage,
                'compute_time': r.compute_time,
            },
        ),
        '/h4/drive/command': _fixed(
            ts,
            _TOPICS['/h4/drive/command'],
            n,
            {**stamps, 'seq': k, 'voltage': r.voltage, 'enable': r.enable, 'vacuum': vacuum},
        ),
        '/h4/drive/encoders': _fixed(
            ts,
            _TOPICS['/h4/drive/encoders'],
            n,
            {
                **stamps,
                'seq': k,
                'counts': np.round(r.q_true * COUNTS_PER_REV / (2 * math.pi)).astype(np.int64),
                'command_seq': np.maximum(k - 1, 0),
                'command_received.sec': sec,
                'command_received.nanosec': nsec,
                'status': r.status,
                'vacuum': applied,
            },
        ),
    }
    offsets = {'/h4/state': 150_000, '/h4/drive/command': 140_000, '/h4/drive/encoders': 100_000}
    sink = BagSink(path, custom_data={'synthetic': 'h4 program run (offline simulation)'})
    for topic, msgtype in _TOPICS.items():
        sink.add_topic(topic, msgtype, *message_definition(ts, msgtype))
    for lo in range(0, n, 10):  # 10 ms batches, as the recorder takes them
        hi = min(lo + 10, n)
        for topic, items in msgs.items():
            sink.put_many(topic, items[lo:hi], (stamp_ns[lo:hi] + offsets[topic]).tolist())
    report = sink.close()
    if not report.complete:
        msg = f'program bag {path}: {report.error}'
        raise RuntimeError(msg)
    return Path(path)


def main(argv: Sequence[str] | None = None) -> int:
    """Write the standard cycle's offline run as a bag (``-m`` entry point)."""
    parser = argparse.ArgumentParser(description=(__doc__ or '').splitlines()[0])
    parser.add_argument('out', type=Path, help='new bag directory')
    parser.add_argument('--count', type=int, default=3, help='runs of the cycle (default 3)')
    parser.add_argument('--dwell', type=float, default=0.0, help='gripper dwell (s)')
    parser.add_argument('--payload', type=float, default=0.1, help='payload (kg)')
    args = parser.parse_args(argv)
    from h4_control.control.cycle import standard_cycle
    from h4_control.model.robot_params import default_robot_file, load_robot
    from h4_control.program_simulation import simulate_program

    robot = load_robot(default_robot_file())
    program = standard_cycle(robot.kin.geometry, dwell=args.dwell, count=args.count)
    run = simulate_program(program, robot=robot, payload_mass=args.payload, settle=0.05)
    path = write_program_bag(args.out, run)
    print(f'{path}: {run.result.t.size} cycles, plan cycle time {run.plan.cycle_time:.3f} s')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
