"""The operator panel: its pure parts, its web server, and the page in a real browser.

The browser tests start drive, controller and panel as processes (shipped parameter files,
the panel on a free port), open the page in headless Chromium through selenium
(``/usr/bin/chromium``, ``/usr/bin/chromedriver``: ``tools/setup.sh`` installs them), click
what an operator clicks and read what the page shows. ``doc/panel.png`` is the screenshot
taken during a move (refreshed with ``H4_UPDATE_SCREENSHOT=1``).
"""

from __future__ import annotations

import json
import math
import os
import re
import signal
import tempfile
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from test_controller import LOCKSTEP, SERVICES, start_graph, wait_for_samples

from h4_control.operator.panel.history import TrackingHistory
from h4_control.operator.panel.server import PanelServer, load_static
from h4_control.ros import wire
from h4_interfaces.srv import Move

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = Path('/usr/bin/chromium')
CHROMEDRIVER = Path('/usr/bin/chromedriver')
BROWSER_FLAGS = (
    '--headless',
    '--no-sandbox',
    '--disable-gpu',
    '--disable-quic',
    '--no-first-run',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
    '--window-size=1400,900',
)


# --- the plot history (pure) ---------------------------------------------------------------
def feed(history, t0, t1, x_of_t, lag=0.0, step=0.001):
    t = t0
    while t < t1 - 1e-12:
        x = x_of_t(t)
        xd = x_of_t(t + lag)
        history.add(t, x, xd)
        t += step


def test_history_bins_keep_the_peak_error_and_the_speed():
    h = TrackingHistory(bin_width=0.005, window=1.0)
    feed(h, 0.0, 0.042, lambda t: (2.0 * t, 0.0, -0.3, 0.0), lag=0.001)  # 2 m/s, 2 mm behind
    h.add(0.0421, (0.0842, 0.0, -0.3, 0.0), (0.0942, 0.0, -0.3, 0.01))  # one bad sample
    feed(h, 0.0422, 0.1, lambda t: (2.0 * t, 0.0, -0.3, 0.0), lag=0.001)
    cursor, rows = h.since(0)
    assert cursor == rows[-1].seq == len(rows)
    assert 15 <= len(rows) <= 20
    assert all(
        r.position_error == pytest.approx(0.002, abs=1e-9) for r in rows if not 0.040 <= r.t < 0.045
    )
    peak = max(rows, key=lambda r: r.position_error)
    assert peak.position_error == pytest.approx(0.010, abs=1e-9)
    assert peak.theta_error == pytest.approx(0.01)
    assert math.isnan(rows[0].speed)
    assert [round(r.speed, 6) for r in rows[2:6]] == [2.0] * 4


def test_history_cursor_window_gaps_and_bad_samples():
    h = TrackingHistory(bin_width=0.01, window=0.1, gap=0.05)
    feed(h, 0.0, 0.3, lambda t: (t, 0.0, -0.3, 0.0))
    cursor, rows = h.since(0)
    assert len(rows) == 10  # the window: 0.1 s of 10 ms rows
    assert h.since(cursor) == (cursor, [])
    assert [r.seq for r in h.since(cursor - 2)[1]] == [cursor - 1, cursor]
    h.add(0.31, (math.nan, 0.0, -0.3, 0.0), (0.0, 0.0, -0.3, 0.0))  # skipped
    feed(h, 0.5, 0.53, lambda t: (t, 0.0, -0.3, 0.0))  # after a gap: no speed across it
    _, rows = h.since(cursor)
    assert math.isnan(rows[1].speed)
    assert all(math.isfinite(r.position_error) for r in rows)
    h.clear()
    assert h.since(0)[1] == []
    with pytest.raises(ValueError, match='bin'):
        TrackingHistory(bin_width=0.0)


