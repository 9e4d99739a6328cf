"""The faults of the controller core's step: the checks of each cycle, the entry into FAULT.

:class:`FaultSide` is the part of :class:`~h4_control.control.core.ControllerCore` that
checks a cycle's sample and drive status (:meth:`FaultSide._check_faults`: an invalid or
stale sample, a forward-model failure, the drive's enable not confirmed in time, a drive
fault bit, the torque off) and enters mode FAULT (:meth:`FaultSide._fault`: a zero command,
``enable = false``, the reason kept until the next enable). The faults and their order:
``doc/controller.md`` (The core's step).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from h4_control.control import core_kernels as ck
from h4_control.control.records import FaultEntry
from h4_control.interfaces import DriveStatus, Mode

if TYPE_CHECKING:
    import numpy as np
    from numpy.typing import NDArray

    from h4_control.control.control_law import CascadeController
    from h4_control.control.core_state import _DriveLink, _Faults, _Sample
    from h4_control.control.motion import _Motion
    from h4_control.control.records import ControllerConfig

    FloatArray = NDArray[np.float64]

__all__ = ["FaultSide"]

_FAULT_BITS = (
    DriveStatus.WATCHDOG,
    DriveStatus.OVERTRAVEL,
    DriveStatus.BAD_COMMAND,
    DriveStatus.OVERSPEED,
)
_ENABLED_BIT = int(DriveStatus.ENABLED)


class FaultSide:
    """The fault checks and the entry into FAULT of :class:`.ControllerCore`.

    A part of the core (its base class): the attributes below are the core's.
    """

    mode: Mode
    cycle: int
    config: ControllerConfig
    law: CascadeController
    _sample: _Sample
    _link: _DriveLink
    _faults: _Faults
    _motion: _Motion
    _voltage: FloatArray  # the voltage row of the state block (V)
    _command: int  # what the publication does to the voltage row
    _fault_mask: int  # the status bits that are faults

    def _check_faults(self, c: int, status: int, echo: int, new: bool) -> None:
        cfg = self.config
        s = self._sample
        link = self._link
        age = s.missed
        if s.bad:
            self._fault(s.bad)
            return
        if age > cfg.stale_limit:
            self._fault(
                f"encoder sample stale: no new sample for {age} cycles (limit {cfg.stale_limit})"
            )
            return
        if new and s.fk_error:
            self._fault(s.fk_error)
            return
        if link.enable_seq < 0:
            return  # still sending enable = false: the drive's old bits are not ours
        if not link.confirmed:
            if echo >= link.enable_seq:
                link.confirmed = True
            elif c - link.enable_seq > cfg.drive_ack_limit:
                self._fault(
                    f"drive has not applied the enable command within "
                    f"{cfg.drive_ack_limit} cycles (command_seq echo {echo}, "
                    f"expected >= {link.enable_seq})"
                )
                return
            else:
                return
        if status & self._fault_mask:
            bad = ", ".join(b.name or "?" for b in _FAULT_BITS if status & self._fault_mask & b)
            self._fault(f"drive fault: {bad} (status 0x{status:02x})")
        elif not status & _ENABLED_BIT:
            self._fault(f"drive reports the torque off (status 0x{status:02x}) while enabled")

    def _fault(self, reason: str) -> None:
        f = self._faults
        if reason not in f.active:
            f.active.append(reason)
            f.shown = tuple(f.active)
        if self.mode is not Mode.FAULT:
            f.last = FaultEntry(f.last.number + 1, reason, self.cycle)
        self.mode = Mode.FAULT
        self._motion.track = None
        self.law.zero()
        self._voltage[:] = 0.0
        self._command = ck.COMMAND_ZERO
        self._link.enable = False

    def _internal_fault(self, err: Exception) -> None:
        try:
            self._fault(f"internal error in the control step: {type(err).__name__}: {err}")
        except Exception:  # last resort: the safe command below, mode FAULT
            if self.mode is not Mode.FAULT:
                last = self._faults.last
                why = "internal error in the control step"
                self._faults.last = FaultEntry(last.number + 1, why, self.cycle)
            self.mode = Mode.FAULT
        self._voltage[:] = 0.0
        self._command = ck.COMMAND_ZERO
        self._link.enable = False
