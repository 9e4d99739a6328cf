"""Periodic real-time loop on absolute CLOCK_MONOTONIC deadlines.

The paper's RTX process runs its control task as a periodic 1 kHz task. Here that task is a
dedicated :class:`threading.Thread` that calls a callback every ``period`` seconds on absolute
deadlines ``t_k = t_0 + k * period`` (ns on ``CLOCK_MONOTONIC``), shared by the controller and
the drive node.

Timing:
    Python has no ``clock_nanosleep``, so the thread sleeps with :func:`time.sleep` to
    ``spin_window`` before the deadline (in chunks of at most 50 ms so that :meth:`RtLoop.stop`
    is honoured quickly) and then busy-spins on :func:`time.monotonic_ns` until the deadline.
    The thread's timer slack is set to 1 ns (``prctl(PR_SET_TIMERSLACK)``) so that the kernel
    does not add its default 50 µs to every sleep. A spin holds the GIL and a core, so keep
    the window short (a real-time thread that spins for more than about 100 µs per
    cycle starves the other nodes and the DDS threads).

Overruns:
    When a cycle ends after the next deadline (a slow callback, a late wake-up, a stalled
    virtual machine), the missed deadlines are skipped rather than run back to back: the next
    deadline is the first one still in the future and every skipped deadline counts as one
    overrun. The loop thread never logs them: it counts them (:attr:`RtLoop.overruns`) and
    keeps the worst lateness and compute time since the last :meth:`RtLoop.take_worst`, and
    another thread summarises them (:class:`~h4_control.realtime.overruns.OverrunReport`).
    A first deadline that has already passed when the thread is ready (a slow start) is moved
    on by whole periods, so a start is never counted as an overrun.

Real-time set-up (each step is optional and reports a :class:`SetupStep` instead of failing:
what was granted, or what the OS refused and what that means for the loop):
    * ``priority > 0``: ``SCHED_FIFO`` at that priority for this thread only
      (``os.sched_setscheduler`` on the thread's native id); 0 leaves the policy alone.
    * ``cpu``: pin the loop thread to one CPU (``os.sched_setaffinity``).
    * ``cpu_latency``: a PM QoS request on ``/dev/cpu_dma_latency`` that keeps idle CPUs in
      shallow states while the loop runs (:func:`request_cpu_latency`).
    * ``lock_memory``: ``mlockall(MCL_CURRENT | MCL_FUTURE)`` through libc, so page faults do
      not stall the loop. This is process-wide and is not undone at stop.
    * ``switch_interval``: :func:`sys.setswitchinterval` while the loop runs. A thread that
      wakes while another Python thread holds the GIL waits up to that interval (5 ms by
      default in CPython) before it may force a hand-over; a short interval bounds that wait.
      Process-wide; the previous value is restored at stop. ``None`` leaves it alone.

Garbage collection (``gc_mode="slack"``, the default):
    At start the existing objects are moved to the permanent generation (:func:`gc.freeze`),
    so later collections never traverse the start-up heap (modules, the node, numpy). The
    automatic collector is then disabled (:func:`gc.disable`) while any loop runs, because it
    would otherwise fire in the middle of whichever allocation crosses the threshold — on any
    thread, inside the callback included. Instead, after each cycle, when at least
    ``gc_slack`` seconds remain before the next deadline, the loop runs the collection the
    automatic collector would have run (the youngest generation whose count exceeds its
    threshold, as given by :func:`gc.get_threshold`), so cyclic garbage of every thread of the
    process is still reclaimed, in the loop's idle time. Collections are cheap because the
    frozen heap is excluded. Reference counting, which frees most objects, is unaffected.
    The collector's state is restored when the last running loop stops. ``gc_mode="off"``
    leaves the collector alone.

Statistics:
    Per-cycle lateness (wake-up time minus deadline, s) and compute time (callback duration,
    s) go into pre-allocated numpy ring buffers of ``window`` samples; :meth:`RtLoop.stats`
    summarises the last window as a :class:`LoopStats`.

The callback is ``callback(cycle, deadline_ns)``: ``cycle`` counts the callbacks run (0, 1,
2, ...), ``deadline_ns`` is the absolute deadline of this cycle (ns, ``CLOCK_MONOTONIC``);
after overruns ``(deadline_ns - start_ns) // period_ns - cycle`` equals the overruns so far.
It must return quickly and never block on ROS. If it raises, the loop reports the exception
through ``logger``, keeps it in :attr:`RtLoop.exception` and stops.
"""

