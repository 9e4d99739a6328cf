"""The OS side of a real-time thread: SCHED_FIFO, CPU affinity and latency, locked memory.

What ros2_control keeps in ``realtime_tools``. Each function applies one request and returns
None or a sentence (the ``*_step`` ones a :class:`SetupStep`): what the OS granted, or what
it refused and what that means for the loop. :class:`~h4_control.realtime.rt_loop.RtLoop`
applies them in its own thread; see ``doc/realtime.md``.
"""

from __future__ import annotations

import ctypes
import functools
import os
import sys
from typing import NamedTuple

__all__ = [
    "SetupStep",
    "affinity_steps",
    "cpu_latency_step",
    "cpu_text",
    "fifo_step",
    "lock_process_memory",
    "memory_lock_step",
    "request_cpu_latency",
    "set_cpu_affinity",
    "set_fifo_priority",
    "set_thread_os_name",
    "set_timer_slack_ns",
    "thread_cpus",
    "thread_os_name",
]

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_PR_SET_TIMERSLACK = 29
_PR_SET_NAME = 15


class SetupStep(NamedTuple):
    """One step of a loop's real-time set-up, as the OS answered it.

    Attributes:
        granted: True when the step was applied (or deliberately left alone).
        text: what holds now; for a refusal, the OS's reason and what it means for the loop.
    """

    granted: bool
    text: str


@functools.cache
def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


def lock_process_memory() -> str | None:
    """Lock the process's current and future pages in RAM (``mlockall``).

    Returns:
        None on success, otherwise a sentence saying why memory could not be locked.
    """
    libc = _libc()
    if libc is None or not hasattr(libc, "mlockall"):
        return "memory not locked: mlockall is not available on this system"
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        return f"memory not locked: mlockall failed ({os.strerror(err)}, errno {err})"
    return None


def set_fifo_priority(priority: int, native_id: int = 0) -> str | None:
    """Put a thread under ``SCHED_FIFO`` at ``priority``.

    Args:
        priority: SCHED_FIFO priority (1..99 on Linux).
        native_id: the thread's kernel id (:func:`threading.get_native_id`); 0 = the caller.

    Returns:
        None on success, otherwise a sentence saying why the policy was not applied.
    """
    if not hasattr(os, "sched_setscheduler"):
        return "SCHED_FIFO not applied: os.sched_setscheduler is not available on this system"
    try:
        os.sched_setscheduler(native_id, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, ValueError) as err:
        return f"SCHED_FIFO priority {priority} not applied: {err}"
    return None


def request_cpu_latency(latency_us: int) -> tuple[int | None, str | None]:
    """Ask the kernel to keep every CPU's wake-up latency under ``latency_us`` (PM QoS).

    Writes the value to ``/dev/cpu_dma_latency`` and keeps the file open, as cyclictest
    does: while it is open, idle CPUs stay in shallow idle states, so a loop that sleeps
    most of its period wakes on a CPU that is still warm (on virtual machines whose idle
    CPUs halt, this divides the cost of a cycle after a sleep by about three). Closing the
    file descriptor withdraws the request.

    Args:
        latency_us: the largest acceptable wake-up latency (µs); 0 = the shallowest state.

    Returns:
        The open file descriptor (close it to withdraw), or None and the reason.
    """
    try:
        fd = os.open("/dev/cpu_dma_latency", os.O_WRONLY)
    except OSError as err:
        return None, f"CPU wake-up latency not requested: /dev/cpu_dma_latency: {err.strerror}"
    try:
        os.write(fd, int(latency_us).to_bytes(4, sys.byteorder, signed=True))
    except OSError as err:
        os.close(fd)
        return None, f"CPU wake-up latency not requested: {err.strerror}"
    return fd, None


def set_cpu_affinity(cpu: int) -> str | None:
    """Pin the calling thread to one CPU.

    Args:
        cpu: CPU index; negative counts from the last one (-1 = the last CPU).

    Returns:
        None on success, otherwise a sentence saying why the affinity was not applied.
    """
    count = os.cpu_count() or 1
    index = cpu % count if cpu < 0 else cpu
    if not hasattr(os, "sched_setaffinity"):
        return "CPU affinity not applied: os.sched_setaffinity is not available on this system"
    try:
        os.sched_setaffinity(0, {index})
    except (OSError, ValueError) as err:
        return f"CPU affinity {cpu} not applied: {err}"
    return None


