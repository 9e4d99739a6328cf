"""The operator's command language, shared by the ``h4`` command line and the operator shell.

:func:`build_parser` parses the words (``enable``, ``move X Y Z THETA``, ``gains set``,
``record``, ...); the converters (:func:`cartesian_to_si`, :func:`joints_to_si`,
:func:`move_orders`) take the command line's mm and degrees (unless ``--si``) to SI at the
edge, so the wire carries m, rad and s. The language and its units:
``doc/operator.md`` (The command language).
"""

from __future__ import annotations

import argparse
import math
from typing import NamedTuple, NoReturn

from h4_control.errors import CommandError, UsageError
from h4_control.operator.program_client import add_program_parsers
from h4_kinematics import paper

SPACE_CARTESIAN = 0  # h4_interfaces/srv/Move.SPACE_CARTESIAN
SPACE_JOINT = 1  # h4_interfaces/srv/Move.SPACE_JOINT

# The paper's typical displacement (section 6), SI: x, y, z in m, theta in rad.
TYPICAL_START = paper.TYPICAL_START
TYPICAL_END = paper.TYPICAL_TARGET
TYPICAL_DURATION = paper.TYPICAL_DURATION  # s


class MoveOrder(NamedTuple):
    """A Move request in SI units, ready for ``h4_interfaces/srv/Move``."""

    target: tuple[float, float, float, float]  # m, m, m, rad (Cartesian) or rad (joint)
    space: int  # SPACE_CARTESIAN or SPACE_JOINT
    duration: float  # s, 0 = fastest within the motor limits
    max_speed: float = 0.0  # m/s at the nacelle (Cartesian) or rad/s (joint); 0 = none


CONTROL_MODES = ('feedforward', 'paper')  # h4_control.control.control_law.ControlMode values
PANEL_PORT = 8044  # the panel's default TCP port
PANEL_ADDRESS = '127.0.0.1'  # loopback only, unless another address is given on purpose


class Assignment(NamedTuple):
    """One ``NAME=VALUE`` of ``gains set``, the value still as typed."""

    name: str  # parameter name
    text: str  # value as typed; converted once the parameter's type is known


def parse_assignments(words: list[str]) -> list[Assignment]:
    """Split ``NAME=VALUE`` words (UsageError naming the first malformed one).

    >>> parse_assignments(['kp_position=50', 'control_mode=paper'])
    [Assignment(name='kp_position', text='50'), Assignment(name='control_mode', text='paper')]
    """
    out: list[Assignment] = []
    for word in words:
        name, sep, text = word.partition('=')
        name = name.strip()
        if not sep or not name or not text.strip():
            msg = f'expected NAME=VALUE, got {word!r}'
            raise UsageError(msg)
        if any(a.name == name for a in out):
            msg = f'{name} is given twice'
            raise UsageError(msg)
        out.append(Assignment(name, text.strip()))
    return out


ParamValue = bool | int | float | str | list[float]


def coerce_value(text: str, kind: str | None) -> ParamValue:
    """Convert a typed value to the type of the parameter it is meant for.

    Args:
        text: the value as typed (``50``, ``1e-3``, ``true``, ``paper``, ``[1, 2]``).
        kind: the parameter's current type, one of ``bool``, ``int``, ``double``,
            ``string``, ``double_array``; None when unknown (then guessed like YAML).

    Returns:
        The value; a text that does not fit ``kind`` is returned as given (a string), so
        that the controller refuses it with its own words.

    >>> coerce_value('50', 'double')
    50.0
    >>> coerce_value('50', None)
    50
    >>> coerce_value('fast', 'double')
    'fast'
    """
    lowered = text.lower()
    if kind == 'string':
        return text
    if kind == 'bool' or (kind is None and lowered in ('true', 'false')):
        return {'true': True, 'false': False}.get(lowered, text)
    if kind == 'double_array' and text.startswith('[') and text.endswith(']'):
        try:
            return [float(v) for v in text[1:-1].split(',') if v.strip()]
        except ValueError:
            return text
    if kind in ('int', None):
        try:
            return int(text)
        except ValueError:
            if kind == 'int':
                return text
    try:
        return float(text)
    except ValueError:
        return text


def cartesian_to_si(values: list[float], si: bool) -> tuple[float, float, float, float]:
    """Convert a Cartesian target to m and rad.

    Args:
        values: x, y, z, theta; in mm and deg unless ``si`` (then m and rad).
        si: whether ``values`` are already SI.

    Returns:
        x, y, z (m), theta (rad, nacelle, before the gear).

    >>> cartesian_to_si([25, 75, -500, 20], si=False)
    (0.025, 0.075, -0.5, 0.3490658503988659)
    """
    x, y, z, theta = (float(v) for v in values)
    if si:
        return (x, y, z, theta)
    return (x / 1000.0, y / 1000.0, z / 1000.0, math.radians(theta))


