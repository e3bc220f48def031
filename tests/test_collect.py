"""Collection recipes: the paper's file naming and keys, requested levels only, the mixed recipe, refusals."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from gendgrl.collect import collect, diversity_split_overrides, manifest_path
from gendgrl.data import store as store_lib
from gendgrl.data.episodes import parse_episode_name
from gendgrl.online import ppo
from gendgrl.quickstart import shipped_checkpoint

CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")
GAME = "starpilot"  # short episodes (~75 steps for a random policy): cheap to collect


def _policy_checkpoint(path: Path, game: str, favourite: int | None, score: float, update: int) -> Path:
    """A tiny actor-critic that always plays `favourite` (None: uniform random), saved as a PPO checkpoint."""
    model = ppo.ActorCritic(channels=(4, 8, 8), hidden=16)
    with torch.no_grad():
        model.actor.weight.zero_()
        model.actor.bias.zero_()
        if favourite is not None:
            model.actor.bias[favourite] = 20.0
    payload = ppo.checkpoint_payload(model, game, "easy", update=update, env_steps=update * 100, score=score)
    ppo.save_checkpoint(path, payload)
    return path


@pytest.fixture(scope="module")
def ppo_run(tmp_path_factory) -> Path:
    """A PPO run folder: final.pt = the shipped starpilot policy (the expert), and two scored checkpoints of
    which update_20 (a uniform policy) scores closest to 50% of the final's."""
    run = tmp_path_factory.mktemp("ppo_run")
    (run / "checkpoints").mkdir()
    final = ppo.load_checkpoint(shipped_checkpoint("starpilot"), game=GAME)
    shutil.copy(shipped_checkpoint("starpilot"), run / "final.pt")
    half = 0.5 * final["score"]
    _policy_checkpoint(run / "checkpoints" / "update_00010.pt", GAME, 9, score=0.1, update=10)
    _policy_checkpoint(run / "checkpoints" / "update_00020.pt", GAME, None, score=half + 0.2, update=20)
    index = [
        {
            "file": "checkpoints/update_00010.pt",
            "update": 10,
            "env_steps": 1000,
            "score": 0.1,
            "final": False,
        },
        {
            "file": "checkpoints/update_00020.pt",
            "update": 20,
            "env_steps": 2000,
            "score": half + 0.2,
            "final": False,
        },
        {"file": "final.pt", "update": 30, "env_steps": 3000, "score": final["score"], "final": True},
    ]
    (run / "checkpoints" / "index.json").write_text(json.dumps(index))
    return run


def _cfg(tmp_path: Path, *overrides: str):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(
            config_name="collect",
            overrides=[
                f"env.game={GAME}",
                f"paths.data_dir={tmp_path / 'data'}",
                f"paths.output_dir={tmp_path / 'run'}",
                "num_envs=8",
                "progress=false",
                "precision=fp32",
                *overrides,
            ],
        )


def test_expert_episodes_have_paper_naming_keys_and_requested_levels(tmp_path, ppo_run):
    checkpoint = ppo_run / "checkpoints" / "update_00020.pt"  # uniform random actions
    cfg = _cfg(
        tmp_path,
        "recipe=expert",
        f"checkpoint={checkpoint}",
        "recipe.num_transitions=300",
        "recipe.levels.start=40",
        "recipe.levels.stop=45",
        "format=npz",
    )
    manifest = collect(cfg)
    folder = Path(cfg.out_dir)
    assert folder == tmp_path / "data" / "procgen" / "1M_E" / GAME  # where conf/dataset/* looks
    files = sorted(folder.iterdir())
    assert manifest["transitions"] >= 300 and len(files) == manifest["episodes"]
    indices = []
    for path in files:
        name = parse_episode_name(path.name)  # <timestamp>_<index>_<length>_<level>_<return>.npz
        assert path.suffix == ".npz" and 40 <= name.level < 45
        with np.load(path) as f:
            assert set(f.files) == {"observations", "actions", "rewards", "dones"}
            assert f["observations"].shape == (name.length + 1, 64, 64, 3)
            assert f["actions"].shape == (name.length, 1) and f["dones"][-1] == 1 and f["dones"].sum() == 1
            assert abs(float(f["rewards"].sum()) - name.ret) < 0.01
            assert f["actions"].min() >= 0 and f["actions"].max() < 15
        indices.append(name.index)
    assert sorted(indices) == list(range(len(files)))
    store = store_lib.EpisodeStore.open(cfg.store_dir)  # the store was built too
    assert store.num_transitions == manifest["transitions"] and store.game == GAME
    assert json.loads(manifest_path(folder).read_text())["sources"][0]["path"] == str(checkpoint)


