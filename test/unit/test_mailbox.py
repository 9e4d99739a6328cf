"""Tests of the mailbox and the latest-value slot, with real threads."""

from __future__ import annotations

import threading
import time

import pytest

from h4_control.control.mailbox import LatestValue, Mailbox, MailboxBusyError, MailboxTimeoutError


def _rt_server(box: Mailbox, stop: threading.Event, handled: list[int]) -> None:
    while not stop.is_set():
        order = box.take()
        if order is not None:
            while not box.reply(order * 10):
                time.sleep(0)
            handled.append(order)
        time.sleep(0.0005)


def test_request_response_round_trip_many_times():
    box: Mailbox[int, int] = Mailbox()
    stop = threading.Event()
    handled: list[int] = []
    t = threading.Thread(target=_rt_server, args=(box, stop, handled))
    t.start()
    try:
        for i in range(50):
            assert box.request(i, timeout=2.0) == 10 * i
    finally:
        stop.set()
        t.join()
    assert handled == list(range(50))
    assert not box.pending


def test_second_order_while_pending_is_busy():
    box: Mailbox[int, int] = Mailbox()
    errors: list[Exception] = []

    def first() -> None:
        try:
            box.request(1, timeout=1.0)
        except MailboxTimeoutError as err:
            errors.append(err)

    t = threading.Thread(target=first)
    t.start()
    while not box.pending:
        time.sleep(0.001)
    with pytest.raises(MailboxBusyError, match="busy"):
        box.request(2, timeout=0.1)
    assert box.take() == 1
    assert box.reply(11)
    t.join()
    assert errors == []


def test_timeout_when_not_taken_withdraws_the_order():
    box: Mailbox[str, str] = Mailbox()
    with pytest.raises(MailboxTimeoutError, match="not taken"):
        box.request("a", timeout=0.02)
    assert box.take() is None  # withdrawn
    assert not box.pending


def test_late_reply_after_timeout_is_dropped_and_next_order_works():
    box: Mailbox[str, str] = Mailbox()
    taken: list[str] = []

    def rt_takes_but_is_slow() -> None:
        while (order := box.take()) is None:
            time.sleep(0.001)
        taken.append(order)

    t = threading.Thread(target=rt_takes_but_is_slow)
    t.start()
    with pytest.raises(MailboxTimeoutError, match="not answered"):
        box.request("slow", timeout=0.1)
    t.join()
    assert taken == ["slow"]
    assert box.reply("late answer")  # dropped
    stop = threading.Event()
    handled: list[int] = []
    server = threading.Thread(target=_rt_server, args=(box, stop, handled))
    server.start()
    try:
        assert box.request(3, timeout=2.0) == 30
    finally:
        stop.set()
        server.join()


def test_rt_side_never_waits_while_the_lock_is_held():
    box: Mailbox[int, int] = Mailbox()
    slot: LatestValue[int] = LatestValue(7)
    with box._lock, slot._lock:
        t0 = time.monotonic()
        assert box.take() is None
        assert box.reply(1) is False
        assert slot.try_write(8) is False
        assert slot.read_rt().value == 7
        assert time.monotonic() - t0 < 0.5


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
