"""What the operator panel costs: its own CPU share, and the controller's lateness with it open.

Starts the drive and the controller (shipped parameter files) on a ROS domain of its own,
then alternates phases of ``--seconds`` each: *without* the panel, and *with* the panel and
one headless Chromium showing its page (``/usr/bin/chromium`` through selenium). For each
phase it prints the controller's loop lateness (the per-second p99 of ``/h4/loop_stats``:
median and worst of the windows, and the overruns per second) and, with the panel, the
panel process's CPU share (``/proc/PID/stat`` user + system time over the phase), the
browser's and the frames per second the page received.

    python test/benchmarks/bench_panel.py                 # the shipped panel
    python test/benchmarks/bench_panel.py --variant service --rate 20
    python test/benchmarks/bench_panel.py --variant fastapi     # needs fastapi + uvicorn

Variants (the panel process, same page and node, one part swapped):

- ``polled`` (the shipped default): takes every /h4/state sample at each frame, no callback;
- ``service``: no /h4/state subscription, ``/h4/get_state`` at the frame rate only;
- ``callback``: /h4/state through an executor callback at 1 kHz (what the panel avoids);
- ``fastapi``: the polled node behind FastAPI + uvicorn instead of the standard library's
  ``http.server`` (Server-Sent Events in both).

It prints figures and never fails on a time. The machine's own stalls (2 shared CPUs) make
single phases noisy: compare the medians over several rounds (``--rounds``).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import re
import statistics
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'config'
PANEL_CPU_BUDGET = 0.10  # share of one CPU for the panel process at 20 frames/s
CHROMIUM = '/usr/bin/chromium'
CHROMEDRIVER = '/usr/bin/chromedriver'
BROWSER_FLAGS = (
    '--headless',
    '--no-sandbox',
    '--disable-gpu',
    '--disable-quic',
    '--no-first-run',
    '--disable-background-networking',
    '--disable-component-update',
    '--disable-sync',
    '--window-size=1400,1000',
)
CLK_TCK = os.sysconf('SC_CLK_TCK')


# --- the panel process of a variant ------------------------------------------------------
def serve(variant: str, ros_args: list[str]) -> int:
    """Run a panel of ``variant`` (this script started as the panel process)."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    from h4_control.ros import names
    from h4_control.ros.nodes.panel import Panel
    from h4_control.ros.nodes.runner import run_node
    from h4_interfaces.msg import ControllerState

    class CallbackPanel(Panel):
        """/h4/state through an executor callback, every sample."""

        def __init__(self) -> None:
            super().__init__()
            if self._state_sub is not None:
                self.destroy_subscription(self._state_sub)
                self._state_sub = None
            qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
            self.create_subscription(
                ControllerState, names.absolute(names.STATE), self._state_cb, qos
            )

        def _state_cb(self, msg: ControllerState) -> None:
            self._frames.show(msg, time.monotonic())

    class FastApiPanel(Panel):
        """The same node, served by FastAPI + uvicorn."""

        def make_server(self, address: str, port: int) -> Any:
            return UvicornServer(self, address, port)

    factory = {'callback': CallbackPanel, 'fastapi': FastApiPanel}.get(variant, Panel)
    return run_node(factory, ['panel', '--ros-args', *ros_args])


class UvicornServer:
    """A FastAPI app with the panel's routes (page, SSE stream, orders), run by uvicorn."""

    def __init__(self, backend: Any, address: str, port: int) -> None:
        import uvicorn
        from fastapi import FastAPI, Request
        from fastapi.responses import JSONResponse, Response, StreamingResponse

        from h4_control.operator.panel.server import load_static

        static = load_static()
        app = FastAPI()
        self.loopback_only = True

        @app.get('/api/stream')
        async def stream() -> StreamingResponse:
            async def frames() -> Any:
                cursor, version = 0, -1
                period = 1.0 / backend.rate
                yield b'retry: 500\n\n'
                while True:
                    await asyncio.sleep(period)
                    frame = backend.frame(cursor, version)
                    cursor, version = frame['cursor'], frame['params_version']
                    yield b'data: ' + json.dumps(frame).encode() + b'\n\n'

            return StreamingResponse(frames(), media_type='text/event-stream')

        @app.post('/api/{action}')
        async def act(action: str, request: Request) -> JSONResponse:
            body = await request.json()
            return JSONResponse(await asyncio.to_thread(backend.act, action, body))

        def static_route(body: bytes, kind: str) -> Any:
            async def route() -> Response:
                return Response(body, media_type=kind)

            return route

        for path, (body, kind) in static.items():
            app.add_api_route(path, static_route(body, kind))

        sock_config = uvicorn.Config(
            app, host=address, port=port or 8046, log_level='warning', lifespan='off'
        )
        self._server = uvicorn.Server(sock_config)
        self.port = sock_config.port
        self.url = f'http://{address}:{self.port}/'
        self._thread = threading.Thread(target=self._server.run, daemon=True)

    def start(self) -> UvicornServer:
        self._thread.start()
        return self

    def close(self) -> None:
        self._server.should_exit = True
        self._thread.join(timeout=3.0)


