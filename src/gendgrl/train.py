"""Entry point: compose an experiment, train offline, select by validation return, evaluate, write results.

python train.py algo=cql dataset=procgen_expert_1m env.game=miner
gendgrl-train algo=bc dataset=synthetic trainer.max_epochs=2
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
from hydra.utils import get_class, instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

import gendgrl
from gendgrl import config_checks, config_schema, hardware, quiet, runs
from gendgrl.evaluation import (
    EvaluationPlanError,
    apply_action_selection,
    evaluate_splits,
    evaluation_plan,
    generalization_gap,
    print_summary,
)
from gendgrl.runs import ConfigError
from gendgrl.utils import atomic_write_bytes, atomic_write_json, recorded_path, seed_everything

# torch and Lightning are imported inside train() and main(), once a run starts: `--help`, `--cfg` and
# Hydra's config errors answer without them (benchmarks/bench_startup.py).
if TYPE_CHECKING:
    import lightning as L

log = logging.getLogger(__name__)
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def validate(cfg: DictConfig) -> type:
    """Everything that can be checked without loading data; returns the algorithm class."""
    config_schema.check_values(cfg)  # every value's type and range, the level splits (one table)
    if cfg.env.name == "webshop":  # env.search, env.tagger: before any catalogue is loaded
        from gendgrl.envs.webshop.factory import WebShopConfigError, check_env

        try:
            check_env(cfg.env)
        except WebShopConfigError as err:
            raise ConfigError(str(err)) from err
    algo_cls = get_class(module_config(cfg)._target_)
    if cfg.env.name not in algo_cls.supported_envs:
        raise ConfigError(
            f"algorithm {cfg.algo.name!r} does not support env {cfg.env.name!r} "
            f"(it supports: {', '.join(algo_cls.supported_envs)})"
        )
    webshop_data = str(cfg.dataset.get("_target_", "")).endswith(("webshop_data", "WebShopDataModule"))
    if webshop_data != (cfg.env.name == "webshop"):
        raise ConfigError(
            f"dataset {cfg.dataset.name!r} is {'a' if webshop_data else 'not a'} WebShop dataset but env "
            f"is {cfg.env.name!r}: pair env=webshop with dataset=webshop_*, Procgen datasets with env=procgen"
        )
    kind = cfg.dataset.get("batch_kind")
    if kind is not None and kind != algo_cls.batch_kind:  # the algorithm's batches: not a user's choice
        raise ConfigError(
            f"dataset.batch_kind={kind!r}: must be null (train.py sets it from the algorithm: "
            f"{cfg.algo.name} trains on {algo_cls.batch_kind}); leave it out"
        )
    for split in cfg.final_eval.splits:
        if split not in cfg.env.splits:
            raise ConfigError(f"final_eval.splits has {split!r}; env.splits defines {list(cfg.env.splits)}")
    runs.check_run_config(cfg)  # an experiment of another command, a variant's name, signals
    config_checks.check_config_values(cfg)  # typo'd keys under algo, encoder_layers against the encoder
    return algo_cls


def module_config(cfg: DictConfig) -> DictConfig:
    """The algorithm's LightningModule config: `algo.module`, or on WebShop the text model's
    `algo.webshop_module` (set by conf/algo_env/<algo>_webshop.yaml)."""
    if cfg.env.name != "webshop":
        return cfg.algo.module
    # protocol=paper's WebShop values create algo.webshop_module for any algorithm: without a _target_ it
    # is not a text model, and the algorithm has none
    if cfg.algo.get("webshop_module") is None or "_target_" not in cfg.algo.webshop_module:
        why = (
            "its loss needs a fixed action space, and each WebShop state has its own action set"
            if cfg.algo.name == "iql"
            else "one WebShop state is up to 512 tokens, so a causal transformer's context cannot hold "
            "several (state, action) pairs"
        )
        raise ConfigError(
            f"algorithm {cfg.algo.name!r} does not support env 'webshop' (it supports: bc, bcq, cql); as in "
            f"the paper it is left out: {why}"
        )
    return cfg.algo.webshop_module


def _resume_path(cfg: DictConfig, out: Path) -> str | None:
    if cfg.ckpt_path is None:
        return None
    if cfg.ckpt_path == "last":  # no usable last.ckpt but other checkpoints: names the one to pass
        return config_checks.last_checkpoint(out / "checkpoints")
    return runs.check_checkpoint(cfg.ckpt_path)


def train(cfg: DictConfig) -> dict[str, Any]:
    import torch

    from gendgrl.callbacks import preemption  # imports Lightning
    from gendgrl.callbacks.finite_loss import LossGrowth

    quiet.lightning_logs_once()  # Lightning came after Hydra's logging: its lines print once, in train.log
    algo_cls = validate(cfg)
    out = Path(cfg.paths.output_dir)
    # one process per run folder, before overwrite may remove anything and before this process logs a line
    # (a refused second run writes nothing into the live run's train.log)
    runs.claim_run_folder(out)
    accelerator, precision, threads = resolve_hardware(cfg)  # before any data is loaded: a bad value fails
    results_path = out / "results.json"
    if cfg.get("overwrite", False):
        if cfg.ckpt_path is not None:
            raise ConfigError("overwrite=true starts the run again, ckpt_path resumes one: pass only one")
        runs.clean_run_folder(out)  # old checkpoints, TensorBoard events and results go
    if results_path.exists():
        if cfg.ckpt_path == "last":
            log.info("%s exists: the run is complete", results_path)
            return json.loads(results_path.read_text())
        if not cfg.get("overwrite", False):
            raise ConfigError(
                f"{out} already holds a finished run (results.json). Use another seed or output folder, "
                "or pass overwrite=true to train it again."
            )
    ckpt_path = _resume_path(cfg, out)
    if ckpt_path is None and (out / "checkpoints").is_dir() and any((out / "checkpoints").iterdir()):
        if not cfg.get("overwrite", False):
            raise ConfigError(
                f"{out}/checkpoints already has checkpoints: pass ckpt_path=last to resume, "
                "or overwrite=true to start again"
            )

    with open_dict(cfg):  # config_resolved.yaml records the batches the run trains on
        cfg.dataset.batch_kind = algo_cls.batch_kind
    datamodule = instantiate(cfg.dataset, _convert_="all")
    datamodule.check_available()  # before the model, the env or any data
    plan = None  # how the run evaluates (Procgen): the action rule and the train split's levels
    store_record = None  # the store's identity, written into every checkpoint
    if cfg.env.name == "procgen":
        runs.check_resume_recipe(out, ckpt_path, datamodule)  # before a rebuild could replace the store
        datamodule.setup()  # converts a raw folder on first use; the store's game must be env.game
        runs.check_store_game(datamodule, cfg)
        store_record = runs.check_same_store(out, datamodule, ckpt_path)  # or records it
        config_checks.check_batch_size(datamodule, cfg)  # a warning when a batch is the whole selection
        data_levels = [int(level) for level in datamodule.statistics()["per_level"]]
        try:
            plan = evaluation_plan(cfg, module_config(cfg).get("action_selection"), data_levels)
        except EvaluationPlanError as err:
            raise ConfigError(str(err)) from None
        log.info("evaluation: actions by %s (%s)", plan["action_selection"], plan["action_selection_reason"])

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "config_resolved.yaml", OmegaConf.to_yaml(cfg, resolve=True).encode())
    hardware.apply_threads(threads)
    if accelerator.resolved == "cpu":  # activations live in host memory: reuse its pages step after step
        log.info("%s", hardware.keep_freed_memory())
    seed_everything(cfg.seed)

    module = instantiate(module_config(cfg), _convert_="all")
    if plan is not None:
        apply_action_selection(module, plan)  # validation and the final splits alike
    if hasattr(module, "configure_from_data"):
        datamodule.setup()
        module.configure_from_data(datamodule)
    if ckpt_path is not None:  # before the trainer and loggers write anything
        runs.check_checkpoint_fits(ckpt_path, module)
    loggers = [instantiate(lg, _convert_="all") for lg in cfg.logger.values() if lg is not None]
    callbacks = [
        instantiate(c, _convert_="all")
        for c in cfg.callbacks.values()
        # LearningRateMonitor refuses to run without a logger (logger=none)
        if c is not None and (loggers or not str(c.get("_target_", "")).endswith("LearningRateMonitor"))
    ]
    # preemption, exact-resume RNG, NaN/inf-loss stop, the store's record in each checkpoint
    callbacks += runs.training_callbacks(cfg, out, store_record)
    trainer: L.Trainer = instantiate(
        cfg.trainer,
        accelerator=accelerator.resolved,
        precision=precision.resolved,
        callbacks=callbacks,
        logger=loggers or False,
        _convert_="all",
    )
    for lg in loggers:
        resolved = {"resolved": _hardware_record(accelerator, precision, threads)}  # what auto / null became
        lg.log_hyperparams(_flat({**OmegaConf.to_container(cfg, resolve=True), **resolved}))

    preemption.fit(trainer, module, datamodule=datamodule, ckpt_path=ckpt_path)  # Preempted on a signal

    checkpoint = trainer.checkpoint_callback  # the first ModelCheckpoint: best by val/return
    last = out / "checkpoints" / "last.ckpt"
    chosen = checkpoint.best_model_path if cfg.final_eval.checkpoint == "best" else str(last)
    if not chosen:
        log.warning("no best checkpoint (validation never ran?): evaluating %s", last)
        chosen = str(last)
    module.to(accelerator.device)  # Lightning's teardown moved it to the CPU: evaluate on the device
    state = torch.load(chosen, map_location=module.device, weights_only=False)
    module.load_state_dict(state["state_dict"])
    signals = list(cfg.get("preemption", {}).get("signals", preemption.DEFAULT_SIGNALS) or [])
    with preemption.final_evaluation_signals(signals, out / "checkpoints", runs.resume_command(cfg)):
        train_levels = plan["train_levels"]["levels"] if plan and "train_levels" in plan else None
        splits = evaluate_splits(
            module, cfg, list(cfg.final_eval.splits), cfg.final_eval.episodes, train_levels=train_levels
        )

    results = {
        "schema_version": 1,
        "package_version": gendgrl.__version__,
        "algo": cfg.algo.name,
        "env": _env_record(cfg),
        "dataset": {
            "name": cfg.dataset.name,
            "store_dir": recorded_path(datamodule.store_dir),
            **datamodule.statistics(),
        },
        "seed": cfg.seed,
        "protocol": OmegaConf.select(cfg, "protocol.name", default="default"),  # docs/protocol.md
        "overrides": runs.task_overrides(),  # what the command set (gendgrl-report tells runs apart by it)
        "normalization": cfg.env.get("normalization", "webshop_reward"),  # WebShop: reward in [0, 1]
        "checkpoint": {
            "path": str(Path(chosen).relative_to(out)) if Path(chosen).is_relative_to(out) else chosen,
            "selected_by": checkpoint.monitor if cfg.final_eval.checkpoint == "best" else "last",
            "epoch": int(state.get("epoch", -1)),
            "global_step": int(state.get("global_step", -1)),
            "val_return": _float_or_none(checkpoint.best_model_score),
        },
        **_hardware_record(accelerator, precision, threads),
        "epochs_trained": trainer.current_epoch,
        "stopped_early": bool(getattr(trainer.early_stopping_callback, "stopped_epoch", 0)),
        "loss_growth": next(c.record() for c in callbacks if isinstance(c, LossGrowth)),
        **({"evaluation": plan} if plan is not None else {}),
        "splits": splits,
        "generalization_gap": generalization_gap(splits),
    }
    atomic_write_json(results_path, results)
    for lg in loggers:
        lg.log_metrics({f"final/{k}/return": v["mean"] for k, v in splits.items()}, step=trainer.global_step)
        lg.finalize("success")
    print_summary(results)
    return results


def resolve_hardware(
    cfg: DictConfig,
) -> tuple[hardware.AcceleratorChoice, hardware.PrecisionChoice, hardware.ThreadChoice]:
    """`trainer.accelerator` (`auto` = a GPU where torch sees one), `trainer.precision` (= `algo.precision`;
    `auto` = from the hardware) and `threads` (null = from the CPU affinity / cgroup quota), resolved once;
    all are logged and recorded in results.json. A job given GPUs that sees none fails here (NoGpuError)."""
    try:
        accelerator = hardware.resolve_accelerator(str(cfg.trainer.accelerator))
        precision = hardware.resolve_precision(
            str(cfg.trainer.precision),
            accelerator=accelerator.resolved,
            bf16_validated=bool(cfg.algo.get("bf16_validated", False)),
        )
        threads = hardware.resolve_threads(cfg.get("threads"))
    except hardware.HardwareConfigError as err:
        if isinstance(err, hardware.NoGpuError):
            raise ConfigError(str(err)) from err
        keys = "trainer.accelerator, trainer.precision / algo.precision, threads"
        raise ConfigError(f"{err} ({keys})") from err
    message = (
        f"accelerator {accelerator.resolved} (requested {accelerator.requested}: {accelerator.reason}); "
        f"precision {precision.resolved} (requested {precision.requested}: {precision.reason}); "
        f"torch threads {threads.resolved} ({threads.reason}); "
        f"OpenMP wait policy {hardware.omp_wait_policy()}"
    )
    log.info(message)
    if not logging.getLogger().handlers:  # train() called without Hydra's logging (the quickstart, tests)
        print(message, flush=True)
    return accelerator, precision, threads


def _hardware_record(
    accelerator: hardware.AcceleratorChoice,
    precision: hardware.PrecisionChoice,
    threads: hardware.ThreadChoice,
) -> dict[str, Any]:
    return {
        "accelerator": accelerator.to_dict(),
        "precision": precision.to_dict(),
        "threads": threads.to_dict(),
        "cpu": hardware.cpu_info().summary(),  # every number names its CPU kind and precision
    }


def _env_record(cfg: DictConfig) -> dict[str, Any]:
    if cfg.env.name == "webshop":  # "game" names the env so gendgrl-report groups WebShop runs too
        from gendgrl.envs.webshop.factory import describe, make_shop

        env = OmegaConf.to_container(cfg.env, resolve=True)
        return {"name": "webshop", "game": "webshop", "shop": describe(make_shop(env), env)}
    return {"name": cfg.env.name, "game": cfg.env.game, "distribution_mode": cfg.env.distribution_mode}


def _float_or_none(x: Any) -> float | None:
    return None if x is None else float(x)


def _flat(d: dict, prefix: str = "") -> dict[str, Any]:
    flat = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            flat.update(_flat(v, key + "/"))
        else:
            flat[key] = v if isinstance(v, int | float | str | bool) else str(v)
    return flat


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
def main(cfg: DictConfig) -> float | None:
    from gendgrl.callbacks.preemption import Preempted

    try:
        results = train(cfg)
    except Preempted as exc:  # a checkpoint was saved; a non-zero exit tells the scheduler
        log.error("%s", exc)
        raise SystemExit(exc.exit_code) from None
    except runs.USER_ERRORS as exc:  # bad input or a NaN loss: one line that names it, no traceback
        if isinstance(exc, runs.RunFolderBusy):  # the folder and its train.log are the live run's
            runs.stop_logging_into(cfg.paths.output_dir)
            log.error("%s: %s", type(exc).__name__, exc)
            raise SystemExit(2) from None
        log.error("%s: %s", type(exc).__name__, exc)
        runs.remove_unstarted_run_folder(cfg)  # a refused command leaves no run folder behind
        raise SystemExit(2) from None
    val = results["splits"].get("val")
    return val["normalized_mean"] if val else None  # what a Hydra sweeper optimizes


if __name__ == "__main__":
    main()
