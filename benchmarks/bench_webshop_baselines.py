"""WebShop baselines on the default generated shop: random clicking, the rule baseline, the scripted expert.

    python -m benchmarks.run_all webshop_baselines           # 5,000 products, the default shop
    python -m benchmarks.bench_webshop_baselines --quick     # 1,000 products, fewer goals (a smoke run)

The shop is the default one (`conf/env/webshop.yaml`: 5,000 generated products, seed 0, human goals, the
spaCy tagger, BM25 search), built from scratch in a temporary folder and timed (the tagger is loaded
before the clock starts: it is shared by every shop of a process). Every baseline plays the
baselines' environment (`WebShopEnv.baseline`: x10 reward, 100 steps, the >20-action reduction) once per goal
of the test, validation and train_eval splits (train_eval: the training goals the paper reports):

    random   the query of env.query (rule), then a uniformly random valid action on every page
             (`RandomClickPolicy`), one run per seed in RANDOM_SEEDS
    rule     WebShop's rule baseline: search the instruction text (the wrapper's last search action, what
             test.py does with --bart 0), click the first result, buy with the default options (none selected)
    reader   a heuristic that knows only what the pages show: the rule query, the first page's result
             whose title has the most instruction words and a price under the limit, the option values the
             instruction names (how far reading titles, prices and options gets without the goal)
    expert   the scripted expert without noise (`ScriptedExpert(ExpertNoise())`): knows the goal

Score = mean reward x 100, success = % of episodes with reward 1 (the paper's WebShop metrics). The real
WebShop (Yao et al. 2022, Table 2): rule 45.6 score / 9.6% success, human experts 82.1 / 59.6%. The rule and
expert rows also give the mean of each reward term of their purchases, to see where points are lost.
"""

from __future__ import annotations

import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

from gendgrl.envs.webshop import Shop, WebShopEnv, get_reward, load_catalogue, write_catalogue
from gendgrl.envs.webshop.expert import ExpertNoise, ScriptedExpert
from gendgrl.envs.webshop.generator import DEFAULT_PRODUCTS
from gendgrl.envs.webshop.queries import rule_query
from gendgrl.envs.webshop.rollout import (
    RandomClickPolicy,
    choice_decider,
    rule_decider,
    run_episode,
    summarize,
)
from gendgrl.envs.webshop.tagger import DEFAULT_TAGGER, get_tagger

RANDOM_SEEDS = (0, 1, 2)
REAL_WEBSHOP = {  # Yao et al. 2022, Table 2 (test goals of the real shop)
    "rule": {"score": 45.6, "success_rate": 9.6},
    "human_expert": {"score": 82.1, "success_rate": 59.6},
}
_TERMS = ("r_type", "r_att", "r_option", "r_price")


class Reader:
    """A decider that reads the pages: titles, prices and option values (see the module docstring)."""

    def __init__(self):
        self._clicks: list[str] | None = None

    def decide(self, env: WebShopEnv) -> str:
        kind, valid = env.page_kind, env.valid_actions()
        instruction = env.goal["instruction_text"].lower()
        if kind == "search":
            self._clicks = None
            return f"search[{rule_query(instruction)}]"
        if kind == "results":
            items = [a for a in valid if a.startswith("click[item - ")]
            if not items:
                return "click[back to search]"
            return max(items, key=lambda a: _title_score(_product(env, a), instruction))
        if kind == "item":
            if self._clicks is None:  # for each option, its longest value that the instruction names
                named = instruction.replace("/", " | ")
                options = env.shop.catalogue.by_asin[env._session.asin]["options"]
                values = [[v for v in vs if v in named] for vs in options.values()]
                self._clicks = [f"click[{max(vs, key=len)}]" for vs in values if vs]
            while self._clicks:
                click = self._clicks.pop(0)
                if click in valid:
                    return click
            return "click[buy now]"
        return "click[< prev]"


def _product(env: WebShopEnv, item_action: str) -> dict:
    """The product a 'click[item - <title>]' action opens (its title and price are on the results page)."""
    lower_asin = env.shop.item_names[1][item_action[len("click[item - ") : -1]]
    return env.shop.catalogue.by_asin[env.shop.catalogue.by_lower_asin[lower_asin]]


def _title_score(product: dict, instruction: str) -> float:
    """Share of the title's words in the instruction, minus 1 when even the lowest price is over the limit."""
    limit = re.search(r"price lower than ([\d.]+) dollars", instruction)
    title = set(_words(product["Title"]))
    score = len(title & set(_words(instruction))) / max(1, len(title))
    return score - (1.0 if limit and product["pricing"][0] > float(limit.group(1)) else 0.0)


def _words(text: str) -> list[str]:
    return re.findall(r"[a-z0-9]+", text.lower())


def build_shop(products: int, tmp: Path, seed: int = 0) -> tuple[Shop, dict]:
    """The default shop from scratch, with the time of each stage (generate + write, load, goals + index)."""
    get_tagger(DEFAULT_TAGGER)
    start = time.perf_counter()
    directory = write_catalogue(tmp / "catalogue", num_products=products, seed=seed)
    written = time.perf_counter()
    catalogue = load_catalogue(directory)
    loaded = time.perf_counter()
    shop = Shop(catalogue, cache_dir=tmp / "search", tagger=DEFAULT_TAGGER)
    built = time.perf_counter()
    timing = {"generate_s": written - start, "load_s": loaded - written, "goals_and_index_s": built - loaded,
              "total_s": built - start}  # fmt: skip
    return shop, timing