def test_the_panel_reads_the_state_where_wire_writes_it():
    from h4_control.operator.panel.frames import STATE_VIEW, X_DESIRED, X

    arrays = tuple(tuple(float(10 * k + i) for i in range(4)) for k in range(7))
    raws = [
        wire.encode_controller_state(1_500_000_000_250_000_000 + n, 7, 2, arrays, 1e-5, 2e-5)
        for n in range(3)
    ]
    v = np.frombuffer(b''.join(raws), dtype=STATE_VIEW)
    assert len(v) == 3
    assert v['sec'][0] + v['nanosec'][0] * 1e-9 == pytest.approx(1_500_000_000.25)
    assert v['nanosec'][2] - v['nanosec'][0] == 2
    assert tuple(v['arrays'][1, X]) == arrays[4]  # x
    assert tuple(v['arrays'][1, X_DESIRED]) == arrays[5]  # x_desired
    np.testing.assert_array_equal(v['arrays'][0], np.array(arrays))
    assert STATE_VIEW.itemsize == wire.CONTROLLER_STATE_SIZE == len(raws[0])


def test_a_sample_read_from_its_bytes_is_the_message():
    from rclpy.serialization import deserialize_message

    from h4_control.operator.formatting import controller_state_record
    from h4_control.operator.panel.frames import STATE_VIEW, SampleView
    from h4_interfaces.msg import ControllerState

    arrays = tuple(tuple(0.1 * k + 0.01 * i for i in range(4)) for k in range(7))
    raw = wire.encode_controller_state(1_700_000_000_123_456_789, 4242, 3, arrays, 1.5e-5, 3.25e-5)
    view = SampleView(np.frombuffer(raw, dtype=STATE_VIEW)[0])
    assert controller_state_record(view) == controller_state_record(
        deserialize_message(raw, ControllerState)
    )


def test_bulk_rows_equal_one_by_one_rows():
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.0002, 0.003, 400))
    t[200:] += 0.8  # a gap
    x = rng.normal(0.0, 0.01, (400, 4))
    xd = x + rng.normal(0.0, 0.001, (400, 4))
    x[17, 2] = np.nan  # skipped by both
    one, bulk = TrackingHistory(), TrackingHistory()
    for k in range(400):
        one.add(float(t[k]), tuple(x[k]), tuple(xd[k]))
    for chunk in np.array_split(np.arange(400), 23):  # as frames take them
        bulk.add_many(t[chunk], x[chunk], xd[chunk])
    a, b = one.since(0)[1], bulk.since(0)[1]
    assert len(a) == len(b) > 100
    np.testing.assert_allclose(
        np.array(a, dtype=float), np.array(b, dtype=float), rtol=1e-12, equal_nan=True
    )


# --- the web server, with a stand-in backend ----------------------------------------------
class FakeBackend:
    rate = 50.0

    def __init__(self):
        self.tick = 0
        self.orders = []
        self.changed = threading.Condition()

    def wait_tick(self, last, timeout):
        time.sleep(0.02)
        self.tick += 1
        return self.tick

    def frame(self, cursor, params_version):
        return {
            'tick': self.tick,
            'cursor': cursor + 1,
            'params_version': 3,
            'rows': [[1.0, 0.001, None, 2.5]],
            'state': None,
        }

    def act(self, action, body):
        if action not in ('enable', 'move'):
            raise KeyError(action)
        self.orders.append((action, body))
        return {'ok': action == 'enable', 'message': f'{action} {json.dumps(body)}'}


@pytest.fixture
def server():
    backend = FakeBackend()
    srv = PanelServer('127.0.0.1', 0, backend).start()
    try:
        yield srv, backend
    finally:
        srv.close()


def request(srv, path, body=None, headers=None):
    data = (
        None if body is None else (body if isinstance(body, bytes) else json.dumps(body).encode())
    )
    req = urllib.request.Request(
        f'http://127.0.0.1:{srv.port}{path}', data=data, headers=headers or {}
    )
    try:
        with urllib.request.urlopen(req, timeout=5) as response:
            return response.status, response.headers, response.read()
    except urllib.error.HTTPError as err:
        return err.code, err.headers, err.read()


