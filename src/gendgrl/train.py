"""Entry point: compose an experiment, train offline, select by validation return, evaluate, write results.

python train.py algo=cql dataset=procgen_expert_1m env.game=miner
gendgrl-train algo=bc dataset=synthetic trainer.max_epochs=2
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import hydra
from hydra.utils import instantiate
from omegaconf import DictConfig, OmegaConf, open_dict

import gendgrl
from gendgrl import config_checks, hardware, quiet, runs
from gendgrl.config_checks import module_config, validate
from gendgrl.errors import ConfigError
from gendgrl.evaluation import (
    EvaluationPlanError,
    apply_action_selection,
    evaluate_splits,
    evaluation_plan,
    generalization_gap,
    print_summary,
)
from gendgrl.utils import atomic_write_bytes, atomic_write_json, recorded_path, seed_everything

# torch and Lightning are imported inside train() and main(), once a run starts: `--help`, `--cfg` and
# Hydra's config errors answer without them (benchmarks/bench_startup.py).
if TYPE_CHECKING:
    import lightning as L

log = logging.getLogger(__name__)
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def train(cfg: DictConfig) -> dict[str, Any]:
    """Start-up in one pass (each step done before the next begins; nothing is written before step 3),
    then training, checkpoint selection, the final evaluation and results.json."""
    from gendgrl.callbacks import preemption  # imports Lightning

    quiet.lightning_logs_once()  # Lightning came after Hydra's logging: its lines print once, in train.log
    algo_cls = validate(cfg)  # 1. values: the table, then what needs the classes (gendgrl.config_checks)
    machine = hardware.resolve_run(cfg)  # 2. accelerator, precision, threads (gendgrl.hardware)
    out = Path(cfg.paths.output_dir)
    start = runs.prepare_run_folder(cfg, out)  # 3. claim the folder; overwrite, finished or resume (runs)
    if start.finished is not None:
        return start.finished
    _log(machine.describe())
    datamodule, plan, store_record = _open_data(cfg, algo_cls, out, start.ckpt_path)  # 4. build
    out.mkdir(parents=True, exist_ok=True)
    runs.record_invocation(out)  # results.json "run_time": the run's time over all its invocations
    atomic_write_bytes(out / "config_resolved.yaml", OmegaConf.to_yaml(cfg, resolve=True).encode())
    hardware.apply_threads(machine.threads)
    if machine.accelerator.resolved == "cpu":  # activations live in host memory: reuse its pages
        log.info("%s", hardware.keep_freed_memory())
    seed_everything(cfg.seed)
    module = _build_module(cfg, datamodule, plan, start.ckpt_path)
    trainer, loggers = _build_trainer(cfg, out, machine, store_record)

    preemption.fit(trainer, module, datamodule=datamodule, ckpt_path=start.ckpt_path)  # Preempted on a signal

    results = _final_evaluation(cfg, out, machine, module, datamodule, trainer, plan)
    atomic_write_json(out / "results.json", results)
    for lg in loggers:
        splits = results["splits"]
        lg.log_metrics({f"final/{k}/return": v["mean"] for k, v in splits.items()}, step=trainer.global_step)
        lg.finalize("success")
    print_summary(results)
    return results


def _open_data(
    cfg: DictConfig, algo_cls: type, out: Path, ckpt_path: str | None
) -> tuple[Any, dict | None, dict | None]:
    """The DataModule with its store open and checked against the run (Procgen: the store's game, the store
    a resumed run trained on), the evaluation plan (Procgen: the action rule and the train split's levels)
    and the store's record for every checkpoint."""
    with open_dict(cfg):  # config_resolved.yaml records the batches the run trains on
        cfg.dataset.batch_kind = algo_cls.batch_kind
    datamodule = instantiate(cfg.dataset, _convert_="all")
    datamodule.check_available()  # before the model, the env or any data
    if cfg.env.name != "procgen":
        return datamodule, None, None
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
    return datamodule, plan, store_record


def _build_module(cfg: DictConfig, datamodule: Any, plan: dict | None, ckpt_path: str | None) -> Any:
    module = instantiate(module_config(cfg), _convert_="all")
    if plan is not None:
        apply_action_selection(module, plan)  # validation and the final splits alike
    if hasattr(module, "configure_from_data"):
        datamodule.setup()
        module.configure_from_data(datamodule)
    if ckpt_path is not None:  # before the trainer and loggers write anything
        runs.check_checkpoint_fits(ckpt_path, module)
    return module


def _build_trainer(
    cfg: DictConfig, out: Path, machine: hardware.RunHardware, store_record: dict | None
) -> tuple[L.Trainer, list]:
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
        accelerator=machine.accelerator.resolved,
        precision=machine.precision.resolved,
        callbacks=callbacks,
        logger=loggers or False,
        _convert_="all",
    )
    for lg in loggers:
        resolved = {"resolved": machine.record()}  # what auto / null became
        lg.log_hyperparams(_flat({**OmegaConf.to_container(cfg, resolve=True), **resolved}))
    return trainer, loggers


