"""The parameter files of config/ name only declared parameters, with values they accept."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from h4_control.ros.nodes.controller import NODE_PARAMETERS, gain_specs
from h4_control.ros.nodes.drive import PARAMETERS as DRIVE_PARAMETERS

CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.mark.parametrize(
    ('file', 'node', 'specs'),
    [
        ('drive.yaml', '/h4/drive', DRIVE_PARAMETERS),
        ('controller.yaml', '/h4/controller', NODE_PARAMETERS + gain_specs()),
    ],
)
def test_parameter_file_matches_the_node(file, node, specs):
    values = yaml.safe_load((CONFIG / file).read_text())[node]['ros__parameters']
    by_name = {s.name: s for s in specs}
    unknown = sorted(set(values) - set(by_name))
    assert not unknown, f'{file} sets undeclared parameters {unknown}'
    for name, value in values.items():
        reason = by_name[name].check(value)
        assert reason is None, f'{file}: {reason}'
    missing = sorted(set(by_name) - set(values))
    assert not missing, f'{file} leaves out {missing}'


def test_parameter_reference_is_generated_from_the_tables():
    """doc/parameters.md is what tools/parameters_doc.py makes of the nodes' tables."""
    import importlib.util

    path = CONFIG.parent / 'tools' / 'parameters_doc.py'
    spec = importlib.util.spec_from_file_location('parameters_doc', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.DOC.read_text() == module.render(), 'run python tools/parameters_doc.py'