def test_server_serves_the_page_and_nothing_from_elsewhere(server):
    srv, _ = server
    for path in ('/', '/panel.js', '/panel.css'):
        status, headers, body = request(srv, path)
        assert status == 200, path
        assert "default-src 'none'" in headers['Content-Security-Policy']
        assert b'cdn' not in body.lower()
        # No asset names another host: every URL is relative to the panel itself.
        assert not re.search(rb'''(src|href)=["'](https?:)?//''', body), path
        assert not re.search(rb'''(fetch|EventSource)\(\s*["'`]https?:''', body), path
    assert request(srv, '/nope')[0] == 404
    assert set(load_static()) == {'/', '/index.html', '/panel.js', '/panel.css'}


def test_server_frames_and_orders(server):
    srv, backend = server
    status, _, body = request(srv, '/api/state?cursor=4&params=1')
    assert status == 200
    assert json.loads(body)['cursor'] == 5
    json_headers = {'Content-Type': 'application/json'}
    status, _, body = request(srv, '/api/enable', {'on': True}, json_headers)
    assert (status, json.loads(body)['ok']) == (200, True)
    status, _, body = request(srv, '/api/move', {'target': [1, 2, 3, 4]}, json_headers)
    assert json.loads(body) == {'ok': False, 'message': 'move {"target": [1, 2, 3, 4]}'}
    assert request(srv, '/api/fly', {}, json_headers)[0] == 404
    assert request(srv, '/api/enable', b'{"on": true}', {'Content-Type': 'text/plain'})[0] == 415
    assert request(srv, '/api/enable', b'{not json', json_headers)[0] == 400
    assert request(srv, '/api/enable', b'[1]', json_headers)[0] == 400
    assert [a for a, _ in backend.orders] == ['enable', 'move']


def test_server_answers_only_for_this_machine(server):
    srv, _ = server
    assert request(srv, '/', headers={'Host': 'evil.example:8044'})[0] == 403
    assert request(srv, '/', headers={'Host': f'localhost:{srv.port}'})[0] == 200


def test_server_streams_frames(server):
    srv, _ = server
    with urllib.request.urlopen(f'http://127.0.0.1:{srv.port}/api/stream', timeout=5) as stream:
        assert stream.headers['Content-Type'] == 'text/event-stream'
        events = []
        while len(events) < 3:
            line = stream.readline()
            if line.startswith(b'data: '):
                events.append(json.loads(line[6:]))
    assert [e['cursor'] for e in events] == [1, 2, 3]  # each frame continues the last


# --- the page, in a browser, on the live graph --------------------------------------------
def _browser_missing() -> str | None:
    if not (CHROMIUM.exists() and CHROMEDRIVER.exists()):
        return f'{CHROMIUM} or {CHROMEDRIVER} missing (tools/setup.sh installs them)'
    try:
        import selenium  # noqa: F401
    except ImportError:
        return 'selenium is not installed'
    return None


browser_test = pytest.mark.skipif(_browser_missing() is not None, reason=_browser_missing() or '')


@pytest.fixture
def panel(graph):
    """Drive, controller (lockstep clock: what the page shows, not the VM's stalls, is under
    test) and panel (on a free port); returns the page's URL."""
    start_graph(graph, LOCKSTEP)
    graph.start('h4_control', 'panel', parameters={'port': 0})
    graph.wait_for_services(SERVICES, timeout=30.0)
    wait_for_samples(graph)
    return serving(graph)


def serving(graph):
    """Wait for the panel (the last process) to say where it serves; keep it as ``url``."""
    found = {}

    def said_where() -> bool:
        m = re.search(r'panel on (http://127\.0\.0\.1:\d+/)', graph.processes[-1].log())
        found['url'] = m.group(1) if m else None
        return m is not None

    graph.spin_until(said_where, 30.0, 'the panel saying where it serves')
    graph.url = found['url']
    return graph


