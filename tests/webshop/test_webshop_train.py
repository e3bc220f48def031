"""WebShop learning end to end through train.py: BC, BCQ, CQL on a tiny text model; BC beats random clicks."""

import json
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from tiny_runs import CONF_DIR

from gendgrl.envs.webshop import write_catalogue
from gendgrl.train import ConfigError, train, validate


@pytest.fixture(scope="module")
def catalogue_1k(tmp_path_factory):
    # 1,000 products: about 500 goals, so about 60 held-out (test + validation) goals to compare policies on
    return write_catalogue(tmp_path_factory.mktemp("webshop") / "catalogue", num_products=1000, seed=0)


def webshop_config(tmp_path, catalogue, *overrides, algo="bc"):
    tiny = ["algo.webshop_module.encoder=tiny"] if algo in ("bc", "bcq", "cql") else []
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="train", overrides=[
            "env=webshop", "dataset=webshop_expert", f"algo={algo}",
            f"env.catalogue={catalogue}", f"env.cache_dir={tmp_path / 'search'}", "env.tag=test",
            "env.tagger=heuristic", *tiny, "trainer.accumulate_grad_batches=1",
            f"paths.data_dir={tmp_path / 'data'}", f"paths.output_dir={tmp_path / algo}", "threads=1",
            "~callbacks.progress_bar", "~callbacks.learning_rate_monitor", "logger=none",
            "trainer.enable_progress_bar=false", *overrides,
        ])  # fmt: skip


@pytest.mark.parametrize("algo", ["bcq", "cql"])
def test_q_learning_algorithms_train_and_report(tmp_path, catalogue_1k, algo):
    cfg = webshop_config(
        tmp_path, catalogue_1k, "dataset.generate.episodes=12", "trainer.max_epochs=1",
        "dataset.steps_per_epoch=3",
        "algo.batch_size=2", "env.val_goals=2", "env.eval_goals=2", "env.step_limit=8", algo=algo,
    )  # fmt: skip
    results = train(cfg)
    on_disk = json.loads((tmp_path / algo / "results.json").read_text())
    assert on_disk["splits"].keys() == {"train", "test"} and on_disk["env"]["game"] == "webshop"
    for split in on_disk["splits"].values():
        assert {"score", "success_rate", "mean", "normalized_mean"} <= split.keys()
        assert len(split["returns"]) == 2 and 0.0 <= split["success_rate"] <= 100.0
    assert results["dataset"]["num_episodes"] == 12
    assert (tmp_path / algo / "checkpoints" / "last.ckpt").is_file()