def cpu_text(cpus: set[int] | frozenset[int]) -> str:
    """Say where a thread whose CPU affinity is ``cpus`` runs.

    Args:
        cpus: the thread's affinity (:func:`os.sched_getaffinity`), CPU indices.

    Returns:
        ``"pinned to CPU k"`` for one CPU, else the CPUs it may run on.

    >>> cpu_text({1})
    'pinned to CPU 1'
    >>> cpu_text({0, 1, 2, 5})
    'not pinned: runs on any of CPUs 0-2, 5'
    """
    if len(cpus) == 1:
        return f"pinned to CPU {next(iter(cpus))}"
    runs: list[list[int]] = []
    for c in sorted(cpus):
        if runs and c == runs[-1][-1] + 1:
            runs[-1].append(c)
        else:
            runs.append([c])
    text = ", ".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else f"{r[0]}" for r in runs)
    return f"not pinned: runs on any of CPUs {text}"


def thread_cpus() -> set[int] | None:
    """The calling thread's CPU affinity, or None where the OS cannot say."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    try:
        return set(os.sched_getaffinity(0))
    except OSError:
        return None


def set_timer_slack_ns(slack_ns: int) -> None:
    """Set the calling thread's timer slack (ns, ``PR_SET_TIMERSLACK``), where libc has prctl."""
    libc = _libc()
    if libc is not None and hasattr(libc, "prctl"):
        libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0)


def thread_os_name(name: str) -> str:
    """The kernel name (``/proc/PID/task/TID/comm``, 15 bytes) of the loop thread ``name``.

    >>> thread_os_name("controller")
    'rt-controller'
    """
    return f"rt-{name}".encode()[:15].decode(errors="ignore")


def set_thread_os_name(name: str) -> None:
    """Name the calling thread for ``top -H``, ``ps -L`` and ``/proc`` (PR_SET_NAME)."""
    libc = _libc()
    if libc is not None and hasattr(libc, "prctl"):
        libc.prctl(_PR_SET_NAME, ctypes.c_char_p(thread_os_name(name).encode()), 0, 0, 0)


def fifo_step(priority: int, native_id: int) -> SetupStep:
    """Put a thread under ``SCHED_FIFO`` at ``priority``; 0 keeps the default policy.

    Args:
        priority: SCHED_FIFO priority (1..99 on Linux); 0 = leave the policy alone.
        native_id: the thread's kernel id (:func:`threading.get_native_id`).

    Returns:
        The step, granted or refused, with what a refusal means for the loop.
    """
    if priority <= 0:
        return SetupStep(True, "default scheduling policy (priority 0)")
    why = set_fifo_priority(priority, native_id)
    if why is None:
        return SetupStep(True, f"SCHED_FIFO priority {priority}")
    return SetupStep(
        False,
        f"{why}: the thread runs under the default policy, where any busy process"
        " can delay its cycles (allow it with an rtprio limit or CAP_SYS_NICE)",
    )


def affinity_steps(cpu: int | None) -> list[SetupStep]:
    """Pin the calling thread to ``cpu`` (None = no affinity) and say where it runs.

    Args:
        cpu: CPU index (negative: counted from the last one); None = leave the affinity alone.

    Returns:
        A refusal, if any, then where the thread runs (where the OS can say).
    """
    steps = []
    why = None if cpu is None else set_cpu_affinity(cpu)
    if why is not None:
        steps.append(SetupStep(False, f"{why}: the thread may run on any CPU, beside other work"))
    cpus = thread_cpus()
    if cpus is not None:
        steps.append(SetupStep(True, cpu_text(cpus)))
    return steps


def cpu_latency_step(latency_us: int) -> tuple[int | None, SetupStep]:
    """:func:`request_cpu_latency`, as a set-up step.

    Args:
        latency_us: the largest acceptable wake-up latency (µs).

    Returns:
        The open file descriptor (close it to withdraw) or None, and the step.
    """
    fd, why = request_cpu_latency(latency_us)
    if why is None:
        return fd, SetupStep(True, f"CPU wake-up latency held at {latency_us} us")
    return fd, SetupStep(
        False,
        f"{why}: idle CPUs may sleep deeply and wake the loop later (it needs"
        " write access to /dev/cpu_dma_latency)",
    )


def memory_lock_step() -> SetupStep:
    """:func:`lock_process_memory`, as a set-up step (process-wide, never undone)."""
    why = lock_process_memory()
    if why is None:
        return SetupStep(True, "memory locked")
    return SetupStep(
        False,
        f"{why}: a page fault can stall a cycle (raise the locked-memory limit, ulimit -l)",
    )
