"""The loops' reports: their state and statistics as ROS messages, and their fault lines.

For the executor threads, never a cycle. :func:`loop_stats_message` is the controller's
``/h4/loop_stats``; :func:`controller_diagnostics` and :func:`drive_diagnostics` are the two
loop nodes' ``/diagnostics``; :func:`fault_line` logs the controller's entries into FAULT;
:func:`fill_state` and :func:`fill_stats` fill the mailbox's ``/h4/get_state`` answer from
shared memory. See ``doc/nodes.md`` and ``doc/realtime.md``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from h4_control.interfaces import LOOP_STATS_FIGURES, STATE_ROW_NAMES, DriveStatus, Mode
from h4_control.plant.drive_faults import fault_lines
from h4_control.ros import names
from h4_interfaces.msg import LoopStats

if TYPE_CHECKING:
    from h4_control.control.records import CoreSnapshot, FaultEntry
    from h4_control.realtime.loop_stats import LoopStats as LoopSummary
    from h4_interfaces.msg import ControllerState

__all__ = [
    "MODE_TEXT",
    "STATS_FIELDS",
    "controller_diagnostics",
    "drive_diagnostics",
    "fault_line",
    "fill_state",
    "fill_stats",
    "loop_stats_message",
    "stats_values",
]

STATS_FIELDS = ('cycles', 'overruns', *LOOP_STATS_FIGURES, 'clock', 'real_time_factor')
"""The fields of a LoopStats message that the mailbox process reads from shared memory."""
MODE_TEXT = {m: m.name for m in Mode}


def loop_stats_message(
    s: LoopSummary, stamp: Any, clock: str, real_time_factor: float
) -> LoopStats:
    """``/h4/loop_stats`` from the loop's summary (times in s) at ``stamp`` (a ROS Time).

    ``real_time_factor``: the drive's sample time (simulated in lockstep) per wall second.
    """
    msg = LoopStats()
    msg.stamp = stamp
    msg.cycles = s.cycles
    msg.overruns = s.overruns
    msg.period = s.period
    msg.lateness_p50, msg.lateness_p99, msg.lateness_max = (
        s.lateness_p50,
        s.lateness_p99,
        s.lateness_max,
    )
    msg.compute_p50, msg.compute_p99, msg.compute_max = (
        s.compute_p50,
        s.compute_p99,
        s.compute_max,
    )
    msg.clock = clock
    msg.real_time_factor = real_time_factor
    return msg


def stats_values(msg: LoopStats) -> dict[str, Any]:
    """The :data:`STATS_FIELDS` of a LoopStats message, for ``SharedState.write_stats``."""
    return {k: getattr(msg, k) for k in STATS_FIELDS}


def controller_diagnostics(snap: CoreSnapshot, stats: LoopStats, split_text: str) -> Any:
    """The controller's ``/diagnostics``: its mode, faults and loop timing (stamp: ``stats``).

    Args:
        snap: the core's latest snapshot.
        stats: the LoopStats message just published.
        split_text: the mean cost of each part of a cycle (``CycleSplit.text``, µs).
    """
    level = (
        DiagnosticStatus.ERROR
        if snap.mode == Mode.FAULT
        else DiagnosticStatus.WARN
        if stats.overruns and snap.mode == Mode.MOVING
        else DiagnosticStatus.OK
    )
    values = {
        'mode': MODE_TEXT.get(snap.mode, str(snap.mode)),
        'cycles': str(stats.cycles),
        'overruns': str(stats.overruns),
        'lateness p99 (s)': f'{stats.lateness_p99:.6f}',
        'lateness max (s)': f'{stats.lateness_max:.6f}',
        'compute p99 (s)': f'{stats.compute_p99:.6f}',
        'drive status bits': str(snap.drive_status),
        'cycle split (us)': split_text,
    }
    diag = DiagnosticStatus(
        level=level,
        name=names.absolute(names.CONTROLLER_NODE),
        message='; '.join(snap.faults) or MODE_TEXT.get(snap.mode, ''),
        hardware_id='h4 controller',
        values=[KeyValue(key=k, value=v) for k, v in values.items()],
    )
    array = DiagnosticArray(status=[diag])
    array.header.stamp = stats.stamp
    return array


def drive_diagnostics(
    status: int,
    stats: LoopSummary,
    split_text: str,
    clock: str,
    real_time_factor: float,
    name: str,
    stamp: Any,
) -> Any:
    """The drive's ``/diagnostics``: its status bits, faults and loop timing.

    Args:
        status: the drive's status bits (:class:`~h4_control.interfaces.DriveStatus`).
        stats: the loop's summary (times in s).
        split_text: the mean cost of each part of a cycle (``CycleSplit.text``, µs).
        clock: the clock parameter (``realtime`` or ``lockstep``).
        real_time_factor: simulated seconds per wall second.
        name: the node's full name.
        stamp: the array's ROS Time.
    """
    faults = fault_lines(status)
    level = (
        DiagnosticStatus.ERROR
        if status & ~(DriveStatus.ENABLED | DriveStatus.OVERSPEED)
        else DiagnosticStatus.WARN
        if faults
        else DiagnosticStatus.OK
    )
    values = {
        'status bits': str(status),
        'torque on': str(bool(status & DriveStatus.ENABLED)),
        'cycles': str(stats.cycles),
        'overruns': str(stats.overruns),
        'lateness p99 (s)': f'{stats.lateness_p99:.6f}',
        'compute p99 (s)': f'{stats.compute_p99:.6f}',
        'cycle split (us)': split_text,
        'clock': clock,
        'real-time factor': f'{real_time_factor:.3f}',
    }
    diag = DiagnosticStatus(
        level=level,
        name=name,
        message='; '.join(faults)
        or ('torque on' if status & DriveStatus.ENABLED else 'torque off'),
        hardware_id='h4 simulated drive',
        values=[KeyValue(key=k, value=v) for k, v in values.items()],
    )
    array = DiagnosticArray(status=[diag])
    array.header.stamp = stamp
    return array


def fault_line(fault: FaultEntry, new: int) -> str:
    """The controller's log line of ``new`` entries into FAULT, the latest being ``fault``."""
    more = f' ({new - 1} more since the last report)' if new > 1 else ''
    return (
        f'FAULT at cycle {fault.cycle}: {fault.reason}{more}; zero command, '
        f'drive enable false; {names.absolute(names.ENABLE)} true clears it'
    )


def fill_state(msg: ControllerState, snap: Any, stamp_ns: int) -> None:
    """Copy a :class:`~h4_control.control.records.CoreSnapshot` into a ControllerState."""
    msg.stamp.sec, msg.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    msg.cycle = max(int(snap.cycle), 0)
    msg.mode = int(snap.mode)
    for name, row in zip(STATE_ROW_NAMES, snap.block, strict=True):
        target = getattr(msg, name)
        for i in range(4):
            target[i] = float(row[i])
    msg.lateness = float(snap.lateness)
    msg.compute_time = float(snap.compute_time)
    msg.speed_scale = float(snap.speed_scale)
    msg.trajectory_cycle = max(int(snap.trajectory_cycle), 0)


def fill_stats(msg: LoopStats, stats: dict[str, Any], stamp_ns: int) -> None:
    """Copy the loop statistics (``SharedState.stats()``) into a LoopStats message."""
    msg.stamp.sec, msg.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
    for key, value in stats.items():
        if hasattr(msg, key):
            setattr(msg, key, value)
