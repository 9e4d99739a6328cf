"""Orders across the mailbox's socket: arrays out of band, nothing changed on the way."""

from __future__ import annotations

import socket
import threading

import numpy as np
import pytest

from h4_control.control.order_link import recv_order, send_order


def test_an_order_with_large_arrays_arrives_whole_and_writable():
    ours, theirs = socket.socketpair()
    table = np.random.default_rng(1).normal(size=(40_000, 40))  # 12.8 MB, like a program's
    events = np.arange(7, dtype=np.int64)
    order = ("move", {"seq": 3, "table": table, "events": events, "view": table[::2, 0]})
    sender = threading.Thread(target=send_order, args=(theirs, order))
    sender.start()  # the socket's buffer is far smaller than the order: both sides at once
    kind, got = recv_order(ours)
    sender.join()
    assert kind == "move"
    assert got["seq"] == 3
    np.testing.assert_array_equal(got["table"], table)
    np.testing.assert_array_equal(got["events"], events)
    np.testing.assert_array_equal(got["view"], table[::2, 0])  # not contiguous: in band
    got["table"][0, 0] = 1.0  # the loop may use the arrays as its own
    ours.close()
    theirs.close()


def test_orders_follow_each_other_and_a_closed_socket_ends_the_reader():
    ours, theirs = socket.socketpair()
    for k in range(3):
        send_order(theirs, ("speed", k))
    assert [recv_order(ours) for _ in range(3)] == [("speed", k) for k in range(3)]
    theirs.shutdown(socket.SHUT_RDWR)
    with pytest.raises(EOFError):
        recv_order(ours)
    ours.close()
    theirs.close()
