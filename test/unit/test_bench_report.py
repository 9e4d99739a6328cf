"""tools/bench_report.py: a benchmark's own section, and the report updated section by section."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[2] / 'tools' / 'bench_report.py'


@pytest.fixture(scope='module')
def report():
    spec = importlib.util.spec_from_file_location('bench_report', TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _result(name: str, value: float, title: str = '', markdown: tuple[str, ...] = ()) -> dict:
    return {
        'name': name,
        'script': f'{name}.py',
        'args': [],
        'status': 0,
        'started': '2026-12-23 22:00 UTC',
        'seconds': 9.0,
        'load_before': '0.50 / 0.40 / 0.30',
        'load_after': '0.60 / 0.40 / 0.30',
        'figures': [
            {
                'name': 'x',
                'value': value,
                'unit': 's',
                'goal': 1.0,
                'op': '<=',
                'met': True,
                'note': '',
            }
        ],
        'title': title,
        'markdown': list(markdown),
        'tail': '',
    }


def test_a_section_has_its_title_mark_command_and_markdown(report):
    lines = report.section(_result('bench_cycle', 0.5, 'Cycle (offline)', ('| a |', '|---|')))
    assert lines[:2] == ['## Cycle (offline)', '<!-- bench_cycle -->']
    assert lines[3].startswith('`python test/benchmarks/bench_cycle.py`: exit 0, 9 s, 2026-12-23')
    assert '| a |' in lines
    assert lines.index('| a |') < lines.index('| figure | value | goal | |')


def test_update_replaces_its_own_sections_and_keeps_the_others(report):
    text = report.render([_result('bench_a', 0.5), _result('bench_b', 0.5)], 'full', 'now')
    text += '\n## Written by hand\n\nkept as it is\n'
    new = report.update(text, [_result('bench_b', 0.7), _result('bench_c', 0.2, 'C')])
    assert new.count('## bench_b') == 1
    assert '| x | 0.7 s |' in new.split('## bench_b')[1].split('## ')[0]
    assert '| x | 0.5 s |' in new.split('## bench_a')[1].split('## ')[0]
    assert 'kept as it is' in new
    assert new.rstrip().split('\n## ')[-1].startswith('C\n<!-- bench_c -->')
    assert report.update(new, [_result('bench_c', 0.2, 'C')]) == new
