"""The demo's verdict on the moves it analysed (``tools/demo.py``)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from h4_control.analysis.bag_series import read_bag
from h4_control.analysis.moves import FAULT
from h4_control.analysis.report import analyze
from h4_control.analysis.synthetic import Ending, write_synthetic_run

DEMO = Path(__file__).resolve().parents[2] / 'tools' / 'demo.py'


def load_demo():
    spec = importlib.util.spec_from_file_location('demo', DEMO)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_run_whose_moves_all_ended_has_nothing_to_report(tmp_path):
    run = write_synthetic_run(tmp_path / 'bag', duration=2.0)
    moves = analyze(read_bag(run.path)).moves
    assert moves
    assert load_demo().unfinished_moves('paper', moves) == []


def test_a_move_that_ended_in_fault_is_named_with_its_reason(tmp_path):
    run = write_synthetic_run(tmp_path / 'bag', duration=2.0, ending=Ending('fault', 1.38))
    moves = analyze(read_bag(run.path)).moves
    lines = load_demo().unfinished_moves('paper', moves)
    assert len(lines) == 1, lines
    faulted = next(k for k, m in enumerate(moves, start=1) if m.outcome == FAULT)
    assert lines[0].startswith(f'paper: move {faulted} ended {FAULT}: ')
    assert len(lines[0]) > len(f'paper: move {faulted} ended {FAULT}: ')  # the reason is given