@pytest.fixture
def browser(tmp_path):
    """Headless Chromium driven by selenium; quit at the end, and its processes ended by PID."""
    os.environ.setdefault('SE_OFFLINE', 'true')  # selenium: never look for a driver online
    os.environ.setdefault('SE_AVOID_STATS', 'true')
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    for flag in (*BROWSER_FLAGS, f'--user-data-dir={tmp_path / "chromium"}'):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=options)
    pids = _descendants(driver.service.process.pid)
    try:
        yield driver
    finally:
        pids |= _descendants(driver.service.process.pid)
        driver.quit()
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and any(_alive(p) for p in pids):
            time.sleep(0.1)
        for pid in pids:  # what quit() left behind, by PID
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, todo = set(), [pid]
    while todo:
        p = todo.pop()
        found.add(p)
        todo += children.get(p, [])
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def page(driver, script: str):
    return driver.execute_script(f'return {script}')


def text(driver, element_id: str) -> str:
    return page(driver, f'document.getElementById({element_id!r}).textContent')


def wait_page(graph, driver, condition: str, timeout: float, what: str):
    """Spin the test node until the page's JavaScript ``condition`` is true."""
    graph.spin_until(lambda: bool(page(driver, condition)), timeout, what)


def set_parameter(graph, name: str, value: float):
    p = Parameter(
        name=name, value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    )
    request = SetParameters.Request(parameters=[p])
    return graph.call(SetParameters, '/h4/controller/set_parameters', request).results[0]


def last_message(graph, driver, count: int, timeout: float = 15.0) -> dict:
    wait_page(
        graph,
        driver,
        f'h4panel.messages.length >= {count}',
        timeout,
        f'response {count} on the page',
    )
    return page(driver, f'h4panel.messages[{count - 1}]')


def enable_and_run_typical(graph, driver, attempts: int = 3) -> dict:
    """Click enable, then the typical move, until it ends at rest at its end point.

    This machine can stall the drive for longer than the controller's stale-sample limit;
    the controller then faults (the page shows why) and the operator enables it again.
    """
    for _ in range(attempts):
        sent = page(driver, 'h4panel.messages.length')
        driver.find_element('id', 'btn-enable').click()
        assert last_message(graph, driver, sent + 1)['ok']
        wait_page(
            graph,
            driver,
            "['IDLE', 'HOLDING', 'FAULT'].includes(h4panel.state && h4panel.state.mode)",
            10.0,
            'the page showing the robot enabled',
        )
        driver.find_element('id', 'btn-typical').click()
        typical = last_message(graph, driver, sent + 2, timeout=30.0)
        if typical['ok']:
            wait_page(
                graph,
                driver,
                "h4panel.state && (h4panel.state.mode === 'FAULT' ||"
                " h4panel.state.mode === 'HOLDING' && Math.abs(h4panel.state.x[2] + 0.5)"
                ' < 1e-3)',
                10.0,
                'the robot at the end point',
            )
            if page(driver, 'h4panel.state.mode') == 'HOLDING':
                return typical
        assert 'fault' in typical['text'] or page(driver, 'h4panel.state.mode') == 'FAULT', typical
        wait_page(
            graph,
            driver,
            "document.getElementById('faults').textContent !== 'none'",
            5.0,
            'the fault on the page',
        )
    pytest.fail(f'the controller faulted in each of {attempts} typical moves')


