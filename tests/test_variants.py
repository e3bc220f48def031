"""Ablations in the configs (Hydra compose, no training): a variant file keeps every per-dataset, per-env and
protocol=paper value of its base, in conf/ or in a user's --config-dir; run folders are named by what differs;
the paper's remaining experiments compose to the appendix's grids."""

import shutil
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from hydra.errors import HydraException
from omegaconf import OmegaConf
from tiny_runs import CONF_DIR

from gendgrl.config_checks import check_run_config
from gendgrl.envs import procgen
from gendgrl.runs import MAX_FOLDER_NAME, ConfigError, overrides_dirname

GAMES = ",".join(procgen.GAMES)
CQL_A8 = "defaults:\n  - cql\n  - _self_\nname: cql_a8\nmodule:\n  alpha: 8.0\n"


def _compose(
    *overrides: str, config_dir: str | Path = CONF_DIR, config: str = "train", user_dir: Path | None = None
):
    extra = [f"hydra.searchpath=[file://{user_dir}]"] if user_dir else []
    with initialize_config_dir(config_dir=str(config_dir), version_base="1.3"):
        return compose(
            config, overrides=["paths.output_dir=unused", *extra, *overrides], return_hydra_config=True
        )


def _job(cfg) -> dict:
    return OmegaConf.to_container(OmegaConf.masked_copy(cfg, [k for k in cfg if k != "hydra"]), resolve=True)


def _user_dir(tmp_path: Path, name: str, text: str) -> Path:
    (tmp_path / "my_conf" / "algo").mkdir(parents=True, exist_ok=True)
    (tmp_path / "my_conf" / "algo" / f"{name}.yaml").write_text(text)
    return tmp_path / "my_conf"


def _assert_variant_keeps_base(variant: dict, base: dict, changed: dict) -> None:
    assert (
        variant["algo"]["name"] != base["algo"]["name"]
        and variant["algo"]["family"] == base["algo"]["family"]
    )
    for key, value in base["algo"]["module"].items():
        assert variant["algo"]["module"][key] == changed.get(key, value), key
    for group in ("dataset", "env", "final_eval", "callbacks", "trainer"):
        assert variant[group] == base[group], group


def test_a_variant_in_a_users_config_dir_keeps_cqls_mixed_and_paper_values(tmp_path):
    user = _user_dir(tmp_path, "cql_a8", CQL_A8)
    base = _job(_compose("experiment=mixed_1m", "protocol=paper", "algo=cql"))
    variant = _job(_compose("experiment=mixed_1m", "protocol=paper", "algo=cql_a8", user_dir=user))
    # the per-dataset values (Polyak 0.99) and protocol=paper's (epsilon-greedy, 0..255 inputs) of CQL
    assert variant["algo"]["module"]["target_update"] == "polyak" and variant["algo"]["module"]["tau"] == 0.99
    assert variant["algo"]["module"]["action_selection"] == "epsilon_greedy"
    assert variant["algo"]["module"]["scale_pixels"] is False
    _assert_variant_keeps_base(variant, base, {"alpha": 8.0})
    assert variant["algo"]["name"] == "cql_a8" and variant["algo"]["module"]["alpha"] == 8.0


def test_a_variant_in_conf_keeps_its_bases_values_too(tmp_path):
    conf = tmp_path / "conf"
    shutil.copytree(CONF_DIR, conf)
    (conf / "algo" / "iql_t7.yaml").write_text("defaults: [iql, _self_]\nname: iql_t7\nmodule: {beta: 7.0}\n")
    base = _job(_compose("algo=iql", "dataset=procgen_level1_expert", "protocol=paper", config_dir=conf))
    variant = _job(
        _compose("algo=iql_t7", "dataset=procgen_level1_expert", "protocol=paper", config_dir=conf)
    )
    assert (
        variant["algo"]["module"]["target_update"] == "polyak"
    )  # algo_dataset/iql_procgen_level1_expert.yaml
    _assert_variant_keeps_base(variant, base, {"beta": 7.0})


