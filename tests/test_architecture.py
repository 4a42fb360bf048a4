"""The house rules that keep the data flow one-way (docs/architecture.md).

* The synthetic test worlds (:mod:`clogkit.artificial`) draw their own truth: none of
  their modules imports :mod:`clogkit.vision`, the analysis they check.
* The command-line layer holds no physics: the model's distinctive defaults (the clog
  criterion, the arch and relaxation speeds, the wall angle) are written only in
  :mod:`clogkit.sim.model`.
"""

from __future__ import annotations

import ast
from dataclasses import fields
from pathlib import Path

import pytest

from clogkit.sim.model import SimParams

SRC = Path(__file__).resolve().parents[1] / "src" / "clogkit"


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def _code_numbers(path: Path) -> list[tuple[int, float]]:
    """Numeric literals of a module outside its docstrings, with line numbers."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    docstrings = set()
    for node in ast.walk(tree):
        if isinstance(node, (ast.Module, ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                docstrings.add(id(body[0].value))
    return [
        (node.lineno, float(node.value))
        for node in ast.walk(tree)
        if isinstance(node, ast.Constant)
        and isinstance(node.value, (int, float))
        and not isinstance(node.value, bool)
        and id(node) not in docstrings
    ]


ARTIFICIAL = sorted((SRC / "artificial").glob("*.py"))


@pytest.mark.parametrize("path", ARTIFICIAL, ids=lambda p: p.name)
def test_the_test_worlds_do_not_import_the_analysis(path):
    bad = sorted(
        m for m in _imports(path) if m == "clogkit.vision" or m.startswith("clogkit.vision.")
    )
    assert not bad, f"{path.name} imports {bad}: the truth would share code with the detector"


def test_the_import_check_sees_a_vision_import(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text("def f():\n    from clogkit.vision.kernels import x\n    return x\n")
    assert "clogkit.vision.kernels" in _imports(probe)


#: SimParams defaults distinctive enough that a copy of one is a copy of the model.
MODEL_DEFAULTS = {
    f.name: float(f.default)
    for f in fields(SimParams)
    if f.name in ("clog_speed", "arch_speed", "wall_angle_deg")
}


def test_model_defaults_are_the_ones_looked_for():
    assert MODEL_DEFAULTS == {"clog_speed": 1e-10, "arch_speed": 1e-6, "wall_angle_deg": 34.0}


@pytest.mark.parametrize("path", sorted((SRC / "cli").glob("*.py")), ids=lambda p: p.name)
def test_the_cli_holds_no_model_constants(path):
    copies = [
        (line, value)
        for line, value in _code_numbers(path)
        for name, default in MODEL_DEFAULTS.items()
        if value == default
    ]
    assert not copies, f"{path.name} restates model defaults at (line, value) {copies}"


def test_the_constant_check_sees_a_copy(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text('"""Uses 1e-10 in prose only."""\nFACTOR = 1e-10\n')
    assert _code_numbers(probe) == [(2, 1e-10)]