def joints_to_si(values: list[float], si: bool) -> tuple[float, float, float, float]:
    """Convert a joint target to rad (from deg unless ``si``)."""
    q = tuple(float(v) if si else math.radians(float(v)) for v in values)
    return (q[0], q[1], q[2], q[3])


def check_finite(values: list[float], what: str) -> None:
    """Raise CommandError naming ``what`` when a value is NaN or infinite."""
    if not all(math.isfinite(v) for v in values):
        msg = f'{what} must be finite numbers, got {values}'
        raise CommandError(msg)


def check_duration(duration: float) -> float:
    """Return ``duration`` (s) if finite and >= 0, else raise CommandError."""
    if not math.isfinite(duration) or duration < 0.0:
        msg = f'duration must be >= 0 s (0 = fastest), got {duration} s'
        raise CommandError(msg)
    return duration


def check_max_speed(args: argparse.Namespace) -> float:
    """``--max-speed`` in SI (m/s for ``move``, rad/s for ``joints``), CommandError if < 0.

    ``move`` takes m/s (the paper's unit of nacelle speed); ``joints`` takes deg/s, or rad/s
    with ``--si``.
    """
    value = float(getattr(args, 'max_speed', 0.0))
    unit = 'm/s' if args.command == 'move' else ('rad/s' if args.si else 'deg/s')
    if not math.isfinite(value) or value < 0.0:
        msg = f'--max-speed must be >= 0 {unit} (0 = the motors\' limits only), got {value}'
        raise CommandError(msg)
    if args.command == 'joints' and not args.si:
        return math.radians(value)
    return value


def speed_fraction(percent: float) -> float:
    """The speed override as a fraction, from a percentage (CommandError outside 0-100).

    >>> speed_fraction(50)
    0.5
    """
    if not (math.isfinite(percent) and 0.0 <= percent <= 100.0):
        msg = f'speed must be a percentage in 0..100, got {percent}'
        raise CommandError(msg)
    return percent / 100.0


