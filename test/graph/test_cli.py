"""The operator side as a user meets it: the h4 command line, the shell and the launcher."""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import time
import urllib.request
from pathlib import Path

import pytest
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import Trigger
from test_controller import LOCKSTEP, start_graph, wait_for_samples

from h4_bringup.processes import NodeProcess, executable, ros_environment
from h4_interfaces.srv import GetState, StartRecording

pytestmark = pytest.mark.graph


def cli_environment(graph, discovery: float | None = 20.0) -> dict[str, str]:
    """The environment of an ``h4`` command on the graph's domain.

    Where a controller runs, its services are waited for up to ``discovery`` s (DDS discovery
    of a new process takes seconds on a loaded machine); None = the command's own 2.5 s.
    """
    env = ros_environment(graph.domain_id)
    if discovery is not None:
        env['H4_DISCOVERY_TIMEOUT'] = str(discovery)
    return env


def h4(
    graph, *args: str, stdin: str | None = None, discovery: float | None = 20.0
) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(executable('h4_control', 'h4')), *args],
        env=cli_environment(graph, discovery),
        capture_output=True,
        text=True,
        timeout=60,
        input=stdin,
        check=False,
    )


@pytest.fixture
def controller(graph):
    """Drive and controller on the lockstep clock (the CLI is under test, not the VM)."""
    start_graph(graph, LOCKSTEP)
    graph.wait_for_services([('/h4/get_state', GetState)], timeout=30.0)
    wait_for_samples(graph)
    return graph


def test_h4_is_on_the_path_of_the_environment():
    found = shutil.which('h4')
    assert found is not None, 'source env.sh puts h4 on PATH'
    out = subprocess.run([found, '--help'], capture_output=True, text=True, timeout=60, check=False)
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
        env={**cli_environment(graph), 'PYTHONUNBUFFERED': '1'},
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert out.returncode == 1
    assert 'not available' in out.stderr


