"""The offline training spine end to end: config -> data -> BC -> online validation -> results.json."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra.errors import HydraException
from omegaconf import OmegaConf
from tiny_runs import CONF_DIR, tiny_config

from gendgrl.callbacks import online_eval
from gendgrl.data.modules import DatasetNotFoundError
from gendgrl.envs.procgen import EvalResult
from gendgrl.train import ConfigError, train

REPO = Path(__file__).resolve().parents[1]


def _algos() -> list[str]:
    return sorted(p.stem for p in (REPO / "conf" / "algo").glob("*.yaml"))


def _datasets() -> list[str]:
    return sorted(p.stem for p in (REPO / "conf" / "dataset").glob("*.yaml") if not p.stem.startswith("_"))


# datasets stored under another name than their config's: the mini WebShop data of the page reader, and the
# expert's under the name the committed docs/results/webshop_mini/ table was made with
STORED_AS = {"webshop_mini": "webshop_mini_reader", "webshop_mini_expert": "webshop_mini"}


@pytest.mark.parametrize("algo", _algos())
@pytest.mark.parametrize("dataset", _datasets())
def test_every_algo_and_dataset_config_resolves(tmp_path, algo, dataset):
    cfg = tiny_config(tmp_path, f"algo={algo}", f"dataset={dataset}")
    resolved = OmegaConf.to_container(cfg, resolve=True)
    assert resolved["dataset"]["name"] == STORED_AS.get(dataset, dataset)
    assert resolved["algo"]["name"] == algo
    assert str(tmp_path / "data") in resolved["dataset"]["store_dir"]


def test_end_to_end_run_writes_a_complete_run_folder(tmp_path):
    cfg = tiny_config(tmp_path)
    results = train(cfg)
    run = tmp_path / "run"
    on_disk = json.loads((run / "results.json").read_text())
    assert on_disk == json.loads(json.dumps(results))
    assert (run / "config_resolved.yaml").exists()
    assert OmegaConf.load(run / "config_resolved.yaml").dataset.name == "synthetic"
    assert (run / "checkpoints" / "last.ckpt").exists()
    assert list((run / "tensorboard").rglob("events.out.tfevents*"))
    assert set(on_disk["splits"]) == {"train", "val", "test"}
    for split in on_disk["splits"].values():
        assert len(split["returns"]) == len(split["lengths"]) == len(split["levels"]) == 2
        assert split["mean"] == pytest.approx(np.mean(split["returns"]))
    assert all(0 <= lv < 200 for lv in on_disk["splits"]["train"]["levels"])
    assert all(200 <= lv < 250 for lv in on_disk["splits"]["val"]["levels"])
    assert all(lv >= 250 for lv in on_disk["splits"]["test"]["levels"])
    gap = on_disk["generalization_gap"]
    assert gap["return"] == pytest.approx(
        on_disk["splits"]["train"]["mean"] - on_disk["splits"]["test"]["mean"]
    )
    assert on_disk["dataset"]["num_transitions"] > 0
    assert on_disk["seed"] == 0 and on_disk["package_version"]


def _weights_fingerprint(module) -> float:
    return float(sum(p.double().sum() for p in module.parameters()))


class ScriptedValidation:
    """Replaces rollouts: validation returns follow a script; records which weights each call saw."""

    def __init__(self, script):
        self.script = list(script)
        self.calls = []

    def __call__(self, policy, game, split, episodes, **kwargs):
        fingerprint = _weights_fingerprint(policy)
        if split.name == "val" and len(self.calls) < len(self.script) and kwargs.get("progress") is False:
            value = self.script[len(self.calls)]
            self.calls.append(fingerprint)
        else:
            value = 0.0
        n = episodes
        return EvalResult(
            returns=np.full(n, value, dtype=float),
            lengths=np.full(n, 10),
            levels=np.arange(split.start, split.start + n),
            truncated=np.zeros(n, dtype=bool),
        )


def test_early_stopping_triggers_and_final_evaluation_uses_the_best_checkpoint(tmp_path, monkeypatch):
    script = [1.0, 5.0, 2.0, 2.0, 2.0, 9.0]  # best at epoch 1; patience 3 stops after epoch 4
    fake = ScriptedValidation(script)
    monkeypatch.setattr(online_eval.procgen, "evaluate", fake)
    seen_in_final = []
    import gendgrl.train as train_mod

    real_evaluate_splits = train_mod.evaluate_splits

    def spy(module, cfg, splits, episodes, **kwargs):
        seen_in_final.append(_weights_fingerprint(module))
        return real_evaluate_splits(module, cfg, splits, episodes, **kwargs)

    monkeypatch.setattr(train_mod, "evaluate_splits", spy)
    cfg = tiny_config(tmp_path, "trainer.max_epochs=20", "callbacks.early_stopping.patience=3")
    results = train(cfg)
    assert len(fake.calls) == 5, "training should stop 3 evaluations after the best one"
    assert results["epochs_trained"] == 5 and results["stopped_early"]
    assert results["checkpoint"]["epoch"] == 1
    assert results["checkpoint"]["val_return"] == pytest.approx(5.0)
    # the weights evaluated at the end are the epoch-1 weights, not the last ones
    assert seen_in_final[0] == pytest.approx(fake.calls[1])
    assert seen_in_final[0] != pytest.approx(fake.calls[-1])


class Crash(Exception):
    pass


def test_resume_after_an_interrupted_run_finishes_with_one_results_file(tmp_path, monkeypatch):
    import lightning as L

    class CrashAtEpoch(L.Callback):
        def on_train_epoch_start(self, trainer, pl_module):
            if trainer.current_epoch == 2:
                raise Crash("simulated kill")

    import gendgrl.train as train_mod

    real_instantiate = train_mod.instantiate

    def with_crash(cfg, *args, **kwargs):
        obj = real_instantiate(cfg, *args, **kwargs)
        if isinstance(obj, L.Trainer):
            obj.callbacks.insert(0, CrashAtEpoch())
        return obj

    monkeypatch.setattr(train_mod, "instantiate", with_crash)
    cfg = tiny_config(tmp_path, "trainer.max_epochs=4")
    with pytest.raises(Crash):
        train(cfg)
    run = tmp_path / "run"
    assert not (run / "results.json").exists()
    last = torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["epoch"] == 1

    monkeypatch.setattr(train_mod, "instantiate", real_instantiate)
    with pytest.raises(ConfigError, match="ckpt_path=last"):
        train(tiny_config(tmp_path, "trainer.max_epochs=4"))
    results = train(tiny_config(tmp_path, "trainer.max_epochs=4", "ckpt_path=last"))
    assert results["epochs_trained"] == 4
    assert len(list(run.glob("results*.json"))) == 1
    # a second resume of a finished run is a no-op that returns the same results
    again = train(tiny_config(tmp_path, "trainer.max_epochs=4", "ckpt_path=last"))
    assert again == json.loads((run / "results.json").read_text())


def test_missing_dataset_names_the_path_and_the_fetch_command(tmp_path):
    cfg = tiny_config(tmp_path, "dataset=procgen_expert_1m")
    with pytest.raises(DatasetNotFoundError) as err:
        train(cfg)
    message = str(err.value)
    assert str(tmp_path / "data" / "stores" / "procgen" / "1M_E" / "bigfish") in message
    assert "gendgrl-download --category 1M_E --games bigfish" in message
    assert not (tmp_path / "run").exists(), "nothing is written before the data check"


def test_unknown_game_lists_the_valid_games(tmp_path):
    with pytest.raises(ValueError, match="coinrun") as err:
        train(tiny_config(tmp_path, "env.game=pacman"))
    assert "pacman" in str(err.value)


def test_unknown_algorithm_or_dataset_lists_the_choices(tmp_path):
    with pytest.raises(HydraException, match="Available options") as err:
        tiny_config(tmp_path, "algo=ppo2")
    assert "bc" in str(err.value)
    with pytest.raises(HydraException, match="Available options") as err:
        tiny_config(tmp_path, "dataset=procgen_expert_2m")
    assert "procgen_expert_1m" in str(err.value)


def test_algorithm_that_does_not_support_the_env_fails_at_start_up(tmp_path, monkeypatch):
    from gendgrl.algos.bc import BC

    monkeypatch.setattr(BC, "supported_envs", ("webshop",))
    with pytest.raises(ConfigError, match="does not support env 'procgen'"):
        train(tiny_config(tmp_path))


def test_command_line_entry_point(tmp_path):
    from tiny_runs import TINY

    from gendgrl.runs import overrides_dirname

    cmd = [sys.executable, str(REPO / "train.py"), *TINY, "trainer.max_epochs=1"]
    cmd += [f"paths.data_dir={tmp_path / 'data'}", f"paths.log_dir={tmp_path / 'logs'}"]
    proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    results = list((tmp_path / "logs").rglob("results.json"))
    assert len(results) == 1
    # <game>/<dataset>/<algo>/<the command's other overrides>/seed<k> (conf/hydra/default.yaml)
    overrides = overrides_dirname([*TINY, "trainer.max_epochs=1"]).lstrip("/")
    assert overrides.startswith("algo.batch_size=16,") and len(overrides) <= 64  # readable, then a hash
    assert (
        results[0].parent
        == tmp_path / "logs" / "train" / "bigfish" / "synthetic" / "bc" / overrides / "seed0"
    )
    assert CONF_DIR


@pytest.mark.parametrize("protocol", ["default", "paper"])
@pytest.mark.parametrize("experiment", sorted(p.stem for p in (REPO / "conf" / "experiment").glob("*.yaml")))
def test_every_paper_experiment_composes_with_consistent_splits(tmp_path, experiment, protocol):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(
            "train",
            overrides=[
                f"experiment={experiment}",
                f"protocol={protocol}",
                f"paths.data_dir={tmp_path}",
                f"paths.output_dir={tmp_path}/run",
            ],
        )
    resolved = OmegaConf.to_container(cfg, resolve=True)
    splits = resolved["env"]["splits"]
    train_split, val_split, test_split = splits["train"], splits["val"], splits["test"]
    if resolved["env"]["name"] == "webshop":  # named goal splits (gendgrl.envs.webshop.factory.goal_splits)
        names = [train_split["name"], val_split["name"], test_split["name"]]
        assert names == ["train_eval", "validation", "test"]
    elif experiment.startswith("single_level") or experiment == "mini2_single_level":
        level = resolved["dataset"]["selection"]["levels"][0]
        assert train_split["start"] == val_split["start"] == test_split["start"] == level
    else:
        assert train_split["stop"] <= val_split["start"] < val_split["stop"] <= test_split["start"]
    assert resolved["dataset"]["store_dir"].startswith(str(tmp_path))
    assert resolved["protocol"]["name"] == protocol
    # a protocol sets values inside callbacks; an experiment that drops one must not leave a partial node
    assert all("_target_" in c for c in resolved["callbacks"].values() if c is not None)
