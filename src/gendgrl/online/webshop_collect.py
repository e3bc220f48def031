"""WebShop datasets without the human file: recipes (conf/recipe/webshop_*.yaml) that write a JSONL dataset.

    kind: reader   the page-reading demonstrator (gendgrl.envs.webshop.reader), the default: it sees what a
                   policy sees (instruction and page), noise knobs ("human" = calibrated)
    kind: expert   the omniscient scripted expert (gendgrl.envs.webshop.expert): it knows the target product
                   and pages on until it shows, so its labels depend on what a policy cannot see; an upper
                   bound, not training data a page-only policy can learn product choices from
    kind: il       a trained BC policy (a Lightning checkpoint of gendgrl.algos.webshop.WebShopBC) rolled out
                   with softmax sampling, as gen_dgrl made its IL datasets from WebShop's IL checkpoint
Each plays `episodes` episodes on goals of `split` (the training goals), each goal once before any repeats,
in a seeded order, with the query source of the env config (the IL policy) or its own queries; then
`validation_episodes` (default 0) on validation goals, written after them: held out from training
(`dataset.train_split`), BC's choice accuracy on them is its `val/accuracy_<kind>`.

    run_recipe({"kind": "reader", "episodes": 400, "noise": "human"}, env_cfg, "data/webshop/reader.jsonl")

`<out>.recipe.json` beside the file records the recipe, the shop, the dataset's score, success rate and
purchase rate, and `labels`: what a page-only policy can learn from it (`reader.label_statistics`: the share
of `next >` labels on results pages, a page-only matcher's agreement with the labels).
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from gendgrl.data.webshop_episodes import write_episodes
from gendgrl.utils import atomic_write_json

log = logging.getLogger(__name__)
RECIPE_KINDS = ("reader", "expert", "il")


class RecipeError(ValueError):
    pass


def goal_order(split, episodes: int, seed: int) -> list[int]:
    """`episodes` goal indices of `split`: a seeded permutation, repeated (reshuffled) when more are asked."""
    rng = np.random.default_rng(seed)
    goals: list[int] = []
    while len(goals) < episodes:
        goals += [int(g) for g in rng.permutation(np.arange(split.start, split.stop))]
    return goals[:episodes]


def _noise(spec: Any, kind: str):
    from gendgrl.envs.webshop.expert import ExpertNoise
    from gendgrl.envs.webshop.reader import ReaderNoise

    noise_class = ReaderNoise if kind == "reader" else ExpertNoise
    if spec in (None, "none"):
        return noise_class()
    if spec == "human":
        return noise_class.human()
    if isinstance(spec, dict):
        fields = set(noise_class.__dataclass_fields__)
        unknown = sorted(set(spec) - fields)
        if unknown:
            raise RecipeError(f"recipe noise has unknown fields {unknown} for kind {kind!r}; "
                              f"choose among {sorted(fields)}")  # fmt: skip
        try:
            return noise_class(**spec)
        except ValueError as exc:
            raise RecipeError(f"recipe noise: {exc}") from None
    raise RecipeError(
        f"recipe noise {spec!r}: use 'human', 'none' or a mapping of {noise_class.__name__} fields"
    )


def _il_policy(recipe: dict):
    checkpoint = recipe.get("checkpoint")
    if not checkpoint or not Path(checkpoint).is_file():
        raise RecipeError(
            f"the IL recipe needs a BC checkpoint (dataset.generate.checkpoint={checkpoint!r} "
            "does not exist): "
            "train one with `python train.py env=webshop dataset=webshop_expert algo=bc`, then pass "
            "dataset.generate.checkpoint=<run>/checkpoints/<best>.ckpt"
        )
    from gendgrl.algos.webshop import WebShopBC

    try:
        policy = WebShopBC.load_from_checkpoint(checkpoint, map_location="cpu")
    except Exception as exc:  # not a checkpoint, or one of another algorithm: name the file, no traceback
        raise RecipeError(
            f"dataset.generate.checkpoint={checkpoint!r} is not a WebShop BC checkpoint "
            f"({type(exc).__name__}: {str(exc).splitlines()[0][:200] if str(exc) else ''}); pass the "
            "<run>/checkpoints/*.ckpt of `python train.py env=webshop dataset=webshop_expert algo=bc`"
        ) from None
    policy.action_selection = recipe.get("action_selection", "sample")
    policy.seed_actions(int(recipe.get("seed", 0)))
    return policy


def _percent(share: float | None) -> str:
    return "n/a (no results page)" if share is None else f"{100 * share:.1f}%"


def run_recipe(recipe: dict, env_cfg: dict, out: str | Path) -> dict:
    from gendgrl.envs.webshop.expert import ScriptedExpert, recording_env
    from gendgrl.envs.webshop.factory import make_shop, query_fn, shop_splits
    from gendgrl.envs.webshop.reader import PageReader, label_statistics
    from gendgrl.envs.webshop.rollout import choice_decider, run_episode, summarize

    kind = recipe.get("kind")
    if kind not in RECIPE_KINDS:
        raise RecipeError(f"unknown recipe kind {kind!r}; choose one of {RECIPE_KINDS}")
    episodes = int(recipe.get("episodes", 0))
    if episodes < 1:
        raise RecipeError(f"recipe episodes must be >= 1 (got {recipe.get('episodes')!r})")
    split_name = recipe.get("split", "train")
    validation = int(recipe.get("validation_episodes", 0) or 0)
    if validation < 0 or (validation and split_name == "validation"):
        raise RecipeError(
            f"recipe validation_episodes={validation} must be >= 0, and 0 when the recipe's split is "
            "'validation' (they are held out from it)"
        )
    seed = int(recipe.get("seed", 0))
    if kind in ("reader", "expert"):
        noise = _noise(recipe.get("noise", "human"), kind)  # refused before the shop is loaded
    shop = make_shop(env_cfg)
    splits = shop_splits(shop, env_cfg)
    if split_name not in splits:
        raise RecipeError(f"recipe split {split_name!r} is not one of {', '.join(splits)}")
    if validation and len(splits["validation"]) == 0:
        raise RecipeError(
            f"recipe validation_episodes={validation}, but this catalogue has no validation goals "
            f"({len(shop.goals)} goals); set validation_episodes: 0"
        )
    env = recording_env(shop, seed=seed)
    if kind == "reader":
        decide = PageReader(noise, seed=seed).decide
    elif kind == "expert":
        decide = ScriptedExpert(noise, seed=seed).decide
    else:
        decide = choice_decider(_il_policy(recipe), query_fn(env_cfg, shop))
    results = [
        run_episode(env, g, decide, record=True) for g in goal_order(splits[split_name], episodes, seed)
    ]
    held_out = [  # on validation goals: never trained on, BC's held-out choice accuracy (val/accuracy_*)
        run_episode(env, g, decide, record=True) for g in goal_order(splits["validation"], validation, seed)
    ] if validation else []  # fmt: skip
    write_episodes(out, [r.episode for r in results + held_out])
    summary = {k: v for k, v in summarize(results).items() if k not in ("rewards", "goal_indices")}
    record = {"recipe": dict(recipe), "shop": shop.describe(), "split": str(splits[split_name]), **summary,
              "labels": label_statistics([r.episode for r in results])}  # fmt: skip
    if held_out:
        record["validation"] = {"split": str(splits["validation"]), "episodes": len(held_out),
                                "score": summarize(held_out)["score"]}  # fmt: skip
    atomic_write_json(Path(str(out) + ".recipe.json"), record)
    labels = record["labels"]
    log.info("wrote %d %s episodes to %s: score %.1f, success %.1f%%; on results pages `next >` is the label "
             "of %s, a page-only matcher's product of %s", episodes, kind, out, summary["score"],
             summary["success_rate"], _percent(labels["next_share"]),
             _percent(labels["page_matcher_agreement"]))  # fmt: skip
    return record
