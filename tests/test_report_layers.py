"""The report package imports in one direction: each module only modules of lower layers
(gendgrl.report.LAYERS, listed in the package's docstring), every gendgrl import at the top of its module,
so no import inside a function hides a circle."""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import gendgrl.report as report

PACKAGE = Path(report.__file__).parent
# gendgrl modules outside the report that a function may import late: they pull torch and procgen's stack (or
# WebShop's shop), which a figure rebuilt from committed runs (cached baselines) never needs
LATE_IMPORTS_ALLOWED = {
    ("curves", "gendgrl.envs"),
    ("curves", "gendgrl.online.ppo"),
    ("webshop_study", "gendgrl.envs"),
    ("mini2", "gendgrl.envs"),
}


def _layer_of() -> dict[str, int]:
    return {name: k for k, layer in enumerate(report.LAYERS) for name in layer}


def _imported(node: ast.Import | ast.ImportFrom) -> list[tuple[str, str]]:
    """(absolute module, report module it names or "") for each thing the statement imports."""
    if isinstance(node, ast.Import):
        names = [(alias.name, alias.name) for alias in node.names]
    else:
        base = node.module or ""
        if node.level:  # relative (`from . import x`, `from .runs import y`): within the report package
            base = "gendgrl.report" + (f".{base}" if base else "")
        names = [(base, f"{base}.{alias.name}") for alias in node.names]
    found = []
    for module, candidate in names:
        target = ""
        for dotted in (candidate, module):
            if dotted == "gendgrl.report":
                target = "__init__"
            elif dotted.startswith("gendgrl.report."):
                target = dotted.split(".")[2]
            if target and (target == "__init__" or (PACKAGE / f"{target}.py").is_file()):
                break
            target = ""
        found.append((module, target))
    return found


def _problems() -> list[str]:
    layer_of = _layer_of()
    problems = []
    for path in sorted(PACKAGE.glob("*.py")):
        name = path.stem
        if name not in layer_of:
            problems.append(f"{name}.py: in no layer of gendgrl.report.LAYERS")
            continue
        tree = ast.parse(path.read_text(), filename=str(path))
        functions = [n for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]
        inside = {id(n) for f in functions for n in ast.walk(f) if isinstance(n, ast.Import | ast.ImportFrom)}
        for node in ast.walk(tree):
            if not isinstance(node, ast.Import | ast.ImportFrom):
                continue
            for module, target in _imported(node):
                where = f"{name}.py:{node.lineno}"
                if id(node) in inside and (module == "gendgrl" or module.startswith("gendgrl.") or target):
                    if not any(name == m and module.startswith(p) for m, p in LATE_IMPORTS_ALLOWED):
                        problems.append(f"{where}: imports {module} inside a function")
                if target and target != name and layer_of.get(target, -1) >= layer_of[name]:
                    problems.append(
                        f"{where}: {name} (layer {layer_of[name] + 1}) imports {target} "
                        f"(layer {layer_of.get(target, -1) + 1}): only lower layers may be imported"
                    )
    return list(dict.fromkeys(problems))  # one line per statement and problem


def test_report_modules_import_only_lower_layers_and_at_the_top():
    assert _problems() == []


def test_every_layer_is_stated_in_the_package_docstring_in_order():
    stated = re.findall(r"^(\d+)\. [^:]+: (.*(?:\n   .*)*)", report.__doc__, flags=re.MULTILINE)
    assert [int(k) for k, _ in stated] == list(range(1, len(report.LAYERS) + 1))
    for (_, text), layer in zip(stated, report.LAYERS):
        assert re.findall(r"`(\w+)`", text) == list(layer)


def test_the_check_sees_a_late_import_and_an_upward_one(tmp_path, monkeypatch):
    """The walk is not vacuous: a function's import of a report module and an import of a higher layer
    are both reported."""
    for path in PACKAGE.glob("*.py"):
        (tmp_path / path.name).write_text(path.read_text())
    (tmp_path / "runs.py").write_text(
        (PACKAGE / "runs.py").read_text()
        + "\n\nfrom gendgrl.report import tables\n\n\n"
        + "def late():\n    from gendgrl.report.plots import _plt\n"
    )
    monkeypatch.setattr(sys.modules[__name__], "PACKAGE", tmp_path)
    problems = _problems()
    assert any("runs.py" in p and "imports gendgrl.report.plots inside a function" in p for p in problems)
    assert any("runs (layer 1) imports tables (layer 3)" in p for p in problems)
    assert any("runs (layer 1) imports plots (layer 4)" in p for p in problems)
