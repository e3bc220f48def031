"""Start-up is one pass (gendgrl.train.train): 1. values, 2. hardware, 3. the run folder, 4. build. Each
step's module imports only the modules of the steps before it, so no check calls back up into an earlier
step's caller, and each step is done before the next begins: a refused value or machine leaves nothing on
disk, not even the run folder's lock."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from tiny_runs import tiny_config

import gendgrl
from gendgrl import config_checks, hardware, runs
from gendgrl import train as train_module
from gendgrl.errors import ConfigError

PACKAGE = Path(gendgrl.__file__).parent
# in the order a training run starts: a module may import only the ones before it
STEPS = ("errors", "config_schema", "config_checks", "hardware", "runs", "train")


def _gendgrl_imports(path: Path) -> set[tuple[str, int]]:
    """(top-level gendgrl module, line) for every import of the file, at the top or inside a function."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            base = node.module
            names = [f"{base}.{alias.name}" for alias in node.names] if base == "gendgrl" else [base]
        else:
            continue
        for name in names:
            parts = name.split(".")
            if parts[0] == "gendgrl" and len(parts) > 1:
                found.add((parts[1], node.lineno))
    return found


def test_each_start_up_step_imports_only_the_steps_before_it():
    problems = []
    for k, step in enumerate(STEPS):
        for module, line in sorted(_gendgrl_imports(PACKAGE / f"{step}.py")):
            if module in STEPS and STEPS.index(module) > k:
                problems.append(f"{step}.py:{line} imports {module}, a later start-up step")
    assert problems == []


def test_the_steps_run_in_order_and_each_is_done_before_the_next(tmp_path, monkeypatch):
    order = []

    def recorded(name, function):
        def wrapper(*args, **kwargs):
            order.append(name)
            return function(*args, **kwargs)

        return wrapper

    monkeypatch.setattr(train_module, "validate", recorded("values", config_checks.validate))
    monkeypatch.setattr(hardware, "resolve_run", recorded("hardware", hardware.resolve_run))
    monkeypatch.setattr(runs, "prepare_run_folder", recorded("run folder", runs.prepare_run_folder))

    def build(*args, **kwargs):
        order.append("build")
        raise ConfigError("stop here")

    monkeypatch.setattr(train_module, "_open_data", build)
    with pytest.raises(ConfigError, match="stop here"):
        train_module.train(tiny_config(tmp_path))
    assert order == ["values", "hardware", "run folder", "build"]


@pytest.mark.parametrize(
    "override, refused",
    [
        ("algo.module.lr=-1", "algo.module.lr"),  # step 1
        ("trainer.accelerator=gpu", "GPU"),  # step 2, on a machine without one (or a CPU-only torch)
    ],
)
def test_a_refused_value_or_machine_leaves_nothing_on_disk(tmp_path, monkeypatch, override, refused):
    if override.startswith("trainer.accelerator"):
        monkeypatch.setattr("torch.cuda.is_available", lambda: False)
    with pytest.raises(ConfigError, match=refused):
        train_module.train(tiny_config(tmp_path, override))
    assert sorted(p.name for p in tmp_path.iterdir()) == []  # no run folder, no lock, no data
