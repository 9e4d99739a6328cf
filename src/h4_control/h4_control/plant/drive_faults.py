"""The drive's status bits in words: its faults, and what changed from one status to the next.

:func:`fault_lines` names the fault bits set in a status (``/diagnostics``);
:func:`status_changes` the faults raised and cleared and the torque switched between two
(the drive node's log). The bits are :class:`~h4_control.interfaces.DriveStatus`; the faults
are explained in ``doc/plant.md``.
"""

from __future__ import annotations

from h4_control.interfaces import DriveStatus

__all__ = ["FAULT_TEXT", "fault_lines", "status_changes"]

FAULT_TEXT = {
    DriveStatus.WATCHDOG: 'command watchdog: no command within the timeout, torque off',
    DriveStatus.OVERTRAVEL: 'over-travel: a joint left its configured range, torque off',
    DriveStatus.OVERSPEED: 'overspeed: a joint exceeds 2.4 rev/s, torque folded back',
    DriveStatus.BAD_COMMAND: 'bad command: NaN, infinite or out-of-range voltage, applied as 0',
}
"""The line of each fault bit."""


def fault_lines(status: int) -> list[str]:
    """Human-readable lines for the fault bits set in ``status``."""
    return [text for bit, text in FAULT_TEXT.items() if status & bit]


def status_changes(old: int, new: int) -> list[tuple[bool, str]]:
    """What changed from status ``old`` to ``new``: ``(is_error, line)`` per change.

    The faults raised come first (errors), then those cleared, then the torque switched on
    or off.

    >>> status_changes(int(DriveStatus.ENABLED), int(DriveStatus.WATCHDOG))[-1]
    (False, 'torque off')
    """
    changes = [(True, line) for line in fault_lines(new & ~old)]
    changes += [(False, f'cleared: {line}') for line in fault_lines(old & ~new)]
    if (new ^ old) & DriveStatus.ENABLED:
        changes.append((False, 'torque on' if new & DriveStatus.ENABLED else 'torque off'))
    return changes
