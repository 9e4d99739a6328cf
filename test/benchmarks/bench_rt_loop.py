"""Benchmark of the real-time loop helper against a bare Python loop (prints figures).

For each scheduling policy (SCHED_FIFO when the OS allows it, then the default policy) it
runs, one after the other and for the same duration:

* ``rt_loop``: :class:`h4_control.realtime.rt_loop.RtLoop` with an empty callback (sleep to
  ``spin`` before the deadline, then spin; GC in slack time);
* ``bare``: a bare Python loop in a thread on the same absolute deadlines and policy, with
  ``time.sleep(deadline - now)`` and no spin, skipping missed deadlines the same way.

and prints cycles, overruns and lateness p50/p99/max (µs). Usage::

    python test/benchmarks/bench_rt_loop.py --seconds 60 --priority 50 [--json PATH]
"""

from __future__ import annotations

import argparse
import math
import os
import threading
import time

import numpy as np
from report_figures import Figures

from h4_control.realtime.rt_loop import LoopStats, RtLoop, set_fifo_priority, summarize


def run_rt_loop(seconds: float, period: float, priority: int, spin: float) -> LoopStats:
    """Run the helper with an empty callback; return its statistics over the whole run."""
    n = int(seconds / period) + 10
    loop = RtLoop(lambda k, d: None, period, priority=priority, spin_window=spin, window=n)
    return loop.run_for(seconds)


def run_bare(seconds: float, period: float, priority: int) -> LoopStats:
    """Run a bare sleep-until-deadline loop in a thread; return its statistics."""
    n = int(seconds / period) + 10
    lateness = np.zeros(n)
    compute = np.zeros(n)
    result: dict[str, int] = {}

    def body() -> None:
        if priority > 0:
            set_fifo_priority(priority)
        period_ns = round(period * 1e9)
        deadline = time.monotonic_ns() + period_ns
        end = deadline + round(seconds * 1e9)
        cycles = overruns = 0
        while deadline < end and cycles < n:
            now = time.monotonic_ns()
            if deadline > now:
                time.sleep((deadline - now) / 1e9)
            wake = time.monotonic_ns()
            lateness[cycles] = (wake - deadline) / 1e9
            done = time.monotonic_ns()
            compute[cycles] = (done - wake) / 1e9
            cycles += 1
            deadline += period_ns
            if done >= deadline:
                missed = (done - deadline) // period_ns + 1
                deadline += missed * period_ns
                overruns += missed
        result["cycles"] = cycles
        result["overruns"] = overruns

    t = threading.Thread(target=body, name="bare_loop", daemon=True)
    t.start()
    t.join()
    c = result["cycles"]
    return summarize(
        lateness[:c], compute[:c], cycles=c, overruns=result["overruns"], period=period
    )


def fifo_allowed(priority: int) -> bool:
    """True when this process may put a thread under SCHED_FIFO."""
    out: list[str | None] = []
    t = threading.Thread(target=lambda: out.append(set_fifo_priority(priority)))
    t.start()
    t.join()
    return out[0] is None


def main() -> None:
    """Parse arguments, run the variants and print the table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=10.0, help="duration of each run (s)")
    p.add_argument("--period", type=float, default=1e-3, help="loop period (s)")
    p.add_argument("--priority", type=int, default=50, help="SCHED_FIFO priority")
    p.add_argument("--spin", type=float, default=100e-6, help="spin window of rt_loop (s)")
    p.add_argument("--json", metavar="PATH", help="also write the figures as JSON")
    a = p.parse_args()
    figures = Figures("bench_rt_loop")
    policies = [a.priority] if fifo_allowed(a.priority) else []
    if not policies:
        print(f"SCHED_FIFO priority {a.priority} not allowed here: default policy only")
    policies.append(0)
    print(
        f"{a.seconds:g} s per run, period {a.period * 1e3:g} ms, spin {a.spin * 1e6:g} us, "
        f"{os.cpu_count()} CPUs"
    )
    print(
        f"{'variant':<10} {'policy':<9} {'cycles':>7} {'overruns':>8} {'lat p50':>9} "
        f"{'lat p99':>9} {'lat max':>10} {'cpu p99':>8}  (us)"
    )
    for prio in policies:
        policy = f"FIFO {prio}" if prio else "default"
        overruns = {}
        for name, run in (
            ("rt_loop", lambda pr=prio: run_rt_loop(a.seconds, a.period, pr, a.spin)),
            ("bare", lambda pr=prio: run_bare(a.seconds, a.period, pr)),
        ):
            s = run()
            print(
                f"{name:<10} {policy:<9} {s.cycles:>7} {s.overruns:>8} "
                f"{s.lateness_p50 * 1e6:>9.1f} {s.lateness_p99 * 1e6:>9.1f} "
                f"{s.lateness_max * 1e6:>10.1f} {s.compute_p99 * 1e6:>8.1f}",
                flush=True,
            )
            overruns[name] = s.overruns
            figures.add(f"{name} {policy}: overruns in {a.seconds:g} s", s.overruns, "")
            figures.add(f"{name} {policy}: lateness p99", s.lateness_p99 * 1e6, "us")
        if overruns["bare"]:
            ratio = overruns["rt_loop"] / overruns["bare"]
        else:  # no overruns of the bare loop: a ratio only when both have none
            ratio = 0.0 if overruns["rt_loop"] == 0 else math.inf
        figures.add(f"rt_loop / bare overruns, {policy}", ratio, "x", note="same run")
    figures.write(a.json)


if __name__ == "__main__":
    main()