def _final_evaluation(
    cfg: DictConfig,
    out: Path,
    machine: hardware.RunHardware,
    module: Any,
    datamodule: Any,
    trainer: L.Trainer,
    plan: dict | None,
) -> dict[str, Any]:
    """Load the selected checkpoint, evaluate it on `final_eval.splits`; the run's results.json record."""
    import torch

    from gendgrl.callbacks import preemption
    from gendgrl.callbacks.finite_loss import LossGrowth

    checkpoint = trainer.checkpoint_callback  # the first ModelCheckpoint: best by val/return
    last = out / "checkpoints" / "last.ckpt"
    chosen = checkpoint.best_model_path if cfg.final_eval.checkpoint == "best" else str(last)
    if not chosen:
        log.warning("no best checkpoint (validation never ran?): evaluating %s", last)
        chosen = str(last)
    module.to(machine.accelerator.device)  # Lightning's teardown moved it to the CPU: evaluate on the device
    state = torch.load(chosen, map_location=module.device, weights_only=False)
    module.load_state_dict(state["state_dict"])
    signals = list(cfg.get("preemption", {}).get("signals", preemption.DEFAULT_SIGNALS) or [])
    with preemption.final_evaluation_signals(signals, out / "checkpoints", runs.resume_command(cfg)):
        train_levels = plan["train_levels"]["levels"] if plan and "train_levels" in plan else None
        splits = evaluate_splits(
            module, cfg, list(cfg.final_eval.splits), cfg.final_eval.episodes, train_levels=train_levels
        )
        also = _also_evaluated(cfg, module, plan, train_levels)
    loss_growth = next(c for c in trainer.callbacks if isinstance(c, LossGrowth))
    return {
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
        **machine.record(),
        "epochs_trained": trainer.current_epoch,
        "stopped_early": bool(getattr(trainer.early_stopping_callback, "stopped_epoch", 0)),
        "loss_growth": loss_growth.record(),
        **({"evaluation": plan} if plan is not None else {}),
        "splits": splits,
        "generalization_gap": generalization_gap(splits),
        **({"also_evaluated": also} if also is not None else {}),
        "run_time": runs.run_time(out, time.time()),
    }


def _also_evaluated(
    cfg: DictConfig, module: Any, plan: dict | None, train_levels: list[int] | None
) -> dict[str, Any] | None:
    """`final_eval.also_action_selection`: the same checkpoint, splits and levels (the same seeds) under a
    second rule. A rule that is already the run's own is not played twice."""
    rule = cfg.final_eval.get("also_action_selection")
    if rule is None or plan is None or not hasattr(module, "action_selection"):
        return None
    if rule == plan["action_selection"]:
        return {"action_selection": rule, "same_as_first": True}
    first = module.action_selection
    module.action_selection = rule
    try:
        splits = evaluate_splits(
            module, cfg, list(cfg.final_eval.splits), cfg.final_eval.episodes, train_levels=train_levels
        )
    finally:
        module.action_selection = first
    return {
        "action_selection": rule,
        "same_as_first": False,
        "splits": splits,
        "generalization_gap": generalization_gap(splits),
    }


def _log(message: str) -> None:
    log.info(message)
    if not logging.getLogger().handlers:  # train() called without Hydra's logging (the quickstart, tests)
        print(message, flush=True)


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
