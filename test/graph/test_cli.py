"""The operator side as a user meets it: the h4 command line, the shell and the launcher."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import time
from pathlib import Path

import pytest
from test_controller import start_graph, wait_for_samples

from h4_bringup.processes import NodeProcess, executable, ros_environment
from h4_interfaces.srv import GetState

pytestmark = pytest.mark.graph


def h4(graph, *args: str, stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(executable('h4_control', 'h4')), *args],
        env=ros_environment(graph.domain_id), capture_output=True, text=True, timeout=60,
        input=stdin, check=False,
    )


@pytest.fixture
def controller(graph):
    start_graph(graph)
    graph.wait_for_services([('/h4/get_state', GetState)], timeout=30.0)
    wait_for_samples(graph)
    return graph


def test_h4_is_on_the_path_of_the_environment():
    found = shutil.which('h4')
    assert found is not None, 'source env.sh puts h4 on PATH'
    out = subprocess.run([found, '--help'], capture_output=True, text=True, timeout=60,
                         check=False)
    assert out.returncode == 0, out.stderr
    assert 'mm' in out.stdout


def test_cli_reports_state_and_refusals(controller):
    out = h4(controller, 'state')
    assert out.returncode == 0, out.stderr
    assert 'DISABLED' in out.stdout
    assert 'mm' in out.stdout  # the units it prints in
    assert 'deg' in out.stdout

    refused = h4(controller, 'move', '25', '75', '-500', '20')
    assert refused.returncode == 1
    assert 'refused' in refused.stderr
    assert 'disabled' in refused.stderr.lower()

    bad = h4(controller, 'move', 'nan', '0', '-300', '0')
    assert bad.returncode == 1
    assert 'finite' in bad.stderr

    usage = h4(controller, 'move', '1', '2')
    assert usage.returncode == 2

    assert h4(controller, 'enable').returncode == 0
    moved = h4(controller, 'move', '0', '0', '-350', '0', '--duration', '0.3')
    assert moved.returncode == 0, moved.stderr
    assert 'accepted: 300.0 ms' in moved.stdout
    assert h4(controller, 'wait', '5').returncode == 0
    final = h4(controller, 'state', '--si')
    assert 'HOLDING' in final.stdout
    assert 'z -0.350' in final.stdout


def test_cli_without_a_controller_says_so(graph):
    out = subprocess.run(
        [str(executable('h4_control', 'h4')), 'state'],
        env={**ros_environment(graph.domain_id), 'PYTHONUNBUFFERED': '1'},
        capture_output=True, text=True, timeout=60, check=False,
    )
    assert out.returncode == 1
    assert 'not available' in out.stderr


def test_operator_shell_reads_commands(controller):
    proc = subprocess.run(
        [str(executable('h4_control', 'operator'))],
        env=ros_environment(controller.domain_id), capture_output=True, text=True,
        timeout=60, input='state\nmove 0 0 9999 0\nbogus\nquit\n', check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert 'DISABLED' in proc.stdout
    assert proc.stdout.count('error:') == 2


def _processes_on_domain(domain_id: int) -> list[int]:
    """PIDs of h4 node processes running with ROS_DOMAIN_ID=domain_id."""
    found = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            environ = (entry / 'environ').read_bytes().split(b'\0')
            cmdline = (entry / 'cmdline').read_bytes()
        except OSError:
            continue
        if f'ROS_DOMAIN_ID={domain_id}'.encode() in environ and b'h4_control' in cmdline:
            found.append(int(entry.name))
    return found


def test_launcher_starts_and_stops_the_graph(graph, tmp_path):
    launcher = NodeProcess(
        name='launch',
        argv=[str(executable('h4_bringup', 'launch')), '--domain-id', str(graph.domain_id),
              '--log-dir', str(tmp_path / 'logs')],
        log_path=tmp_path / 'launch.log',
        env=ros_environment(graph.domain_id),
    ).start()
    try:
        graph.wait_for_topics(['/h4/state', '/h4/drive/encoders'], timeout=30.0)
        assert len(_processes_on_domain(graph.domain_id)) >= 2
        launcher.signal(signal.SIGINT)
        assert launcher.wait(20.0) == 0, launcher.log()
    finally:
        launcher.stop()
    time.sleep(0.2)
    assert _processes_on_domain(graph.domain_id) == [], 'the launcher left nodes running'
    assert (tmp_path / 'logs' / 'controller.log').exists()
    assert os.path.getsize(tmp_path / 'logs' / 'drive.log') > 0
