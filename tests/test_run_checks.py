"""A training run refuses bad values before any work, starts clean on overwrite=true, and stops at the
first NaN/inf loss with the step and the loss terms."""

from __future__ import annotations

import math

import pytest
import torch
from tiny_runs import tiny_config

from gendgrl.algos.bc import BC
from gendgrl.callbacks.finite_loss import NonFiniteLossError
from gendgrl.data.synthetic import make_synthetic_store
from gendgrl.train import ConfigError, train


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("seed=-1", r"seed=-1: must be an integer in \[0, "),
        ("final_eval.episodes=0", "final_eval.episodes=0: must be an integer >= 1"),
        ("final_eval.num_envs=0", "final_eval.num_envs=0: must be an integer >= 1"),
        ("env.distribution_mode=medium", "env.distribution_mode='medium': must be one of easy, hard"),
        ("trainer.max_epochs=0", "trainer.max_epochs=0: must be an integer >= 1"),
        ("preemption.signals=[SIGFOO]", "preemption.signals has 'SIGFOO'"),
    ],
)
def test_bad_run_values_fail_before_any_work(tmp_path, override, message):
    with pytest.raises(ConfigError, match=message):
        train(tiny_config(tmp_path, override))
    assert not (tmp_path / "data").exists() and not (tmp_path / "run").exists()


@pytest.mark.parametrize("content", [b"hello", b"PK\x03\x04 truncated zip"])
def test_a_ckpt_path_that_is_not_a_checkpoint_is_named(tmp_path, content):
    bogus = tmp_path / "model.ckpt"
    bogus.write_bytes(content)
    with pytest.raises(ConfigError, match=f"ckpt_path {bogus} is not a"):
        train(tiny_config(tmp_path, f"ckpt_path={bogus}"))


def test_a_store_of_another_game_is_refused_before_training(tmp_path):
    make_synthetic_store(tmp_path, num_episodes=4, game="coinrun")
    # a dataset that only opens its store (a synthetic one would rebuild a store without its recipe)
    cfg = tiny_config(
        tmp_path, "dataset=procgen_expert_1m", f"dataset.store_dir={tmp_path / 'store'}", "env.game=bigfish"
    )
    with pytest.raises(
        ConfigError, match="holds coinrun episodes but env.game=bigfish: pass env.game=coinrun"
    ):
        train(cfg)
    assert not (tmp_path / "run" / "checkpoints").exists()


def test_overwrite_true_composes_and_starts_a_clean_run_folder(tmp_path):
    data = tmp_path / "data"
    train(tiny_config(tmp_path, "trainer.max_epochs=1", data_dir=data))
    run = tmp_path / "run"
    old_events = set((run / "tensorboard").rglob("events.out.tfevents*"))
    assert old_events
    with pytest.raises(ConfigError, match="overwrite=true"):
        train(tiny_config(tmp_path, "trainer.max_epochs=1", data_dir=data))
    train(tiny_config(tmp_path, "trainer.max_epochs=1", "overwrite=true", data_dir=data))  # no "+"
    new_events = set((run / "tensorboard").rglob("events.out.tfevents*"))
    assert new_events and not (new_events & old_events), "the old run's TensorBoard events are gone"
    with pytest.raises(ConfigError, match="pass only one"):
        train(tiny_config(tmp_path, "overwrite=true", "ckpt_path=last", data_dir=data))


def test_a_nan_loss_stops_at_once_with_the_step_and_keeps_the_checkpoints(tmp_path, monkeypatch):
    real = BC.compute_loss

    def nan_from_step_3(self, batch):
        losses = real(self, batch)
        if self.global_step >= 3:
            losses["loss"] = losses["loss"] * float("nan")
        return losses

    monkeypatch.setattr(BC, "compute_loss", nan_from_step_3)
    with pytest.raises(
        NonFiniteLossError, match=r"training loss is nan at batch 3 \(epoch 1, global step 3\)"
    ):
        train(tiny_config(tmp_path, "trainer.max_epochs=5", "dataset.steps_per_epoch=2"))
    run = tmp_path / "run"
    assert not (run / "results.json").exists()
    last = torch.load(run / "checkpoints" / "last.ckpt", weights_only=False)
    assert last["epoch"] == 0 and all(torch.isfinite(w).all() for w in last["state_dict"].values())
    assert math.isfinite(float(sum(w.double().sum() for w in last["state_dict"].values())))