from __future__ import annotations

import contextlib
import ctypes
import functools
import gc
import os
import sys
import threading
import time
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

__all__ = [
    "CycleSplit",
    "LoopStats",
    "RtLoop",
    "SetupStep",
    "aligned_start_ns",
    "cpu_text",
    "lock_process_memory",
    "request_cpu_latency",
    "set_cpu_affinity",
    "set_fifo_priority",
    "summarize",
    "thread_os_name",
]

_NS = 1_000_000_000
_MAX_SLEEP_CHUNK_NS = 50_000_000
_MCL_CURRENT = 1
_MCL_FUTURE = 2
_PR_SET_TIMERSLACK = 29
_PR_SET_NAME = 15

Logger = Callable[[str], object]
Callback = Callable[[int, int], object]


class SetupStep(NamedTuple):
    """One step of a loop's real-time set-up, as the OS answered it.

    Attributes:
        granted: True when the step was applied (or deliberately left alone).
        text: what holds now; for a refusal, the OS's reason and what it means for the loop.
    """

    granted: bool
    text: str


class LoopStats(NamedTuple):
    """Summary of a periodic loop over its last window (all times in s).

    Attributes:
        cycles: callbacks run since start.
        overruns: deadlines skipped since start.
        period: target period (s).
        lateness_p50: median wake-up time minus deadline over the window (s).
        lateness_p99: 99th percentile of the lateness (s).
        lateness_max: largest lateness in the window (s).
        compute_p50: median callback duration over the window (s).
        compute_p99: 99th percentile of the callback duration (s).
        compute_max: largest callback duration in the window (s).
        samples: number of cycles in the window.
    """

    cycles: int
    overruns: int
    period: float
    lateness_p50: float
    lateness_p99: float
    lateness_max: float
    compute_p50: float
    compute_p99: float
    compute_max: float
    samples: int


def summarize(
    lateness: np.ndarray, compute: np.ndarray, *, cycles: int, overruns: int, period: float
) -> LoopStats:
    """Summarise lateness and compute-time samples into a :class:`LoopStats`.

    Args:
        lateness: wake-up time minus deadline per cycle (s).
        compute: callback duration per cycle (s).
        cycles: callbacks run.
        overruns: deadlines skipped.
        period: target period (s).

    Returns:
        The summary; percentiles are 0.0 when there are no samples.

    >>> s = summarize(np.array([0.0, 1e-5]), np.array([2e-5, 2e-5]), cycles=2, overruns=0,
    ...               period=1e-3)
    >>> (s.samples, s.lateness_max, s.compute_p50)
    (2, 1e-05, 2e-05)
    """
    n = int(min(len(lateness), len(compute)))
    if n == 0:
        return LoopStats(cycles, overruns, period, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0)
    lat = np.percentile(lateness[:n], [50.0, 99.0])
    com = np.percentile(compute[:n], [50.0, 99.0])
    return LoopStats(
        cycles=cycles,
        overruns=overruns,
        period=period,
        lateness_p50=float(lat[0]),
        lateness_p99=float(lat[1]),
        lateness_max=float(np.max(lateness[:n])),
        compute_p50=float(com[0]),
        compute_p99=float(com[1]),
        compute_max=float(np.max(compute[:n])),
        samples=n,
    )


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


