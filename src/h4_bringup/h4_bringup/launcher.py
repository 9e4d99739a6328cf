"""The stand-alone launcher: start the H4 graph as processes, watch it, stop it cleanly.

``ros2 run h4_bringup launch`` does what ``ros2 launch h4_bringup h4.launch.py`` does on a
native install, for machines where the ``launch`` package is not available:

    ros2 run h4_bringup launch                          # drive + controller + markers
    ros2 run h4_bringup launch --record bags/run1       # ... + recorder
    ros2 run h4_bringup launch --mode paper             # the paper's cascade, no feedforward
    ros2 run h4_bringup launch --panel                  # ... + the panel, http://127.0.0.1:8044
    ros2 run h4_bringup launch --clock lockstep         # simulated time, stepped with the loop
    ros2 run h4_bringup launch --no-markers             # without /h4/robot_markers

The graph is :func:`graph_specs`, which ``h4.launch.py`` starts too. How the processes run,
log and stop: ``doc/nodes.md`` (Launching the graph).
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ament_index_python.packages import get_package_share_directory

from h4_bringup.processes import (
    DomainLease,
    NodeProcess,
    allocate_domain,
    node_argv,
    ros_environment,
    stop_all,
)

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence
    from typing import IO


@dataclass(frozen=True)
class NodeSpec:
    """One node of the graph: its executable, parameter file and overrides."""

    name: str  # executable of h4_control, also the log label
    params_file: str | None = None  # file name in share/h4_control/config
    parameters: tuple[tuple[str, object], ...] = ()


def clock_parameters(clock: str) -> tuple[tuple[str, object], ...]:
    """The parameters that put a node on the graph's clock (``realtime`` or ``lockstep``).

    In lockstep the drive owns time and publishes ``/clock``: the drive and the controller
    take ``clock``, and every node runs on simulated time (``use_sim_time``).
    """
    if clock == 'realtime':
        return ()
    return (('clock', clock), ('use_sim_time', True))


def graph_specs(
    mode: str = 'feedforward',
    record: str | None = None,
    topics: Sequence[str] = (),
    clock: str = 'realtime',
    panel_port: int | None = None,
    markers: bool = True,
    idle: bool = False,
) -> list[NodeSpec]:
    """The nodes of the H4 graph, in start order.

    Args:
        mode: the controller's ``control_mode`` (``feedforward`` or ``paper``).
        record: bag directory for a recorder, or None for no recorder.
        topics: what the recorder records (default: its own default, every /h4 topic).
        clock: ``realtime`` (the drive follows the wall clock) or ``lockstep`` (the drive
            owns time and steps with the controller).
        panel_port: TCP port of the operator panel (on 127.0.0.1; 0 = any free port), or
            None for no panel.
        markers: start the markers node (the robot drawn on ``/h4/robot_markers``).
        idle: start a recorder without a bag (``record`` None): it records on
            ``h4 record start NAME``, a new bag each time.
    """
    on_clock = clock_parameters(clock)
    specs = [
        NodeSpec('drive', 'drive.yaml', on_clock),
        NodeSpec('controller', 'controller.yaml', (('control_mode', mode), *on_clock)),
    ]
    if markers:
        specs.append(NodeSpec('markers'))
    if record is not None or idle:
        extra = (('topics', list(topics)),) if topics else ()
        sim_time = on_clock[1:]  # the recorder takes use_sim_time only
        first = (('output', record),) if record is not None else (('idle', True),)
        specs.append(NodeSpec('recorder', None, (*first, *extra, *sim_time)))
    if panel_port is not None:
        specs.append(NodeSpec('panel', None, (('port', panel_port),)))
    return specs


LAUNCH_ARGUMENTS: tuple[tuple[str, str, str], ...] = (
    ('control_mode', 'feedforward', 'controller mode: feedforward or paper'),
    (
        'clock',
        'realtime',
        'realtime (wall clock) or lockstep (the drive owns time and steps with the controller)',
    ),
    ('record', 'false', 'also start the recorder'),
    ('bag', '', "the recorder's new bag directory (default bags/<UTC time>)"),
    ('record_idle', 'false', 'start the recorder idle: a bag on each h4 record start NAME'),
    ('panel', 'false', 'also start the operator panel (web page)'),
    ('panel_port', '8044', 'TCP port of the panel, on 127.0.0.1'),
    ('markers', 'true', 'start the markers node: the robot drawn on /h4/robot_markers'),
)
"""The arguments of ``h4.launch.py``: name, default value, description."""


def launch_flag(name: str, value: str) -> bool:
    """A launch argument's ``true``/``false`` (or ``1``/``0``), as launch's conditions read it.

    >>> launch_flag('record', 'True'), launch_flag('panel', '0')
    (True, False)
    """
    text = value.strip().lower()
    if text in ('true', '1'):
        return True
    if text in ('false', '0'):
        return False
    msg = f"launch argument {name}:={value!r} must be 'true' or 'false'"
    raise ValueError(msg)


def launch_specs(arguments: Mapping[str, str]) -> list[NodeSpec]:
    """The nodes ``h4.launch.py`` starts for its arguments' values (strings, as launch has them).

    The launch file and ``main`` both go through :func:`graph_specs`, so the graph is described
    once.

    Args:
        arguments: the value of each of :data:`LAUNCH_ARGUMENTS` (missing: its default).

    Raises:
        ValueError: on a flag that is neither true nor false, or a port that is not a number.
    """
    value = {name: default for name, default, _ in LAUNCH_ARGUMENTS} | dict(arguments)
    return graph_specs(
        value['control_mode'],
        record=value['bag'] if launch_flag('record', value['record']) else None,
        clock=value['clock'],
        panel_port=int(value['panel_port']) if launch_flag('panel', value['panel']) else None,
        markers=launch_flag('markers', value['markers']),
        idle=launch_flag('record_idle', value['record_idle']),
    )


def spec_parameters(spec: NodeSpec, config: Path) -> tuple[list[Path], dict[str, object]]:
    """The parameter files (in ``config``) and the overrides a node of the graph starts with."""
    return ([config / spec.params_file] if spec.params_file else []), dict(spec.parameters)


class Launcher:
    """Starts node processes on one domain and stops them all, by PID."""

    def __init__(self, domain_id: int, log_dir: Path, echo: IO[str] | None = sys.stdout) -> None:
        self.domain_id = domain_id
        self.log_dir = log_dir
        self.echo = echo
        self.processes: list[NodeProcess] = []

    def start(self, spec: NodeSpec) -> NodeProcess:
        """Start one node of ``h4_control``."""
        config = Path(get_package_share_directory('h4_control')) / 'config'
        files, parameters = spec_parameters(spec, config)
        argv = node_argv('h4_control', spec.name, parameters, files)
        proc = NodeProcess(
            name=spec.name,
            argv=argv,
            log_path=self.log_dir / f'{spec.name}.log',
            env=ros_environment(self.domain_id),
        ).start(self.echo)
        self.processes.append(proc)
        return proc

    def exited(self) -> list[NodeProcess]:
        """The processes that have exited."""
        return [p for p in self.processes if not p.running()]

    def stop(self) -> list[str]:
        """Stop every process, last started first; return the problems seen."""
        return stop_all(self.processes)


def domain_from(arg: str) -> tuple[int, DomainLease | None]:
    """Resolve ``--domain-id``: a number, ``env`` (ROS_DOMAIN_ID or 0) or ``auto``."""
    if arg == 'auto':
        lease = allocate_domain()
        return lease.domain_id, lease
    if arg == 'env':
        return int(os.environ.get('ROS_DOMAIN_ID', '0') or 0), None
    value = int(arg)
    if not 0 <= value <= 101:
        msg = f'domain id {value} outside 0..101'
        raise ValueError(msg)
    return value, None


def build_parser() -> argparse.ArgumentParser:
    """The launcher's command line."""
    parser = argparse.ArgumentParser(
        prog='ros2 run h4_bringup launch',
        description='Start the H4 graph (drive, controller, optional recorder and panel) until'
        ' Ctrl-C.',
    )
    parser.add_argument(
        '--mode',
        choices=('feedforward', 'paper'),
        default='feedforward',
        help="controller's control_mode (default feedforward)",
    )
    parser.add_argument(
        '--clock',
        choices=('realtime', 'lockstep'),
        default='realtime',
        help="realtime (default): the drive follows the wall clock, like "
        "hardware; lockstep: it owns time (/clock) and steps with the "
        "controller, repeatably",
    )
    parser.add_argument('--record', metavar='BAG', help='also record to this new bag directory')
    parser.add_argument(
        '--idle',
        action='store_true',
        help='also start the recorder, idle: a new bag on each `h4 record start NAME`',
    )
    parser.add_argument(
        '--panel',
        action='store_true',
        help='also start the operator panel (a web page on 127.0.0.1)',
    )
    parser.add_argument(
        '--panel-port',
        type=int,
        default=8044,
        metavar='PORT',
        help='TCP port of the panel (default 8044; 0 = any free port)',
    )
    parser.add_argument(
        '--no-markers',
        dest='markers',
        action='store_false',
        help='do not start the markers node (the robot drawn on /h4/robot_markers, 30 Hz)',
    )
    parser.add_argument(
        '--domain-id',
        default='env',
        help="ROS domain: a number, 'env' (ROS_DOMAIN_ID, default) or 'auto'",
    )
    parser.add_argument(
        '--log-dir',
        type=Path,
        default=None,
        help='where node logs go (default log/launch/<UTC time>)',
    )
    return parser


