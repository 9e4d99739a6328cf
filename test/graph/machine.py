"""The machine's own stalls, watched while a graph test runs on the realtime clock.

A 2-core virtual machine shared with other work loses a CPU now and then: the host runs
something else on it (the guest counts it as steal time), for tens of milliseconds under
disk load. No thread inside the machine can run then, whatever its priority, so a realtime
graph faults as its rules say (a drive silent for 20 cycles, a controller silent for 20 ms)
before a test has injected anything.

:class:`StallWatch` tells such a run from a fault of the graph: one bare loop per CPU,
pinned, under SCHED_FIFO above every thread of the graph, wakes every millisecond and writes
down each wake-up later than :data:`LOGGED_S`. Its loop does no work, so a late wake-up is
the machine's, not the graph's. Where SCHED_FIFO is refused the watch is not available and
reports no stall (a loop under the default policy would count the graph's own threads).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import NamedTuple

PRIORITY = 70
"""SCHED_FIFO priority of the bare loops: above the graph's (drive 60, controller 50, their
middleware threads one below)."""
LOGGED_S = 0.002
"""Wake-ups at least this late (s) are written down."""
STALL_S = 0.015
"""A stall at least this long (s) explains a fault of the 20 ms rules: the loops' own lateness
on this machine reaches a few milliseconds (``bench_graph.py``), which makes up the rest."""

CANARY = r"""
import os, sys, time
cpu, priority, logged_ns, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
parent = os.getppid()
os.sched_setaffinity(0, {cpu})
try:
    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
except OSError:
    sys.exit(3)
with open(out, 'w', buffering=1) as f:
    f.write('ready\n')
    due = time.monotonic_ns()
    n = 0
    while True:
        due += 1_000_000
        now = time.monotonic_ns()
        if due > now:
            time.sleep((due - now) * 1e-9)
        now = time.monotonic_ns()
        if now - due >= logged_ns:
            f.write(f'{now} {now - due}\n')
            due = now
        n += 1
        if n % 1000 == 0 and os.getppid() != parent:
            break
"""


def _ready(path: Path) -> bool:
    return path.exists() and path.read_text().startswith('ready')


class Stall(NamedTuple):
    """A wake-up of a bare loop that came late: the CPU, when it woke (CLOCK_MONOTONIC ns)
    and how late (s)."""

    cpu: int
    woke_ns: int
    seconds: float

    def describe(self) -> str:
        return (
            f'the machine held CPU {self.cpu} for {self.seconds * 1e3:.1f} ms (a bare loop at'
            f' SCHED_FIFO {PRIORITY}, above every thread of the graph, woke that late)'
        )


class StallWatch:
    """Bare loops on every CPU, writing their late wake-ups to files in ``log_dir``."""

    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.available = False
        self._procs: dict[int, subprocess.Popen[bytes]] = {}
        cpus = sorted(os.sched_getaffinity(0))
        self._files = {cpu: log_dir / f'stalls-cpu{cpu}.txt' for cpu in cpus}

    def start(self, timeout: float = 10.0) -> StallWatch:
        """Start the loops; wait until each runs (``available`` False where one cannot)."""
        for cpu, path in self._files.items():
            argv = [sys.executable, '-c', CANARY, str(cpu), str(PRIORITY)]
            argv += [str(round(LOGGED_S * 1e9)), str(path)]
            self._procs[cpu] = subprocess.Popen(argv, stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(p.poll() is not None for p in self._procs.values()):
                break  # SCHED_FIFO refused
            if all(_ready(path) for path in self._files.values()):
                self.available = True
                break
            time.sleep(0.01)
        if not self.available:
            self.stop()
        return self

    def stalls(self, since_ns: int) -> list[Stall]:
        """Every stall that ended after ``since_ns`` (CLOCK_MONOTONIC ns), oldest first."""
        out = []
        for cpu, path in self._files.items():
            if not path.exists():
                continue
            for line in path.read_text().splitlines()[1:]:
                woke, late = (int(v) for v in line.split())
                if woke >= since_ns:
                    out.append(Stall(cpu, woke, late * 1e-9))
        return sorted(out, key=lambda s: s.woke_ns)

    def longest(self, since_ns: int) -> Stall | None:
        """The longest stall that ended after ``since_ns``, None when there was none."""
        return max(self.stalls(since_ns), key=lambda s: s.seconds, default=None)

    def stop(self) -> None:
        """End the loops (by their PIDs)."""
        for proc in self._procs.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self._procs.values():
            try:
                proc.wait(5.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self._procs.clear()
