"""The real-time parameters shared by the drive and the controller, and their loop.

:func:`rt_parameters` declares them, :func:`start_rt_loop` starts the node's
:class:`~h4_control.realtime.rt_loop.RtLoop` and logs, from the node's threads, its set-up
once and its missed deadlines every :data:`OVERRUN_INTERVAL` s. See ``doc/realtime.md``
(In the nodes).
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

from rclpy.callback_groups import MutuallyExclusiveCallbackGroup

from h4_control.realtime.os_setup import SetupStep
from h4_control.realtime.overruns import OverrunReport
from h4_control.realtime.process_threads import raise_threads
from h4_control.realtime.rt_loop import RtLoop, aligned_start_ns
from h4_control.validation import ParameterSpec

if TYPE_CHECKING:
    from collections.abc import Callable

    from rclpy.node import Node


OVERRUN_INTERVAL = 10.0
"""Period of the overrun summary in the log (s): at most one line per interval."""
OVERRUN_FLOOR = 10.0
"""Default ``overrun_floor`` (1/s): a bare SCHED_FIFO loop on a busy two-CPU virtual machine."""


def rt_parameters(
    thread: str, *, priority: int, cpu: int, phase: float, spin: float
) -> tuple[ParameterSpec, ...]:
    """The loop's parameters, with this node's defaults.

    Args:
        thread: what the thread does, for the descriptions ("physics", "control").
        priority: default SCHED_FIFO priority (0 = none).
        cpu: default CPU (negative counts from the last; -2 = no pinning).
        phase: default offset of the deadlines within the period (s).
        spin: default busy-wait before each deadline (s).
    """
    return (
        ParameterSpec(
            'rt_priority',
            priority,
            f'SCHED_FIFO priority of the {thread} thread (0 = none; the drive runs above'
            ' the controller, as hardware is never late)',
            0,
            98,
            read_only=True,
        ),
        ParameterSpec(
            'middleware_priority',
            -1,
            'SCHED_FIFO priority of the middleware\'s threads (DDS receive and events), so'
            f' that a busy machine cannot hold the {thread} loop\'s input back'
            ' (-1 = one below rt_priority, 0 = the default policy; realtime clock only)',
            -1,
            98,
            read_only=True,
        ),
        ParameterSpec(
            'process_priority',
            1,
            'SCHED_FIFO priority of every other thread of the process (the executor\'s, which'
            f' hands the GIL back to the {thread} loop only while it runs; 0 = the default'
            ' policy; realtime clock only)',
            0,
            98,
            read_only=True,
        ),
        ParameterSpec(
            'spin_window', spin, 'busy-wait before each deadline (s)', 0.0, 500e-6, read_only=True
        ),
        ParameterSpec(
            'rt_phase',
            phase,
            'offset of the deadlines within each period (s): the drive samples at 0,'
            ' the controller runs half a period later',
            0.0,
            0.01,
            read_only=True,
        ),
        ParameterSpec(
            'rt_cpu',
            cpu,
            f'CPU the {thread} thread is pinned to (the drive takes the first, the'
            ' controller the last; negative counts from the last, -2 = no pinning)',
            -64,
            63,
            read_only=True,
        ),
        ParameterSpec(
            'cpu_latency',
            0,
            'CPU wake-up latency held through /dev/cpu_dma_latency while running (us);'
            ' -1 = leave the power management alone',
            -1,
            10_000,
            read_only=True,
        ),
        ParameterSpec('lock_memory', False, 'mlockall the process at start', read_only=True),
        ParameterSpec(
            'overrun_floor',
            OVERRUN_FLOOR,
            f'missed deadlines per second that the machine alone accounts for (what a bare'
            f' loop misses here; bench_rt_loop.py measures it): the {thread} loop logs its'
            f' missed deadlines every {OVERRUN_INTERVAL:g} s only when above it (1/s)',
            0.0,
            1000.0,
            read_only=True,
        ),
        ParameterSpec(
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


def clock_parameters() -> tuple[ParameterSpec, ...]:
    """The clock settings that the drive and the controller share (set both alike)."""
    return (
        ParameterSpec(
            'clock',
            'realtime',
            "'realtime': the drive follows the wall clock, like hardware; 'lockstep': the"
            ' drive owns time (/clock) and steps only once the controller has answered'
            ' each sample',
            read_only=True,
            choices=CLOCKS,
        ),
        ParameterSpec(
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

    The set-up is logged once: the facts at INFO, each refusal of the OS at WARN. With
    ``trigger`` the loop is event-driven (the lockstep clock, see
    :class:`~h4_control.realtime.rt_loop.RtLoop`), with ``period`` as its longest wait;
    otherwise a timer of the node logs the missed deadlines above ``overrun_floor`` (at most
    every :data:`OVERRUN_INTERVAL` s).
    """
    log = node.get_logger()
    loop = RtLoop(
        callback,
        period,
        name=node.get_name(),
        logger=log.error,
        priority=p['rt_priority'],
        lock_memory=p['lock_memory'],
        spin_window=p['spin_window'],
        switch_interval=p['switch_interval'],
        cpu=None if p['rt_cpu'] == -2 else p['rt_cpu'],
        cpu_latency=None if p['cpu_latency'] < 0 else p['cpu_latency'],
        trigger=trigger,
    )
    loop.start(None if trigger is not None else aligned_start_ns(period, p['rt_phase']))
    if trigger is None:
        threads = raise_threads(middleware_priority(p), p['process_priority'])
    else:  # lockstep runs as fast as it can: under SCHED_FIFO it would starve every process
        threads = SetupStep(True, 'the other threads under the default policy (lockstep)')
    log.info(setup_text(loop, p, event_driven=trigger is not None, threads=threads))
    for step in (*loop.setup_steps, threads):
        if not step.granted:
            log.warning(f"rt_loop '{loop.name}': {step.text}")
    if trigger is None:
        report = OverrunReport(loop.name, period, p['overrun_floor'], start=time.monotonic())

        def overruns_cb() -> None:
            line = report.update(time.monotonic(), loop.overruns, *loop.take_worst())
            if line is not None:
                log.warning(line)

        node.create_timer(
            OVERRUN_INTERVAL, overruns_cb, callback_group=MutuallyExclusiveCallbackGroup()
        )
    return loop