def test_mixed_recipe_mean_return_lies_between_its_sources(tmp_path, ppo_run):
    # a fixed number of episodes per level, so stopping at N transitions cannot favour short episodes
    common = [
        f"ppo_run={ppo_run}",
        "recipe.num_transitions=null",
        "recipe.levels.stop=4",
        "build_store=false",
    ]
    mixed = collect(_cfg(tmp_path, "recipe=mixed", *common, "recipe.episodes_per_level=2"))
    expert_source, sub_source = mixed["sources"]
    assert expert_source["path"].endswith("final.pt")
    assert sub_source["path"].endswith("update_00020.pt")  # the score closest to 50% of the final's
    assert expert_source["episodes"] == sub_source["episodes"] == 4  # half each
    single = [*common, "recipe.episodes_per_level=1", "recipe.sources=[{checkpoint: final, fraction: 1}]"]
    expert = collect(_cfg(tmp_path, "recipe=mixed", *single, f"out_dir={tmp_path / 'expert'}"))
    suboptimal = collect(
        _cfg(
            tmp_path,
            "recipe=mixed",
            *single,
            f"checkpoint={sub_source['path']}",
            f"out_dir={tmp_path / 'sub'}",
        )
    )
    assert suboptimal["mean_return"] < mixed["mean_return"] < expert["mean_return"]


def test_episodes_per_level_gives_exactly_k_per_level(tmp_path, ppo_run):
    cfg = _cfg(
        tmp_path,
        "recipe=episodes_per_level",
        "recipe.num_levels=2",
        "recipe.episodes_per_level=2",
        f"checkpoint={ppo_run / 'checkpoints' / 'update_00020.pt'}",
        "build_store=false",
    )
    collect(cfg)
    levels = sorted(parse_episode_name(p).level for p in Path(cfg.out_dir).iterdir())
    assert levels == [0, 0, 1, 1]


def test_checkpoint_from_another_game_or_architecture_is_refused(tmp_path, ppo_run):
    other_game = _policy_checkpoint(tmp_path / "coinrun.pt", "coinrun", None, 1.0, 1)
    with pytest.raises(ppo.CheckpointError, match="'coinrun', not 'starpilot'"):
        collect(_cfg(tmp_path, f"checkpoint={other_game}"))
    lightning = tmp_path / "bc.ckpt"
    torch.save({"state_dict": {}, "epoch": 3}, lightning)
    with pytest.raises(ppo.CheckpointError, match="not a gendgrl PPO checkpoint"):
        collect(_cfg(tmp_path, f"checkpoint={lightning}"))
    with pytest.raises(ValueError, match="ppo_run"):  # mixed needs scored checkpoints
        collect(_cfg(tmp_path, "recipe=mixed", f"checkpoint={ppo_run / 'final.pt'}"))
    assert not (tmp_path / "data").exists()  # refused before anything was written


def test_recipes_compose():
    for recipe in (
        "expert",
        "mixed",
        "expert_10m",
        "training_log",
        "level_1_expert",
        "level_1_mixed",
        "level_40_expert",
        "level_40_mixed",
        "diversity",
        "episodes_per_level",
    ):
        with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
            cfg = compose(config_name="collect", overrides=[f"recipe={recipe}"])
        assert cfg.recipe.category and cfg.recipe.sources
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="collect", overrides=["recipe=diversity", "recipe.num_train_levels=800"])
    assert cfg.recipe.levels.stop == 800 and cfg.recipe.category == "1M_E_levels800"
    assert diversity_split_overrides(800) == [
        "env.splits.train.stop=800",
        "env.splits.val.start=800",
        "env.splits.val.stop=850",
        "env.splits.test.start=850",
    ]


def test_an_interrupted_collection_leaves_the_old_folder_not_a_part(tmp_path, ppo_run, monkeypatch):
    """Issue 32 (lost): episodes written straight into out_dir by a killed collection read as the whole
    dataset on first use. They are collected in a side folder and renamed into place when complete."""
    import gendgrl.collect as collect_mod

    common = ("recipe=episodes_per_level", "recipe.num_levels=2", "recipe.episodes_per_level=1",
              f"checkpoint={ppo_run / 'checkpoints' / 'update_00020.pt'}", "build_store=false",
              f"out_dir={tmp_path / 'episodes' / GAME}")  # fmt: skip
    cfg = _cfg(tmp_path, *common)
    collect(cfg)
    before = sorted(p.name for p in Path(cfg.out_dir).iterdir())
    real = collect_mod.collect_episodes

    def collect_then_die(*args, **kwargs):
        real(*args, **kwargs)  # the episodes are on disk, then the process is stopped
        raise KeyboardInterrupt

    monkeypatch.setattr(collect_mod, "collect_episodes", collect_then_die)
    with pytest.raises(KeyboardInterrupt):
        collect(_cfg(tmp_path, *common, "recipe.episodes_per_level=2", "overwrite=true"))
    assert sorted(p.name for p in Path(cfg.out_dir).iterdir()) == before
    monkeypatch.setattr(collect_mod, "collect_episodes", real)
    collect(_cfg(tmp_path, *common, "recipe.episodes_per_level=2", "overwrite=true"))  # cleans the part up
    assert len(list(Path(cfg.out_dir).iterdir())) == 4
    assert sorted(p.name for p in Path(cfg.out_dir).parent.iterdir() if p.name.startswith(".")) == []
