"""The sub-packages of h4_control import only the layers below them (parsed with ast)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[2] / "src" / "h4_control" / "h4_control"

FORBIDDEN = {
    "control": ("plant", "ros", "realtime", "operator", "recording", "analysis", "simulation"),
    "plant": ("control", "ros", "realtime", "operator", "recording", "analysis", "simulation"),
    "model": ("control", "plant", "ros", "realtime", "operator", "recording", "analysis"),
}
"""Per sub-package, the h4_control modules and sub-packages its modules never import."""


def _imports(path: Path, source: str | None = None) -> set[str]:
    """Every module a file of the package imports (any scope, TYPE_CHECKING included).

    ``source`` is parsed instead of the file's text when given (relative imports are still
    resolved against ``path``).
    """
    text = path.read_text() if source is None else source
    tree = ast.parse(text, filename=str(path))
    found: set[str] = set()
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the file's package
                base = ".".join(parts[: len(parts) - node.level])
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            found.add(module)
            found.update(f"{module}.{alias.name}" for alias in node.names)
    return found


def _layer(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 and parts[0] == "h4_control" else None


def test_imports_are_parsed_in_every_scope():
    """The checker itself: imports in functions, TYPE_CHECKING blocks and relative ones."""
    source = (
        "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    from h4_control.plant.drive_model import DriveModel\n"
        "def f():\n    import h4_control.ros.wire\n"
        "from ..realtime import rt_loop\n"
    )
    found = {_layer(m) for m in _imports(PACKAGE / "control" / "probe.py", source)}
    assert {"plant", "ros", "realtime"} <= found


@pytest.mark.parametrize("package", sorted(FORBIDDEN))
def test_a_layer_never_imports_the_layers_it_must_not(package):
    files = sorted((PACKAGE / package).rglob("*.py"))
    assert files, f"no modules in {package}/"
    bad = []
    for path in files:
        for module in sorted(_imports(path)):
            if _layer(module) in FORBIDDEN[package]:
                bad.append(f"{path.relative_to(PACKAGE)} imports {module}")
    assert not bad, "\n".join(bad)


def test_the_interfaces_module_depends_on_nothing_of_the_package():
    assert not {m for m in _imports(PACKAGE / "interfaces.py") if _layer(m)}
