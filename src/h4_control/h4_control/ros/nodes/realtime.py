"""The real-time parameters shared by the drive and the controller, and their loop.

Both nodes run their 1 kHz work in an :class:`~h4_control.realtime.rt_loop.RtLoop`; the same seven
parameters set it up (only their defaults differ: the drive runs above the controller, on
the first CPU, at phase 0; the controller on the last CPU, half a period later).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from h4_control.realtime.rt_loop import RtLoop, aligned_start_ns
from h4_control.ros.nodes.parameters import ParamSpec

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node


def rt_parameters(
    thread: str, *, priority: int, cpu: int, phase: float, spin: float
) -> tuple[ParamSpec, ...]:
    """The loop's parameters, with this node's defaults.

    Args:
        thread: what the thread does, for the descriptions ("physics", "control").
        priority: default SCHED_FIFO priority (0 = none).
        cpu: default CPU (negative counts from the last; -2 = no pinning).
        phase: default offset of the deadlines within the period (s).
        spin: default busy-wait before each deadline (s).
    """
    return (
        ParamSpec(
            'rt_priority',
            priority,
            f'SCHED_FIFO priority of the {thread} thread (0 = none; the drive runs above'
            ' the controller, as hardware is never late)',
            0,
            98,
            read_only=True,
        ),
        ParamSpec(
            'spin_window', spin, 'busy-wait before each deadline (s)', 0.0, 500e-6, read_only=True
        ),
        ParamSpec(
            'rt_phase',
            phase,
            'offset of the deadlines within each period (s): the drive samples at 0,'
            ' the controller runs half a period later',
            0.0,
            0.01,
            read_only=True,
        ),
        ParamSpec(
            'rt_cpu',
            cpu,
            f'CPU the {thread} thread is pinned to (the drive takes the first, the'
            ' controller the last; negative counts from the last, -2 = no pinning)',
            -64,
            63,
            read_only=True,
        ),
        ParamSpec(
            'cpu_latency',
            0,
            'CPU wake-up latency held through /dev/cpu_dma_latency while running (us);'
            ' -1 = leave the power management alone',
            -1,
            10_000,
            read_only=True,
        ),
        ParamSpec('lock_memory', False, 'mlockall the process at start', read_only=True),
        ParamSpec(
            'switch_interval',
            200e-6,
            f'Python GIL switch interval while the loop runs: bounds how long the'
            f' {thread} thread waits for the executor thread to let go (s)',
            50e-6,
            5e-3,
            read_only=True,
        ),
    )


CLOCKS = ('realtime', 'lockstep')
"""The graph's clocks: the drive follows the wall clock, or owns time and waits for answers."""


def clock_parameters() -> tuple[ParamSpec, ...]:
    """The clock settings that the drive and the controller share (set both alike)."""
    return (
        ParamSpec(
            'clock',
            'realtime',
            "'realtime': the drive follows the wall clock, like hardware; 'lockstep': the"
            ' drive owns time (/clock) and steps only once the controller has answered'
            ' each sample',
            read_only=True,
            choices=CLOCKS,
        ),
        ParamSpec(
            'lockstep_timeout',
            1.0,
            'lockstep: wall-clock time without an answer to the current sample before'
            ' the drive trips its watchdog (s)',
            0.01,
            60.0,
            read_only=True,
        ),
    )


def start_rt_loop(
    node: Node,
    callback: Callable[[int, int], object],
    period: float,
    p: dict[str, Any],
    trigger: Callable[[float], bool] | None = None,
) -> RtLoop:
    """Create the node's loop from its parameter values ``p`` and start it on its phase.

    The loop reports its real-time set-up (what the OS granted, what it refused) through the
    node's logger. With ``trigger`` it is event-driven (the lockstep clock, see
    :class:`~h4_control.realtime.rt_loop.RtLoop`), with ``period`` as its longest wait.
    """
    loop = RtLoop(
        callback,
        period,
        name=node.get_name(),
        logger=node.get_logger().warning,
        priority=p['rt_priority'],
        lock_memory=p['lock_memory'],
        spin_window=p['spin_window'],
        switch_interval=p['switch_interval'],
        cpu=None if p['rt_cpu'] == -2 else p['rt_cpu'],
        cpu_latency=None if p['cpu_latency'] < 0 else p['cpu_latency'],
        trigger=trigger,
    )
    loop.start(None if trigger is not None else aligned_start_ns(period, p['rt_phase']))
    return loop
