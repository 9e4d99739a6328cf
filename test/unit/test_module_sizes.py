"""The house's size rules: thin nodes, short modules, module docstrings of a few lines."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[2] / "src"
MODULES = sorted(p for p in SRC.rglob("*.py") if "build" not in p.parts)
NODES = sorted((SRC / "h4_control" / "h4_control" / "ros" / "nodes").glob("*.py"))

NODE_LINES = 350
"""Most lines of a node module (the wiring: parameters, topics, services, callbacks)."""
MODULE_LINES = 700
"""Most lines of any module."""
DOCSTRING_LINES = 15
"""Most lines of a module docstring (the explanations live in doc/)."""


def _name(path: Path) -> str:
    return str(path.relative_to(SRC))


def test_the_rules_see_the_tree():
    assert len(MODULES) > 50
    assert len(NODES) > 5


@pytest.mark.parametrize("path", NODES, ids=_name)
def test_node_modules_are_thin(path):
    lines = len(path.read_text().splitlines())
    assert lines <= NODE_LINES, f"{lines} lines"


@pytest.mark.parametrize("path", MODULES, ids=_name)
def test_modules_are_short(path):
    lines = len(path.read_text().splitlines())
    assert lines <= MODULE_LINES, f"{lines} lines"


@pytest.mark.parametrize("path", MODULES, ids=_name)
def test_module_docstrings_are_short(path):
    doc = ast.get_docstring(ast.parse(path.read_text()), clean=False) or ""
    assert len(doc.splitlines()) <= DOCSTRING_LINES, f"{len(doc.splitlines())} lines"
