"""Entry point: compose an experiment, train offline, select by validation return, evaluate, write results.

python train.py algo=cql dataset=procgen_expert_1m env.game=miner
gendgrl-train algo=bc dataset=synthetic trainer.max_epochs=2
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import numpy as np
import torch
from hydra.utils import get_class, instantiate
from omegaconf import DictConfig, OmegaConf

import gendgrl
from gendgrl.envs import procgen
from gendgrl.utils import atomic_write_bytes, atomic_write_json, seed_everything

log = logging.getLogger(__name__)
CONF_DIR = Path(__file__).resolve().parents[2] / "conf"
SUPPORTED_ENVS = ("procgen",)


class ConfigError(ValueError):
    pass


def validate(cfg: DictConfig) -> type:
    """Everything that can be checked without loading data; returns the algorithm class."""
    if cfg.env.name not in SUPPORTED_ENVS:
        raise ConfigError(f"unknown env {cfg.env.name!r}; valid choices: {', '.join(SUPPORTED_ENVS)}")
    procgen.check_game(cfg.env.game)
    if cfg.env.normalization not in procgen.NORMALIZATION:
        raise ConfigError(
            f"unknown env.normalization {cfg.env.normalization!r}; valid: {', '.join(procgen.NORMALIZATION)}"
        )
    algo_cls = get_class(cfg.algo.module._target_)
    if cfg.env.name not in algo_cls.supported_envs:
        raise ConfigError(
            f"algorithm {cfg.algo.name!r} does not support env {cfg.env.name!r} "
            f"(it supports: {', '.join(algo_cls.supported_envs)})"
        )
    for split in cfg.final_eval.splits:
        if split not in cfg.env.splits:
            raise ConfigError(f"final_eval.splits has {split!r}; env.splits defines {list(cfg.env.splits)}")
    if cfg.final_eval.checkpoint not in ("best", "last"):
        raise ConfigError("final_eval.checkpoint must be 'best' or 'last'")
    return algo_cls


def _resume_path(cfg: DictConfig, out: Path) -> str | None:
    if cfg.ckpt_path is None:
        return None
    if cfg.ckpt_path == "last":
        last = out / "checkpoints" / "last.ckpt"
        if last.exists():
            return str(last)
        log.warning("ckpt_path=last but %s does not exist: starting from scratch", last)
        return None
    if not Path(cfg.ckpt_path).exists():
        raise ConfigError(f"ckpt_path {cfg.ckpt_path} does not exist")
    return str(cfg.ckpt_path)


def evaluate_splits(module: Any, cfg: DictConfig, splits: list[str], episodes: int) -> dict[str, Any]:
    """Roll `module` out on each split; per-episode returns, lengths and levels, raw and normalized means."""
    results = {}
    for i, name in enumerate(splits):
        split = procgen.LevelSplit.from_config(dict(cfg.env.splits[name]))
        seed = cfg.seed * 1000 + 17 + i  # levels differ per split but are fixed by the run's seed
        if hasattr(module, "seed_actions"):
            module.seed_actions(seed)
        result = procgen.evaluate(
            module,
            cfg.env.game,
            split,
            episodes=episodes,
            num_envs=cfg.final_eval.num_envs,
            seed=seed,
            distribution_mode=cfg.env.distribution_mode,
            max_episode_steps=cfg.env.max_episode_steps,
            progress=True,
        )
        normalized = procgen.normalize(cfg.env.game, result.returns, cfg.env.normalization)
        results[name] = {
            **result.to_dict(),
            "split": {"start": split.start, "stop": split.stop, "any_level": split.any_level},
            "eval_seed": seed,
            "mean": float(np.mean(result.returns)),
            "std": float(np.std(result.returns)),
            "normalized_mean": float(np.mean(normalized)),
        }
    return results


def generalization_gap(splits: dict[str, Any]) -> dict[str, float] | None:
    if "train" not in splits or "test" not in splits:
        return None
    return {
        "return": splits["train"]["mean"] - splits["test"]["mean"],
        "normalized_return": splits["train"]["normalized_mean"] - splits["test"]["normalized_mean"],
    }


def train(cfg: DictConfig) -> dict[str, Any]:
    algo_cls = validate(cfg)
    out = Path(cfg.paths.output_dir)
    results_path = out / "results.json"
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
        for old in (out / "checkpoints").glob("*.ckpt"):
            old.unlink()

    datamodule = instantiate(cfg.dataset, batch_kind=algo_cls.batch_kind, _convert_="all")
    datamodule.check_available()  # before the model, the env or any data

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(out / "config_resolved.yaml", OmegaConf.to_yaml(cfg, resolve=True).encode())
    if cfg.get("threads"):
        torch.set_num_threads(int(cfg.threads))
    seed_everything(cfg.seed)

    module = instantiate(cfg.algo.module, _convert_="all")
    if hasattr(module, "configure_from_data"):
        datamodule.setup()
        module.configure_from_data(datamodule)
    callbacks = [instantiate(c, _convert_="all") for c in cfg.callbacks.values() if c is not None]
    loggers = [instantiate(lg, _convert_="all") for lg in cfg.logger.values() if lg is not None]
    trainer: L.Trainer = instantiate(
        cfg.trainer, callbacks=callbacks, logger=loggers or False, _convert_="all"
    )
    for lg in loggers:
        lg.log_hyperparams(_flat(OmegaConf.to_container(cfg, resolve=True)))

    trainer.fit(module, datamodule=datamodule, ckpt_path=ckpt_path)

    checkpoint = trainer.checkpoint_callback  # the first ModelCheckpoint: best by val/return
    last = out / "checkpoints" / "last.ckpt"
    chosen = checkpoint.best_model_path if cfg.final_eval.checkpoint == "best" else str(last)
    if not chosen:
        log.warning("no best checkpoint (validation never ran?): evaluating %s", last)
        chosen = str(last)
    state = torch.load(chosen, map_location=module.device, weights_only=False)
    module.load_state_dict(state["state_dict"])
    splits = evaluate_splits(module, cfg, list(cfg.final_eval.splits), cfg.final_eval.episodes)

    results = {
        "schema_version": 1,
        "package_version": gendgrl.__version__,
        "algo": cfg.algo.name,
        "env": {"name": cfg.env.name, "game": cfg.env.game, "distribution_mode": cfg.env.distribution_mode},
        "dataset": {
            "name": cfg.dataset.name,
            "store_dir": str(datamodule.store_dir),
            **datamodule.statistics(),
        },
        "seed": cfg.seed,
        "normalization": cfg.env.normalization,
        "checkpoint": {
            "path": str(Path(chosen).relative_to(out)) if Path(chosen).is_relative_to(out) else chosen,
            "selected_by": checkpoint.monitor if cfg.final_eval.checkpoint == "best" else "last",
            "epoch": int(state.get("epoch", -1)),
            "global_step": int(state.get("global_step", -1)),
            "val_return": _float_or_none(checkpoint.best_model_score),
        },
        "epochs_trained": trainer.current_epoch,
        "stopped_early": bool(getattr(trainer.early_stopping_callback, "stopped_epoch", 0)),
        "splits": splits,
        "generalization_gap": generalization_gap(splits),
    }
    atomic_write_json(results_path, results)
    for lg in loggers:
        lg.log_metrics({f"final/{k}/return": v["mean"] for k, v in splits.items()}, step=trainer.global_step)
        lg.finalize("success")
    _print_summary(results)
    return results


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


def _print_summary(results: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{results['algo']} on {results['env']['game']} ({results['dataset']['name']})")
    for col in ("split", "episodes", "return", "normalized"):
        table.add_column(col)
    for name, s in results["splits"].items():
        table.add_row(name, str(len(s["returns"])), f"{s['mean']:.2f}", f"{s['normalized_mean']:.3f}")
    Console().print(table)
    if results["generalization_gap"]:
        gap = results["generalization_gap"]
        Console().print(
            f"generalization gap (train - test): {gap['return']:.2f} ({gap['normalized_return']:.3f})"
        )


@hydra.main(version_base="1.3", config_path=str(CONF_DIR), config_name="train")
def main(cfg: DictConfig) -> float | None:
    results = train(cfg)
    val = results["splits"].get("val")
    return val["normalized_mean"] if val else None  # what a Hydra sweeper optimizes


if __name__ == "__main__":
    main()