def test_a_webshop_variant_keeps_the_algo_env_and_algo_dataset_values(tmp_path):
    user = _user_dir(tmp_path, "bcq_t01", "defaults: [bcq, _self_]\nname: bcq_t01\nepochs: 3\n")
    base = _job(_compose("env=webshop", "dataset=webshop_il_100", "algo=bcq"))
    variant = _job(_compose("env=webshop", "dataset=webshop_il_100", "algo=bcq_t01", user_dir=user))
    assert variant["algo"]["webshop_module"] == base["algo"]["webshop_module"]
    assert variant["algo"]["webshop_module"]["threshold"] == 0.9  # the IL value (algo_dataset)
    assert variant["algo"]["epochs"] == 3 and variant["algo"]["batch_size"] == base["algo"]["batch_size"] == 1


def test_a_variant_whose_base_is_missing_is_an_error_naming_the_file(tmp_path):
    user = _user_dir(tmp_path, "cql_typo", "defaults:\n  - cqll\n  - _self_\nname: cql_typo\n")
    with pytest.raises(HydraException, match=r"In 'algo/cql_typo': Could not load 'algo/cqll'"):
        _compose("algo=cql_typo", user_dir=user)


def test_a_variant_without_its_own_name_is_refused_before_training(tmp_path):
    user = _user_dir(tmp_path, "cql_same", "defaults: [cql, _self_]\nmodule: {alpha: 8.0}\n")
    cfg = _compose("algo=cql_same", user_dir=user)
    HydraConfig.instance().set_config(cfg)
    try:
        with pytest.raises(ConfigError, match=r"algo=cql_same: its file sets name: 'cql'.*`name: cql_same`"):
            check_run_config(cfg)
        base = _compose("algo=cql")
        HydraConfig.instance().set_config(base)
        check_run_config(base)  # a base: its own name
    finally:
        HydraConfig.instance().cfg = None


def test_runs_that_differ_in_a_hyperparameter_get_their_own_run_folder():
    def run_dir(*overrides: str) -> str:
        return _compose("env.game=miner", *overrides).hydra.run.dir

    base = run_dir("algo=cql")
    assert base.endswith("/miner/procgen_expert_1m/cql/seed0")
    alpha8 = run_dir("algo=cql", "algo.module.alpha=8")
    assert alpha8.endswith("/cql/algo.module.alpha=8/seed0") and alpha8 != run_dir(
        "algo=cql", "algo.module.alpha=1"
    )
    # the same command again (a resume, other threads or data folder) finds the same folder
    same = run_dir("algo.module.alpha=8", "algo=cql", "ckpt_path=last", "threads=1", "paths.data_dir=/data")
    assert same == alpha8
    assert run_dir("algo=cql", "protocol=paper", "algo.module.alpha=8").endswith(
        "/cql-paper/algo.module.alpha=8/seed0"
    )
    assert "/cql_a8/" not in base


def test_long_or_unsafe_override_names_are_cut_with_a_hash():
    many = [f"algo.module.lr={lr}" for lr in ("5e-3",)] + [
        "algo.batch_size=64",
        "dataset.raw_dir=/a/b",
        "trainer.max_epochs=3",
    ]
    name = overrides_dirname(many)
    assert name.startswith("/algo.batch_size=64,algo.module.lr=5e-3,") and len(name) <= MAX_FOLDER_NAME + 1
    assert "/" not in name[1:] and name != overrides_dirname([*many[:-1], "trainer.max_epochs=4"])
    assert overrides_dirname(["seed=1", "env.game=miner", "algo=bc", "hydra.verbose=true"]) == ""


def test_a_sweep_job_folder_names_the_values_its_experiment_sweeps():
    cfg = _compose(
        "experiment=ablation_cql_alpha_size",
        "algo.module.alpha=4.0",
        "dataset.selection.num_transitions=250000",
        "env.game=miner",
        "seed=1",
        "trainer.max_epochs=2",
    )
    cfg.hydra.job.num = 5
    assert cfg.hydra.sweep.subdir == (
        "miner/procgen_expert_1m/cql/algo.module.alpha=4.0,dataset.selection.num_transitions=250000/seed1/job5"
    )
    plain = _compose("experiment=expert_1m", "algo=bc", "env.game=miner", "seed=0", "trainer.max_epochs=2")
    plain.hydra.job.num = 0
    assert plain.hydra.sweep.subdir == "miner/procgen_expert_1m/bc/seed0/job0"


