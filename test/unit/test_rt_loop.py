"""Tests of the real-time loop helper (no timing limits beyond loose sanity)."""

from __future__ import annotations

import gc
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from h4_control.realtime.loop_stats import CycleSplit
from h4_control.realtime.rt_loop import LoopStats, RtLoop, cpu_text, summarize


def test_runs_cycles_in_order_on_absolute_deadlines():
    seen: list[tuple[int, int, int]] = []  # cycle, deadline, deadlines skipped before it
    loop = RtLoop(lambda k, d: seen.append((k, d, loop.overruns)), period=0.002, gc_mode="off")
    loop.start()
    # Counted in cycles, not in wall time: a loaded machine may stall the thread for a while.
    give_up = time.monotonic() + 60.0
    while loop.cycles < 20 and time.monotonic() < give_up:
        time.sleep(0.005)
    loop.stop(timeout=None)
    stats = loop.stats()
    assert stats.cycles == len(seen) >= 20
    cycles = [k for k, _, _ in seen]
    assert cycles == list(range(len(seen)))
    deadlines = np.array([d for _, d, _ in seen])
    steps = np.diff(deadlines)
    # Deadlines are whole multiples of the period after the start deadline.
    assert np.all((deadlines - loop.start_ns) % loop.period_ns == 0)
    assert np.all(steps >= loop.period_ns)
    # Skipped deadlines are exactly the overruns counted up to the last callback (the last
    # cycle may overrun too: those deadlines are counted, with no callback after them).
    assert int(np.sum(steps // loop.period_ns - 1)) == seen[-1][2] <= stats.overruns


def test_stats_are_sane():
    loop = RtLoop(lambda k, d: None, period=0.001, window=50, gc_mode="off")
    stats = loop.run_for(0.15)
    assert isinstance(stats, LoopStats)
    assert stats.period == pytest.approx(0.001)
    assert stats.samples == min(stats.cycles, 50)
    assert 0.0 <= stats.lateness_p50 <= stats.lateness_p99 <= stats.lateness_max
    assert 0.0 <= stats.compute_p50 <= stats.compute_p99 <= stats.compute_max
    assert stats.compute_max < 1.0
    lat, com = loop.samples()
    assert lat.shape == com.shape == (stats.samples,)


def test_slow_callback_counts_overruns_and_the_loop_thread_never_logs_them():
    lines: list[str] = []

    def slow(k: int, d: int) -> None:
        if k % 2 == 0:
            time.sleep(0.0035)  # misses at least 3 deadlines of 1 ms

    loop = RtLoop(slow, period=0.001, logger=lines.append, gc_mode="off")
    stats = loop.run_for(0.3)
    slow_cycles = (stats.cycles + 1) // 2
    assert stats.overruns >= 3 * slow_cycles - 3
    assert lines == []  # overruns are for the owner to summarise (OverrunReport)
    worst_lateness, worst_compute = loop.take_worst()
    assert worst_compute >= 0.0035
    assert worst_lateness >= 0.0
    assert loop.take_worst() == (0.0, 0.0)  # a new window: nothing ran since


def test_a_first_deadline_already_past_is_moved_on_by_whole_periods():
    loop = RtLoop(lambda k, d: None, period=0.002, gc_mode="off")
    requested = time.monotonic_ns() - 50_000_000  # 50 ms ago
    loop.start(requested)
    try:
        assert loop.start_ns > requested
        assert (loop.start_ns - requested) % loop.period_ns == 0
    finally:
        loop.stop()


def test_stop_is_clean_and_prompt_with_a_long_period():
    loop = RtLoop(lambda k, d: None, period=5.0, gc_mode="off")
    loop.start()
    assert loop.running
    t0 = time.monotonic()
    assert loop.stop(timeout=2.0)
    assert time.monotonic() - t0 < 1.0
    assert not loop.running
    assert loop.stop()  # idempotent


def test_callback_exception_stops_loop_and_is_kept():
    lines: list[str] = []

    def bad(k: int, d: int) -> None:
        if k == 3:
            raise RuntimeError("boom")

    loop = RtLoop(bad, period=0.001, logger=lines.append, gc_mode="off")
    loop.start()
    assert loop.join(timeout=2.0)
    assert isinstance(loop.exception, RuntimeError)
    assert loop.cycles == 3
    assert any("boom" in line for line in lines)


def test_gc_is_disabled_while_running_and_restored_after():
    assert gc.isenabled()
    started = threading.Event()
    loop = RtLoop(lambda k, d: started.set(), period=0.001)
    loop.start()
    started.wait(2.0)
    try:
        assert not gc.isenabled()
    finally:
        loop.stop()
    assert gc.isenabled()


def test_gc_collections_run_in_slack_time():
    garbage: list[object] = []

    def make_cycles(k: int, d: int) -> None:
        for _ in range(200):
            a: list[object] = []
            a.append(a)  # a reference cycle only the collector frees
        garbage.clear()

    loop = RtLoop(make_cycles, period=0.002)
    loop.run_for(0.2)
    assert loop.gc_collections > 0


def test_setup_report_says_what_was_applied():
    loop = RtLoop(lambda k, d: None, period=0.001, priority=0, gc_mode="off")
    report = loop.start()
    loop.stop()
    assert any("priority 0" in line for line in report)
    assert all(step.granted for step in loop.setup_steps)


def test_setup_says_the_cpu_actually_used():
    last = (os.cpu_count() or 1) - 1
    if last not in os.sched_getaffinity(0):
        pytest.skip(f"this process may not run on CPU {last}")
    loop = RtLoop(lambda k, d: None, period=0.001, cpu=-1, gc_mode="off")
    loop.start()
    loop.stop()
    assert f"pinned to CPU {last}" in loop.setup_report
    assert not any("CPU -1" in line for line in loop.setup_report)
    free = RtLoop(lambda k, d: None, period=0.001, gc_mode="off")
    free.start()
    free.stop()
    assert cpu_text(os.sched_getaffinity(0)) in free.setup_report


def test_refusals_of_the_os_say_what_they_mean():
    # CPU 4096 does not exist and priority 100 is beyond SCHED_FIFO's range: both refused.
    loop = RtLoop(lambda k, d: None, period=0.001, cpu=4096, priority=100, gc_mode="off")
    loop.start()
    loop.stop()
    refused = [step.text for step in loop.setup_steps if not step.granted]
    assert len(refused) == 2
    fifo = "SCHED_FIFO priority 100 not applied"
    assert any(fifo in t and "default policy" in t for t in refused)
    assert any("CPU affinity 4096 not applied" in t and "any CPU" in t for t in refused)
    assert cpu_text(os.sched_getaffinity(0)) in loop.setup_report  # where it runs instead


def test_cpu_text_names_the_cpus():
    assert cpu_text({0}) == "pinned to CPU 0"
    assert cpu_text({0, 1}) == "not pinned: runs on any of CPUs 0-1"
    assert cpu_text({0, 2, 3, 7}) == "not pinned: runs on any of CPUs 0, 2-3, 7"


def test_fifo_and_mlockall_report_a_line_either_way():
    # In a subprocess: mlockall is process-wide and permanent.
    code = (
        "from h4_control.realtime.rt_loop import RtLoop\n"
        "loop = RtLoop(lambda k, d: None, period=0.001, priority=10, lock_memory=True,"
        " gc_mode='off')\n"
        "print('\\n'.join(loop.start())); loop.stop()\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=30,
        check=True,
        env=env,
    )
    assert "SCHED_FIFO" in out.stdout
    assert "memory" in out.stdout


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"period": 0.0}, "period"),
        ({"period": 0.001, "spin_window": -1.0}, "spin window"),
        ({"period": 0.001, "priority": -1}, "priority"),
        ({"period": 0.001, "gc_mode": "sometimes"}, "gc_mode"),
        ({"period": 0.001, "window": 0}, "window"),
    ],
)
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RtLoop(lambda k, d: None, **kwargs)


