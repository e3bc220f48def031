"""The data layer imports nothing above it: DataModules open stores, and where a dataset comes from (a
release, a collection recipe, a synthetic build, a WebShop recipe) is `gendgrl.datasets`' decision."""

from __future__ import annotations

import ast
from pathlib import Path

import gendgrl

PACKAGE = Path(gendgrl.__file__).parent
# what src/gendgrl/data/ may import from the project: itself, the helpers, the environments (level ranges,
# the shop's goals), the text model's tokenizer, and the package root (ASSETS_DIR)
BELOW = ("gendgrl.data", "gendgrl.utils", "gendgrl.envs", "gendgrl.models.text")


def imported_modules(path: Path) -> list[tuple[int, str]]:
    """Every project module `path` imports, anywhere in it (functions included), with its line."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: from the package of `path`
                base = ".".join(("gendgrl", "data")[: 2 - (node.level - 1)])
                module = f"{base}.{node.module}" if node.module else base
            else:
                module = node.module or ""
            if module == "gendgrl":  # `from gendgrl import x`: x is a module, or a name of gendgrl/__init__
                found += [
                    (node.lineno, f"gendgrl.{alias.name}")
                    for alias in node.names
                    if (PACKAGE / alias.name).is_dir() or (PACKAGE / f"{alias.name}.py").is_file()
                ]
            else:
                found.append((node.lineno, module))
    return [(line, name) for line, name in found if name == "gendgrl" or name.startswith("gendgrl.")]


def test_the_data_layer_imports_nothing_above_it():
    above = [
        f"{path.relative_to(PACKAGE.parent)}:{line} imports {name}"
        for path in sorted((PACKAGE / "data").glob("*.py"))
        for line, name in imported_modules(path)
        if name != "gendgrl" and not any(name == ok or name.startswith(ok + ".") for ok in BELOW)
    ]
    assert not above, "the data layer reaches above itself:\n" + "\n".join(above)


def test_the_walk_sees_imports_inside_functions(tmp_path):
    probe = tmp_path / "probe.py"
    probe.write_text(
        "def f():\n    from gendgrl.collect import manifest_path\n    from gendgrl import online\n"
    )
    assert [name for _, name in imported_modules(probe)] == ["gendgrl.collect", "gendgrl.online"]
