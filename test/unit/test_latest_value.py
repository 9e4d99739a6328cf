"""Tests of the latest-value slot between the executor thread and the real-time thread."""

from __future__ import annotations

import threading

from h4_control.control.latest_value import LatestValue, Sample


def test_rt_side_never_waits_while_the_lock_is_held():
    slot: LatestValue[int] = LatestValue(7)
    assert slot.read_rt() == Sample(7, 0)
    with slot._lock:
        assert slot.try_write(8) is False
        assert slot.read_rt() == Sample(7, 0)
    assert slot.read() == Sample(7, 0)


def test_rt_side_keeps_the_value_it_read_last_when_the_lock_is_busy():
    slot: LatestValue[int] = LatestValue()
    slot.write(1)
    assert slot.read_rt() == Sample(1, 1)
    with slot._lock:
        slot._value, slot._seq = 2, 2  # a write the reader has not seen yet
        assert slot.read_rt() == Sample(1, 1)
    assert slot.read_rt() == Sample(2, 2)


def test_latest_value_gives_the_newest_and_its_seq():
    slot: LatestValue[int] = LatestValue()
    assert slot.read_rt() == (None, 0)
    slot.write(1)
    slot.write(2)
    assert slot.read_rt() == (2, 2)
    assert slot.try_write(3)
    assert slot.read() == (3, 3)


def test_latest_value_under_concurrent_writes_is_monotonic():
    slot: LatestValue[int] = LatestValue(0)
    n = 20000

    def writer() -> None:
        for i in range(1, n + 1):
            slot.write(i)

    t = threading.Thread(target=writer)
    t.start()
    last = 0
    while t.is_alive():
        value, seq = slot.read_rt()
        assert value is not None
        assert value >= last
        assert value == seq
        last = value
    t.join()
    assert slot.read_rt().value == n
