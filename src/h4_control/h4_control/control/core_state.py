"""The controller core's step state in groups: the sample, the drive link, the inbox, the faults.

Small records that :class:`~h4_control.control.core.ControllerCore` allocates once and its
step (:meth:`~h4_control.control.core.ControllerCore.step`) changes in place: the newest
encoder sample and the loop's forward model of it (:func:`_forward_state`), the enable
sequence with the drive, the orders taken, the active faults. The motion's records are in
:mod:`h4_control.control.motion`. The step and its state: ``doc/controller.md`` (The
core's step).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from h4_control.control import core_kernels as ck
from h4_control.control.records import NO_FAULT, FaultEntry

if TYPE_CHECKING:
    from numpy.typing import NDArray

    from h4_control.model.robot_params import RobotModel

    FloatArray = NDArray[np.float64]
    IntArray = NDArray[np.int64]

__all__ = ["FK_MAX_ITER", "FK_STEP_TOLERANCE"]

FK_STEP_TOLERANCE = 2e-4
"""Update size (m, rad) below which one step of the forward recurrence is taken as converged."""
FK_MAX_ITER = 20
"""Evaluation budget of the loop's forward recurrence (as ``H4Kinematics.forward``'s)."""


@dataclass(slots=True)
class _Sample:
    """The newest encoder sample and the loop's forward model of it.

    ``counts`` (int64, 654000 per revolution) is the step's copy; ``fk`` the forward-model
    state of :func:`~h4_control.control.core_kernels.sample_pose` (the next start, the
    previous pose, the last solve's info, its settings); ``geometry`` its constants.
    """

    counts: IntArray
    fk: FloatArray
    geometry: FloatArray
    have: bool = False  # a valid sample was ever received
    cycle: int = -1  # cycle of the newest valid sample
    time: float = -1.0  # its sampling time, in cycles (the cycle itself unless told)
    missed: int = 0  # cycles run since the newest valid sample (a stall of the loop is one)
    status: int = 0  # the drive's status bits of the newest sample
    bad: str = ""  # why this cycle's sample is invalid ("" = valid or none)
    fk_error: str = ""  # why the forward model failed at the newest sample ("" = it did not)


@dataclass(slots=True)
class _DriveLink:
    """The enable sequence with the drive: enable low, then high until the echo confirms it."""

    low_left: int = 0  # cycles of enable = false still to send
    enable_seq: int = -1  # cycle of the first enable = true command (-1: not yet sent)
    confirmed: bool = False  # the drive has applied it
    enable: bool = False  # this cycle's enable flag


@dataclass(slots=True)
class _Inbox:
    """The orders the step has taken: the last sequence number per slot, the newest overall."""

    enable: int = 0
    move: int = 0
    stop: int = 0
    pause: int = 0
    speed: int = 0
    gains: int = 0
    posted_seen: int = 0  # OrderSlots.posted when the slots were last polled
    ack: int = 0  # highest sequence number taken


@dataclass(slots=True)
class _Faults:
    """The active faults and the entries into FAULT."""

    active: list[str] = field(default_factory=list)
    shown: tuple[str, ...] = ()  # ``active`` as the snapshot shows it
    last: FaultEntry = NO_FAULT  # the latest entry into FAULT


def _forward_state(robot: RobotModel, rad_per_count: float) -> FloatArray:
    """The loop's forward-model state (:data:`~.core_kernels.FK_STATE_SIZE`), at the centre."""
    fk = np.zeros(ck.FK_STATE_SIZE)
    fk[0:4] = robot.kin.geometry.center_pose
    fk[4:8] = fk[0:4]
    fk[17] = rad_per_count
    fk[18] = FK_STEP_TOLERANCE
    fk[19] = FK_MAX_ITER
    return fk
