"""The launch file and the stand-alone launcher start one graph: same nodes, same parameters.

``launch`` is not installable here, so the launch file runs against stand-ins of the few
``launch`` and ``launch_ros`` classes it uses, which record what they are given; the launcher's
side is the command line ``main`` would run for each node (``node_argv``), parsed back.
"""

from __future__ import annotations

import ast
import sys
import types
from pathlib import Path

import pytest
import yaml
from ament_index_python.packages import get_package_share_directory

from h4_bringup.launcher import (
    LAUNCH_ARGUMENTS,
    NodeSpec,
    build_parser,
    cli_specs,
    launch_flag,
    launch_specs,
    spec_parameters,
)
from h4_bringup.processes import node_argv

LAUNCH_FILE = Path(__file__).resolve().parents[2] / 'src' / 'h4_bringup' / 'launch' / 'h4.launch.py'

# (launcher command line, the same graph as launch arguments)
SAME_GRAPH = [
    ([], {}),
    (['--mode', 'paper'], {'control_mode': 'paper'}),
    (['--clock', 'lockstep'], {'clock': 'lockstep'}),
    (['--record', 'bags/run1'], {'record': 'true', 'bag': 'bags/run1'}),
    (['--record', ''], {'record': 'true'}),
    (['--panel'], {'panel': 'true'}),
    (['--panel', '--panel-port', '0'], {'panel': 'true', 'panel_port': '0'}),
    (
        ['--clock', 'lockstep', '--record', 'b', '--panel', '--mode', 'paper'],
        {'clock': 'lockstep', 'record': 'True', 'bag': 'b', 'panel': '1', 'control_mode': 'paper'},
    ),
]


class _Recorded:
    """Stand-in of a launch class: keeps its arguments."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        self.args = args
        self.kwargs = kwargs


class _Configuration(_Recorded):
    def perform(self, context: dict[str, str]) -> str:
        return context[str(self.args[0])]


class _ParameterValue(_Recorded):
    pass


def _stand_ins() -> dict[str, types.ModuleType]:
    modules = {}
    for name, members in {
        'launch': {'LaunchContext': dict, 'LaunchDescription': _Recorded},
        'launch.actions': {
            'DeclareLaunchArgument': _Recorded,
            'OpaqueFunction': _Recorded,
            'SetEnvironmentVariable': _Recorded,
        },
        'launch.substitutions': {
            'EnvironmentVariable': _Recorded,
            'LaunchConfiguration': _Configuration,
        },
        'launch_ros': {},
        'launch_ros.actions': {'Node': _Recorded},
        'launch_ros.parameter_descriptions': {'ParameterValue': _ParameterValue},
    }.items():
        module = types.ModuleType(name)
        for member, value in members.items():
            setattr(module, member, value)
        modules[name] = module
    return modules


@pytest.fixture
def launch_file(monkeypatch):
    """The launch file's namespace, run against the stand-ins."""
    for name, module in _stand_ins().items():
        monkeypatch.setitem(sys.modules, name, module)
    namespace: dict[str, object] = {'__name__': 'h4_launch_file'}
    code = compile(LAUNCH_FILE.read_text(), str(LAUNCH_FILE), 'exec')
    exec(code, namespace)
    return namespace


def _launch_nodes(namespace, arguments):
    """What the launch file starts: (executable, parameter files, overrides) per node."""
    description = namespace['generate_launch_description']()
    actions = description.args[0]
    declared = {
        a.args[0]: a.kwargs['default_value']
        for a in actions
        if a.args and 'default_value' in a.kwargs
    }
    context = declared | arguments
    (opaque,) = [a for a in actions if 'function' in a.kwargs]
    nodes = []
    for node in opaque.kwargs['function'](context):
        *files, overrides = node.kwargs['parameters']
        values = {
            key: value.args[0] if isinstance(value, _ParameterValue) else value
            for key, value in overrides.items()
        }
        assert node.kwargs['namespace'] == 'h4'
        assert node.kwargs['name'] == node.kwargs['executable']
        nodes.append((node.kwargs['executable'], [Path(f) for f in files], values))
    return nodes


def _cli_nodes(argv, monkeypatch):
    """What ``main`` starts: the command line of each node, parsed back."""
    monkeypatch.setattr('h4_bringup.processes.executable', lambda package, name: Path(name))
    nodes = []
    for spec in cli_specs(build_parser().parse_args(argv)):
        config = Path(get_package_share_directory('h4_control')) / 'config'
        files, overrides = spec_parameters(spec, config)
        command = node_argv('h4_control', spec.name, overrides, files)
        assert command[1] == '--ros-args'
        paths, values = [], {}
        rest = command[2:]
        for flag, value in zip(rest[::2], rest[1::2], strict=True):
            if flag == '--params-file':
                paths.append(Path(value))
            else:
                assert flag == '-p'
                key, _, text = value.partition(':=')
                values[key] = yaml.safe_load(text)
        nodes.append((command[0], paths, values))
    return nodes


@pytest.mark.parametrize(('argv', 'arguments'), SAME_GRAPH)
def test_the_launch_file_starts_what_the_launcher_starts(launch_file, monkeypatch, argv, arguments):
    launched = _launch_nodes(launch_file, arguments)
    started = _cli_nodes(argv, monkeypatch)
    assert [(str(name), files, values) for name, files, values in started] == launched


def test_the_launch_file_declares_every_argument_with_its_default(launch_file):
    actions = launch_file['generate_launch_description']().args[0]
    declared = [
        (a.args[0], a.kwargs['default_value']) for a in actions if 'default_value' in a.kwargs
    ]
    assert declared == [(name, default) for name, default, _ in LAUNCH_ARGUMENTS]


def test_the_launch_file_takes_its_nodes_from_the_launcher_only():
    tree = ast.parse(LAUNCH_FILE.read_text())
    nodes_made = [
        n for n in ast.walk(tree) if isinstance(n, ast.Call) and getattr(n.func, 'id', '') == 'Node'
    ]
    assert len(nodes_made) == 1, 'one Node(...) call, in the loop over launch_specs'
    called = {
        n.func.id
        for n in ast.walk(tree)
        if isinstance(n, ast.Call) and isinstance(n.func, ast.Name)
    }
    assert {'launch_specs', 'spec_parameters'} <= called


def test_the_default_graph_is_the_drive_the_controller_and_the_markers():
    assert [s.name for s in launch_specs({})] == ['drive', 'controller', 'markers']
    assert [s.name for s in launch_specs({'markers': 'false'})] == ['drive', 'controller']
    assert launch_specs({'record': 'true'})[-1] == NodeSpec('recorder', None, (('output', ''),))


@pytest.mark.parametrize('value', ['yes', '', 'maybe'])
def test_a_flag_that_is_neither_true_nor_false_is_refused(value):
    with pytest.raises(ValueError, match=r"record:=.* must be 'true' or 'false'"):
        launch_flag('record', value)
    with pytest.raises(ValueError, match='must be'):
        launch_specs({'record': value})