def aligned_start_ns(period: float, phase: float, lead: float = 0.02) -> int:
    """The first deadline of a loop whose deadlines fall at ``phase`` within each period.

    Two loops of one machine with the same period and different phases keep a fixed order
    within every period (CLOCK_MONOTONIC is common to all processes): the drive samples at
    phase 0, the controller computes half a period later, and its command is there before the
    drive's next cycle.

    Args:
        period: loop period (s).
        phase: offset of the deadlines within the period (s), in [0, period).
        lead: the first deadline is at least this far in the future (s).

    Returns:
        Absolute time of the first deadline (ns, CLOCK_MONOTONIC).

    >>> start = aligned_start_ns(1e-3, 5e-4)
    >>> start % 1_000_000, start > time.monotonic_ns()
    (500000, True)
    """
    period_ns = round(period * _NS)
    phase_ns = round(phase * _NS) % period_ns
    earliest = time.monotonic_ns() + round(lead * _NS)
    base = earliest - earliest % period_ns + phase_ns
    return base if base >= earliest else base + period_ns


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


def _thread_cpus() -> set[int] | None:
    """The calling thread's CPU affinity, or None where the OS cannot say."""
    if not hasattr(os, "sched_getaffinity"):
        return None
    try:
        return set(os.sched_getaffinity(0))
    except OSError:
        return None


def _set_timer_slack_ns(slack_ns: int) -> None:
    libc = _libc()
    if libc is not None and hasattr(libc, "prctl"):
        libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0)


def thread_os_name(name: str) -> str:
    """The kernel name (``/proc/PID/task/TID/comm``, 15 bytes) of the loop thread ``name``.

    >>> thread_os_name("controller")
    'rt-controller'
    """
    return f"rt-{name}".encode()[:15].decode(errors="ignore")


def _set_thread_os_name(name: str) -> None:
    """Name the calling thread for ``top -H``, ``ps -L`` and ``/proc`` (PR_SET_NAME)."""
    libc = _libc()
    if libc is not None and hasattr(libc, "prctl"):
        libc.prctl(_PR_SET_NAME, ctypes.c_char_p(thread_os_name(name).encode()), 0, 0, 0)


class _GcGuard:
    """Process-wide collector state shared by every running loop (reference counted)."""

    _lock = threading.Lock()
    _users = 0
    _was_enabled = True

    @classmethod
    def acquire(cls) -> None:
        with cls._lock:
            if cls._users == 0:
                cls._was_enabled = gc.isenabled()
                gc.collect()
                gc.freeze()
                gc.disable()
            cls._users += 1

    @classmethod
    def release(cls) -> None:
        with cls._lock:
            cls._users -= 1
            if cls._users == 0:
                gc.unfreeze()
                if cls._was_enabled:
                    gc.enable()


