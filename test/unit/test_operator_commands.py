"""The operator's command language: parsing of every verb, usage errors, value conversion."""

from __future__ import annotations

import json
import math

import pytest

from h4_control.errors import CommandError, UsageError
from h4_control.operator import cli
from h4_control.operator.commands import (
    CONTROL_MODES,
    PANEL_ADDRESS,
    PANEL_PORT,
    Assignment,
    build_parser,
    check_usage,
    coerce_value,
    move_orders,
    parse_assignments,
)

VERBS = (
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
)


def parse(*words):
    args = build_parser().parse_args(list(words))
    check_usage(args)
    return args


@pytest.mark.parametrize('verb', VERBS)
def test_every_verb_has_help(verb, capsys):
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args([verb, '--help'])
    assert done.value.code == 0
    assert f'h4 {verb}' in capsys.readouterr().out


def test_gains_set_has_help(capsys):
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args(['gains', 'set', '--help'])
    assert done.value.code == 0
    assert 'NAME=VALUE' in capsys.readouterr().out


def test_state_json_and_si():
    args = parse('state', '--json')
    assert args.json
    assert not args.si
    assert parse('state', '--si').si


def test_watch_options():
    args = parse('watch')
    assert (args.rate, args.si, args.count) == (10.0, False, 0)
    args = parse('watch', '--rate', '25', '--si', '--count', '3')
    assert (args.rate, args.si, args.count) == (25.0, True, 3)


@pytest.mark.parametrize(
    'words',
    [
        ('watch', '--rate', '0'),
        ('watch', '--rate', 'nan'),
        ('watch', '--rate', '1000'),
        ('watch', '--count', '-1'),
        ('panel', '--port', '70000'),
        ('gains', 'set', 'kp'),
        ('gains', 'set', '=3'),
        ('gains', 'set', 'kp='),
        ('gains', 'set', 'kp=1', 'kp=2'),
    ],
)
def test_usage_errors_name_the_problem(words):
    args = build_parser().parse_args(list(words))
    with pytest.raises(UsageError):
        check_usage(args)


def test_gains_show_and_set():
    assert parse('gains').gains_command is None
    args = parse('gains', 'set', 'kp_position=100', 'control_mode=paper')
    assert args.gains_command == 'set'
    assert parse_assignments(args.assignments) == [
        Assignment('kp_position', '100'),
        Assignment('control_mode', 'paper'),
    ]


@pytest.mark.parametrize('mode', CONTROL_MODES)
def test_mode_takes_the_two_laws(mode):
    assert parse('mode', mode).mode == mode


@pytest.mark.parametrize(
    'words',
    [
        ('mode', 'fast'),
        ('mode',),
        ('record', 'pause'),
        ('record',),
        ('gains', 'set'),
        ('move', '1', '2'),
        ('bogus',),
    ],
)
def test_argparse_usage_errors_exit_2(words, capsys):
    with pytest.raises(SystemExit) as done:
        build_parser().parse_args(list(words))
    assert done.value.code == 2
    assert 'usage' in capsys.readouterr().err


def test_record_and_panel():
    assert parse('record', 'start').action == 'start'
    assert parse('record', 'stop').action == 'stop'
    args = parse('panel')
    assert (args.port, args.address) == (PANEL_PORT, PANEL_ADDRESS) == (8044, '127.0.0.1')
    assert parse('panel', '--port', '0', '--address', '0.0.0.0').port == 0


def test_shell_parser_raises_instead_of_exiting():
    parser = build_parser(prog='', exit_on_error=False)
    with pytest.raises(CommandError, match='invalid choice'):
        parser.parse_args(['mode', 'fast'])