def middleware_priority(p: dict[str, Any]) -> int:
    """The middleware threads' SCHED_FIFO priority from the parameters (0 = default policy).

    >>> middleware_priority({'middleware_priority': -1, 'rt_priority': 50})
    49
    >>> middleware_priority({'middleware_priority': -1, 'rt_priority': 0})
    0
    >>> middleware_priority({'middleware_priority': 30, 'rt_priority': 50})
    30
    """
    if p['middleware_priority'] >= 0:
        return int(p['middleware_priority'])
    return max(int(p['rt_priority']) - 1, 0)


def setup_text(loop: RtLoop, p: dict[str, Any], *, event_driven: bool, threads: SetupStep) -> str:
    """One line of what the loop's set-up holds: timing, then each step the OS granted."""
    if event_driven:
        timing = f'one cycle per input (lockstep), longest wait {loop.period * 1e3:g} ms'
    else:
        timing = (
            f'every {loop.period * 1e3:g} ms at phase {p["rt_phase"] * 1e3:g} ms,'
            f' spin {p["spin_window"] * 1e6:g} us'
        )
    granted = [step.text for step in loop.setup_steps if step.granted]
    if not p['lock_memory']:
        granted.append('memory not locked (lock_memory false)')
    granted.append(f'GIL switch interval {p["switch_interval"] * 1e6:g} us')
    if threads.granted:
        granted.append(threads.text)
    return f"rt_loop '{loop.name}': {timing}; " + '; '.join(granted)
