"""Children started under the default policy, whatever the policy of the thread starting them."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from h4_control.child_processes import children_at_default_policy

POLICY = 'import os; print(os.sched_getscheduler(0))'


def in_fifo_thread(body) -> dict:
    """Run ``body(found)`` in a thread under SCHED_FIFO 1; skip where SCHED_FIFO is refused."""
    found: dict = {}

    def run() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        except OSError as err:
            found['refused'] = str(err)
            return
        body(found)

    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    if 'refused' in found:
        pytest.skip(f'SCHED_FIFO refused here: {found["refused"]}')
    return found


def test_a_child_started_in_the_block_runs_under_the_default_policy():
    def body(found: dict) -> None:
        found['outside'] = subprocess.run(
            [sys.executable, '-c', POLICY], capture_output=True, text=True, check=True
        ).stdout.strip()
        with children_at_default_policy():
            found['inside'] = subprocess.run(
                [sys.executable, '-c', POLICY], capture_output=True, text=True, check=True
            ).stdout.strip()
        found['after'] = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority

    found = in_fifo_thread(body)
    assert found['outside'] == str(os.SCHED_FIFO)  # what a child inherits without the block
    assert found['inside'] == str(os.SCHED_OTHER)
    assert found['after'] == (os.SCHED_FIFO, 1)  # the thread's own policy is back


def test_the_block_is_nothing_under_the_default_policy():
    before = os.sched_getscheduler(0)
    with children_at_default_policy():
        assert os.sched_getscheduler(0) == before
    assert os.sched_getscheduler(0) == before
