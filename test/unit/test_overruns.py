"""Tests of the overrun summary: what a loop's missed deadlines would put in the log."""

from __future__ import annotations

import pytest

from h4_control.realtime.overruns import OverrunReport


def report(floor: float = 10.0) -> OverrunReport:
    return OverrunReport("controller", period=1e-3, floor=floor, start=100.0)


def test_a_window_at_or_below_the_floor_is_not_logged():
    r = report(floor=10.0)
    assert r.update(110.0, 0, 0.0, 0.0) is None  # nothing missed
    assert r.update(120.0, 100, 0.004, 0.0003) is None  # 10 /s: exactly the floor


def test_a_window_above_the_floor_gives_the_count_and_the_worst_cycle():
    r = report(floor=10.0)
    line = r.update(110.0, 101, 0.0234, 0.0056)
    assert line is not None
    assert line.startswith("rt_loop 'controller': 101 deadlines missed in the last 10 s")
    assert "10.1 /s, above the floor of 10 /s" in line
    assert "worst wake-up 23.400 ms late" in line
    assert "longest cycle 5.600 ms" in line
    assert "101 missed since start" in line


def test_each_window_counts_only_its_own_misses():
    r = report(floor=1.0)
    assert r.update(110.0, 500, 0.01, 0.001) is not None  # 50 /s
    assert r.update(120.0, 505, 0.01, 0.001) is None  # 5 more: 0.5 /s
    line = r.update(130.0, 1505, 0.002, 0.001)  # 1000 more
    assert line is not None
    assert "1000 deadlines missed in the last 10 s" in line
    assert "1505 missed since start" in line


def test_the_rate_is_over_the_window_actually_elapsed():
    r = report(floor=10.0)
    # 60 misses in 5 s is 12 /s (above), in 10 s it would be 6 /s (below).
    assert r.update(105.0, 60, 0.0, 0.0) is not None
    r = report(floor=10.0)
    assert r.update(110.0, 60, 0.0, 0.0) is None


def test_a_zero_floor_logs_any_miss_and_an_empty_window_nothing():
    r = report(floor=0.0)
    assert r.update(100.0, 3, 0.0, 0.0) is None  # no time elapsed
    assert r.update(110.0, 4, 0.0, 0.0) is not None


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"period": 0.0, "floor": 1.0}, "period"), ({"period": 1e-3, "floor": -1.0}, "floor")],
)
def test_bad_arguments_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        OverrunReport("x", start=0.0, **kwargs)