def test_the_webshop_hyperparameter_sweeps_are_the_appendixs_grids():
    grids = {
        "webshop_hparams_bc": (
            "bc",
            {"algo.batch_size": "1,4,8", "algo.webshop_module.lr": "2e-5,2e-4,2e-3"},
        ),
        "webshop_hparams_bcq": (
            "bcq",
            {
                "algo.webshop_module.target_update_freq": "100,1000",
                "algo.webshop_module.threshold": "0.1,0.5,0.9",
            },
        ),
        "webshop_hparams_cql": (
            "cql",
            {"algo.webshop_module.target_update_freq": "100,1000", "algo.webshop_module.alpha": "4.0,7.0"},
        ),
    }
    for experiment, (algo, grid) in grids.items():
        cfg = _compose(f"experiment={experiment}")
        assert cfg.algo.name == algo and cfg.env.name == "webshop" and cfg.dataset.name == "webshop_human"
        # one trial each; values as the sweeper writes them into overrides (`seed: 0` in the file)
        assert {k: str(v) for k, v in cfg.hydra.sweeper.params.items()} == {**grid, "seed": "0"}
        assert list(cfg.final_eval.splits) == ["train", "val", "test"]  # validation goals select
    scaling = _compose("experiment=webshop_il_scaling_bcq_threshold")
    params = scaling.hydra.sweeper.params
    assert params["algo.webshop_module.threshold"] == "0.01,0.1,0.2,0.3,0.4,0.5,0.6,0.7,0.8,0.9"
    assert (
        params["dataset"] == "webshop_il_100,webshop_il_1000,webshop_il_1500,webshop_il_5000,webshop_il_10000"
    )
    assert scaling.algo.webshop_module.target_update_freq == 1000  # the selected IL value


def test_the_25m_and_10m_hyperparameter_sweeps_compose_with_each_algorithms_grid():
    sub = _job(_compose("experiment=hparams_suboptimal_25m", "sweep=cql"))
    assert (
        sub["dataset"]["name"] == "procgen_suboptimal_25m"
        and sub["dataset"]["selection"]["num_transitions"] == 1_000_000
    )
    assert sub["algo"]["name"] == "cql" and sub["callbacks"]["early_stopping"] is not None
    ten = _compose("experiment=hparams_expert_10m", "sweep=iql")
    job = _job(ten)
    assert (
        job["dataset"]["name"] == "procgen_expert_10m"
        and job["dataset"]["selection"]["num_transitions"] is None
    )
    assert job["trainer"]["max_epochs"] == 3 and job["callbacks"]["early_stopping"] is None  # fixed 3 epochs
    params = ten.hydra.sweeper.params
    assert (
        params["algo.module.beta"] == "3.0,7.0,10.0"
        and params["env.game"] == GAMES
        and params["seed"] == "0,1,2"
    )
    assert _compose("experiment=hparams_expert_10m").algo.name == "bc"  # sweep=bc unless given


def test_the_ppo_reference_runs_with_gendgrl_ppo_and_gendgrl_train_refuses_it():
    cfg = _compose("+experiment=ppo_reference", config="ppo")
    assert dict(cfg.hydra.sweeper.params) == {"env.game": GAMES, "seed": "0,1,2"}
    assert (cfg.env.splits.train.start, cfg.env.splits.train.stop) == (0, 200)
    assert cfg.report.experiment == "ppo_reference" and cfg.ppo.total_env_steps == 25_000_000
    with pytest.raises(ConfigError, match=r"gendgrl-ppo -m \+experiment=ppo_reference"):
        check_run_config(_compose("experiment=ppo_reference"))
