"""Every user-settable value is declared once (gendgrl.config_schema.SCHEMA) and checked at start-up, before
any file is written, for train.py, collect.py, PPO and multiruns (the launchers' dry run included): one line
that names the key, the value and the valid range, exit 2 (issue 32: "late", "silent, configs" and the
constructor-only checks of "unclear")."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from tiny_runs import CONF_DIR, TINY, tiny_config

from gendgrl import config_schema
from gendgrl.config_schema import SCHEMA, check_sweep, check_values
from gendgrl.runs import ConfigError
from gendgrl.train import train

REPO = Path(__file__).resolve().parents[1]

# (overrides, the message's start): every case of issue 32 that a training run met late or not at all
TRAIN_CASES = [
    (["+dataset.synthetic.foo=1"], r"dataset.synthetic.foo: not a parameter of the synthetic episodes"),
    (["algo=cql", "algo.module.alpha=-5"], r"algo.module.alpha=-5: must be a finite number >= 0 \(CQL"),
    (["algo=cql", "algo.module.alpha=nan"], r"algo.module.alpha=nan: must be a finite number >= 0"),
    (["algo=iql", "algo.module.beta=-3"], r"algo.module.beta=-3: must be a finite number >= 0 \(IQL"),
    (["algo=iql", "algo.module.max_weight=-1"], r"algo.module.max_weight=-1: must be a finite number > 0"),
    (
        ["algo=iql", "algo.module.expectile=1.5"],
        r"algo.module.expectile=1.5: must be a finite number in \(0, 1\)",
    ),
    (
        ["algo=bcq", "algo.module.threshold=1.5"],
        r"algo.module.threshold=1.5: must be a finite number in \[0, 1\)",
    ),
    (["algo=dt", "algo.module.context_len=0"], r"algo.module.context_len=0: must be an integer >= 1"),
    (["algo=bct", "algo.module.context_len=0"], r"algo.module.context_len=0: must be an integer >= 1"),
    (["algo=cql", "algo.module.tau=2"], r"algo.module.tau=2: must be a finite number in \(0, 1\]"),
    (
        ["algo=cql", "algo.module.target_update_freq=0"],
        r"algo.module.target_update_freq=0: must be an integer >= 1",
    ),
    (
        ["algo.module.action_selection=gredy"],
        r"algo.module.action_selection='gredy': must be one of greedy, sample",
    ),
    (
        ["final_eval.also_action_selection=auto"],
        r"final_eval.also_action_selection='auto': must be one of greedy, sample, epsilon_greedy",
    ),
    (["algo=cql", "algo.module.gamma=1.5"], r"algo.module.gamma=1.5: must be a finite number in \[0, 1\]"),
    (["algo=iql", "algo.module.gamma=-1"], r"algo.module.gamma=-1: must be a finite number in \[0, 1\]"),
    (["algo.module.epsilon=5"], r"algo.module.epsilon=5: must be a finite number in \[0, 1\]"),
    (["algo.module.hidden=0"], r"algo.module.hidden=0: must be an integer >= 1"),
    (["algo.module.lr=-1"], r"algo.module.lr=-1: must be a finite number in \(0, 1\]"),
    (["algo.module.lr=inf"], r"algo.module.lr=inf: must be a finite number in \(0, 1\]"),
    (
        ["dataset.selection.num_transitions=0"],
        r"dataset.selection.num_transitions=0: must be an integer >= 1",
    ),
    (
        ["dataset.selection.levels=[3,-4]"],
        r"dataset.selection.levels=\[3, -4\]: must be a list of integers in \[0, 2147483647\]",
    ),
    (
        ["dataset.selection.levels={start:300,stop:260}"],
        r"dataset.selection.levels: start=300 must be below stop=260",
    ),
    (["dataset.selection.how=best"], r"dataset.selection.how='best': must be one of random, top_return"),
    (["final_eval.checkpoint=best2"], r"final_eval.checkpoint='best2': must be one of best, last"),
    (["env.game=notagame"], r"env.game='notagame': must be one of bigfish, .* \(a Procgen game\)"),
    (["overwrite=yes"], r"overwrite='yes': must be true or false"),
    # level splits: order (a reversed test split used to fail after Trainer.fit) and overlap
    (
        ["env.splits.test.start=300", "env.splits.test.stop=260"],
        r"env.splits.test: start=300 must be below stop=260 \(the levels are \[start, stop\)\)",
    ),
    (
        ["env.splits.val.start=260", "env.splits.val.stop=250"],
        r"env.splits.val: start=260 must be below stop=250",
    ),
    (
        ["env.splits.train.start=200", "env.splits.train.stop=0"],
        r"env.splits.train: start=200 must be below stop=0",
    ),
    (["env.splits.test.start=-1"], r"env.splits.test.start=-1: must be an integer in \[0, 2147483647\]"),
    (
        ["env.splits.test.start=0"],
        r"env.splits.test=\[0, inf\) overlaps env.splits.train=\[0, 200\): .* env.splits.test.start=250, or "
        "protocol=paper",
    ),
    (
        ["env.splits.test.start=220"],
        r"env.splits.test=\[220, inf\) overlaps env.splits.val=\[200, 250\)",
    ),
    # the attack on issue 32's fixes: found late (F4), in a constructor (F2, F3) or not at all (F5, F10)
    (
        ["final_eval.train_levels=somewhere"],
        r"final_eval.train_levels='somewhere': must be one of data, split",
    ),
    (
        ["eval_action_selection=gredy"],
        r"eval_action_selection='gredy': must be one of auto, algorithm, greedy, sample, epsilon_greedy",
    ),
    (
        ["dataset.synthetic.min_len=100"],
        r"dataset.synthetic.min_len=100: must be at most dataset.synthetic.max_len=60",
    ),
    (
        ["dataset.synthetic.levels.start=5", "dataset.synthetic.levels.stop=2"],
        r"dataset.synthetic.levels: start=5 must be below stop=2",
    ),
    (["dataset.synthetic.seed=-3"], r"dataset.synthetic.seed=-3: must be an integer >= 0"),
    (["dataset.synthetic.levels=0"], r"dataset.synthetic.levels=0: must be an integer >= 1"),
    (
        ["algo=dt", "algo.module.n_head=3"],
        r"algo.module.n_head=3: must divide algo.module.n_embd=128 .* e.g. algo.module.n_head=4",
    ),
    (
        ["algo=dt", "+algo.module.cnn_channels=[0,-1]"],
        r"algo.module.cnn_channels=\[0, -1\]: must be a list of integers >= 1",
    ),
    (
        ["algo=dt", "+algo.module.cnn_channels=[8,8]"],
        r"algo.module.cnn_channels=\[8, 8\]: must be a list of 3 integers",
    ),
    (
        ["env.splits.val.start=100"],
        r"env.splits.val=\[100, 250\) overlaps env.splits.train=\[0, 200\): .* "
        "env.val_levels_may_overlap=true",
    ),
    (["dataset.batch_kind=frames"], r"dataset.batch_kind='frames': must be null \(train.py sets it"),
    (["algo=dt", "dataset.batch_kind=transitions"], r"dt trains on windows"),
]


@pytest.mark.parametrize(
    ("overrides", "message"), TRAIN_CASES, ids=lambda x: " ".join(x) if isinstance(x, list) else ""
)
def test_a_bad_value_is_refused_before_anything_is_written(tmp_path, overrides, message):
    with pytest.raises(ConfigError, match=message) as refused:
        train(tiny_config(tmp_path, *overrides))
    assert "\n" not in str(refused.value)
    assert sorted(os.listdir(tmp_path)) == []  # no run folder, no config_resolved.yaml, no data


@pytest.mark.parametrize(
    "overrides",
    [
        ["protocol=paper", "env.splits.test.start=0"],  # the official any-level test includes train levels
        ["env.splits.test.any_level=true"],
        ["experiment=single_level_1_expert", "algo=bc"],  # train = val = test = level 1, as in the paper
        ["mini_condition=level40_mixed"],
        ["env.splits.test.start=0", "env.test_levels_may_overlap=true"],
        ["env.splits.val.start=100", "env.val_levels_may_overlap=true"],
        ["algo=dt", "algo.module.n_head=4", "~dataset.synthetic.levels", "+dataset.synthetic.levels=[3,7]"],
        ["dataset.synthetic.levels=5", "dataset.synthetic.min_len=60"],
        ["algo=cql", "algo.module.alpha=0", "algo.module.gamma=1", "algo.module.tau=1"],  # range ends
        ["algo=dt", "algo.module.decay_tokens=1e6", "algo.module.target_return=-3.5"],
        ["trainer.max_epochs=-1", "algo.module.lr=1"],
    ],
)
def test_what_the_paper_and_the_defaults_use_is_accepted(tmp_path, overrides):
    check_values(tiny_config(tmp_path, *overrides))


@pytest.mark.parametrize("algo", ["bc", "bcq", "bct", "cql", "dt", "iql"])
def test_every_value_an_algorithm_file_sets_has_a_rule(tmp_path, algo):
    """The table covers each algorithm's own keys (conf/algo/<algo>.yaml): a new constructor parameter set in
    a config file needs its line in SCHEMA."""
    module = OmegaConf.to_container(tiny_config(tmp_path, f"algo={algo}").algo.module, resolve=True)
    unruled = [k for k in module if not k.startswith("_") and f"algo.module.{k}" not in SCHEMA]
    assert unruled == [], f"add rules for {unruled} to gendgrl.config_schema.SCHEMA"


def test_every_value_the_ppo_and_collect_configs_set_has_a_rule():
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        ppo, collect = compose(config_name="ppo"), compose(config_name="collect")
    free = {"task_name", "ppo_run", "checkpoint", "out_dir", "store_dir", "device"}  # paths; hardware.py
    for cfg in (ppo, collect):
        for group in ("ppo", "model", "checkpoint", "final_eval", "recipe"):
            node = cfg.get(group)
            if OmegaConf.is_dict(node):
                keys = [
                    f"{group}.{k}"
                    for k in node
                    if k not in ("splits", "name", "category", "sources", "levels")
                ]
                assert [k for k in keys if k not in SCHEMA] == []
        top = [k for k, v in cfg.items() if not OmegaConf.is_dict(v) and k not in free]
        assert [k for k in top if k not in SCHEMA] == []


def _ppo_config(tmp_path, *overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name="ppo", overrides=[f"paths.output_dir={tmp_path / 'run'}", *overrides])


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("ppo.gamma=1.5", r"ppo.gamma=1.5: must be a finite number in \[0, 1\]"),
        ("ppo.lr=-1", r"ppo.lr=-1: must be a finite number in \(0, 1\]"),
        ("model.hidden=0", r"model.hidden=0: must be an integer >= 1"),
        ("ppo.num_envs=0", r"ppo.num_envs=0: must be an integer >= 1"),
        ("model.channels=[16,0,32]", r"model.channels=\[16, 0, 32\]: must be a list of integers >= 1"),
        ("env.game=notagame", r"env.game='notagame': must be one of bigfish"),
        ("env.splits.test.start=100", r"env.splits.test=\[100, inf\) overlaps env.splits.train=\[0, 200\)"),
    ],
)
def test_ppo_refuses_a_bad_value_before_its_run_folder_is_written(tmp_path, override, message):
    from gendgrl.online.ppo import train_ppo

    with pytest.raises(ConfigError, match=message):
        train_ppo(_ppo_config(tmp_path, override))
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("recipe.num_transitions=0", r"recipe.num_transitions=0: must be an integer >= 1"),
        ("num_envs=0", r"num_envs=0: must be an integer >= 1"),
        ("format=zip", r"format='zip': must be one of npz, npy"),
        ("recipe.levels.stop=-3", r"recipe.levels.stop=-3: must be an integer in \[1, "),
    ],
)
def test_collect_refuses_a_bad_value_before_any_rollout(tmp_path, override, message):
    from gendgrl.collect import collect

    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        cfg = compose(
            config_name="collect",
            overrides=[f"paths.data_dir={tmp_path}", f"paths.output_dir={tmp_path / 'log'}", override],
        )
    with pytest.raises(ConfigError, match=message):
        collect(cfg)
    assert sorted(os.listdir(tmp_path)) == []


# ------------------------------------------------------------------------------------------ multiruns


def _sweep_config(*overrides: str, config_name: str = "train"):
    with initialize_config_dir(config_dir=CONF_DIR, version_base="1.3"):
        return compose(config_name=config_name, overrides=list(overrides), return_hydra_config=True)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["hydra/launcher=slurm", "hydra.launcher.gpus_per_node=-1"],
            r"hydra.launcher.gpus_per_node=-1: must be",
        ),
        (
            ["hydra/launcher=slurm", "hydra.launcher.timeout_min=-5"],
            r"hydra.launcher.timeout_min=-5: must be",
        ),
        (
            ["hydra/launcher=slurm", "hydra.launcher.array_parallelism=0"],
            r"array_parallelism=0: must be an integer",
        ),
        (
            ["hydra/launcher=local", "hydra.launcher.n_jobs=0"],
            r"hydra.launcher.n_jobs=0: must be an integer >= 1",
        ),
        (["hydra/launcher=slurm", "env.game=notagame"], r"env.game='notagame': must be one of"),
        (["hydra/launcher=slurm", "algo.module.lr=-1"], r"algo.module.lr=-1: must be"),
    ],
)
def test_a_multirun_checks_its_launcher_and_job_values_first(overrides, message):
    with pytest.raises(ConfigError, match=message):
        check_sweep(_sweep_config(*overrides))


def test_a_swept_bad_value_is_found_without_composing_the_jobs(monkeypatch):
    cfg = _sweep_config("hydra/launcher=slurm")
    cfg.hydra.overrides.task = ["algo.module.lr=1e-4,-1", "seed=range(0,3)", "+algo.module.alpha=1,2"]
    with pytest.raises(ConfigError, match=r"algo.module.lr=-1: must be a finite number in \(0, 1\]"):
        check_sweep(cfg)
    cfg.hydra.overrides.task = ["algo.module.lr=1e-4,5e-4", "seed=range(0,3)", "algo=glob(*)"]
    check_sweep(cfg)


@pytest.mark.parametrize(
    ("launcher", "override", "must_be"),
    [
        ("slurm", "hydra.launcher.gpus_per_node=-1", "an integer >= 0 (GPUs per job)"),
        ("slurm", "hydra.launcher.timeout_min=-5", "a finite number > 0 (a job's time limit in minutes)"),
        ("slurm", "hydra.launcher.array_parallelism=0", "an integer >= 1"),
        ("slurm", "algo.module.lr=-1", "a finite number in (0, 1]"),
        ("slurm", "env.game=notagame", "one of bigfish"),
        ("local", "hydra.launcher.n_jobs=0", "an integer >= 1"),
    ],
)
def test_a_multirun_with_a_bad_value_is_one_line_and_exit_2_before_any_store(
    tmp_path, launcher, override, must_be
):
    """A SLURM dry run used to print a plan ("-3 GPUs, -12.0 GPU-hours") and exit 0; a local sweep with
    n_jobs=0 was a traceback after the stores were prepared."""
    sweep, data = tmp_path / "sweep", tmp_path / "data"
    command = [
        sys.executable, str(REPO / "train.py"), "-m", f"hydra/launcher={launcher}", override,
        f"hydra.sweep.dir={sweep}", f"paths.data_dir={data}", "dataset=synthetic", "seed=0,1",
        *(["hydra.launcher.dry_run=true"] if launcher == "slurm" else []),
    ]  # fmt: skip
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)
    output = done.stdout + done.stderr
    assert done.returncode == 2, output
    key, value = override.split("=")
    shown = value if value.lstrip("-").isdigit() else repr(value)
    assert f"{key}={shown}: must be {must_be}" in output and output.strip().count("\n") == 0, output
    assert "Traceback" not in output and "GPU-hours" not in output
    assert not sweep.exists() and not data.exists()  # no plan, no job folder, no store prepared


def test_levels_the_store_does_not_have_are_one_line_before_the_run_folder_is_written(tmp_path):
    from gendgrl import runs

    with pytest.raises(runs.USER_ERRORS) as refused:
        train(tiny_config(tmp_path, "dataset.selection.levels=[9999]"))
    message = str(refused.value)
    assert "\n" not in message and message.startswith("dataset.selection.levels: no episode on levels [9999]")
    assert "which has levels 0..19 (20 distinct): select levels it has, or another dataset" in message
    assert not (tmp_path / "run" / "config_resolved.yaml").exists()


def test_a_bad_value_on_the_command_line_exits_2_and_leaves_no_run_folder(tmp_path):
    run = tmp_path / "run"
    command = [
        sys.executable, str(REPO / "train.py"), *TINY, "algo=cql", "algo.module.alpha=nan",
        f"hydra.run.dir={run}", f"paths.data_dir={tmp_path / 'data'}",
    ]  # fmt: skip
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)
    output = (done.stdout + done.stderr).strip()
    assert done.returncode == 2, output
    assert output.count("\n") == 0 and "algo.module.alpha=nan: must be a finite number >= 0" in output
    assert sorted(os.listdir(tmp_path)) == []


@pytest.mark.parametrize("output_dir", [True, False], ids=["paths.output_dir set", "the default layout"])
def test_a_refused_run_leaves_neither_hydras_folder_nor_empty_parents(tmp_path, output_dir):
    # the attack: with paths.output_dir=X the Hydra run folder (.hydra/, train.log) stayed; with the default
    # layout, empty outputs/train/<game>/synthetic/cql/<overrides>/ folders did
    command = [
        sys.executable, str(REPO / "train.py"), *TINY, "algo=cql", "algo.module.alpha=nan",
        f"paths.log_dir={tmp_path / 'outputs'}", f"paths.data_dir={tmp_path / 'data'}",
        *([f"paths.output_dir={tmp_path / 'X'}"] if output_dir else []),
    ]  # fmt: skip
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "algo.module.alpha=nan: must be" in done.stdout + done.stderr
    left = sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*"))
    assert left in ([], ["outputs"]), left  # paths.log_dir itself may stay, empty


def test_a_refused_second_run_writes_nothing_into_the_live_runs_folder(tmp_path):
    """A second training of a folder in use wrote its error into the first one's train.log, and would
    remove the live run's folder while it held only .hydra/ and train.log."""
    from gendgrl.runs import claim_run_folder

    run = tmp_path / "run"
    run.mkdir()
    (run / "train.log").write_text("the first run's log\n")
    claim_run_folder(run)  # this process is the first run
    command = [
        sys.executable, str(REPO / "train.py"), *TINY,
        f"hydra.run.dir={run}", f"paths.data_dir={tmp_path / 'data'}",
    ]  # fmt: skip
    done = subprocess.run(command, cwd=REPO, capture_output=True, text=True, timeout=300)
    output = done.stdout + done.stderr
    assert done.returncode == 2, output
    assert f"another process (pid {os.getpid()}) is training in {run}" in output
    assert (run / "train.log").read_text() == "the first run's log\n"
    assert not (tmp_path / "data").exists()


