"""Evaluation that cannot be degenerate: trajectories are counted, one-level runs act by a distribution,
"train" is evaluated on the levels the data covers, and a loss that explodes is named."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from tiny_runs import tiny_config

from gendgrl.callbacks.finite_loss import LossGrowth
from gendgrl.envs import procgen
from gendgrl.evaluation import EvaluationPlanError, evaluation_plan
from gendgrl.runs import ConfigError
from gendgrl.train import train


def test_a_deterministic_policy_on_one_level_is_one_trajectory_and_a_random_one_is_not():
    one_level = procgen.LevelSplit("train", 40, 41)
    always_fire = procgen.FunctionPolicy(lambda obs: np.full(len(obs), 9))
    result = procgen.evaluate(
        always_fire, "starpilot", one_level, episodes=4, num_envs=2, max_episode_steps=30
    )
    record = result.to_dict()
    assert record["distinct_trajectories"] == 1 and record["one_trajectory"] is True
    assert len(set(record["returns"])) == 1  # what the count explains: zero spread by construction

    random = procgen.evaluate(
        procgen.RandomPolicy(0), "starpilot", one_level, episodes=4, num_envs=2, max_episode_steps=30
    )
    assert random.distinct_trajectories == 4 and not random.one_trajectory


def test_a_level_pool_draws_every_episode_from_the_pool():
    split = procgen.LevelSplit("train", 0, 200)
    result = procgen.evaluate(
        procgen.RandomPolicy(0),
        "bigfish",
        split,
        episodes=6,
        num_envs=3,
        max_episode_steps=5,
        level_pool=[3, 17],
    )
    assert set(result.levels.tolist()) <= {3, 17}
    with pytest.raises(ValueError, match="level_pool"):
        procgen.evaluate(procgen.RandomPolicy(0), "bigfish", split, episodes=2, level_pool=[250])


def _cfg(**values):
    base = {
        "eval_action_selection": "auto",
        "final_eval": {"splits": ["train", "test"], "train_levels": "data"},
        "env": {"splits": {"train": {"name": "train", "start": 0, "stop": 200}}},
    }
    return OmegaConf.merge(base, values)


def test_auto_samples_on_one_level_data_and_keeps_each_algorithms_rule_elsewhere():
    one = evaluation_plan(_cfg(), "greedy", [40, 40, 40])
    assert one["action_selection"] == "sample" and "one level (40)" in one["action_selection_reason"]
    assert one["train_levels"] == {"source": "data", "count": 1, "levels": [40]}
    many = evaluation_plan(_cfg(), "greedy", [1, 5, 9])
    assert many["action_selection"] == "greedy" and many["train_levels"]["levels"] == [1, 5, 9]
    official = evaluation_plan(_cfg(eval_action_selection="algorithm"), "greedy", [40])
    assert official["action_selection"] == "greedy"  # protocol=paper: degenerate, and flagged as such
    assert evaluation_plan(_cfg(eval_action_selection="epsilon_greedy"), "sample", [1, 2])[
        "action_selection"
    ] == ("epsilon_greedy")
    whole = evaluation_plan(_cfg(final_eval={"train_levels": "split"}), "greedy", [1, 2])
    assert whole["train_levels"] == {"source": "split", "count": 200, "levels": None}


def test_bad_evaluation_settings_are_named():
    with pytest.raises(EvaluationPlanError, match="eval_action_selection='gredy'; valid: auto, algorithm"):
        evaluation_plan(_cfg(eval_action_selection="gredy"), "greedy", [1])
    with pytest.raises(EvaluationPlanError, match="final_eval.train_levels='seen'"):
        evaluation_plan(_cfg(final_eval={"train_levels": "seen"}), "greedy", [1])
    with pytest.raises(EvaluationPlanError, match=r"covers no level of env.splits.train \[0, 200\)"):
        evaluation_plan(_cfg(), "greedy", [300, 301])


def test_a_run_evaluates_train_on_its_datas_levels_and_records_the_plan(tmp_path):
    results = train(tiny_config(tmp_path, "final_eval.episodes=6", "final_eval.splits=[train,test]"))
    covered = {int(level) for level in results["dataset"]["per_level"]}
    assert set(results["splits"]["train"]["levels"]) <= covered and len(covered) < 200
    assert results["evaluation"]["train_levels"]["levels"] == sorted(covered)
    assert results["splits"]["train"]["levels_from"] == "data"
    assert (
        results["splits"]["test"]["levels_from"] == "split"
        and min(results["splits"]["test"]["levels"]) >= 250
    )
    for split in results["splits"].values():
        assert split["distinct_trajectories"] == len(set(split["trajectories"])) <= split["episodes"]
    assert set(results["loss_growth"]) == {"factor", "window", "terms", "diverged"}
    assert json.loads((tmp_path / "run" / "results.json").read_text())["evaluation"] == results["evaluation"]


def test_cql_on_one_level_samples_on_every_split(tmp_path):
    results = train(
        tiny_config(
            tmp_path,
            "algo=cql",
            "dataset.synthetic.levels={start:7,stop:8}",
            "env.splits.train={start:7,stop:8}",
        )
    )
    assert results["evaluation"]["action_selection"] == "sample"
    assert {s["action_selection"] for s in results["splits"].values()} == {"sample"}


def test_a_second_rule_evaluates_the_same_checkpoint_on_the_same_levels(tmp_path):
    results = train(
        tiny_config(
            tmp_path,
            "algo=cql",
            "final_eval.episodes=6",
            "final_eval.splits=[train,test]",
            "final_eval.also_action_selection=sample",
        )
    )
    first, also = results["splits"], results["also_evaluated"]
    assert results["evaluation"]["action_selection"] == "greedy" and also["action_selection"] == "sample"
    assert not also["same_as_first"] and set(also["splits"]) == set(first) == {"train", "test"}
    for name, split in also["splits"].items():
        assert split["action_selection"] == "sample" and split["levels"] == first[name]["levels"]
    assert also["generalization_gap"]["return"] == pytest.approx(
        also["splits"]["train"]["mean"] - also["splits"]["test"]["mean"]
    )


def test_a_second_rule_that_is_the_runs_own_is_not_played_twice(tmp_path):
    results = train(tiny_config(tmp_path, "final_eval.episodes=4", "final_eval.also_action_selection=sample"))
    assert results["also_evaluated"] == {"action_selection": "sample", "same_as_first": True}


def test_the_modules_own_rule_is_restored_when_the_second_evaluation_fails(monkeypatch):
    from types import SimpleNamespace

    from gendgrl import train as train_module

    seen = []

    def interrupted(module, *args, **kwargs):
        seen.append(module.action_selection)
        raise KeyboardInterrupt  # e.g. a stop signal during the second evaluation

    monkeypatch.setattr(train_module, "evaluate_splits", interrupted)
    cfg = OmegaConf.create(
        {"final_eval": {"also_action_selection": "sample", "splits": ["test"], "episodes": 2}}
    )
    module = SimpleNamespace(action_selection="greedy")
    with pytest.raises(KeyboardInterrupt):
        train_module._also_evaluated(cfg, module, {"action_selection": "greedy"}, None)
    assert seen == ["sample"] and module.action_selection == "greedy"


def test_data_that_misses_the_train_split_is_refused_before_training(tmp_path):
    cfg = tiny_config(
        tmp_path, "dataset.synthetic.levels={start:7,stop:8}", "env.splits.train={start:0,stop:5}"
    )
    with pytest.raises(ConfigError, match="covers no level of env.splits.train"):
        train(cfg)
    assert not (tmp_path / "run" / "checkpoints").exists()


class _Trainer:
    def __init__(self):
        self.callback_metrics: dict = {}
        self.global_step = 0


def _feed(callback: LossGrowth, trainer: _Trainer, values: list[float], key: str = "train/td_loss"):
    for v in values:
        trainer.callback_metrics = {key: torch.tensor(v), "train/loss_epoch": torch.tensor(1e9)}
        callback.on_train_batch_end(trainer, None, None, None, 0)
        trainer.global_step += 1


def test_loss_growth_names_a_term_that_grows_by_orders_of_magnitude(caplog):
    growing, trainer = LossGrowth(factor=100, window=5), _Trainer()
    _feed(growing, trainer, [1.0] * 5 + [10.0] * 5 + [500.0] * 5)
    record = growing.record()
    assert record["diverged"] == ["train/td_loss"] and record["terms"]["train/td_loss"]["ratio"] == 500
    assert "train/td_loss grew 500x" in caplog.text
    assert "train/loss" not in record["terms"]  # the epoch aggregate is not a step value

    steady = LossGrowth(factor=100, window=5)
    _feed(steady, _Trainer(), [1.0] * 5 + [30.0] * 10)  # 30x: large, but not two orders of magnitude
    assert steady.record()["diverged"] == []

    tiny_start = LossGrowth(factor=100, window=5, floor=1e-2)
    _feed(tiny_start, _Trainer(), [1e-5] * 5 + [0.5] * 5)  # from ~0 to an ordinary size: not a divergence
    assert tiny_start.record()["diverged"] == []