def move_orders(args: argparse.Namespace) -> list[MoveOrder]:
    """Turn parsed ``move``/``joints``/``typical`` arguments into SI :class:`MoveOrder` s.

    ``typical`` gives two orders: the fastest move to the paper's start point, then the
    typical displacement itself (150 ms unless ``--duration`` says otherwise).
    """
    duration = check_duration(args.duration)
    if args.command == 'typical':
        return [
            MoveOrder(TYPICAL_START, SPACE_CARTESIAN, 0.0),
            MoveOrder(TYPICAL_END, SPACE_CARTESIAN, duration or TYPICAL_DURATION),
        ]
    values = [getattr(args, label) for label in args.labels]
    check_finite(values, 'target values')
    speed = check_max_speed(args)
    if args.command == 'move':
        return [MoveOrder(cartesian_to_si(values, args.si), SPACE_CARTESIAN, duration, speed)]
    return [MoveOrder(joints_to_si(values, args.si), SPACE_JOINT, duration, speed)]


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises CommandError instead of exiting (for the shell)."""

    def error(self, message: str) -> NoReturn:
        raise CommandError(message)


def build_parser(prog: str = 'h4', *, exit_on_error: bool = True) -> argparse.ArgumentParser:
    """Return the argument parser of the operator commands.

    Args:
        prog: program name shown in the help.
        exit_on_error: False for the interactive shell (errors raise CommandError).
    """
    cls = argparse.ArgumentParser if exit_on_error else _Parser
    parser = cls(
        prog=prog,
        description='Operate the H4 controller (positions in mm, angles in deg; --si for m, rad).',
    )
    sub = parser.add_subparsers(dest='command', required=True, parser_class=cls)
    sub.add_parser('enable', help='switch the amplifiers on (clears a fault)')
    sub.add_parser('disable', help='switch the amplifiers off')
    sub.add_parser(
        'stop', help='stop the move on its path (ramp its speed to 0 in the loop) and hold there'
    )
    sub.add_parser('pause', help='ramp the move to rest on its path and wait there (resume)')
    sub.add_parser('resume', help='ramp a paused move back to the speed override')
    speed = sub.add_parser(
        'speed',
        help='the speed override in percent (0-100): the running move and the next ones',
    )
    speed.add_argument('percent', type=float, help='% of the planned speed (100 = as planned)')
    state = sub.add_parser('state', help='print the controller state, faults and loop stats')
    state.add_argument('--si', action='store_true', help='print m and rad instead of mm and deg')
    state.add_argument(
        '--json',
        action='store_true',
        help='print one JSON object (SI units: m, rad, s, V; null = unknown)',
    )
    watch = sub.add_parser('watch', help='a state line refreshed until Ctrl-C')
    watch.add_argument('--rate', type=float, default=10.0, help='refreshes per s (default 10)')
    watch.add_argument('--si', action='store_true', help='m and rad instead of mm and deg')
    watch.add_argument(
        '--count', type=int, default=0, help='stop after this many lines (default 0: until Ctrl-C)'
    )
    wait = sub.add_parser('wait', help='wait until the current move has ended')
    wait.add_argument('timeout', nargs='?', type=float, default=10.0, help='s (default 10)')
    for name, what, labels, units in (
        (
            'move',
            'Cartesian straight-line move to X Y Z THETA',
            ('X', 'Y', 'Z', 'THETA'),
            ('mm', 'mm', 'mm', 'deg, nacelle angle before the 4:1 gear'),
        ),
        ('joints', 'joint-space quintic move to Q1..Q4', ('Q1', 'Q2', 'Q3', 'Q4'), ('deg',) * 4),
    ):
        cmd = sub.add_parser(name, help=what)
        for label, unit in zip(labels, units, strict=True):
            cmd.add_argument(
                label.lower(),
                type=float,
                metavar=label,
                help=f'{unit} ({"m" if unit == "mm" else "rad"} with --si)',
            )
        cmd.set_defaults(labels=tuple(label.lower() for label in labels))
        cmd.add_argument('--duration', type=float, default=0.0, help='s (0 = fastest)')
        cmd.add_argument(
            '--max-speed',
            type=float,
            default=0.0,
            help='the maximal velocity: '
            + (
                'm/s at the nacelle point'
                if name == 'move'
                else 'deg/s per joint (rad/s with --si)'
            )
            + ' (0 = the motors\' limits only)',
        )
        cmd.add_argument('--si', action='store_true', help='values in m and rad, not mm and deg')
    typical = sub.add_parser(
        'typical',
        help="the paper's typical move: to [0, 0, -300 mm, 0], then 150 ms to"
        ' [25, 75, -500 mm, 20 deg]',
    )
    typical.add_argument('--duration', type=float, default=0.0, help='s (default 0.15)')
    gains = sub.add_parser(
        'gains',
        help="show the control parameters, or change them ('gains set NAME=VALUE')",
        description="Show the controller's run-time parameters (gains and control_mode), or"
        ' change them: h4 gains set kp_position=100 ki_position=150 (several at once are'
        ' set together: all or none).',
    )
    gains_sub = gains.add_subparsers(dest='gains_command', parser_class=cls)
    gains_set = gains_sub.add_parser('set', help='set NAME=VALUE ... (all or none)')
    gains_set.add_argument(
        'assignments',
        nargs='+',
        metavar='NAME=VALUE',
        help='parameter and value, e.g. kp_position=100',
    )
    mode = sub.add_parser('mode', help="the control law: 'paper' (cascade) or 'feedforward'")
    mode.add_argument(
        'mode',
        choices=CONTROL_MODES,
        help="'paper': PID/PI cascade only; 'feedforward': plus the model",
    )
    add_program_parsers(sub)  # cycle, program: the /h4/run_program action
    record = sub.add_parser('record', help='start, stop or ask the recorder (bags one by one)')
    record.add_argument('action', choices=('start', 'stop', 'status'))
    record.add_argument(
        'name', nargs='?', default='', help="start: the new bag's name (default: the UTC time)"
    )
    panel = sub.add_parser('panel', help='serve the operator panel (a web page) until Ctrl-C')
    panel.add_argument(
        '--port', type=int, default=PANEL_PORT, help=f'TCP port (default {PANEL_PORT})'
    )
    panel.add_argument(
        '--address',
        default=PANEL_ADDRESS,
        help=f'address to listen on (default {PANEL_ADDRESS}: this machine only)',
    )
    return parser


def check_usage(args: argparse.Namespace) -> None:
    """Check the options argparse cannot (ranges); UsageError naming the bad one."""
    if args.command == 'watch':
        if not (math.isfinite(args.rate) and 0.0 < args.rate <= 100.0):
            msg = f'--rate must be in (0, 100] refreshes per s, got {args.rate}'
            raise UsageError(msg)
        if args.count < 0:
            msg = f'--count must be >= 0, got {args.count}'
            raise UsageError(msg)
    if args.command == 'panel' and not 0 <= args.port <= 65535:
        msg = f'--port must be in 0..65535 (0 = any free port), got {args.port}'
        raise UsageError(msg)
    if args.command == 'gains' and args.gains_command == 'set':
        parse_assignments(args.assignments)
