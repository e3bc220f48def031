"""PPO: the shipped behaviour policy beats random, the update learns, a run folder has what collection needs.

Real PPO learning takes minutes of CPU even on starpilot (the shipped checkpoint's ~40k steps are several
minutes on 2 cores), so "PPO improves return" is checked on the shipped checkpoint, which was trained with
`python -m gendgrl.online.ppo` (see src/gendgrl/assets/README.md), plus a short update sanity check.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from gendgrl.envs import procgen
from gendgrl.online import ppo
from gendgrl.quickstart import shipped_checkpoint

CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")


# jumper's 0-or-10 rewards and 1.5x-random policy need more episodes than starpilot's dense ones
@pytest.mark.parametrize("game, episodes", [("starpilot", 24), ("coinrun", 24), ("jumper", 96)])
def test_shipped_checkpoint_beats_a_random_policy_on_the_same_levels(game, episodes):
    policy = ppo.load_policy(shipped_checkpoint(game), precision="fp32", seed=0)
    assert policy.meta["game"] == game
    assert policy.meta["arch"]["name"] == ppo.ARCH_NAME and policy.meta["score"] is not None
    levels = procgen.LevelSplit("train", 0, 200)
    trained = procgen.evaluate(policy, game, levels, episodes=episodes, num_envs=24, seed=3)
    random = procgen.evaluate(procgen.RandomPolicy(0), game, levels, episodes=episodes, num_envs=24, seed=3)
    assert list(trained.levels) == list(random.levels)
    assert trained.mean > random.mean + 1.0, (trained.mean, random.mean)


def test_ppo_update_moves_the_policy_towards_advantaged_actions():
    torch.manual_seed(0)
    model = ppo.ActorCritic(channels=(4, 8, 8), hidden=16)
    hp = ppo.PPOHyperparameters(num_envs=8, num_steps=8, num_minibatches=2, update_epochs=3, ent_coef=0.0)
    n = hp.batch_size
    obs = torch.randint(0, 255, (n, 64, 64, 3), dtype=torch.uint8)
    actions = torch.randint(0, 15, (n,))
    optimizer = torch.optim.Adam(model.parameters(), lr=hp.lr, eps=hp.adam_eps)
    rng = np.random.default_rng(0)
    history = []
    for _ in range(4):  # PPO iterations on the same data: action 3 always has the advantage
        with torch.no_grad():
            logits, values = model(obs)
        history.append((torch.softmax(logits, -1)[:, 3].mean(), (values - 2.0).abs().mean()))
        batch = {
            "obs": obs,
            "actions": actions,
            "logprobs": torch.distributions.Categorical(logits=logits).log_prob(actions),
            "values": values,
            "advantages": torch.where(actions == 3, 1.0, -0.1),
            "returns": torch.full((n,), 2.0),
        }
        stats = ppo.ppo_update(model, optimizer, batch, hp, "fp32", rng)
        assert 0 <= stats["clipfrac"] <= 1 and np.isfinite(stats["approx_kl"])
    (p_first, v_first), (p_last, v_last) = history[0], history[-1]
    assert all(later[0] > earlier[0] for earlier, later in zip(history, history[1:]))
    assert p_last > 1.02 * p_first
    assert v_last < v_first


def test_gae_bootstraps_and_stops_at_episode_ends():
    rewards = torch.tensor([[1.0], [0.0], [2.0]])
    values = torch.tensor([[0.5], [0.5], [0.5]])
    terminated = torch.tensor([[0.0], [1.0], [0.0]])
    next_value = torch.tensor([1.0])
    adv, ret = ppo.compute_gae(rewards, values, terminated, next_value, gamma=0.9, lam=1.0)
    # t=2: 2 + 0.9*1 - 0.5; t=1 ends an episode: 0 - 0.5; t=0: 1 + 0.9*0.5 - 0.5 + 0.9*(-0.5)
    assert torch.allclose(adv[:, 0], torch.tensor([0.5, -0.5, 2.4]))
    assert torch.allclose(ret, adv + values)


def test_return_normalizer_scales_rewards_by_the_return_std():
    norm = ppo.ReturnNormalizer(num_envs=4, gamma=0.99)
    rng = np.random.default_rng(0)
    scaled = [norm(rng.normal(5.0, 1.0, 4), np.zeros(4, bool)) for _ in range(500)]
    assert 0.005 < np.mean(scaled) < 0.2  # rewards of 5 over returns of ~500 in scale


def _tiny_cfg(tmp_path: Path, *overrides: str):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(
            config_name="ppo",
            overrides=[
                "env.game=starpilot",
                f"paths.output_dir={tmp_path / 'run'}",
                "ppo.total_env_steps=128",
                "ppo.num_envs=4",
                "ppo.num_steps=16",
                "ppo.num_minibatches=2",
                "ppo.update_epochs=1",
                "model.channels=[4,8,8]",
                "model.hidden=16",
                "checkpoint.every_updates=1",
                "checkpoint.score_episodes=2",
                "checkpoint.score_num_envs=2",
                "final_eval.episodes=2",
                "final_eval.num_envs=2",
                "env.max_episode_steps=30",
                "precision=fp32",
                *overrides,
            ],
        )


def test_ppo_run_writes_scored_checkpoints_tensorboard_and_results(tmp_path):
    cfg = _tiny_cfg(tmp_path)
    results = ppo.train_ppo(cfg)
    run = tmp_path / "run"
    on_disk = json.loads((run / "results.json").read_text())
    assert on_disk["algo"] == "ppo" and on_disk["dataset"] is None and on_disk["env"]["game"] == "starpilot"
    for key in ("schema_version", "package_version", "seed", "normalization", "splits", "generalization_gap"):
        assert key in on_disk
    assert set(on_disk["splits"]) == {"train", "test"}
    for split in on_disk["splits"].values():
        assert len(split["returns"]) == len(split["lengths"]) == len(split["levels"]) == 2
        assert {"mean", "std", "normalized_mean"} <= set(split)
    assert all(lv < 200 for lv in on_disk["splits"]["train"]["levels"])
    assert all(lv >= 250 for lv in on_disk["splits"]["test"]["levels"])
    gap = on_disk["generalization_gap"]["return"]
    assert gap == pytest.approx(on_disk["splits"]["train"]["mean"] - on_disk["splits"]["test"]["mean"])
    assert results["online"]["env_steps"] == 128
    index = ppo.read_index(run)
    assert [e["update"] for e in index] == [1, 2] and index[-1]["final"] and index[-1]["file"] == "final.pt"
    assert all(np.isfinite(e["score"]) for e in index)
    policy = ppo.load_policy(run / "final.pt", game="starpilot")
    assert policy.meta["train_levels"] == {"name": "train", "start": 0, "stop": 200, "any_level": False}
    assert list((run / "tensorboard").glob("events.out.tfevents*"))
    assert not (run / "last.pt").exists()
    with pytest.raises(ValueError, match="finished PPO run"):
        ppo.train_ppo(cfg)


def test_bad_checkpoints_are_refused(tmp_path):
    with pytest.raises(ppo.CheckpointError, match="does not exist"):
        ppo.load_policy(tmp_path / "missing.pt")
    model = ppo.ActorCritic(channels=(4, 8, 8), hidden=16)
    path = tmp_path / "m.pt"
    ppo.save_checkpoint(path, ppo.checkpoint_payload(model, "miner", "easy"))
    with pytest.raises(ppo.CheckpointError, match="policy for 'miner', not 'ninja'"):
        ppo.load_policy(path, game="ninja")
    with pytest.raises(ppo.CheckpointError, match="hidden=16, expected 256"):
        ppo.load_checkpoint(path, arch={"hidden": 256})
    payload = torch.load(path, weights_only=False)
    payload["arch"]["name"] = "nature_cnn"
    torch.save(payload, path)
    with pytest.raises(ppo.CheckpointError, match="architecture 'nature_cnn'"):
        ppo.load_policy(path)