@browser_test
@pytest.mark.graph
def test_panel_enables_runs_the_typical_move_and_plots_it(panel, browser):
    driver = browser
    driver.get(panel.url)
    wait_page(panel, driver, 'window.h4panel && h4panel.frames > 5', 20.0, 'frames on the page')
    wait_page(
        panel,
        driver,
        "document.getElementById('mode').textContent === 'DISABLED'",
        10.0,
        'mode DISABLED on the page',
    )
    assert text(driver, 'controller-status') == 'controller answers'
    wait_page(
        panel,
        driver,
        "document.getElementById('recording-status').textContent.includes('no recorder')",
        5.0,
        'recording shown unavailable (no recorder)',
    )
    assert page(driver, "document.getElementById('btn-record-start').disabled")
    f0, t0 = page(driver, 'h4panel.frames'), time.monotonic()
    time.sleep(2.0)
    rate = (page(driver, 'h4panel.frames') - f0) / (time.monotonic() - t0)
    assert rate >= 18.0, f'the page updates {rate:.1f} times a second'
    wait_page(
        panel,
        driver,
        "document.getElementById('gain-kp_position') !== null",
        10.0,
        'the gains on the page',
    )
    assert text(driver, 'gain-kp_position') == '120'

    # A refusal, shown as the controller gave it: theta 60 deg is outside +-45 deg.
    expected = panel.call(
        Move,
        '/h4/move',
        Move.Request(target=[0.0, 0.0, -0.4, math.radians(60.0)], space=0, duration=0.0),
    ).message
    for field, value in zip('abcd', ('0', '0', '-400', '60'), strict=True):
        box = driver.find_element('id', f'move-{field}')
        box.clear()
        box.send_keys(value)
    driver.find_element('id', 'move-fastest').click()
    driver.find_element('id', 'btn-move').click()
    refused = last_message(panel, driver, 1)
    assert refused == {'text': f'move refused: {expected}', 'ok': False}
    assert text(driver, 'last-message') == f'move refused: {expected}'

    before = page(driver, "document.getElementById('plot').toDataURL()")
    z_before = text(driver, 'pose-z')
    typical = enable_and_run_typical(panel, driver)
    assert 'accepted: 150.0 ms' in typical['text']
    time.sleep(0.3)
    assert text(driver, 'mode') == 'HOLDING'
    assert text(driver, 'pose-z') != z_before
    assert float(text(driver, 'pose-z')) == pytest.approx(-500.0, abs=0.5)
    assert float(text(driver, 'pose-x')) == pytest.approx(25.0, abs=0.5)
    assert float(text(driver, 'pose-y')) == pytest.approx(75.0, abs=0.5)
    assert float(text(driver, 'pose-theta')) == pytest.approx(20.0, abs=0.1)
    assert float(text(driver, 'pose-tool')) == pytest.approx(80.0, abs=0.4)
    peak_error = page(driver, 'Math.max(...h4panel.rows.map(r => r[1]))')
    peak_speed = page(driver, 'Math.max(...h4panel.rows.map(r => r[3] || 0))')
    assert peak_error > 1e-4, 'the plot rows carry the tracking error of the move'
    assert 1.0 < peak_speed < 8.0, 'the plot rows carry the nacelle speed (m/s), planned 2.7'
    assert page(driver, "document.getElementById('plot').toDataURL()") != before

    # A gain refusal, verbatim.
    expected = set_parameter(panel, 'kp_velocity', -1.0).reason
    sent = page(driver, 'h4panel.messages.length')
    driver.find_element('id', 'gain-input-kp_velocity').send_keys('-1')
    driver.find_element('id', 'gain-set-kp_velocity').click()
    assert last_message(panel, driver, sent + 1) == {'text': expected, 'ok': False}
    assert text(driver, 'gain-reason-kp_velocity') == expected

    # The screenshot: a slower move under way, the typical move's trace in the plot.
    for field, value in zip('abcd', ('-40', '20', '-420', '-10'), strict=True):
        box = driver.find_element('id', f'move-{field}')
        box.clear()
        box.send_keys(value)
    driver.find_element('id', 'move-fastest').click()  # off again: the duration counts
    duration = driver.find_element('id', 'move-duration')
    duration.clear()
    duration.send_keys('1.5')
    for _ in range(3):
        sent = page(driver, 'h4panel.messages.length')
        driver.find_element('id', 'btn-move').click()
        moved = last_message(panel, driver, sent + 1)
        if moved['ok']:
            wait_page(
                panel,
                driver,
                "['MOVING', 'FAULT'].includes(document.getElementById('mode').textContent)",
                5.0,
                'the page showing the move',
            )
            if text(driver, 'mode') == 'MOVING':
                break
        else:
            assert 'faulted' in moved['text'], moved
        # A stall of this machine faulted the controller: enable again, as an operator would.
        sent = page(driver, 'h4panel.messages.length')
        driver.find_element('id', 'btn-enable').click()
        assert last_message(panel, driver, sent + 1)['ok']
        wait_page(
            panel,
            driver,
            "h4panel.state && ['IDLE', 'HOLDING'].includes(h4panel.state.mode)",
            10.0,
            'the robot enabled again',
        )
    else:
        pytest.fail('the controller faulted in each of 3 slow moves')
    time.sleep(0.6)
    # doc/panel.png is refreshed on request only, so that a test run leaves the tree as it was.
    shot = (
        ROOT / 'doc'
        if os.environ.get('H4_UPDATE_SCREENSHOT') == '1'
        else Path(tempfile.gettempdir())
    ) / 'panel.png'
    driver.save_screenshot(str(shot))
    assert shot.stat().st_size > 10_000


