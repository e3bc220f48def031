"""BCQ, CQL and IQL train through the Hydra entry point (`train.py algo=<name>`) and write results.json."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import tiny_runs
import torch

# seconds on 2 CPU cores: a synthetic store, 3 updates, 2 short episodes per evaluation
FAST = [
    "trainer.max_epochs=1",
    "dataset.steps_per_epoch=3",
    "algo.batch_size=8",
    "logger=none",
    "~callbacks.learning_rate_monitor",
]


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("data")  # one synthetic store for all the runs here


def tiny_config(tmp_path: Path, data_dir: Path, *overrides: str):
    return tiny_runs.tiny_config(tmp_path, *FAST, *overrides, data_dir=data_dir)


@pytest.mark.parametrize("algo", ["bcq", "cql", "iql"])
def test_trains_from_the_entry_point_and_writes_results(tmp_path, data_dir, algo):
    from gendgrl.train import train

    cfg = tiny_config(tmp_path, data_dir, f"algo={algo}", "algo.module.target_update_freq=2")
    results = train(cfg)

    run = tmp_path / "run"
    on_disk = json.loads((run / "results.json").read_text())
    assert on_disk["algo"] == algo
    assert set(on_disk["splits"]) == {"train", "val", "test"}
    assert all(len(s["returns"]) == 2 for s in on_disk["splits"].values())
    assert on_disk == json.loads(json.dumps(results))

    # the checkpoint carries the target networks and the update counter (one update per batch, also for IQL)
    state = torch.load(run / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    state = state["state_dict"]
    assert int(state["num_updates"]) == 3
    assert any(k.startswith("target_") for k in state)


def test_polyak_rule_and_stochastic_evaluation_are_config_switches(tmp_path, data_dir):
    from gendgrl.train import train

    cfg = tiny_config(
        tmp_path,
        data_dir,
        "algo=cql",
        "algo.module.target_update=polyak",
        "algo.module.tau=0.5",
        "algo.module.action_selection=epsilon_greedy",
    )
    results = train(cfg)
    assert results["algo"] == "cql"
    state = torch.load(tmp_path / "run" / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=False)
    online = {k[len("q.") :]: v for k, v in state["state_dict"].items() if k.startswith("q.")}
    target = {k[len("target_q.") :]: v for k, v in state["state_dict"].items() if k.startswith("target_q.")}
    assert online.keys() == target.keys()
    assert any(not torch.equal(online[k], target[k]) for k in online)  # a moving average, not a copy