# --- measuring ---------------------------------------------------------------------------
def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far (s), all its threads."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def tree(pid: int) -> list[int]:
    """``pid`` and its descendants (the browser's renderer, GPU, ... processes)."""
    children: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        p = todo.pop()
        out.append(p)
        todo += children.get(p, [])
    return out


def tree_cpu(pids: list[int]) -> float:
    total = 0.0
    for p in pids:
        with contextlib.suppress(OSError, IndexError, ValueError):
            total += cpu_seconds(p)
    return total


def open_browser(url: str) -> Any:
    os.environ.setdefault('SE_OFFLINE', 'true')  # selenium: never look for a driver online
    os.environ.setdefault('SE_AVOID_STATS', 'true')
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for flag in (*BROWSER_FLAGS, f'--user-data-dir={tempfile.mkdtemp(prefix="h4-bench-")}'):
        options.add_argument(flag)
    driver = webdriver.Chrome(service=Service(CHROMEDRIVER), options=options)
    driver.get(url)
    return driver


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=20.0, help='s per phase (default 20)')
    parser.add_argument('--rounds', type=int, default=2, help='without/with pairs (default 2)')
    parser.add_argument(
        '--variant', default='polled', choices=('polled', 'service', 'callback', 'fastapi')
    )
    parser.add_argument('--rate', type=float, default=20.0, help='panel frames per s')
    parser.add_argument(
        '--no-browser',
        action='store_true',
        help='the panel alone, no page open (what the browser costs)',
    )
    parser.add_argument('--serve', help=argparse.SUPPRESS)
    parser.add_argument('--json', metavar='PATH', help='also write the figures as JSON')
    args, ros_args = parser.parse_known_args()
    if args.serve:
        return serve(args.serve, [a for a in ros_args if a != '--ros-args'])

    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from report_figures import Figures

    from h4_bringup.processes import NodeProcess, allocate_domain, node_argv, ros_environment
    from h4_interfaces.msg import LoopStats

    figures = Figures('bench_panel')
    lease = allocate_domain()
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    env = ros_environment(lease.domain_id)
    logs = Path(tempfile.mkdtemp(prefix='h4-bench-panel-'))
    graph = [
        NodeProcess(
            'drive',
            node_argv('h4_control', 'drive', None, [CONFIG / 'drive.yaml']),
            logs / 'drive.log',
            env,
        ).start(),
        NodeProcess(
            'controller',
            node_argv('h4_control', 'controller', None, [CONFIG / 'controller.yaml']),
            logs / 'controller.log',
            env,
        ).start(),
    ]
    context = Context()
    rclpy.init(context=context, domain_id=lease.domain_id)
    node = rclpy.create_node('bench_panel', namespace='bench', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stats: list[tuple[float, LoopStats]] = []
    node.create_subscription(
        LoopStats, '/h4/loop_stats', lambda m: stats.append((time.monotonic(), m)), 10
    )
    spinning = threading.Event()

    def spin() -> None:
        while not spinning.is_set():
            executor.spin_once(timeout_sec=0.1)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()

    def wait_stats(n: int, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while len(stats) < n:
            if time.monotonic() > deadline:
                msg = f'no /h4/loop_stats after {timeout:g} s (logs in {logs})'
                raise SystemExit(msg)
            time.sleep(0.1)

    print(
        f'bench_panel: variant {args.variant}, {args.rate:g} frames/s, {args.rounds} rounds'
        f' of {args.seconds:g} s per phase, ROS_DOMAIN_ID={lease.domain_id}, logs {logs}'
    )
    results: dict[str, list[dict[str, float]]] = {'without': [], 'with': []}
    try:
        wait_stats(3, 60.0)
        time.sleep(3.0)  # past the start-up
        for _round in range(args.rounds):
            for phase in ('without', 'with'):
                panel = driver = None
                browser_pids: list[int] = []
                if phase == 'with':
                    params = ['-p', 'port:=0', '-p', f'rate:={args.rate}']
                    if args.variant == 'service':
                        params += ['-p', 'state_source:=service']
                    if args.variant == 'polled' or args.variant == 'service':
                        argv = node_argv('h4_control', 'panel', None, []) + params
                    else:
                        argv = [
                            sys.executable,
                            __file__,
                            '--serve',
                            args.variant,
                            '--ros-args',
                            *params,
                        ]
                    panel = NodeProcess('panel', argv, logs / 'panel.log', env).start()
                    url = None
                    deadline = time.monotonic() + 30.0
                    while url is None and time.monotonic() < deadline:
                        found = re.search(r'panel on (http://\S+/)', panel.log())
                        url = found.group(1) if found else None
                        time.sleep(0.2)
                    if url is None:
                        msg = f'the panel never said where it serves (logs in {logs})'
                        raise SystemExit(msg)
                    if args.variant == 'fastapi':
                        time.sleep(1.0)
                    if not args.no_browser:
                        driver = open_browser(url)
                        time.sleep(3.0)  # the page is loaded and receiving
                        browser_pids = tree(driver.service.process.pid)
                        frames0 = driver.execute_script('return window.h4panel.frames')
                    else:
                        time.sleep(3.0)
                t0 = time.monotonic()
                cpu0 = cpu_seconds(panel.pid) if panel else 0.0
                browser0 = tree_cpu(browser_pids)
                time.sleep(args.seconds)
                t1 = time.monotonic()
                row: dict[str, float] = {}
                if panel is not None:
                    row['panel_cpu'] = (cpu_seconds(panel.pid) - cpu0) / (t1 - t0)
                    row['browser_cpu'] = (tree_cpu(browser_pids) - browser0) / (t1 - t0)
                    row['frames'] = 0.0
                    if driver is not None:
                        frames = driver.execute_script('return window.h4panel.frames') - frames0
                        row['frames'] = frames / (t1 - t0)
                        driver.quit()
                    panel.stop()
                window = [m for t, m in stats if t0 + 1.0 < t <= t1]
                if window:
                    p99 = [m.lateness_p99 for m in window]
                    row['p99_median'] = statistics.median(p99)
                    row['p99_worst'] = max(p99)
                    row['overruns'] = (window[-1].overruns - window[0].overruns) / max(
                        1, len(window) - 1
                    )
                    row['compute_p99'] = statistics.median(m.compute_p99 for m in window)
                results[phase].append(row)
                extra = (
                    f'  panel CPU {row["panel_cpu"] * 100:5.1f} %  browser CPU'
                    f' {row["browser_cpu"] * 100:5.1f} %  page {row["frames"]:.1f}'
                    ' frames/s'
                    if 'panel_cpu' in row
                    else ''
                )
                print(
                    f'{phase:>8}: lateness p99 median {row.get("p99_median", 0) * 1e6:6.0f} us'
                    f' worst {row.get("p99_worst", 0) * 1e6:6.0f} us, overruns'
                    f' {row.get("overruns", 0):5.1f}/s, compute p99'
                    f' {row.get("compute_p99", 0) * 1e6:4.0f} us{extra}',
                    flush=True,
                )
        print('summary (medians over the rounds):')
        for phase in ('without', 'with'):
            rows = results[phase]

            def med(key: str, rows: list[dict[str, float]] = rows) -> float:
                values = [r[key] for r in rows if key in r]
                return statistics.median(values) if values else float('nan')

            text = (
                f'  {phase:>8}: controller lateness p99 {med("p99_median") * 1e6:6.0f} us,'
                f' overruns {med("overruns"):5.1f}/s'
            )
            if phase == 'with':
                text += (
                    f'; panel CPU {med("panel_cpu") * 100:.1f} % of a CPU, browser'
                    f' {med("browser_cpu") * 100:.1f} %, page {med("frames"):.1f}'
                    ' frames/s'
                )
            print(text)
            figures.add(
                f'{phase} the panel: controller lateness p99', med('p99_median') * 1e6, 'us'
            )
            figures.add(f'{phase} the panel: controller overruns', med('overruns'), '/s')
            if phase == 'with':
                figures.add(
                    f'panel CPU ({args.variant}, {args.rate:g} frames/s)',
                    med('panel_cpu') * 100,
                    '%',
                    PANEL_CPU_BUDGET * 100,
                )
                figures.add('browser CPU', med('browser_cpu') * 100, '%')
                figures.add('page frames', med('frames'), '/s', note=f'asked {args.rate:g}/s')
        figures.write(args.json)
    finally:
        spinning.set()
        spinner.join(timeout=2.0)
        for proc in reversed(graph):
            proc.stop()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        lease.release()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