NACELLES = (
    "[...document.querySelectorAll('#robot .nacelle')]"
    ".map((c) => [Number(c.getAttribute('cx')), Number(c.getAttribute('cy'))])"
)


def drawn_segments(driver, view: str, group: str) -> np.ndarray:
    """The segments of one group of links in one view of the page, (K, 2, 2) (mm, SVG axes)."""
    d = page(driver, f"document.querySelector('#view-{view} .link-{group}').getAttribute('d')")
    numbers = [float(v) for v in re.findall(r'-?\d+(?:\.\d+)?', d)]
    return np.array(numbers).reshape(-1, 2, 2)


@browser_test
@pytest.mark.graph
def test_panel_draws_the_robot_and_the_drawing_follows_a_move(panel, browser):
    driver = browser
    driver.get(panel.url)
    wait_page(
        panel,
        driver,
        "window.h4panel && h4panel.robotDraws > 3"
        " && document.querySelector('#view-top .link-arms').getAttribute('d').length > 0",
        20.0,
        'the robot drawn on the page',
    )
    assert page(driver, "document.querySelectorAll('#robot .cube').length") == 2
    assert drawn_segments(driver, 'top', 'arms').shape == (4, 2, 2)
    assert drawn_segments(driver, 'side', 'rods').shape == (8, 2, 2)
    before = page(driver, NACELLES)
    side_arms = drawn_segments(driver, 'side', 'arms')
    draws = page(driver, 'h4panel.robotDraws')

    enable_and_run_typical(panel, driver)  # ends at rest at [25, 75, -500 mm, 20 deg]
    end = (25.0, 75.0, -500.0)

    def at_the_end() -> bool:
        (tx, ty), (_, sz) = page(driver, NACELLES)
        return abs(tx - end[0]) < 1.0 and abs(ty + end[1]) < 1.0 and abs(sz + end[2]) < 1.0

    panel.spin_until(at_the_end, 10.0, 'the drawn nacelle at the end of the move')
    (tx, _), (sx, _) = page(driver, NACELLES)
    assert sx == pytest.approx(tx, abs=0.05)  # one x in both views
    assert page(driver, NACELLES) != before
    assert not np.allclose(drawn_segments(driver, 'side', 'arms'), side_arms)
    assert page(driver, 'h4panel.robotDraws') > draws + 10
    target = page(driver, "document.querySelector('#view-top .target').getAttribute('d')")
    cross = np.array([float(v) for v in re.findall(r'-?\d+(?:\.\d+)?', target)]).reshape(4, 2)
    np.testing.assert_allclose(cross.mean(axis=0), [end[0], -end[1]], atol=0.2)
    if os.environ.get('H4_UPDATE_SCREENSHOT'):
        drawing = driver.find_element('id', 'robot')
        driver.execute_script('arguments[0].scrollIntoView()', drawing)
        drawing.screenshot(str(ROOT / 'doc' / 'panel-robot.png'))


