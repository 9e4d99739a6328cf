"""The drive's status bits in words: the faults set, and what changed between two statuses."""

from __future__ import annotations

import pytest

from h4_control.interfaces import DriveStatus
from h4_control.plant.drive_faults import FAULT_TEXT, fault_lines, status_changes

ON = int(DriveStatus.ENABLED)
WATCHDOG = int(DriveStatus.WATCHDOG)
OVERSPEED = int(DriveStatus.OVERSPEED)


def test_each_fault_bit_has_its_line_and_the_enable_bit_none():
    assert fault_lines(ON) == []
    assert fault_lines(WATCHDOG | OVERSPEED) == [
        FAULT_TEXT[DriveStatus.WATCHDOG],
        FAULT_TEXT[DriveStatus.OVERSPEED],
    ]


@pytest.mark.parametrize(
    ('old', 'new', 'changes'),
    [
        (ON, ON, []),
        (0, ON, [(False, 'torque on')]),
        (ON, WATCHDOG, [(True, FAULT_TEXT[DriveStatus.WATCHDOG]), (False, 'torque off')]),
        (
            WATCHDOG,
            ON,
            [(False, f'cleared: {FAULT_TEXT[DriveStatus.WATCHDOG]}'), (False, 'torque on')],
        ),
        (
            ON | OVERSPEED,
            ON | WATCHDOG,
            [
                (True, FAULT_TEXT[DriveStatus.WATCHDOG]),
                (False, f'cleared: {FAULT_TEXT[DriveStatus.OVERSPEED]}'),
            ],
        ),
    ],
)
def test_a_change_of_status_lists_raised_then_cleared_then_torque(old, new, changes):
    assert status_changes(old, new) == changes