def test_the_rules_say_their_range(tmp_path):
    rule = config_schema.Int("[1, inf)", "epochs", also=(-1,), null="no limit")
    assert rule.problem("k", 0) == "k=0: must be an integer >= 1 (epochs), or -1, or null (no limit)"
    assert rule.problem("k", -1) is None and rule.problem("k", None) is None and rule.problem("k", 3) is None
    assert rule.problem("k", True) and rule.problem("k", 2.0) and rule.problem("k", "3")
    assert config_schema.Int("[1, inf)", float_ok=True).problem("k", 1e6) is None
    assert (
        config_schema.Float("(0, 1]").problem("k", float("nan")) == "k=nan: must be a finite number in (0, 1]"
    )


@pytest.mark.parametrize("experiment", sorted(p.stem for p in (REPO / "conf" / "experiment").glob("*.yaml")))
def test_every_experiment_passes_the_table_with_every_swept_value(experiment):
    """No paper experiment is refused: its composed config and each value its sweep sets are in range."""
    check_sweep(_sweep_config(f"experiment={experiment}", "paths.output_dir=unused"))


def _leaves(node, prefix=""):
    for key, value in node.items():
        if isinstance(value, dict):
            yield from _leaves(value, f"{prefix}{key}.")
        else:
            yield f"{prefix}{key}", value