def _terms(env: WebShopEnv, result) -> dict | None:
    """The reward terms of the episode's purchase (None when it bought nothing)."""
    if not result.purchased:
        return None
    session, shop = env._session, env.shop
    product, price = shop.catalogue.by_asin[session.asin], shop.product_prices[session.asin]
    _, info = get_reward(product, session.goal, price, session.options, verbose=True, tagger=shop.tagger)
    info["bought_target"] = session.asin == session.goal["asin"]
    return info


def _run(env: WebShopEnv, goals: list[int], decide) -> dict:
    results, terms = [], []
    for g in goals:
        result = run_episode(env, g, decide)
        results.append(result)
        terms.append(_terms(env, result))
    summary = summarize(results)
    bought = [t for t in terms if t is not None]
    means = {
        k: statistics.fmean(float(t[k]) for t in bought if k in t)
        for k in _TERMS
        if any(k in t for t in bought)
    }
    means["bought_target"] = 100 * statistics.fmean(t["bought_target"] for t in bought) if bought else 0.0
    return {k: summary[k] for k in ("episodes", "score", "success_rate", "purchase_rate", "mean_steps")} | {
        "purchase_terms": means
    }


def evaluate_baselines(shop: Shop, goals: list[int], random_seeds=RANDOM_SEEDS) -> dict:
    rows = {}
    runs = []
    for seed in random_seeds:
        env = WebShopEnv.baseline(shop, seed=seed)
        runs.append(_run(env, goals, choice_decider(RandomClickPolicy(seed), rule_query)))
    rows["random"] = {
        "score": statistics.fmean(r["score"] for r in runs),
        "success_rate": statistics.fmean(r["success_rate"] for r in runs),
        "score_per_seed": [r["score"] for r in runs],
        "success_per_seed": [r["success_rate"] for r in runs],
        "episodes": sum(r["episodes"] for r in runs),
        "seeds": list(random_seeds),
        "purchase_rate": statistics.fmean(r["purchase_rate"] for r in runs),
        "mean_steps": statistics.fmean(r["mean_steps"] for r in runs),
        "purchase_terms": {
            k: statistics.fmean(r["purchase_terms"][k] for r in runs) for k in runs[0]["purchase_terms"]
        },
    }
    rows["rule"] = _run(WebShopEnv.baseline(shop, seed=0), goals, rule_decider)
    rows["reader"] = _run(WebShopEnv.baseline(shop, seed=0), goals, Reader().decide)
    expert = ScriptedExpert(ExpertNoise(), seed=0)
    rows["expert"] = _run(WebShopEnv.baseline(shop, seed=0), goals, expert.decide)
    return rows


def _print_table(split: str, rows: dict) -> None:
    print(f"\n{split}: {rows['rule']['episodes']} goals (random: {len(rows['random']['seeds'])} seeds)")
    print(f"{'baseline':<10}{'score':>8}{'success %':>11}{'bought %':>10}{'steps':>7}")
    for name, row in rows.items():
        print(f"{name:<10}{row['score']:>8.1f}{row['success_rate']:>11.1f}{row['purchase_rate']:>10.1f}"
              f"{row['mean_steps']:>7.1f}")  # fmt: skip
    print("real WebShop: rule 45.6 / 9.6%, human experts 82.1 / 59.6% (score / success)")
    for name, row in rows.items():
        terms = row["purchase_terms"]
        print(f"  {name} purchases: " + ", ".join(f"{k} {v:.2f}" for k, v in terms.items()))


def main(quick: bool = False) -> dict:
    products = 1000 if quick else DEFAULT_PRODUCTS
    seeds = RANDOM_SEEDS[:1] if quick else RANDOM_SEEDS
    with tempfile.TemporaryDirectory() as tmp:
        shop, timing = build_shop(products, Path(tmp))
        print(f"shop: {products} products, {len(shop.goals)} goals, tagger {shop.tagger.name}; built in "
              f"{timing['total_s']:.1f} s (generate {timing['generate_s']:.1f}, load {timing['load_s']:.1f}, "
              f"goals + index {timing['goals_and_index_s']:.1f})", flush=True)  # fmt: skip
        splits = shop.goals.splits()
        result = {"products": products, "catalogue_seed": 0, "goals": len(shop.goals),
                  "shop": shop.describe(), "build": timing, "random_seeds": list(seeds),
                  "real_webshop": REAL_WEBSHOP, "splits": {}}  # fmt: skip
        for name in ("test", "validation", "train_eval"):
            goals = list(splits[name].indices())[: 40 if quick else None]
            start = time.perf_counter()
            rows = evaluate_baselines(shop, goals, seeds)
            result["splits"][name] = {"goals": [splits[name].start, splits[name].start + len(goals)],
                                      "seconds": time.perf_counter() - start, **rows}  # fmt: skip
            _print_table(f"{name} goals [{splits[name].start}, {splits[name].start + len(goals)})", rows)
    return result


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
