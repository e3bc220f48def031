"""The seams between WebShop learning, its environment config and the shared training machinery: the
evaluation interval, the tagger and search backend from config, protocol=paper, shared item names."""

import json
from types import SimpleNamespace

import pytest
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate
from tiny_runs import CONF_DIR

from gendgrl.envs.webshop import Shop, WebShopEnv, load_catalogue
from gendgrl.envs.webshop.search import pyserini_available
from gendgrl.envs.webshop.tagger import get_tagger
from gendgrl.train import ConfigError, train, validate


def _spacy_or_heuristic() -> str:
    try:
        return get_tagger("spacy").name
    except ImportError:  # CI installs spaCy (make install); elsewhere the explicit fallback
        return get_tagger("heuristic").name


def webshop_config(tmp_path, catalogue, *overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="train", overrides=[
            "env=webshop", "dataset=webshop_expert", "algo=bc", "algo.webshop_module.encoder=tiny",
            f"env.catalogue={catalogue}", f"env.cache_dir={tmp_path / 'search'}", "env.tag=test",
            "trainer.accumulate_grad_batches=1", f"paths.data_dir={tmp_path / 'data'}",
            f"paths.output_dir={tmp_path / 'run'}", "threads=1", "~callbacks.progress_bar",
            "~callbacks.learning_rate_monitor", "logger=none", "trainer.enable_progress_bar=false",
            *overrides,
        ])  # fmt: skip


def test_evaluation_every_two_epochs_selects_an_evaluation_epoch(tmp_path, catalogue_dir):
    tagger = "spacy" if _spacy_or_heuristic().startswith("spacy") else "heuristic"
    cfg = webshop_config(
        tmp_path, catalogue_dir, "callbacks.webshop_evaluation.every_n_epochs=2", "trainer.max_epochs=4",
        "dataset.generate.episodes=6", "dataset.steps_per_epoch=2", "algo.batch_size=2", "env.val_goals=2",
        "env.eval_goals=2", "env.step_limit=6", f"env.tagger={tagger}",
    )  # fmt: skip
    assert (
        cfg.callbacks.model_checkpoint.every_n_epochs == 2
        and cfg.callbacks.early_stopping.every_n_epochs == 2
    )
    results = train(cfg)
    assert results["epochs_trained"] == 4
    # evaluations end epochs 1 and 3 (0-based): the best checkpoint is one of them, scored by val/return
    assert results["checkpoint"]["epoch"] in (1, 3), results["checkpoint"]
    assert results["checkpoint"]["path"] in ("checkpoints/epoch001.ckpt", "checkpoints/epoch003.ckpt")
    assert results["checkpoint"]["selected_by"] == "val/return"
    assert 0.0 <= results["checkpoint"]["val_return"] <= 100.0
    on_disk = json.loads((tmp_path / "run" / "results.json").read_text())
    assert on_disk["env"]["shop"]["tagger"] == get_tagger(tagger).name  # the tagger the rewards used


def test_monitors_follow_the_webshop_interval_and_a_mismatch_is_refused(tmp_path, catalogue_dir):
    cfg = webshop_config(tmp_path, catalogue_dir, "callbacks.webshop_evaluation.every_n_epochs=3",
                         "callbacks.model_checkpoint.every_n_epochs=1")  # fmt: skip
    callbacks = [instantiate(c, _convert_="all") for c in cfg.callbacks.values() if c is not None]
    evaluation = next(c for c in callbacks if type(c).__name__ == "WebShopEvaluation")
    with pytest.raises(
        ValueError, match="ModelCheckpoint.*checks every 1 epoch.*every 3: set its every_n_epochs=3"
    ):
        evaluation.setup(SimpleNamespace(callbacks=callbacks), None, "fit")


def test_env_defaults_spacy_tagger_and_bm25_search(tmp_path, catalogue_dir):
    cfg = webshop_config(tmp_path, catalogue_dir)
    assert cfg.env.tagger == "spacy" and cfg.env.search == "bm25"
    with pytest.raises(ConfigError, match="env.search='lucene' is unknown; choose one of bm25, pyserini"):
        validate(webshop_config(tmp_path, catalogue_dir, "env.search=lucene"))
    with pytest.raises(ConfigError, match="env.tagger='nltk' is unknown"):
        validate(webshop_config(tmp_path, catalogue_dir, "env.tagger=nltk"))


@pytest.mark.skipif(pyserini_available() is None, reason="pyserini runs here: nothing to refuse")
def test_pyserini_backend_names_what_to_install(tmp_path, catalogue_dir):
    with pytest.raises(
        ConfigError, match="env.search=pyserini cannot run here .*pyserini 0.17.0 and pyjnius"
    ):
        validate(webshop_config(tmp_path, catalogue_dir, "env.search=pyserini"))


@pytest.mark.skipif(pyserini_available() is not None, reason=f"pyserini cannot run: {pyserini_available()}")
def test_pyserini_backend_from_config(tmp_path, catalogue_dir):
    from gendgrl.envs.webshop.factory import make_shop

    shop = make_shop({"catalogue": str(catalogue_dir), "num_products": None, "search": "pyserini",
                      "tagger": "heuristic", "cache_dir": str(tmp_path)})  # fmt: skip
    assert shop.describe()["search"].startswith("PyseriniSearch:")
    assert shop.search_engine.search("shoes", k=5)


def test_click_item_name_dictionaries_are_shared_by_the_shop(catalogue_dir, tmp_path):
    shop = Shop(load_catalogue(catalogue_dir), cache_dir=tmp_path, tagger="heuristic")
    a, b = WebShopEnv.baseline(shop), WebShopEnv.baseline(shop)
    assert a._name_to_asin is b._name_to_asin and a._asin_to_name is b._asin_to_name
    product = shop.catalogue.products[0]
    assert a._asin_to_name[product["asin"].lower()] == product["Title"].lower()
    assert a._name_to_asin[product["Title"].lower()] == product["asin"].lower()


def test_protocol_paper_takes_the_official_webshop_choices(tmp_path, catalogue_dir):
    default = webshop_config(tmp_path, catalogue_dir, "algo=cql")
    paper = webshop_config(tmp_path, catalogue_dir, "algo=cql", "protocol=paper")
    assert (default.final_eval.checkpoint, paper.final_eval.checkpoint) == ("best", "last")
    assert default.callbacks.early_stopping is not None and paper.callbacks.early_stopping is None
    assert (default.algo.webshop_module.lr, paper.algo.webshop_module.lr) == (5e-5, 2e-5)
    assert paper.callbacks.webshop_evaluation is not None  # validation rollouts are still logged
    cfg = webshop_config(
        tmp_path, catalogue_dir, "protocol=paper", "env.tagger=heuristic", "trainer.max_epochs=2",
        "dataset.generate.episodes=4", "dataset.steps_per_epoch=2", "algo.batch_size=2", "env.val_goals=1",
        "env.eval_goals=1", "env.step_limit=4",
    )  # fmt: skip
    results = train(cfg)
    assert results["protocol"] == "paper" and results["checkpoint"]["selected_by"] == "last"
    assert results["checkpoint"]["epoch"] == 1 and not results["stopped_early"]