# numbers and flags of the training config that are not gendgrl's: Lightning's checkpoint callbacks (set once
# for resuming), the devices gendgrl.hardware resolves, the validation loop gendgrl's callbacks replace
NOT_OURS = ("callbacks.model_checkpoint.", "callbacks.last_checkpoint.", "callbacks.early_stopping.strict",
            "callbacks.early_stopping.check_on", "trainer.devices", "trainer.limit_val_batches")  # fmt: skip


@pytest.mark.parametrize(
    "overrides", [[f"algo={a}"] for a in ("bc", "bcq", "bct", "cql", "dt", "iql")] + [["env=webshop"]]
)
def test_every_number_and_flag_of_the_training_config_has_a_rule(overrides):
    cfg = _sweep_config("paths.output_dir=unused", *overrides)
    unruled = [
        key
        for key, value in _leaves(OmegaConf.to_container(cfg, resolve=False))
        if isinstance(value, int | float | bool)
        and not key.startswith(("hydra.", "env.splits.", "logger.", "report.", "paths."))
        and key not in SCHEMA
        and not key.startswith(NOT_OURS)
    ]
    assert unruled == [], f"add rules for {unruled} to gendgrl.config_schema.SCHEMA"


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("env.step_limit=0", r"env.step_limit=0: must be an integer >= 1"),
        ("env.num_products=-3", r"env.num_products=-3: must be an integer >= 1"),
        ("env.val_goals=0", r"env.val_goals=0: must be an integer >= 1 .*, or null \(all\)"),
        ("env.reduce_actions=maybe", r"env.reduce_actions='maybe': must be true or false"),
        ("trainer.accumulate_grad_batches=0", r"trainer.accumulate_grad_batches=0: must be an integer >= 1"),
    ],
)
def test_webshop_and_trainer_values_are_in_the_table(override, message):
    with pytest.raises(ConfigError, match=message):
        check_values(_sweep_config("paths.output_dir=unused", "env=webshop", override))


def test_a_second_action_rule_on_webshop_is_refused_before_training():
    # WebShop's final evaluation has no second one: the key would be silently ignored
    from gendgrl.config_checks import validate

    cfg = _sweep_config(
        "paths.output_dir=unused",
        "env=webshop",
        "dataset=webshop_mini",
        "final_eval.also_action_selection=sample",
    )
    with pytest.raises(
        ConfigError, match=r"final_eval.also_action_selection=sample: .*Procgen.*leave it null"
    ):
        validate(cfg)


def test_the_synthetic_keys_are_the_generators_parameters():
    import inspect

    from gendgrl.config_schema import SYNTHETIC_KEYS
    from gendgrl.data.synthetic import write_synthetic_episodes

    parameters = list(inspect.signature(write_synthetic_episodes).parameters)
    assert sorted(SYNTHETIC_KEYS) == sorted(p for p in parameters if p != "directory")