@pytest.mark.parametrize(
    ('text', 'kind', 'value'),
    [
        ('50', 'double', 50.0),
        ('5e-3', 'double', 0.005),
        ('50', 'int', 50),
        ('50', None, 50),
        ('0.5', None, 0.5),
        ('true', 'bool', True),
        ('False', None, False),
        ('paper', 'string', 'paper'),
        ('12', 'string', '12'),
        ('paper', None, 'paper'),
        ('[1, 2.5]', 'double_array', [1.0, 2.5]),
        ('fast', 'double', 'fast'),
        ('1.5', 'int', '1.5'),
        ('maybe', 'bool', 'maybe'),
    ],
)
def test_values_take_the_parameters_type(text, kind, value):
    got = coerce_value(text, kind)
    assert got == value
    assert type(got) is type(value)


def test_typical_is_two_moves_and_the_second_is_150_ms():
    first, second = move_orders(parse('typical'))
    assert first.target == (0.0, 0.0, -0.3, 0.0)
    assert first.duration == 0.0
    assert second.target[:3] == (0.025, 0.075, -0.5)
    assert second.target[3] == pytest.approx(math.radians(20.0))
    assert second.duration == pytest.approx(0.15)


def test_move_rejects_non_finite_targets():
    with pytest.raises(CommandError, match='finite'):
        move_orders(parse('move', 'nan', '0', '-300', '0'))


@pytest.mark.parametrize('words', [('gains', 'set', 'kp'), ('watch', '--rate', '-1')])
def test_cli_usage_errors_exit_2_before_any_ros(words, capsys):
    assert cli.main(list(words)) == 2
    assert 'h4: error:' in capsys.readouterr().err


def test_cli_help_lists_the_verbs(capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(['--help'])
    assert done.value.code == 0
    out = capsys.readouterr().out
    for verb in VERBS:
        assert verb in out


def test_json_state_record_has_si_fields_and_no_nan():
    from h4_control.operator.formatting import TOOL_GEAR, format_watch_line, state_record
    from h4_interfaces.msg import ControllerState
    from h4_interfaces.srv import GetState
    from h4_kinematics.tool import GEAR_RATIO

    assert TOOL_GEAR == GEAR_RATIO
    response = GetState.Response()
    response.state.mode = ControllerState.MODE_MOVING
    response.state.x[:] = [0.025, 0.075, -0.5, math.radians(20.0)]
    response.state.x_desired[:] = [0.026, 0.075, -0.5, math.radians(20.0)]
    response.state.q[:] = [math.nan] * 4
    response.faults = ['following error']
    record = json.loads(json.dumps(state_record(response), allow_nan=False))
    assert record['mode'] == 'MOVING'
    assert record['q'] == [None] * 4
    assert record['x'][2] == -0.5
    assert record['tool_angle'] == pytest.approx(math.radians(80.0))
    assert record['faults'] == ['following error']
    assert set(record['loop_stats']) >= {'cycles', 'overruns', 'lateness_p99'}
    line = format_watch_line(response)
    assert line.startswith('MOVING')
    assert 'z -500.000 mm' in line
    assert 'err 1.000 mm' in line
    assert 'tool  80.000' in line


class _NeverReady:
    class context:  # noqa: N801 (stands for the rclpy Context)
        @staticmethod
        def ok():
            return True

    def __init__(self, after=None):
        self.after = after
        self.asked = 0

    def service_is_ready(self):
        self.asked += 1
        return self.after is not None and self.asked > self.after


def test_the_wait_for_a_service_keeps_to_the_wall_clock():
    import time

    from h4_control.ros.nodes.operator import _wait_ready

    started = time.monotonic()
    assert not _wait_ready(_NeverReady(), 0.3)
    assert 0.3 <= time.monotonic() - started < 0.5
    client = _NeverReady(after=3)
    started = time.monotonic()
    assert _wait_ready(client, 5.0)
    assert time.monotonic() - started < 0.5  # seen at once (every 20 ms), not after 0.25 s
    assert cli.DISCOVERY_TIMEOUT <= 2.5  # + about 0.5 s of start-up: within 3 s