def test_operator_shell_reads_commands(controller):
    proc = subprocess.run(
        [str(executable('h4_control', 'operator'))],
        env=cli_environment(controller),
        capture_output=True,
        text=True,
        timeout=60,
        input='state\nmove 0 0 9999 0\nbogus\nquit\n',
        check=False,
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
        argv=[
            str(executable('h4_bringup', 'launch')),
            '--domain-id',
            str(graph.domain_id),
            '--log-dir',
            str(tmp_path / 'logs'),
        ],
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


# --- the other verbs -------------------------------------------------------------------
def test_state_json_is_one_object_in_si_units(controller):
    out = h4(controller, 'state', '--json')
    assert out.returncode == 0, out.stderr
    record = json.loads(out.stdout)
    assert record['mode'] == 'DISABLED'
    assert record['x'][2] == pytest.approx(-0.3, abs=0.05)  # m
    assert len(record['q']) == 4
    assert record['faults'] == []
    assert record['loop_stats']['cycles'] > 0


def test_watch_refreshes_until_ctrl_c(controller):
    proc = subprocess.Popen(
        [str(executable('h4_control', 'h4')), 'watch', '--rate', '20'],
        env=cli_environment(controller),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        lines = [proc.stdout.readline() for _ in range(5)]
        assert all(line.startswith('DISABLED') for line in lines), lines
        assert 'mm' in lines[0]
        proc.send_signal(signal.SIGINT)
        assert proc.wait(10.0) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    counted = h4(controller, 'watch', '--count', '2', '--si')
    assert counted.returncode == 0, counted.stderr
    assert len(counted.stdout.splitlines()) == 2
    assert ' m ' in counted.stdout


def set_reason(graph, name, value):
    p = Parameter(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    )
    request = SetParameters.Request(parameters=[p])
    return graph.call(SetParameters, '/h4/controller/set_parameters', request).results[0]


def test_gains_show_set_and_refuse_verbatim(controller):
    shown = h4(controller, 'gains')
    assert shown.returncode == 0, shown.stderr
    assert re.search(r'^kp_position\s+120\s', shown.stdout, re.MULTILINE), shown.stdout
    assert re.search(r"^control_mode\s+'feedforward'", shown.stdout, re.MULTILINE)
    assert 'rate' not in shown.stdout.split()  # read-only parameters are not gains

    done = h4(controller, 'gains', 'set', 'kp_velocity=5')
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == 'set kp_velocity = 5'
    expected = set_reason(controller, 'kp_velocity', -1.0).reason
    refused = h4(controller, 'gains', 'set', 'kp_velocity=-1')
    assert refused.returncode == 1
    assert refused.stderr.strip() == f'h4: refused kp_velocity = -1: {expected}'
    # Several at once: all or none.
    both = h4(controller, 'gains', 'set', 'kp_velocity=7', 'ki_velocity=-5')
    assert both.returncode == 1
    assert 'ki_velocity' in both.stderr
    assert re.search(r'^kp_velocity\s+5\s', h4(controller, 'gains').stdout, re.MULTILINE)
    unknown = h4(controller, 'gains', 'set', 'kp_bogus=1')
    assert unknown.returncode == 1
    assert 'kp_bogus' in unknown.stderr
    assert h4(controller, 'gains', 'set', 'kp_velocity').returncode == 2


def test_mode_switches_the_control_law(controller):
    paper = h4(controller, 'mode', 'paper')
    assert paper.returncode == 0, paper.stderr
    assert paper.stdout.strip() == "set control_mode = 'paper'"
    assert "'paper'" in h4(controller, 'gains').stdout
    assert h4(controller, 'mode', 'feedforward').returncode == 0
    assert h4(controller, 'mode', 'fast').returncode == 2


def test_record_without_a_recorder_service_says_why(controller):
    out = h4(controller, 'record', 'start')
    assert out.returncode == 1
    assert 'recording control is unavailable' in out.stderr
    assert '/h4/recorder/start' in out.stderr


def test_record_uses_the_recorders_services_where_they_exist(graph):
    calls = []

    def answer(action):
        def cb(request, response):
            calls.append(f'{action} {getattr(request, "name", "")}'.strip())
            response.success = True
            response.message = f'recording: {action}'
            return response

        return cb

    recorder = rclpy.create_node('recorder', namespace='h4', context=graph.context)
    graph.executor.add_node(recorder)
    try:
        for action in ('start', 'stop', 'status'):
            kind = StartRecording if action == 'start' else Trigger
            recorder.create_service(kind, f'/h4/recorder/{action}', answer(action))
        proc = subprocess.Popen(
            [str(executable('h4_control', 'h4')), 'record', 'start', 'run1'],
            env=cli_environment(graph),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        graph.spin_until(lambda: proc.poll() is not None, 30.0, 'h4 record start')
        assert proc.returncode == 0, proc.stderr.read()
        assert proc.stdout.read().strip() == 'recording: start'
        assert calls == ['start run1']
    finally:
        graph.executor.remove_node(recorder)
        recorder.destroy_node()


@pytest.mark.parametrize(
    ('words', 'service'),
    [
        (('state',), '/h4/get_state'),
        (('enable',), '/h4/enable'),  # the order's own service, named before the handshake
        (('gains',), '/h4/controller/list_parameters'),
        (('mode', 'paper'), '/h4/controller/get_parameters'),
    ],
)
def test_a_missing_controller_is_named_within_3_s(graph, words, service):
    # The wait itself is 2.5 s of wall time (test_operator_commands checks the clock of it);
    # here: the right service is named, and the command ends, however busy the machine.
    out = h4(graph, *words, discovery=None)
    assert out.returncode == 1
    assert f'service {service} not available after 2.5 s' in out.stderr


def test_every_verb_has_help():
    for verb in (
        'enable',
        'disable',
        'stop',
        'state',
        'watch',
        'wait',
        'move',
        'joints',
        'typical',
        'gains',
        'mode',
        'record',
        'panel',
    ):
        out = subprocess.run(
            [str(executable('h4_control', 'h4')), verb, '--help'],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
        assert out.returncode == 0, (verb, out.stderr)
        assert f'usage: h4 {verb}' in out.stdout


def _panel_url(proc, timeout=30.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        found = re.search(r'panel on (http://127\.0\.0\.1:\d+/)', proc.log())
        if found:
            return found.group(1)
        assert proc.running(), proc.log()
        time.sleep(0.2)
    raise AssertionError(f'the panel never said where it serves:\n{proc.log()}')


def test_h4_panel_serves_the_page_until_ctrl_c(graph, tmp_path):
    panel = NodeProcess(
        name='h4-panel',
        argv=[str(executable('h4_control', 'h4')), 'panel', '--port', '0'],
        log_path=tmp_path / 'panel.log',
        env=ros_environment(graph.domain_id),
    ).start()
    try:
        url = _panel_url(panel)
        with urllib.request.urlopen(url, timeout=10) as page:
            assert page.status == 200
            assert b'<title>H4 panel</title>' in page.read()
        panel.signal(signal.SIGINT)
        assert panel.wait(20.0) == 0, panel.log()
    finally:
        panel.stop()


def test_launcher_starts_the_panel(graph, tmp_path):
    launcher = NodeProcess(
        name='launch',
        argv=[
            str(executable('h4_bringup', 'launch')),
            '--domain-id',
            str(graph.domain_id),
            '--log-dir',
            str(tmp_path / 'logs'),
            '--panel',
            '--panel-port',
            '0',
        ],
        log_path=tmp_path / 'launch.log',
        env=ros_environment(graph.domain_id),
    ).start()
    try:
        url = _panel_url(launcher, timeout=60.0)
        with urllib.request.urlopen(url + 'api/state', timeout=10) as state:
            assert json.loads(state.read())['source'] == 'polled'
        # Every node up before Ctrl-C (one interrupted while importing exits with a traceback).
        graph.wait_for_topics(['/h4/state', '/h4/drive/encoders'], timeout=60.0)
        launcher.signal(signal.SIGINT)
        assert launcher.wait(30.0) == 0, launcher.log()
    finally:
        launcher.stop()
    assert (tmp_path / 'logs' / 'panel.log').exists()
