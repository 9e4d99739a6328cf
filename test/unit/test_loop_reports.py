"""The loops' reports as messages: /h4/loop_stats, /diagnostics, the fault line, lockstep."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from diagnostic_msgs.msg import DiagnosticStatus

from h4_control.control.records import FaultEntry
from h4_control.interfaces import DriveStatus, Mode
from h4_control.realtime.loop_stats import LoopStats as LoopSummary
from h4_control.ros import loop_reports
from h4_control.ros.drive_lockstep import LockstepState
from h4_interfaces.msg import LoopStats

SUMMARY = LoopSummary(1000, 2, 1e-3, 1e-5, 2e-5, 3e-5, 4e-5, 5e-5, 6e-5, 1000)


def _stats() -> LoopStats:
    stamp = SimpleNamespace(sec=12, nanosec=345)
    return loop_reports.loop_stats_message(SUMMARY, stamp, 'lockstep', 0.5)


def test_the_loop_stats_message_carries_the_summary_and_the_clock():
    msg = _stats()
    assert (msg.cycles, msg.overruns, msg.period) == (1000, 2, 1e-3)
    assert (msg.lateness_p50, msg.lateness_p99, msg.lateness_max) == (1e-5, 2e-5, 3e-5)
    assert (msg.compute_p50, msg.compute_p99, msg.compute_max) == (4e-5, 5e-5, 6e-5)
    assert (msg.clock, msg.real_time_factor) == ('lockstep', 0.5)
    values = loop_reports.stats_values(msg)
    assert tuple(values) == loop_reports.STATS_FIELDS
    back = LoopStats()
    loop_reports.fill_stats(back, values, 3_000_000_007)
    assert (back.stamp.sec, back.stamp.nanosec) == (3, 7)
    assert loop_reports.stats_values(back) == values


@pytest.mark.parametrize(
    ('mode', 'faults', 'level', 'message'),
    [
        (Mode.HOLDING, (), DiagnosticStatus.OK, 'HOLDING'),
        (Mode.MOVING, (), DiagnosticStatus.WARN, 'MOVING'),  # overruns while moving
        (Mode.FAULT, ('following error',), DiagnosticStatus.ERROR, 'following error'),
    ],
)
def test_the_controller_diagnostics_grade_its_mode(mode, faults, level, message):
    snap = SimpleNamespace(mode=mode, faults=faults, drive_status=1)
    array = loop_reports.controller_diagnostics(snap, _stats(), 'take 1.0')
    (status,) = array.status
    assert (status.level, status.message) == (level, message)
    assert status.name == '/h4/controller'
    values = {kv.key: kv.value for kv in status.values}
    assert values['cycle split (us)'] == 'take 1.0'
    assert values['overruns'] == '2'


@pytest.mark.parametrize(
    ('status', 'level', 'message'),
    [
        (DriveStatus.ENABLED, DiagnosticStatus.OK, 'torque on'),
        (0, DiagnosticStatus.OK, 'torque off'),
        (DriveStatus.ENABLED | DriveStatus.OVERSPEED, DiagnosticStatus.WARN, 'overspeed'),
        (DriveStatus.WATCHDOG, DiagnosticStatus.ERROR, 'command watchdog'),
    ],
)
def test_the_drive_diagnostics_grade_its_status_bits(status, level, message):
    array = loop_reports.drive_diagnostics(
        int(status), SUMMARY, 'physics 9.0', 'realtime', 1.0, '/h4/drive', 'now'
    )
    (diag,) = array.status
    assert diag.level == level
    assert diag.message.startswith(message)
    values = {kv.key: kv.value for kv in diag.values}
    assert values['real-time factor'] == '1.000'
    assert values['torque on'] == str(bool(status & DriveStatus.ENABLED))


def test_the_fault_line_counts_the_entries_not_reported():
    fault = FaultEntry(number=3, reason='stale encoder', cycle=42)
    assert loop_reports.fault_line(fault, 1).startswith('FAULT at cycle 42: stale encoder;')
    assert '(1 more since the last report)' in loop_reports.fault_line(fault, 2)


def test_the_lockstep_state_starts_at_sample_zero_paced_or_not():
    free = LockstepState.start(1_000_000, 1.0, 0.0)
    assert (free.k, free.dt, free.dt_ns, free.pacer) == (0, 1e-3, 1_000_000, None)
    assert 'as fast as possible' in free.describe()
    paced = LockstepState.start(2_000_000, 0.5, 2.0)
    assert paced.pacer is not None
    assert 'real-time factor 2' in paced.describe()
    assert 'one step of 2 ms' in paced.describe()