class RtLoop:
    """A callback run every period on absolute deadlines in a dedicated thread.

    Args:
        callback: ``callback(cycle, deadline_ns)``, called once per cycle; must return quickly.
        period: cycle period (s), e.g. 0.001 for 1 kHz.
        name: thread name, also used in log lines; the kernel sees it as ``rt-<name>``
            (:func:`thread_os_name`), so `top -H` and `/proc` show the loop thread.
        logger: called (from the loop thread) with one line of text when the callback raises;
            None = silent. The set-up is reported by :attr:`setup_steps` and the overruns by
            :attr:`overruns` and :meth:`take_worst`, for the owner to log.
        priority: SCHED_FIFO priority of the loop thread; 0 = keep the default policy.
        lock_memory: lock the process's memory (mlockall) at start.
        spin_window: time before each deadline spent busy-waiting instead of sleeping (s).
        gc_mode: "slack" (freeze, disable, collect in the slack time) or "off".
        gc_slack: minimum time left before the next deadline to run a collection (s).
        switch_interval: GIL switch interval while running (s); None = leave it alone.
        window: number of cycles kept in the lateness and compute-time ring buffers.
        cpu: pin the loop thread to this CPU (negative: counted from the last one, -1 = the
            last CPU); None = no affinity.
        cpu_latency: hold the CPUs' wake-up latency under this (µs) while the loop runs
            (:func:`request_cpu_latency`); None = leave the power management alone.
        trigger: event mode (the lockstep clock): instead of waiting for deadlines, the loop
            calls ``trigger(timeout)`` (s), which blocks until the cycle's input is there and
            returns True, or returns False after ``timeout`` (``period`` is then the longest
            wait, and the loop checks for a stop). The callback's ``deadline_ns`` is the
            wake-up time; lateness is 0 and there are no overruns.

    Raises:
        ValueError: on a non-positive period or window, a negative spin window or priority,
            or an unknown gc_mode.

    >>> ticks = []
    >>> loop = RtLoop(lambda k, d: ticks.append(k), period=0.002, gc_mode="off")
    >>> stats = loop.run_for(0.02)
    >>> ticks[:3], stats.cycles == len(ticks)
    ([0, 1, 2], True)
    """

    def __init__(
        self,
        callback: Callback,
        period: float,
        *,
        name: str = "rt_loop",
        logger: Logger | None = None,
        priority: int = 0,
        lock_memory: bool = False,
        spin_window: float = 100e-6,
        gc_mode: str = "slack",
        gc_slack: float = 200e-6,
        switch_interval: float | None = None,
        window: int = 1000,
        cpu: int | None = None,
        cpu_latency: int | None = None,
        trigger: Callable[[float], bool] | None = None,
    ) -> None:
        if not (period > 0.0 and np.isfinite(period)):
            raise ValueError(f"period {period} s must be positive and finite")
        if spin_window < 0.0 or not np.isfinite(spin_window):
            raise ValueError(f"spin window {spin_window} s must be >= 0 and finite")
        if priority < 0:
            raise ValueError(f"priority {priority} must be >= 0 (0 = no SCHED_FIFO)")
        if gc_mode not in ("slack", "off"):
            raise ValueError(f"gc_mode {gc_mode!r} must be 'slack' or 'off'")
        if window < 1:
            raise ValueError(f"window {window} cycles must be >= 1")
        if switch_interval is not None and not switch_interval > 0.0:
            raise ValueError(f"switch interval {switch_interval} s must be positive")
        self._callback = callback
        self._trigger = trigger
        self.cpu = cpu
        self.cpu_latency = cpu_latency
        self._latency_fd: int | None = None
        self.period = float(period)
        self.period_ns = round(period * _NS)
        self.name = name
        self._logger = logger
        self.priority = int(priority)
        self.lock_memory = bool(lock_memory)
        self.spin_window_ns = round(spin_window * _NS)
        self.gc_mode = gc_mode
        self._gc_slack_ns = round(gc_slack * _NS)
        self._switch_interval = switch_interval
        self._window = int(window)
        self._rt_lateness = np.zeros(self._window)
        self._rt_compute = np.zeros(self._window)
        self._rt_cycles = 0
        self._rt_overruns = 0
        self._rt_gc_collections = 0
        self._stop_requested = False
        self._started = threading.Event()
        self._thread: threading.Thread | None = None
        self.start_ns = 0
        self._requested_start_ns: int | None = None
        self.native_id: int | None = None
        self.setup_steps: list[SetupStep] = []
        self.exception: BaseException | None = None
        self.last_lateness = 0.0
        self.last_compute = 0.0
        self._rt_worst_lateness = 0.0
        self._rt_worst_compute = 0.0

    # ------------------------------------------------------------------ control
    def start(self, start_ns: int | None = None) -> list[str]:
        """Start the loop thread and wait until its real-time set-up is done.

        Args:
            start_ns: absolute time of the first deadline (ns, CLOCK_MONOTONIC);
                None = one period after the thread's set-up.

        Returns:
            The set-up report (:attr:`setup_report`): one line per step, granted or refused.

        Raises:
            RuntimeError: if the loop was already started.
        """
        if self._thread is not None:
            raise RuntimeError(f"rt_loop '{self.name}' was already started")
        self._requested_start_ns = start_ns
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()
        self._started.wait()
        return self.setup_report

    @property
    def setup_report(self) -> list[str]:
        """The text of each :class:`SetupStep`, in order."""
        return [step.text for step in self.setup_steps]

    def stop(self, timeout: float | None = 1.0) -> bool:
        """Ask the loop to stop after the current cycle and join its thread.

        Args:
            timeout: longest wait for the thread (s); None = wait for ever.

        Returns:
            True when the thread has ended (or never started).
        """
        self._stop_requested = True
        return self.join(timeout)

    def join(self, timeout: float | None = None) -> bool:
        """Wait for the loop thread to end.

        Args:
            timeout: longest wait (s); None = wait for ever.

        Returns:
            True when the thread has ended (or never started).
        """
        if self._thread is None:
            return True
        self._thread.join(timeout)
        return not self._thread.is_alive()

    def run_for(self, seconds: float) -> LoopStats:
        """Run the loop for ``seconds`` from the calling thread's point of view, then stop.

        Args:
            seconds: how long to run (s).

        Returns:
            The statistics at the end.
        """
        self.start()
        deadline = time.monotonic() + seconds
        while self.running and time.monotonic() < deadline:
            time.sleep(min(0.01, max(0.0, deadline - time.monotonic())))
        self.stop(timeout=None)
        return self.stats()

    @property
    def running(self) -> bool:
        """True while the loop thread is alive."""
        return self._thread is not None and self._thread.is_alive()

    @property
    def cycles(self) -> int:
        """Callbacks run since start."""
        return self._rt_cycles

    @property
    def overruns(self) -> int:
        """Deadlines skipped since start."""
        return self._rt_overruns

    @property
    def gc_collections(self) -> int:
        """Garbage collections the loop ran in its slack time."""
        return self._rt_gc_collections

    def stats(self) -> LoopStats:
        """Summarise the last ``window`` cycles (callable from any thread).

        Returns:
            The :class:`LoopStats`; the window may straddle one cycle being written.
        """
        cycles = self._rt_cycles
        n = min(cycles, self._window)
        return summarize(
            self._rt_lateness[:n].copy(),
            self._rt_compute[:n].copy(),
            cycles=cycles,
            overruns=self._rt_overruns,
            period=self.period,
        )

    def take_worst(self) -> tuple[float, float]:
        """The largest lateness and compute time since the last call, and start again (s).

        Callable from any thread: a cycle that races the reset lands in one window or the
        other.

        Returns:
            (lateness, compute): the worst wake-up lateness and the longest callback (s).
        """
        worst = (self._rt_worst_lateness, self._rt_worst_compute)
        self._rt_worst_lateness = 0.0
        self._rt_worst_compute = 0.0
        return worst

    def samples(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of the lateness and compute-time samples of the window, oldest first (s).

        Returns:
            (lateness, compute), each of shape (min(cycles, window),).
        """
        cycles = self._rt_cycles
        n = min(cycles, self._window)
        start = cycles % self._window if cycles > self._window else 0
        order = (np.arange(n) + start) % self._window
        return self._rt_lateness[order], self._rt_compute[order]

    # ------------------------------------------------------------------ thread
    def _log(self, text: str) -> None:
        if self._logger is not None:
            with contextlib.suppress(Exception):  # a broken logger must not stop the loop
                self._logger(text)

    def _setup(self) -> None:
        """Apply the real-time set-up in the loop thread; one :class:`SetupStep` per step."""
        steps = self.setup_steps
        self.native_id = threading.get_native_id()
        _set_thread_os_name(self.name)
        _set_timer_slack_ns(1)
        if self.priority > 0:
            why = set_fifo_priority(self.priority, self.native_id)
            steps.append(
                SetupStep(True, f"SCHED_FIFO priority {self.priority}")
                if why is None
                else SetupStep(
                    False,
                    f"{why}: the thread runs under the default policy, where any busy process"
                    " can delay its cycles (allow it with an rtprio limit or CAP_SYS_NICE)",
                )
            )
        else:
            steps.append(SetupStep(True, "default scheduling policy (priority 0)"))
        why = None if self.cpu is None else set_cpu_affinity(self.cpu)
        if why is not None:
            steps.append(
                SetupStep(False, f"{why}: the thread may run on any CPU, beside other work")
            )
        cpus = _thread_cpus()
        if cpus is not None:
            steps.append(SetupStep(True, cpu_text(cpus)))
        if self.cpu_latency is not None:
            self._latency_fd, why = request_cpu_latency(self.cpu_latency)
            steps.append(
                SetupStep(True, f"CPU wake-up latency held at {self.cpu_latency} us")
                if why is None
                else SetupStep(
                    False,
                    f"{why}: idle CPUs may sleep deeply and wake the loop later (it needs"
                    " write access to /dev/cpu_dma_latency)",
                )
            )
        if self.lock_memory:
            why = lock_process_memory()
            steps.append(
                SetupStep(True, "memory locked")
                if why is None
                else SetupStep(
                    False,
                    f"{why}: a page fault can stall a cycle (raise the locked-memory limit,"
                    " ulimit -l)",
                )
            )
        if self.gc_mode == "slack":
            _GcGuard.acquire()
            steps.append(SetupStep(True, "garbage collector frozen, collections in slack time"))

    def _first_deadline(self, now_ns: int) -> int:
        """The first deadline: the requested one, moved on by whole periods if it has passed."""
        start_ns = self._requested_start_ns
        if start_ns is None:
            return now_ns + self.period_ns
        if start_ns <= now_ns:
            start_ns += ((now_ns - start_ns) // self.period_ns + 1) * self.period_ns
        return start_ns

    def _teardown(self) -> None:
        if self.gc_mode == "slack":
            _GcGuard.release()
        if self._latency_fd is not None:
            os.close(self._latency_fd)
            self._latency_fd = None

    def _run(self) -> None:
        old_interval = sys.getswitchinterval()
        try:
            self._setup()
            if self._switch_interval is not None:
                sys.setswitchinterval(self._switch_interval)
            self.start_ns = self._first_deadline(time.monotonic_ns())
        finally:
            self._started.set()
        try:
            if self._trigger is None:
                self._loop()
            else:
                self._loop_triggered(self._trigger)
        finally:
            if self._switch_interval is not None:
                sys.setswitchinterval(old_interval)
            self._teardown()

    def _callback_failed(self, err: Exception) -> None:
        self.exception = err
        self._log(
            f"rt_loop '{self.name}': callback raised {type(err).__name__}: {err}; loop stopped"
        )

    def _loop_triggered(self, trigger: Callable[[float], bool]) -> None:
        clock = time.monotonic_ns
        callback = self._callback
        timeout = self.period
        collect = self.gc_mode == "slack"
        thresholds = gc.get_threshold()
        compute = self._rt_compute
        window = self._window
        cycle = 0
        while not self._stop_requested:
            if not trigger(timeout):
                continue
            wake = clock()
            try:
                callback(cycle, wake)
            except Exception as err:  # reported, then the loop stops
                self._callback_failed(err)
                return
            i = cycle % window
            took = (clock() - wake) / _NS
            self.last_compute = compute[i] = took
            if took > self._rt_worst_compute:
                self._rt_worst_compute = took
            self._rt_lateness[i] = 0.0
            cycle += 1
            self._rt_cycles = cycle
            if collect and gc.get_count()[0] > thresholds[0]:
                gc.collect(0)
                self._rt_gc_collections += 1

    def _loop(self) -> None:
        # Locals for speed: this is the hot path.
        clock = time.monotonic_ns
        sleep = time.sleep
        callback = self._callback
        period_ns = self.period_ns
        spin_ns = self.spin_window_ns
        gc_slack_ns = self._gc_slack_ns
        collect_in_slack = self.gc_mode == "slack"
        thresholds = gc.get_threshold()
        get_count = gc.get_count
        lateness = self._rt_lateness
        compute = self._rt_compute
        window = self._window
        deadline = self.start_ns
        cycle = 0
        while not self._stop_requested:
            # Sleep to just before the deadline, then spin.
            now = clock()
            while deadline - now > spin_ns:
                sleep(min(deadline - now - spin_ns, _MAX_SLEEP_CHUNK_NS) / _NS)
                if self._stop_requested:
                    return
                now = clock()
            while now < deadline:
                now = clock()
            wake = now
            try:
                callback(cycle, deadline)
            except Exception as err:  # reported, then the loop stops
                self._callback_failed(err)
                return
            end = clock()
            i = cycle % window
            late = (wake - deadline) / _NS
            took = (end - wake) / _NS
            self.last_lateness = lateness[i] = late
            self.last_compute = compute[i] = took
            if late > self._rt_worst_lateness:
                self._rt_worst_lateness = late
            if took > self._rt_worst_compute:
                self._rt_worst_compute = took
            cycle += 1
            self._rt_cycles = cycle
            # Next deadline; skip the ones already missed.
            deadline += period_ns
            if end >= deadline:
                missed = (end - deadline) // period_ns + 1
                deadline += missed * period_ns
                self._rt_overruns += missed
            elif collect_in_slack and deadline - end > gc_slack_ns:
                counts = get_count()
                if counts[0] > thresholds[0]:
                    generation = 0
                    if counts[1] > thresholds[1]:
                        generation = 2 if counts[2] > thresholds[2] else 1
                    gc.collect(generation)
                    self._rt_gc_collections += 1


class CycleSplit:
    """Where a cycle's time goes: the time of each named part, summed over a window.

    The loop thread calls :meth:`begin` at the start of a cycle and :meth:`lap` at the end of
    each part; another thread calls :meth:`take` (once a second, say) for the mean cost of
    each part per cycle since the previous :meth:`take`.

    >>> split = CycleSplit(("take", "step"))
    >>> split.begin(); split.lap(0); split.lap(1); split.end_cycle()
    >>> sorted(split.take()) == ["step", "take"]
    True
    """

    def __init__(self, parts: tuple[str, ...]) -> None:
        self.parts = parts
        self._sums = [0] * len(parts)
        self._cycles = 0
        self._t = 0

    def begin(self) -> None:
        """Start timing a cycle (loop thread)."""
        self._t = time.perf_counter_ns()

    def lap(self, part: int) -> None:
        """End part number ``part`` of this cycle (loop thread)."""
        now = time.perf_counter_ns()
        self._sums[part] += now - self._t
        self._t = now

    def end_cycle(self) -> None:
        """Count the cycle (loop thread)."""
        self._cycles += 1

    def take(self) -> dict[str, float]:
        """Mean time of each part per cycle since the last call (s); starts a new window.

        A lap that races the swap lands in one window or the other; nothing blocks.
        """
        sums, self._sums = self._sums, [0] * len(self.parts)
        cycles, self._cycles = self._cycles, 0
        return {
            name: total / max(cycles, 1) * 1e-9
            for name, total in zip(self.parts, sums, strict=True)
        }

    def text(self) -> str:
        """:meth:`take` as ``"take 2.1, step 12.3"`` (µs), for a diagnostics value."""
        return ", ".join(f"{name} {t * 1e6:.1f}" for name, t in self.take().items())
