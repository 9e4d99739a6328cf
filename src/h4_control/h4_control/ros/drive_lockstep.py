"""The drive's lockstep clock state: sample k, its answer, the command held, the pacing.

:class:`LockstepState` (from :meth:`LockstepState.start`) is what the drive node's
real-time thread keeps between its lockstep steps; the drive owns simulated time and steps
once the controller has answered each sample. See ``doc/realtime.md`` (The lockstep clock).
"""

from __future__ import annotations

from dataclasses import dataclass

from h4_control.realtime.lockstep import Pacer
from h4_control.ros import names
from h4_control.ros.wire import Command

__all__ = ["REPUBLISH_PERIOD", "LockstepState"]

REPUBLISH_PERIOD = 0.1
"""Lockstep: while waiting for an answer, sample k is published again this often (s)."""


@dataclass
class LockstepState:
    """The lockstep clock's state (real-time thread only).

    Attributes:
        dt: simulated time per step (s); dt_ns the same in ns.
        timeout: wall-clock silence before the watchdog trips while enabled (s).
        pacer: holds the steps to the real-time factor; None = as fast as possible.
        k: index of the sample last published (simulated time k * dt).
        answer: the command answering sample k, once it arrived; held: the one that
            answered sample k - 1 (applied during step k -> k + 1).
    """

    dt: float
    dt_ns: int
    timeout: float
    pacer: Pacer | None
    k: int = 0
    answer: Command | None = None
    answer_received_ns: int = 0
    held: Command | None = None
    held_received_ns: int = 0
    published_at: float = 0.0
    republished_at: float = 0.0

    @classmethod
    def start(cls, period_ns: int, timeout: float, factor: float) -> LockstepState:
        """At sample 0: steps of ``period_ns`` (ns), paced to ``factor`` (0 = unpaced)."""
        pacer = Pacer(factor) if factor > 0.0 else None
        return cls(dt=period_ns * 1e-9, dt_ns=period_ns, timeout=timeout, pacer=pacer)

    def describe(self) -> str:
        """The clock's settings, for the log."""
        factor = self.pacer.factor if self.pacer is not None else 0.0
        pace = f'real-time factor {factor:g}' if factor > 0.0 else 'as fast as possible'
        return (
            f'clock lockstep: this drive owns time ({names.CLOCK}); one step of'
            f' {self.dt * 1e3:g} ms per answered sample, {pace}; watchdog after'
            f' {self.timeout:g} s of wall-clock silence'
        )
