"""Shops, splits and environments from the `env` config (conf/env/webshop.yaml), one shop per process.

    shop = make_shop(cfg.env)                  # cached: the DataModule, callbacks and final eval share it
    splits = goal_splits(shop, cfg.env)        # {"train": GoalSplit, "val": ..., "test": ...}
    env = eval_env(shop, cfg.env)              # the baselines' view: x10 reward, 100 steps, >20 reduction

Splits: each `env.splits.<name>` names one of the shop's goal splits (test [0,500), validation [500,1500),
train [1500,N), train_eval [1500,2000) on the real 12,087 goals; proportionally smaller on a generated
catalogue, see `gendgrl.envs.webshop.goals.default_splits`), or gives explicit `start`/`stop`.
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from gendgrl.envs.webshop.catalogue import load_catalogue
from gendgrl.envs.webshop.env import Shop, WebShopEnv
from gendgrl.envs.webshop.generator import cache_root, default_catalogue_dir
from gendgrl.envs.webshop.goals import GoalSplit
from gendgrl.envs.webshop.queries import make_query_fn
from gendgrl.envs.webshop.search import PyseriniSearch, pyserini_available
from gendgrl.envs.webshop.tagger import DEFAULT_TAGGER, TAGGER_NAMES

SEARCH_BACKENDS = ("bm25", "pyserini")


class WebShopConfigError(ValueError):
    pass


def catalogue_dir(env: Mapping[str, Any]) -> Path:
    if env.get("catalogue"):
        path = Path(env["catalogue"]).expanduser()
        if not path.is_dir():
            raise WebShopConfigError(
                f"env.catalogue={env['catalogue']!r} is not a folder; give the folder holding "
                "items_shuffle.json, "
                "items_ins_v2.json and items_human_ins.json, or null for the generated catalogue"
            )
        return path
    return default_catalogue_dir(int(env.get("num_products") or 5000), int(env.get("catalogue_seed", 0)))


def check_search(env: Mapping[str, Any]) -> str:
    """`env.search`: bm25 (the built-in Lucene-equal ranking) or pyserini (the original's Anserini engine,
    optional); refused before any catalogue is loaded when the value is unknown or pyserini cannot run."""
    search = str(env.get("search") or "bm25")
    if search not in SEARCH_BACKENDS:
        choices = ", ".join(SEARCH_BACKENDS)
        raise WebShopConfigError(f"env.search={search!r} is unknown; choose one of {choices}")
    if search == "pyserini" and (reason := pyserini_available()) is not None:
        raise WebShopConfigError(
            f"env.search=pyserini cannot run here ({reason}); it needs Java 11+ on PATH, pyserini 0.17.0 "
            "and pyjnius 1.9.0. Or use env.search=bm25: the same results pages "
            "(benchmarks/bench_webshop_ranking.py)"
        )
    return search


def check_env(env: Mapping[str, Any]) -> None:
    """The env values that can be refused before a catalogue is loaded: the search backend, the tagger."""
    check_search(env)
    tagger = str(env.get("tagger") or DEFAULT_TAGGER)
    if tagger not in TAGGER_NAMES:
        raise WebShopConfigError(f"env.tagger={tagger!r} is unknown; choose one of {', '.join(TAGGER_NAMES)}")


@functools.lru_cache(maxsize=4)
def _shop(directory: str, num_products: int | None, human_goals: bool, price_seed: int, tagger: str,
          cache_dir: str | None, search: str) -> Shop:  # fmt: skip
    catalogue = load_catalogue(directory, num_products=num_products, human_goals=human_goals)
    engine = None  # Shop builds (or loads from the cache) its BM25 index
    if search == "pyserini":
        search_dir = Path(cache_dir) if cache_dir is not None else cache_root() / "search"
        engine = PyseriniSearch.build(catalogue.products, cache_dir=search_dir)
    return Shop(catalogue, human_goals=human_goals, price_seed=price_seed, tagger=tagger, cache_dir=cache_dir,
                search_engine=engine)  # fmt: skip


def make_shop(env: Mapping[str, Any]) -> Shop:
    real = bool(env.get("catalogue"))
    search = check_search(env)
    return _shop(
        str(catalogue_dir(env)),
        env.get("num_products") if real else None,  # a generated catalogue is written at its size
        bool(env.get("human_goals", True)),
        int(env.get("price_seed", 0)),
        str(env.get("tagger") or DEFAULT_TAGGER),
        str(env["cache_dir"]) if env.get("cache_dir") else None,
        search,
    )


def shop_splits(shop: Shop, env: Mapping[str, Any]) -> dict[str, GoalSplit]:
    """The shop's own splits by their names: test, validation, train (all training goals) and train_eval."""
    stops = env.get("split_stops")
    return shop.goals.splits(dict(stops) if stops else None)


