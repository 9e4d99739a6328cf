"""What the nodes log, as a user reads it: the real-time set-up, the overruns, a clean exit.

Each test starts node processes the way ``ros2 run`` does, stops them with SIGINT (a Ctrl-C)
and reads their output: the set-up at INFO with the CPU actually used, no line that failed
to reach ``/rosout`` after the stop began, and no traceback when the signal comes while the
node is still starting (importing numba, loading its kernels, building itself).
"""

from __future__ import annotations

import itertools
import re
import signal
import time
from pathlib import Path

import pytest

from h4_control.analysis.synthetic import write_synthetic_run

pytestmark = pytest.mark.graph

ROSOUT_FAILURE = 'Failed to publish log message to rosout'
STAMP = re.compile(r'^\[(\w+)\] \[(\d+\.\d+)\] \[([\w.]+)\]: (.*)$')


def lines_of(log: str) -> list[tuple[str, float, str, str]]:
    """(level, stamp (s), logger, text) of each ROS log line of a process's output."""
    found = []
    for line in log.splitlines():
        m = STAMP.match(line)
        if m:
            found.append((m[1], float(m[2]), m[3], m[4]))
    return found


def assert_clean_exit(proc, timeout: float = 20.0) -> str:
    """The process exits with status 0, nothing failed to reach rosout, no traceback."""
    status = proc.wait(timeout)
    log = proc.log()
    assert status == 0, log
    assert ROSOUT_FAILURE not in log, log
    assert 'Traceback' not in log, log
    return log


@pytest.mark.parametrize('node', ['drive', 'controller'])
def test_real_time_set_up_is_logged_at_info_with_the_cpu_used(graph, node):
    graph.start('h4_control', 'drive', params_file='drive.yaml')
    graph.start('h4_control', 'controller', params_file='controller.yaml')
    graph.wait_for_topics(['/h4/state', '/h4/drive/encoders'], timeout=60.0)
    time.sleep(2.0)  # a few thousand cycles of both loops
    for proc in reversed(graph.processes):
        proc.signal(signal.SIGINT)
    proc = next(p for p in graph.processes if p.name == node)
    log = assert_clean_exit(proc)
    entries = lines_of(log)
    set_up = [e for e in entries if e[3].startswith(f"rt_loop '{node}': every 1 ms")]
    assert len(set_up) == 1, log
    level, _, _, text = set_up[0]
    assert level == 'INFO'
    # The shipped files pin the drive to CPU 0 and the controller to the last CPU (-1).
    assert re.search(r'pinned to CPU \d+|not pinned: runs on any of CPUs', text), text
    assert 'CPU -1' not in text
    assert 'SCHED_FIFO' in text or 'default scheduling policy' in text
    # Every WARN of the loop is a refusal of the OS (said once) or an overrun summary.
    warnings = [e for e in entries if e[0] == 'WARN' and e[3].startswith(f"rt_loop '{node}'")]
    refusals = [e[3] for e in warnings if 'not applied' in e[3] or 'not locked' in e[3]]
    assert len(refusals) == len(set(refusals))
    summaries = [e for e in warnings if 'deadlines missed' in e[3]]
    assert len(warnings) == len(refusals) + len(summaries), log
    stamps = [e[1] for e in summaries]
    assert all(b - a >= 9.0 for a, b in itertools.pairwise(stamps)), log
    assert any(e[3] == 'SIGINT: stopping' for e in entries), log


def wait_for_numba(proc, timeout: float = 60.0) -> None:
    """Wait until the process has numba's compiled modules mapped: it is importing them."""
    maps = Path(f'/proc/{proc.pid}/maps')
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.running():
        try:
            if 'numba' in maps.read_text():
                return
        except OSError:
            pass
        time.sleep(0.005)
    pytest.fail(f'{proc.name} never mapped numba: {proc.log()}')


def test_sigint_while_importing_stops_without_a_traceback(graph):
    proc = graph.start('h4_control', 'controller', params_file='controller.yaml')
    wait_for_numba(proc)
    proc.signal(signal.SIGINT)
    log = assert_clean_exit(proc)
    # Either still importing (nothing started) or already building: the stop was heard.
    assert 'SIGINT during start-up' in log or 'SIGINT: stopping' in log, log


@pytest.mark.parametrize('node', ['drive', 'controller'])
def test_sigint_while_building_the_node_stops_once_it_is_built(graph, node):
    proc = graph.start('h4_control', node, params_file=f'{node}.yaml')
    graph.spin_until(
        lambda: node in graph.node.get_node_names(), 60.0, f'the {node} node in the graph'
    )
    proc.signal(signal.SIGINT)  # it is loading its kernels, or about to start its loop
    time.sleep(0.05)
    proc.signal(signal.SIGINT)  # a second Ctrl-C changes nothing
    log = assert_clean_exit(proc)
    assert 'SIGINT' in log, log


@pytest.mark.parametrize('node', ['heartbeat', 'recorder', 'panel', 'player'])
def test_every_node_exits_on_sigint_without_rosout_errors(graph, tmp_path, node):
    parameters = {}
    after = []  # the player's own arguments, after the ROS ones
    if node == 'recorder':
        parameters = {'output': str(tmp_path / 'bag')}
    if node == 'panel':
        parameters = {'port': 0}
    if node == 'player':
        write_synthetic_run(tmp_path / 'run', duration=1.0)
        after = ['--', str(tmp_path / 'run'), '--loop']
    proc = graph.start('h4_control', node, parameters=parameters, ros_args=after)
    graph.spin_until(lambda: bool(lines_of(proc.log())), 60.0, f'the first log line of the {node}')
    time.sleep(1.0)
    proc.signal(signal.SIGINT)
    assert_clean_exit(proc)
