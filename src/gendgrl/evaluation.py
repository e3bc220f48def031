"""Online evaluation shared by offline training (`gendgrl.train`) and online PPO (`gendgrl.online.ppo`):
roll a policy out on named splits, the generalization gap, and the summary table printed after a run."""

from __future__ import annotations

from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from gendgrl.config_schema import EVAL_ACTION_SELECTION, TRAIN_LEVELS  # declared once, checked there
from gendgrl.envs import procgen


class EvaluationPlanError(ValueError):
    """An evaluation setting that cannot be carried out (found before training)."""


def evaluation_plan(cfg: DictConfig, own_rule: str | None, data_levels: Any) -> dict[str, Any]:
    """How this run evaluates, decided once before training and recorded in results.json ("evaluation"):

    - the action rule, for validation and every final split alike. `auto`: each algorithm's own (`own_rule`,
      its `algo.module.action_selection`), except on data from one level, where every method samples from
      the softmax of its scores: a level plays deterministically, so a deterministic rule there replays one
      trajectory and its "interval" is a point (docs/protocol.md, row 23);
    - the levels of the "train" split: `data` = the training levels its data covers (a run on 10,000
      transitions of [0, 200) sees about a third of them), `split` = all of `env.splits.train`."""
    rule = str(cfg.get("eval_action_selection", "auto"))
    if rule not in EVAL_ACTION_SELECTION:
        raise EvaluationPlanError(
            f"eval_action_selection={rule!r}; valid: {', '.join(EVAL_ACTION_SELECTION)}"
        )
    source = str(cfg.final_eval.get("train_levels", "data"))
    if source not in TRAIN_LEVELS:
        raise EvaluationPlanError(f"final_eval.train_levels={source!r}; valid: {', '.join(TRAIN_LEVELS)}")
    train_split = procgen.LevelSplit.from_config(dict(cfg.env.splits.train))
    levels = np.unique(np.asarray(data_levels, np.int64))
    inside = levels[train_split.contains(levels)] if len(levels) else levels
    own = own_rule
    if rule == "auto":
        if len(levels) == 1 and own != "sample":
            mode, why = (
                "sample",
                f"auto: the data covers one level ({int(levels[0])}), where a deterministic rule replays one "
                "trajectory",
            )
        else:
            mode, why = own, "auto: the algorithm's own rule (algo.module.action_selection)"
    elif rule == "algorithm":
        mode, why = own, "the algorithm's own rule (algo.module.action_selection)"
    else:
        mode, why = rule, "eval_action_selection"
    plan: dict[str, Any] = {"action_selection": mode, "action_selection_reason": why}
    if "train" in cfg.final_eval.splits:
        if source == "data":
            if len(inside) == 0:
                raise EvaluationPlanError(
                    "final_eval.train_levels=data, but the training data covers no level of env.splits.train "
                    f"[{train_split.low}, {train_split.high}): set env.splits.train to the data's levels, or "
                    "final_eval.train_levels=split"
                )
            plan["train_levels"] = {"source": "data", "count": int(len(inside)), "levels": inside.tolist()}
        else:
            plan["train_levels"] = {"source": "split", "count": train_split.num_levels, "levels": None}
    return plan


def apply_action_selection(module: Any, plan: dict[str, Any]) -> None:
    """Make the module act by the plan's rule (its `act` reads `action_selection` at every call)."""
    if plan["action_selection"] is not None and hasattr(module, "action_selection"):
        module.action_selection = plan["action_selection"]


def evaluate_splits(
    module: Any,
    cfg: DictConfig,
    splits: list[str],
    episodes: int,
    train_levels: list[int] | None = None,
) -> dict[str, Any]:
    """Roll `module` out on each split; per-episode returns, lengths, levels and trajectory digests, raw and
    normalized means, and how many distinct trajectories the episodes were.

    `train_levels` (the levels the training data covers, `evaluation_plan`) replaces the "train" split's
    range: its episodes draw from those levels, under the same seeded generator.
    The policy acts on the device it is on (train.py puts the module back on the training device after
    `fit`; a PPO policy follows its model), one batched call per step; the environments step on the CPU."""
    if cfg.env.name == "webshop":  # every goal of each split once: score, success rate (gendgrl.envs.webshop)
        from gendgrl.envs.webshop.factory import evaluate_splits as evaluate_goal_splits

        return evaluate_goal_splits(module, OmegaConf.to_container(cfg.env, resolve=True), splits, cfg.seed)
    results = {}
    for i, name in enumerate(splits):
        split = procgen.LevelSplit.from_config(dict(cfg.env.splits[name]))
        seed = cfg.seed * 1000 + 17 + i  # levels differ per split but are fixed by the run's seed
        if hasattr(module, "seed_actions"):
            module.seed_actions(seed)
        on_data = name == "train" and train_levels is not None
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
            level_pool=train_levels if on_data else None,
        )
        normalized = procgen.normalize(cfg.env.game, result.returns, cfg.env.normalization)
        results[name] = {
            **result.to_dict(),
            "split": {"start": split.start, "stop": split.stop, "any_level": split.any_level},
            "levels_from": "data" if on_data else "split",
            "action_selection": getattr(module, "action_selection", None),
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


def print_summary(results: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(title=f"{results['algo']} on {results['env']['game']} ({results['dataset']['name']})")
    webshop = results["env"]["name"] == "webshop"  # mean = score (reward x 100), normalized = mean reward
    columns = ("split", "episodes", "score", "mean reward", "success %") if webshop else ()
    for col in columns or ("split", "episodes", "return", "normalized", "trajectories"):
        table.add_column(col)
    for name, s in results["splits"].items():
        row = [name, str(len(s["returns"])), f"{s['mean']:.2f}", f"{s['normalized_mean']:.3f}"]
        if webshop:
            row.append(f"{s['success_rate']:.1f}")
        elif "distinct_trajectories" in s:  # "1 (all one)": a point, not a sample
            row.append(f"{s['distinct_trajectories']}{' (all one)' if s['one_trajectory'] else ''}")
        table.add_row(*row)
    Console().print(table)
    for term in results.get("loss_growth", {}).get("diverged", []):
        ratio = results["loss_growth"]["terms"][term]["ratio"]
        Console().print(f"[bold red]{term} grew {ratio:.0f}x during training: the run may have diverged")
    if results["generalization_gap"]:
        gap = results["generalization_gap"]
        Console().print(
            f"generalization gap (train - test): {gap['return']:.2f} ({gap['normalized_return']:.3f})"
        )
