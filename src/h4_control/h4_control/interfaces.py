"""The values h4_control shares with ``h4_interfaces``: modes, status bits, spaces, state rows.

One home for each constant of the messages that the pure code (controller, plant, planner,
simulation, analysis) needs without importing ROS; ``test_interfaces.py`` pins every value
to the generated message constants.

* :class:`Mode` -- the controller mode, ``ControllerState.MODE_*``;
* :class:`DriveStatus` -- the drive's status bits, ``EncoderCounts.STATUS_*``;
* :class:`Space` -- the space of a move, ``Move.SPACE_*``;
* :data:`STATE_ROWS` -- the seven 4-vectors of ``ControllerState``, in order, with their
  units: the rows of the controller's (7, 4) state block. The core's snapshot, the wire
  codec, the node's messages and the offline simulation's arrays are built from it.
"""

from __future__ import annotations

from enum import IntEnum, IntFlag
from typing import TYPE_CHECKING, NamedTuple

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

__all__ = [
    "AHEAD_CYCLES",
    "LOOP_STATS_FIGURES",
    "STATE_ROWS",
    "STATE_ROW_NAMES",
    "DriveStatus",
    "Mode",
    "PlannedCommands",
    "Space",
    "StateRow",
]


AHEAD_CYCLES = 20
"""Cycles planned ahead in one ``DriveCommand``: as long as the drive's watchdog (20 ms)."""


class PlannedCommands(NamedTuple):
    """The cycles a command plans after itself, for a late link (``DriveCommand.*_ahead``).

    In the ``d``-th drive cycle after the command that carries them, when no newer command
    has come, the drive applies ``voltage[d] + stiffness (position[d] - q) + damping
    (velocity[d] - qd)`` clipped to the voltage limit, with ``q`` the encoder sample of the
    cycle before and ``qd`` its rate over one cycle (what the controller would have read),
    and sets the vacuum output to bit ``d`` of ``vacuum``; after the last, it holds that.

    Attributes:
        voltage: (n, 4) the command if the encoders read ``position`` at ``velocity`` (V).
        position: (n, 4) the joint positions the plan expects to read (rad).
        velocity: (n, 4) the joint rates it expects (rad/s).
        stiffness: (4,) the law's torque per position error, over the amplifier gain (V/rad).
        damping: (4,) the same per rate error (V per rad/s).
        vacuum: bit ``d``: the vacuum output in cycle ``d``.
    """

    voltage: NDArray[np.float64]
    position: NDArray[np.float64]
    velocity: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    damping: NDArray[np.float64]
    vacuum: int = 0


class Mode(IntEnum):
    """Controller modes, equal to ``h4_interfaces/msg/ControllerState.MODE_*``."""

    DISABLED = 0
    """Amplifiers off."""
    IDLE = 1
    """Enabled, holding the pose reached at enable, no move yet."""
    MOVING = 2
    """Following a planned trajectory (a move or a program), paused or not."""
    HOLDING = 3
    """A move ended (or was stopped); holding its final pose."""
    FAULT = 4
    """A fault stopped the robot; an enable clears it."""
    STOPPING = 5
    """A stop ramps the time scale to 0 on the path (IEC 60204-1 category 2), then HOLDING."""


class DriveStatus(IntFlag):
    """Status bits of the drive, equal to ``h4_interfaces/msg/EncoderCounts.STATUS_*``."""

    ENABLED = 1
    """Amplifiers on, torque applied."""
    WATCHDOG = 2
    """No command for longer than the watchdog timeout: torque off."""
    OVERTRAVEL = 4
    """A joint left its configured range: torque off."""
    OVERSPEED = 8
    """A joint exceeds the peak speed: torque folded back."""
    BAD_COMMAND = 16
    """A NaN, infinite or out-of-range voltage was received (applied as 0)."""


class Space(IntEnum):
    """Space of a move, equal to ``h4_interfaces/srv/Move.SPACE_*``."""

    CARTESIAN = 0
    """Target x, y, z (m), theta (rad); straight-line path."""
    JOINT = 1
    """Target q1..q4 (rad); quintic per joint."""


class StateRow(NamedTuple):
    """One 4-vector of the controller state.

    Attributes:
        name: the field of ``ControllerState`` (and of every record derived from it).
        unit: the unit of its four values.
        meaning: what it holds.
    """

    name: str
    unit: str
    meaning: str


STATE_ROWS: tuple[StateRow, ...] = (
    StateRow("q", "rad", "joints measured now (encoders)"),
    StateRow("q_desired", "rad", "joint setpoint; the measured joints in DISABLED and FAULT"),
    StateRow("qd", "rad/s", "joint rates estimated from the encoders; NaN with no fresh sample"),
    StateRow("qd_desired", "rad/s", "joint rate setpoint; zero in DISABLED and FAULT"),
    StateRow("x", "m, m, m, rad", "nacelle x, y, z, theta: the forward model of q"),
    StateRow("x_desired", "m, m, m, rad", "pose setpoint; x in DISABLED and FAULT"),
    StateRow("voltage", "V", "the command sent this cycle; zero in DISABLED and FAULT"),
)
"""The rows of the controller's (7, 4) state block, in the order of ``ControllerState``."""

STATE_ROW_NAMES: tuple[str, ...] = tuple(row.name for row in STATE_ROWS)
"""The names of :data:`STATE_ROWS`, in order (``STATE_ROW_NAMES.index(name)`` is a row).

>>> STATE_ROW_NAMES.index("qd"), STATE_ROW_NAMES.index("voltage")
(2, 6)
"""


LOOP_STATS_FIGURES = (
    "period",
    "lateness_p50",
    "lateness_p99",
    "lateness_max",
    "compute_p50",
    "compute_p99",
    "compute_max",
)
"""The float figures of ``LoopStats`` (s), after its counts ``cycles`` and ``overruns``."""
