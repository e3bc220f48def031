"""A sweep's plan from a few composed configs: which jobs a dry run validates, what each run's size is, and
the GPU-hours estimate's line (or what it lacks). The dry run end to end: tests/test_launchers.py."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from gendgrl import download
from gendgrl.sweep_plan import (
    RELEASE_TRANSITIONS,
    RunSize,
    covering_jobs,
    estimate_gpu_hours,
    run_size,
    size_overrides,
)

CONF = Path(__file__).resolve().parents[1] / "conf"


def _gpu_result(tmp_path: Path, rates: dict[str, float], device: str = "NVIDIA A100-SXM4-80GB") -> Path:
    """A result file as benchmarks/bench_gpu.py writes it (only what the estimate reads)."""
    path = tmp_path / "gpu.json"
    algos = {a: {"samples_per_s": r, "batch_size": 256} for a, r in rates.items()}
    path.write_text(json.dumps({"device": device, "machine": {"gpu": {"name": device}}, "algos": algos}))
    return path


def test_a_grid_is_validated_through_as_many_jobs_as_its_longest_list_holding_every_value():
    algos, games, seeds = ["algo=bc", "algo=dt", "algo=iql"], [f"env.game=g{i}" for i in range(7)], ["seed=0"]
    grid = [list(job) for job in itertools.product(algos, games, seeds)]
    chosen = covering_jobs(grid)
    assert len(chosen) == 7 and all(job in grid for job in chosen)
    assert {o for job in chosen for o in job} == set(algos + games + seeds)


def test_only_overrides_that_change_a_runs_size_tell_runs_apart():
    job = ["algo=cql", "env.game=miner", "seed=3", "algo.module.alpha=4", "algo.epochs=7", "dataset.x=1"]
    assert size_overrides(job) == ("algo=cql", "algo.epochs=7", "dataset.x=1")


def test_a_runs_size_comes_from_its_release_category_or_its_selection_or_its_steps_per_epoch():
    def size(*overrides):
        with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
            return run_size(compose(config_name="train", overrides=list(overrides)))

    assert size("algo=dt", "dataset=procgen_expert_1m") == RunSize("dt", "dt", 1_000_000, 50)
    assert size("dataset=procgen_suboptimal_25m").samples_per_epoch == 1_000_000  # the paper's selection
    steps = size("algo=iql", "dataset=procgen_expert_10m", "dataset.steps_per_epoch=10")
    assert steps.samples_per_epoch == 10 * 512 and steps.epochs == 100
    unknown = size("dataset=synthetic")
    assert unknown.samples_per_epoch is None and "the size of dataset 'synthetic'" in unknown.lacking


def test_every_release_category_has_a_size():
    assert set(RELEASE_TRANSITIONS) == set(download.CATEGORIES)


def test_the_estimate_is_transitions_times_epochs_over_the_measured_rate_per_algorithm(tmp_path):
    gpu = _gpu_result(tmp_path, {"bc": 10_000.0, "cql": 5_000.0})
    sizes = [RunSize("bc", "bc", 1_000_000, 36)] * 2 + [RunSize("cql_big", "cql", 1_000_000, 9)]
    line = estimate_gpu_hours(sizes, gpu)
    # bc: 2 x 1M x 36 / 10,000 / 3600 = 2 h; a variant takes its family's rate: 1M x 9 / 5,000 / 3600 = 0.5 h
    assert line.startswith("GPU-hours: about 2.5 estimated (bc 2.0, cql_big 0.5):")
    assert "on NVIDIA A100-SXM4-80GB (gpu.json)" in line and "early stopping ends runs sooner" in line


def _cpu_result(tmp_path: Path) -> Path:
    """bench_gpu's file from a machine without a GPU (its degraded mode)."""
    path = tmp_path / "gpu.json"
    path.write_text(json.dumps({"device": "cpu (degraded mode: no GPU used)", "machine": {"gpu": None}}))
    return path


@pytest.mark.parametrize(
    "make, says",
    [
        (lambda tmp: tmp / "absent.json", "lacks a GPU measurement: {tmp}/absent.json does not exist; run "),
        (_cpu_result, "was measured on the CPU (cpu (degraded mode: no GPU used)), not on a GPU"),
        (lambda tmp: _gpu_result(tmp, {"bc": 10.0}), "lacks the samples/s of dt on NVIDIA A100-SXM4-80GB"),
    ],
)
def test_the_estimate_says_which_measurement_it_lacks(tmp_path, make, says):
    line = estimate_gpu_hours([RunSize("bc", "bc", 1000, 1), RunSize("dt", "dt", 1000, 1)], make(tmp_path))
    assert line.startswith("GPU-hours estimate: lacks") and says.format(tmp=tmp_path) in line
    assert "python -m benchmarks.bench_gpu" in line


def test_the_estimate_says_when_a_datasets_size_is_unknown(tmp_path):
    sizes = [
        RunSize("bc", "bc", None, 3, lacking="the size of dataset 'synthetic' (category 'synthetic'...)")
    ]
    line = estimate_gpu_hours(sizes, _gpu_result(tmp_path, {"bc": 1.0}))
    assert line == "GPU-hours estimate: lacks the size of dataset 'synthetic' (category 'synthetic'...)"


def test_the_plans_run_count_is_the_number_of_jobs_hydras_own_sweep_runs(tmp_path, monkeypatch):
    """The plan counts runs from the grid's overrides (gendgrl.launchers.sweep_jobs) without composing them;
    Hydra's sweep (its basic launcher, every job composed and run in this process) must run as many."""
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    import gendgrl.runs  # noqa: F401  (the run folders' resolver, as train.py registers it)
    from gendgrl.launchers import sweep_jobs

    monkeypatch.chdir(tmp_path)
    # the experiment's own grid (sweeper params), narrowed and extended on the command line, in batches
    overrides = [
        "experiment=expert_1m",
        "algo=bc,dt",
        "env.game=miner,ninja,maze",
        "seed=range(0,2)",
        "hydra.sweeper.max_batch_size=5",
        "hydra/launcher=basic",
        "~hydra.callbacks.prepare_stores",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
    ]
    ran: list[tuple[str, ...]] = []

    def task(cfg):
        ran.append(tuple(HydraConfig.get().overrides.task))

    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        hydra = GlobalHydra.instance().hydra
        config = hydra.compose_config("train", overrides, run_mode=RunMode.MULTIRUN)
        planned = sweep_jobs(config, hydra.config_loader)
        hydra.multirun("train", task, overrides, with_log_configuration=False)
    assert [len(b) for b in planned] == [5, 5, 2]
    assert len(ran) == sum(len(b) for b in planned) == 2 * 3 * 2
    assert sorted(ran) == sorted(tuple(job) for batch in planned for job in batch)