def test_results_record_what_was_trained_on_per_split_as_info_reports_it(tmp_path, catalogue_1k, capsys):
    from gendgrl.data.cli import main as dataset_cli

    cfg = webshop_config(tmp_path, catalogue_1k, "dataset.generate.episodes=6", "trainer.max_epochs=1",
                         "dataset.steps_per_epoch=2", "env.val_goals=1", "env.eval_goals=1",
                         "env.step_limit=4", "final_eval.splits=[test]")  # fmt: skip
    used = train(cfg)["dataset"]
    capsys.readouterr()
    assert dataset_cli(["info", used["store_dir"], "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert used["train_split"] == "train" and used["episodes_per_split"]["train"] == 6
    for per_split in ("episodes_per_split", "transitions_per_split"):
        assert used[per_split]["train"] == info[per_split]["train"], per_split
    assert used["transitions_per_split"]["train"] == used["num_transitions"]


def test_protocol_paper_trains_and_rolls_out_as_the_original_scripts(tmp_path, catalogue_1k):
    for algo in ("bc", "bcq", "cql"):
        paper = webshop_config(tmp_path, catalogue_1k, "protocol=paper", algo=algo).algo.webshop_module
        assert paper.step_schedule == "original" and paper.rollout_action_tokens == 512, algo
        default = webshop_config(tmp_path, catalogue_1k, algo=algo).algo.webshop_module
        assert default.step_schedule == "lightning" and default.rollout_action_tokens == 128, algo


def test_sequence_models_are_refused_on_webshop(tmp_path, catalogue_1k):
    for algo, reason in (("dt", "512 tokens"), ("bct", "512 tokens"), ("iql", "fixed action space")):
        with pytest.raises(ConfigError, match=f"algorithm '{algo}' does not support env 'webshop'") as err:
            validate(webshop_config(tmp_path, catalogue_1k, algo=algo))
        assert reason in str(err.value)


@pytest.mark.slow  # ~40 s of CPU: 150 expert episodes, 5 epochs of a 1-layer BERT, 2 x ~60 eval episodes
def test_bc_on_expert_data_beats_random_clicks_on_held_out_goals(tmp_path, catalogue_1k):
    from gendgrl.envs.webshop.factory import eval_env, make_shop, query_fn
    from gendgrl.envs.webshop.rollout import RandomClickPolicy, evaluate

    torch.manual_seed(0)
    cfg = webshop_config(
        tmp_path, catalogue_1k, "dataset.generate.episodes=150", "dataset.generate.noise=none",
        "trainer.max_epochs=5", "algo.batch_size=16", "algo.webshop_module.lr=3e-3",
        "algo.webshop_module.action_selection=greedy", "algo.webshop_module.lr_schedule=constant",
        "env.val_goals=8", "final_eval.splits=[val,test]",
    )  # fmt: skip
    results = train(cfg)
    env_cfg = {k: v for k, v in dict(cfg.env).items() if k != "tag"}
    shop = make_shop(env_cfg)
    held_out = {name: results["splits"][name]["goal_indices"] for name in ("val", "test")}
    goals = held_out["val"] + held_out["test"]
    splits = shop.goals.splits()
    assert goals == list(splits["validation"].indices()) + list(
        splits["test"].indices()
    )  # every held-out goal
    random_click = evaluate(RandomClickPolicy(0), eval_env(shop, env_cfg), goals, query_fn(env_cfg, shop))
    bc = sum(results["splits"][n]["score"] * len(held_out[n]) for n in held_out) / len(goals)
    print(f"BC {bc:.1f} vs random click {random_click['score']:.1f} on {len(goals)} held-out goals")
    # measured on the calibrated shop: BC 42.6 vs random 31.4; a margin of 6 leaves room for another CPU's
    # float rounding flipping a few greedy choices
    assert bc > random_click["score"] + 6, (bc, random_click["score"])

    # the IL-policy datasets: this BC policy rolled out with softmax sampling on training goals
    from gendgrl.data.webshop_episodes import read_episodes
    from gendgrl.online.webshop_collect import run_recipe

    best = tmp_path / "bc" / results["checkpoint"]["path"]
    record = run_recipe(
        {"kind": "il", "episodes": 6, "checkpoint": str(best)}, env_cfg, tmp_path / "il.jsonl"
    )
    episodes = read_episodes(tmp_path / "il.jsonl")
    assert len(episodes) == 6 and all(e.rewards is not None for e in episodes)
    assert record["score"] == pytest.approx(sum(e.total_reward for e in episodes) / 6 * 10)


def test_env_and_dataset_must_match(tmp_path, catalogue_1k):
    from tiny_runs import tiny_config

    with pytest.raises(ConfigError, match="'webshop_expert' is a WebShop dataset but env is 'procgen'"):
        validate(tiny_config(tmp_path, "dataset=webshop_expert"))
    with pytest.raises(ConfigError, match="'synthetic' is not a WebShop dataset but env is 'webshop'"):
        validate(webshop_config(tmp_path, catalogue_1k, "dataset=synthetic"))


@pytest.mark.parametrize("layers", ["0", "-2", "true", "two"])
def test_a_bad_encoder_layer_count_is_refused_before_any_work(tmp_path, catalogue_1k, layers):
    cfg = webshop_config(tmp_path, catalogue_1k, f"algo.webshop_module.encoder_layers={layers}")
    with pytest.raises(ConfigError, match=r"encoder_layers=.*: must be an integer >= 1 .* or null"):
        train(cfg)
    assert not (tmp_path / "bc").exists() and not (tmp_path / "data").exists()


def test_the_webshop_mini_experiment_composes_its_scaled_settings(tmp_path):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="train", overrides=["experiment=webshop_mini", "algo=cql"])
    assert cfg.dataset.name == "webshop_mini_reader" and cfg.dataset.generate.episodes == 80
    assert cfg.dataset.generate.kind == "reader" and cfg.dataset.generate.noise == "human"
    assert cfg.algo.webshop_module.encoder_layers == 2 and cfg.algo.webshop_module.encoder == "minilm"
    assert (cfg.algo.batch_size, cfg.trainer.accumulate_grad_batches, cfg.algo.epochs) == (8, 1, 4)
    assert cfg.algo.webshop_module.alpha == 7.0  # the rest is the paper's table
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        old = compose(
            config_name="train", overrides=["experiment=webshop_mini", "dataset=webshop_mini_expert"]
        )
    # the committed docs/results/webshop_mini/ data: the expert's, under its old name (its cached file)
    assert old.dataset.name == "webshop_mini" and old.dataset.generate.kind == "expert"


def test_more_encoder_layers_than_the_encoder_has_is_refused_before_any_work(tmp_path, catalogue_1k):
    cfg = webshop_config(tmp_path, catalogue_1k, "algo.webshop_module.encoder_layers=2")  # tiny has 1
    with pytest.raises(ConfigError, match=r"encoder_layers=2: encoder 'tiny' has 1 layer; choose 1 to 1"):
        train(cfg)
    assert not (tmp_path / "bc").exists() and not (tmp_path / "data").exists()


def test_bc_logs_choice_accuracy_per_step_kind_on_training_and_held_out_demonstrations(
    tmp_path, catalogue_1k
):
    import lightning as L
    from hydra.utils import instantiate

    from gendgrl.algos.webshop import WebShopBC

    cfg = webshop_config(tmp_path, catalogue_1k, "dataset=webshop_reader", "dataset.generate.episodes=6",
                         "dataset.generate.validation_episodes=3", "algo.batch_size=4")  # fmt: skip
    data = instantiate(cfg.dataset, _convert_="all")
    data.setup()
    splits = data.splits()
    record = json.loads(Path(str(data.source.raw_file) + ".recipe.json").read_text())
    assert record["validation"]["episodes"] == 3 and record["episodes"] == 6 and "labels" in record
    held = [g for g in data.store.goal_indices if g in splits["validation"]]
    assert len(held) == 3 and len(data.keep) == 6  # the held-out episodes are never trained on
    assert data.validation_transitions and len(data.transitions) > len(data.validation_transitions) > 0

    module = WebShopBC(encoder="tiny", lr=1e-3)
    trainer = L.Trainer(max_epochs=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu")  # fmt: skip
    trainer.fit(module, datamodule=data)
    logged = {k: float(v) for k, v in trainer.callback_metrics.items()}
    for prefix in ("train", "val"):
        assert 0.0 <= logged[f"{prefix}/accuracy_product"] <= 1.0 and logged[f"{prefix}/steps_product"] >= 3
        assert logged[f"{prefix}/steps_buy"] >= 3
    assert logged["val/steps_product"] + logged["val/steps_buy"] <= len(data.validation_transitions)
    assert 0.0 <= logged["val/accuracy"] <= 1.0


def test_a_webshop_run_writes_its_learning_curve_with_held_out_accuracy_per_step_kind(tmp_path, catalogue_1k):
    cfg = webshop_config(tmp_path, catalogue_1k, "dataset=webshop_reader", "dataset.generate.episodes=6",
                         "dataset.generate.validation_episodes=3", "algo.batch_size=4",
                         "trainer.max_epochs=2", "dataset.steps_per_epoch=2", "env.val_goals=3",
                         "env.eval_goals=1", "env.step_limit=6", "final_eval.splits=[test]",
                         "callbacks.early_stopping=null")  # fmt: skip
    results = train(cfg)
    curve = json.loads((tmp_path / "bc" / "curve.json").read_text())
    points = curve["points"]
    assert [p["epoch"] for p in points] == [0, 1] and [p["updates"] for p in points] == [2, 4]
    for point in points:
        assert len(point["returns"]) == 3 == len(point["goal_indices"])  # one episode per validation goal
        assert point["return"] == pytest.approx(sum(point["returns"]) / 3)
        held_out = point["held_out_accuracy"]
        assert held_out["steps_product"] >= 3 and 0.0 <= held_out["accuracy_product"] <= 1.0
    # the chosen checkpoint's validation score is the curve's best point
    assert results["checkpoint"]["val_return"] == pytest.approx(max(p["return"] for p in points))


def test_the_curve_reading_held_out_accuracy_first_leaves_the_training_counts_alone(tmp_path, catalogue_1k):
    import lightning as L
    from hydra.utils import instantiate

    from gendgrl.algos.webshop import WebShopBC

    cfg = webshop_config(tmp_path, catalogue_1k, "dataset=webshop_reader", "dataset.generate.episodes=6",
                         "dataset.generate.validation_episodes=3", "algo.batch_size=4")  # fmt: skip
    logged = []
    for read_first in (False, True):
        data = instantiate(cfg.dataset, _convert_="all")
        data.setup()

        class ReadsHeldOutFirst(L.Callback):  # as the WebShop evaluation's curve does, before the module
            def __init__(self, active):
                self.active = active

            def on_train_epoch_end(self, trainer, pl_module):
                if self.active:
                    pl_module.held_out_accuracies()

        torch.manual_seed(0)
        module = WebShopBC(encoder="tiny", lr=1e-3)
        trainer = L.Trainer(max_epochs=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                            enable_model_summary=False, accelerator="cpu", deterministic=True,
                            callbacks=[ReadsHeldOutFirst(read_first)])  # fmt: skip
        trainer.fit(module, datamodule=data)
        logged.append(
            {k: float(v) for k, v in trainer.callback_metrics.items() if "accuracy" in k or "steps" in k}
        )
    assert logged[0] == logged[1] and logged[0]["train/steps_product"] > 0


@pytest.mark.parametrize("algo", ["bc", "bcq", "cql"])
def test_the_webshop_cpu_study_composes_its_stated_settings(algo):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(config_name="train", overrides=["experiment=webshop_cpu", f"algo={algo}"])
    validate(cfg)  # every value checked, no key unknown to the algorithm
    module = cfg.algo.webshop_module
    assert cfg.algo.batch_size == 8 and cfg.algo.epochs * cfg.dataset.steps_per_epoch == 600
    assert module.encoder_layers == 2 and cfg.trainer.accumulate_grad_batches == 1 and cfg.env.val_goals == 30
    assert cfg.dataset.generate.episodes == 1000 and cfg.callbacks.early_stopping is None
    if algo == "cql":  # the IL-data row: a target copy within the run
        assert module.alpha == 4.0 and module.target_update_freq == 100
    if algo == "bcq":
        assert module.threshold == 0.5 and module.target_update_freq == 100


def test_the_learning_curve_survives_a_kill_mid_epoch_refuses_a_damaged_file_and_restarts_on_overwrite(
    tmp_path, catalogue_1k, monkeypatch
):
    import signal

    from test_preemption import SignalAtBatch, _train_with

    from gendgrl.callbacks.preemption import Preempted

    run = ["dataset=webshop_reader", "dataset.generate.episodes=6", "dataset.generate.validation_episodes=3",
           "algo.batch_size=4", "dataset.steps_per_epoch=2", "env.val_goals=2", "env.eval_goals=1",
           "env.step_limit=4", "final_eval.splits=[test]", "callbacks.early_stopping=null"]  # fmt: skip
    curve_path = tmp_path / "bc" / "curve.json"

    def epochs_and_updates():
        points = json.loads(curve_path.read_text())["points"]
        return [p["epoch"] for p in points], [p["updates"] for p in points]

    with pytest.raises(Preempted):  # a scheduler's notice in the middle of epoch 1
        _train_with(monkeypatch, webshop_config(tmp_path, catalogue_1k, *run, "trainer.max_epochs=3"),
                    SignalAtBatch(2, signal.SIGTERM))  # fmt: skip
    assert epochs_and_updates() == ([0], [2])
    kept = curve_path.read_text()
    resume = webshop_config(tmp_path, catalogue_1k, *run, "trainer.max_epochs=3", "ckpt_path=last")

    curve_path.write_text(kept[: len(kept) // 2])  # damaged: its earlier points exist nowhere else
    last = tmp_path / "bc" / "checkpoints" / "last.ckpt"
    saved = last.stat().st_mtime_ns
    with pytest.raises(ConfigError, match=r"curve.json cannot be read .* restore it, or delete it"):
        train(resume)
    assert last.stat().st_mtime_ns == saved  # refused before the first update

    curve_path.write_text(kept)
    train(resume)
    assert epochs_and_updates() == ([0, 1, 2], [2, 4, 6])  # no point lost, none twice

    train(webshop_config(tmp_path, catalogue_1k, *run, "trainer.max_epochs=1", "overwrite=true"))
    assert epochs_and_updates() == ([0], [2])  # not the old run's epochs 1 and 2 after the new one's


def test_held_out_accuracy_says_where_the_greedy_choice_went_for_every_algorithm(tmp_path, catalogue_1k):
    import lightning as L
    from hydra.utils import instantiate

    from gendgrl.algos.webshop import WebShopBCQ
    from gendgrl.data.webshop_episodes import STEP_KINDS

    cfg = webshop_config(tmp_path, catalogue_1k, "dataset=webshop_reader", "dataset.generate.episodes=6",
                         "dataset.generate.validation_episodes=3", "algo.batch_size=4")  # fmt: skip
    data = instantiate(cfg.dataset, _convert_="all")
    data.setup()
    module = WebShopBCQ(encoder="tiny", lr=1e-3)  # BCQ: held-out accuracies are no longer BC's alone
    trainer = L.Trainer(max_epochs=1, logger=False, enable_checkpointing=False, enable_progress_bar=False,
                        enable_model_summary=False, accelerator="cpu")  # fmt: skip
    trainer.fit(module, datamodule=data)
    logged = {k: float(v) for k, v in trainer.callback_metrics.items()}
    assert 0.0 <= logged["val/accuracy_product"] <= 1.0 and logged["val/steps_product"] >= 3
    assert 0.0 <= logged["val/chose_next_on_product"] <= 1.0

    def always_next(batch):  # a policy that pages on every results page: the failure the diagnosis names
        kinds = batch["action_kinds"].float()
        is_next = (kinds == STEP_KINDS.index("next")).float()
        rows = torch.split(is_next, batch["sizes"].tolist())
        return torch.nn.utils.rnn.pad_sequence(list(rows), batch_first=True, padding_value=-1.0)

    module.acting_scores = always_next
    module._held_out = None
    values = module.held_out_accuracies()
    pages_with_next = sum(
        1 for t in data.validation_transitions
        if t["kind"] == STEP_KINDS.index("product") and STEP_KINDS.index("next") in t["action_kinds"]
    )  # fmt: skip
    assert values["accuracy_product"] == 0.0
    assert values["chose_next_on_product"] == pytest.approx(pages_with_next / values["steps_product"])
    assert pages_with_next > 0