def goal_splits(shop: Shop, env: Mapping[str, Any]) -> dict[str, GoalSplit]:
    """The evaluation splits of `env.splits` (train = train_eval, val = validation, test = test)."""
    named = shop_splits(shop, env)
    splits = {}
    for name, spec in (env.get("splits") or {}).items():
        spec = dict(spec)
        if spec.get("start") is not None or spec.get("stop") is not None:
            stop = len(shop.goals) if spec.get("stop") is None else int(spec["stop"])
            splits[name] = GoalSplit(name, int(spec.get("start") or 0), min(stop, len(shop.goals)))
        elif spec.get("name") in named:
            splits[name] = named[spec["name"]]
        else:
            raise WebShopConfigError(
                f"env.splits.{name} = {spec}: give name (one of {', '.join(named)}) "
                "or start/stop goal indices"
            )
        if len(splits[name]) == 0:
            raise WebShopConfigError(
                f"env.splits.{name} is empty on this catalogue ({len(shop.goals)} goals)"
            )
    return splits


def eval_env(shop: Shop, env: Mapping[str, Any], seed: int = 0) -> WebShopEnv:
    return WebShopEnv.baseline(shop, step_limit=int(env.get("step_limit", 100)),
                               reduce_actions=bool(env.get("reduce_actions", True)), seed=seed)  # fmt: skip


def query_fn(env: Mapping[str, Any], shop: Shop | None = None):
    spec = dict(env.get("query") or {})
    table = spec.get("table")
    if spec.get("source") == "lookup" and table == "generated":  # a catalogue without human queries
        from gendgrl.envs.webshop.queries import generated_query_map

        table = generated_query_map((shop or make_shop(env)).goals.goals)
    return make_query_fn(spec.get("source", "rule"), table, spec.get("checkpoint"), spec.get("tokenizer"))


def describe(shop: Shop, env: Mapping[str, Any]) -> dict[str, Any]:
    record = shop.describe()
    record["query"] = json.loads(json.dumps(dict(env.get("query") or {}), default=str))
    return record


def evaluate_splits(policy, env: Mapping[str, Any], names: list[str], seed: int = 0) -> dict[str, Any]:
    """Roll `policy` out once per goal of each split; the results in the common schema of results.json.

    `mean` is the score (mean reward x 100, the paper's WebShop score) and `normalized_mean` the mean reward
    in
    [0, 1], so gendgrl-report aggregates WebShop runs like Procgen ones; `success_rate` is the % of episodes
    with reward 1, `purchase_rate` the % ended by a purchase (`never_buys` when none was: a policy that
    pages or browses to the step limit). `eval_goals` (env config) keeps the first N goals of each split.
    """
    from gendgrl.envs.webshop.rollout import evaluate

    shop = make_shop(env)
    splits = goal_splits(shop, env)
    queries = query_fn(env, shop)
    limit = env.get("eval_goals")
    results = {}
    for i, name in enumerate(names):
        split = splits[name]
        goals = list(split.indices())[: int(limit)] if limit else list(split.indices())
        eval_seed = seed * 1000 + 17 + i
        if hasattr(policy, "seed_actions"):
            policy.seed_actions(eval_seed)
        summary = evaluate(policy, eval_env(shop, env, eval_seed), goals, queries, progress=True)
        results[name] = {
            "returns": [r * 10 for r in summary["rewards"]],  # the baselines' x10 episode return
            "goal_indices": summary["goal_indices"],
            "split": {"name": split.name, "start": split.start, "stop": split.stop},
            "eval_seed": eval_seed,
            "mean": summary["score"],
            "std": float(np_std(summary["rewards"]) * 100),
            "normalized_mean": summary["mean_reward"],
            "score": summary["score"],
            "success_rate": summary["success_rate"],
            "purchase_rate": summary["purchase_rate"],  # bought %: episodes ended by a purchase
            "never_buys": summary["purchase_rate"] == 0.0,  # every episode ran to the step limit
            "mean_steps": summary["mean_steps"],
        }
    return results


def np_std(values: list[float]) -> float:
    import numpy as np

    return float(np.std(values)) if values else float("nan")
