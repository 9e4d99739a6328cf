"""Fixtures of the graph tests: a ``graph`` of real node processes on a domain of its own."""

from __future__ import annotations

import os
from typing import TYPE_CHECKING

import pytest

from harness import Graph, allocate_quiet_domain

if TYPE_CHECKING:
    from collections.abc import Iterator
    from pathlib import Path

# This pytest process creates ROS nodes too: keep its discovery on this machine.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)


@pytest.hookimpl(wrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]):
    """Keep each phase's report on the item, so fixtures can tell whether the test failed."""
    report = yield
    setattr(item, f'rep_{report.when}', report)
    return report


@pytest.fixture
def graph(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Graph]:
    """Node processes and a test node on a fresh ROS domain; all stopped at teardown.

    The domain is one no other h4 test holds and on which nobody else is seen (a domain
    with someone's nodes on it is passed over, and said so in the test's output). When the
    test fails, every node's log is printed (pytest shows it with the failure). A node that
    needed more than SIGINT to stop, or exited non-zero, fails the test.
    """
    lease, skipped = allocate_quiet_domain()
    for s in skipped:
        print(f'ROS domain {s.domain_id} passed over: {", ".join(s.occupants)}')
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    graph = Graph(lease.domain_id, tmp_path)
    try:
        yield graph
    finally:
        problems = graph.stop_all()
        call = getattr(request.node, 'rep_call', None)
        if problems or call is None or call.failed:
            print(graph.logs())
        graph.close()
        lease.release()
    if problems:
        pytest.fail('node processes did not stop cleanly: ' + '; '.join(problems))