def test_start_twice_is_refused():
    loop = RtLoop(lambda k, d: None, period=0.001, gc_mode="off")
    loop.start()
    try:
        with pytest.raises(RuntimeError, match="already started"):
            loop.start()
    finally:
        loop.stop()


def test_summarize_percentiles():
    lat = np.arange(101, dtype=float) * 1e-6
    s = summarize(lat, np.full(101, 2e-6), cycles=101, overruns=2, period=1e-3)
    assert s.lateness_p50 == pytest.approx(50e-6)
    assert s.lateness_p99 == pytest.approx(99e-6)
    assert s.lateness_max == pytest.approx(100e-6)
    assert s.overruns == 2
    empty = summarize(np.zeros(0), np.zeros(0), cycles=0, overruns=0, period=1e-3)
    assert empty.samples == 0


def test_the_cycle_split_says_which_part_a_long_cycle_spent_its_time_in():
    split = CycleSplit(("take", "publish"))
    for stalled in (False, False, True, False):
        split.begin()
        split.lap(0)
        if stalled:
            time.sleep(0.02)  # one publish waits 20 ms
        split.lap(1)
        split.end_cycle()
    means, longest = split.take_with_longest()
    assert longest["publish"] >= 0.02 > longest["take"]
    assert 0.005 <= means["publish"] < longest["publish"]  # a quarter of it, per cycle
    again, longest_again = split.take_with_longest()  # a new window
    assert again == {"take": 0.0, "publish": 0.0}
    assert longest_again == again
    split.begin()
    split.lap(0)
    split.lap(1)
    split.end_cycle()
    text = split.text()
    assert text.startswith("take ")
    assert ", publish " in text
    assert "(longest " in text
