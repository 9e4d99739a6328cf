"""Periodic real-time loop on absolute CLOCK_MONOTONIC deadlines: :class:`RtLoop`.

A dedicated thread calls ``callback(cycle, deadline_ns)`` every ``period`` on deadlines
``t_k = t_0 + k * period`` (sleep, then spin), skips and counts the deadlines it missed,
collects garbage in its slack time and keeps ring buffers of lateness and compute time.
The OS set-up it applies is in :mod:`~h4_control.realtime.os_setup`, the statistics in
:mod:`~h4_control.realtime.loop_stats`; the phases of a cycle and the reasons for each
choice are in ``doc/realtime.md``.
"""

from __future__ import annotations

import contextlib
import gc
import os
import sys
import threading
import time
from collections.abc import Callable

import numpy as np

from h4_control.realtime.loop_stats import CycleSplit, LoopStats, summarize
from h4_control.realtime.os_setup import (
    SetupStep,
    affinity_steps,
    cpu_latency_step,
    cpu_text,
    fifo_step,
    lock_process_memory,
    memory_lock_step,
    request_cpu_latency,
    set_cpu_affinity,
    set_fifo_priority,
    set_thread_os_name,
    set_timer_slack_ns,
    thread_os_name,
)

# The set-up and statistics names stay importable from here, where the nodes and the
# benchmarks import them.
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

Logger = Callable[[str], object]
Callback = Callable[[int, int], object]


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
        set_thread_os_name(self.name)
        set_timer_slack_ns(1)
        steps.append(fifo_step(self.priority, self.native_id))
        steps.extend(affinity_steps(self.cpu))
        if self.cpu_latency is not None:
            self._latency_fd, step = cpu_latency_step(self.cpu_latency)
            steps.append(step)
        if self.lock_memory:
            steps.append(memory_lock_step())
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