@browser_test
@pytest.mark.graph
def test_panel_says_when_the_controller_is_gone_and_recovers(panel, browser):
    driver = browser
    driver.get(panel.url)
    wait_page(
        panel,
        driver,
        "document.getElementById('controller-status').textContent === 'controller answers'",
        20.0,
        'the page seeing the controller',
    )
    controller = panel.processes[1]
    assert controller.name == 'controller'
    controller.stop()
    gone_at = time.monotonic()
    wait_page(
        panel,
        driver,
        "document.getElementById('controller-status').textContent.includes('does not answer')",
        5.0,
        'the page saying the controller is gone',
    )
    noticed = time.monotonic() - gone_at
    assert noticed < 2.0, f'the page said so after {noticed:.1f} s'
    assert text(driver, 'mode') == '—'
    assert 'get_state' in text(driver, 'controller-status')

    panel.start(
        'h4_control',
        'controller',
        params_file='controller.yaml',
        parameters=LOCKSTEP,
        label='controller-again',
    )
    wait_page(
        panel,
        driver,
        "document.getElementById('controller-status').textContent === 'controller answers'",
        30.0,
        'the page seeing the controller again',
    )
    wait_page(
        panel,
        driver,
        "document.getElementById('mode').textContent === 'DISABLED'",
        10.0,
        'the mode of the new controller',
    )
    sent = page(driver, 'h4panel.messages.length')
    driver.find_element('id', 'btn-enable').click()
    reply = last_message(panel, driver, sent + 1)
    assert reply['ok'], f'{reply}\n{panel.logs()}'


@browser_test
@pytest.mark.graph
def test_panel_says_when_the_controller_has_no_encoder_samples(graph, browser):
    # A controller up before its drive (or before it has heard it): an enable is refused.
    graph.start('h4_control', 'controller', params_file='controller.yaml', parameters=LOCKSTEP)
    graph.start('h4_control', 'panel', parameters={'port': 0})
    graph.wait_for_services(SERVICES, timeout=30.0)
    driver = browser
    driver.get(serving(graph).url)
    wait_page(
        graph,
        driver,
        "document.getElementById('controller-status').textContent"
        ".includes('no fresh encoder sample')",
        20.0,
        'the page saying the controller has no encoder samples',
    )
    assert 'is the drive running' in text(driver, 'controller-status')
    sent = page(driver, 'h4panel.messages.length')
    driver.find_element('id', 'btn-enable').click()
    refused = last_message(graph, driver, sent + 1)
    assert not refused['ok']
    assert 'no fresh encoder sample' in refused['text'], refused

    graph.start('h4_control', 'drive', params_file='drive.yaml', parameters=LOCKSTEP)
    wait_page(
        graph,
        driver,
        "document.getElementById('controller-status').textContent === 'controller answers'",
        30.0,
        'the page seeing the encoder samples',
    )
    driver.find_element('id', 'btn-enable').click()
    reply = last_message(graph, driver, sent + 2)
    assert reply['ok'], f'{reply}\n{graph.logs()}'


def test_setup_installs_the_browser_only_when_missing():
    script = (ROOT / 'tools' / 'setup.sh').read_text()
    assert '/usr/bin/chromium' in script
    assert '/usr/bin/chromedriver' in script
    assert 'apt-get install -y chromium chromium-driver' in script
    assert 'command -v apt-get' in script
