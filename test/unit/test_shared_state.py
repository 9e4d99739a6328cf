"""The controller state in shared memory: what the loop writes, the mailbox reads back."""

from __future__ import annotations

import os
import threading

import numpy as np

from h4_control.control.records import CoreSnapshot, FaultEntry
from h4_control.control.shared_state import SharedState
from h4_control.interfaces import Mode


def _snapshot(cycle: int, **fields) -> CoreSnapshot:
    block = np.arange(28, dtype=np.float64).reshape(7, 4) + cycle
    base = {
        "cycle": cycle,
        "mode": Mode.STOPPING,
        "block": block,
        "lateness": 1e-5,
        "compute_time": 2e-5,
        "faults": (),
        "drive_status": 1,
        "sample_age": 0,
        "order_ack": 7,
        "trajectory_id": 6,
        "trajectory_start": 100,
        "trajectory_end": 250,
        "hold_id": 3,
        "control_status": 1,
        "enable": True,
        "last_fault": FaultEntry(2, "drive fault: WATCHDOG", 90),
        "speed_scale": 0.25,
        "path_position": 42.5,
        "scale_rate": -12.0,
        "paused": False,
        "stop_cycle": cycle - 3,
        "stop_from": (40.0, 0.5, -10.0),
        "vacuum": True,
        "tracking_error_max": 3.5e-4,
        "trajectory_cycle": cycle - 7,
    }
    base.update(fields)
    return CoreSnapshot(**base)


def test_a_snapshot_reads_back_field_for_field_in_another_mapping():
    writer = SharedState()
    reader = SharedState(os.dup(writer.fd))  # as the child maps the inherited file
    try:
        sent = _snapshot(1234, faults=("stale", "following error"))
        writer.write_snapshot(sent)
        got = reader.snapshot()
        for name in CoreSnapshot._fields:
            want, have = getattr(sent, name), getattr(got, name)
            if name == "block":
                np.testing.assert_array_equal(have, want)
            else:
                assert have == want, name
        assert type(got.mode) is Mode
        writer.write_snapshot(_snapshot(1235, stop_from=()))
        assert reader.snapshot().stop_from == ()
        assert reader.snapshot().faults == ()
        assert reader.stats() == {}
        writer.write_stats({"cycles": 10, "clock": "realtime"})
        assert reader.stats() == {"cycles": 10, "clock": "realtime"}
    finally:
        reader.close()
        writer.close()


def test_a_reader_never_sees_a_half_written_snapshot():
    writer = SharedState()
    reader = SharedState(os.dup(writer.fd))
    done = threading.Event()
    writer.write_snapshot(_snapshot(0))  # as the controller does before the mailbox starts

    def write() -> None:
        k = 1
        while not done.is_set():
            writer.write_snapshot(_snapshot(k))
            k += 1

    thread = threading.Thread(target=write)
    thread.start()
    try:
        for _ in range(2000):
            s = reader.snapshot()
            # Every field of one snapshot belongs to the same cycle.
            np.testing.assert_array_equal(s.block.reshape(-1) - s.cycle, np.arange(28.0))
            assert s.stop_cycle == s.cycle - 3
    finally:
        done.set()
        thread.join()
        reader.close()
        writer.close()