def cli_specs(args: argparse.Namespace) -> list[NodeSpec]:
    """The nodes ``main`` starts for its parsed command line (:func:`build_parser`)."""
    panel_port = args.panel_port if args.panel else None
    return graph_specs(
        args.mode,
        args.record,
        clock=args.clock,
        panel_port=panel_port,
        markers=args.markers,
        idle=args.idle,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``ros2 run h4_bringup launch``; returns the exit status."""
    args = build_parser().parse_args(argv)
    try:
        domain_id, lease = domain_from(args.domain_id)
    except ValueError as err:
        print(f'launch: {err}', file=sys.stderr)
        return 2
    stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
    log_dir = args.log_dir or Path('log') / 'launch' / stamp
    launcher = Launcher(domain_id, log_dir)
    stopping: dict[str, int | None] = {'signal': None}

    def on_signal(signum: int, _frame: object) -> None:
        stopping['signal'] = signum

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print(f'launch: ROS_DOMAIN_ID={domain_id}, logs in {log_dir}', flush=True)
    status = 0
    try:
        for spec in cli_specs(args):
            launcher.start(spec)
        while stopping['signal'] is None:
            dead = launcher.exited()
            if dead:
                names = ', '.join(
                    f'{p.name} (status {p.popen.returncode if p.popen else None})' for p in dead
                )
                print(f'launch: {names} exited; stopping the graph', file=sys.stderr)
                status = 1
                break
            time.sleep(0.1)
    finally:
        problems = launcher.stop()
        for line in problems:
            print(f'launch: {line}', file=sys.stderr)
        if lease is not None:
            lease.release()
    return 1 if problems or status else 0


if __name__ == '__main__':
    raise SystemExit(main())
