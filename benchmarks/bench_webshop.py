"""WebShop: environment steps per second, and search latency over a large generated catalogue.

    python -m benchmarks.bench_webshop          # 5,000-product env, 100k-product search
    python -m benchmarks.bench_webshop --quick  # 200-product env, 5k-product search

Everything runs in a temporary cache folder; timings are wall-clock on this (shared, noisy) machine.
"""

from __future__ import annotations

import random
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from gendgrl.envs.webshop import BM25Search, Catalogue, Shop, WebShopEnv, load_catalogue, write_catalogue
from gendgrl.envs.webshop.catalogue import clean_product, is_valid_asin
from gendgrl.envs.webshop.generator import generate_records


def _env_steps(shop: Shop, episodes: int, seed: int = 0) -> dict:
    """A random policy over the baseline's valid actions (searching with the instruction, as `--bart 0`)."""
    env = WebShopEnv.baseline(shop)
    rng = random.Random(seed)
    timings = {"search": [], "click": []}
    rewards = []
    for _ in range(episodes):
        _, info = env.reset()
        terminated = truncated = False
        while not (terminated or truncated):
            valid = info["valid_actions"]
            # Favour buying late so episodes visit several pages.
            action = valid[-1] if valid[0].startswith("search[") else rng.choice(valid)
            t = time.perf_counter()
            _, reward, terminated, truncated, info = env.step(action)
            timings["search" if action.startswith("search[") else "click"].append(time.perf_counter() - t)
        rewards.append(reward / 10)
    steps = sum(map(len, timings.values()))
    total = sum(map(sum, timings.values()))
    return {
        "episodes": episodes,
        "steps": steps,
        "steps_per_s": steps / total,
        "click_ms": 1000 * float(np.mean(timings["click"])),
        "search_step_ms": 1000 * float(np.mean(timings["search"])),
        "mean_reward": float(np.mean(rewards)),
    }


def _search_latency(num_products: int, cache_dir: Path, queries: int = 200) -> dict:
    t = time.perf_counter()
    raw, attributes, human = generate_records(num_products, seed=0)
    seen, products = set(), []
    for r in raw:
        if is_valid_asin(r["asin"]) and r["asin"] not in seen:
            seen.add(r["asin"])
            products.append(clean_product(r, attributes.get(r["asin"]), human.get(r["asin"])))
    generate_s = time.perf_counter() - t
    t = time.perf_counter()
    engine = BM25Search.build(products, cache_dir=cache_dir)
    index_s = time.perf_counter() - t
    t = time.perf_counter()
    BM25Search.build(products, cache_dir=cache_dir)
    cached_s = time.perf_counter() - t

    rng = random.Random(1)
    instructions = [ins["instruction"].lower() for entries in human.values() for ins in entries]
    short = [f"{rng.choice(p['Attributes'])} {p['query']}" for p in rng.sample(products, queries // 2)]
    texts = rng.sample(instructions, queries - len(short)) + short
    latencies = []
    for text in texts:
        t = time.perf_counter()
        engine.search(text, k=50)
        latencies.append(time.perf_counter() - t)
    ms = 1000 * np.array(latencies)
    return {
        "products": len(products),
        "generate_s": generate_s,
        "index_s": index_s,
        "index_cached_s": cached_s,
        "query_ms_mean": float(ms.mean()),
        "query_ms_p50": float(np.percentile(ms, 50)),
        "query_ms_p95": float(np.percentile(ms, 95)),
    }


def main(quick: bool = False) -> dict:
    env_products, search_products, episodes = (200, 5_000, 30) if quick else (5_000, 100_000, 200)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        directory = write_catalogue(tmp / "catalogue", env_products, seed=0)
        catalogue: Catalogue = load_catalogue(directory)
        shop = Shop(catalogue, cache_dir=tmp / "search", tagger="heuristic")
        setup_s = time.perf_counter() - t
        env = _env_steps(shop, episodes)
        search = _search_latency(search_products, tmp / "search-big")
    results = {"env": {"products": env_products, "goals": len(shop.goals), "setup_s": setup_s, **env},
               "search": search}  # fmt: skip

    print(f"WebShop environment ({env_products} products, {len(shop.goals)} goals, setup {setup_s:.1f} s)")
    print(f"  {'episodes':>9} {'steps':>7} {'steps/s':>9} {'click ms':>9} {'search ms':>10} {'reward':>7}")
    print(f"  {env['episodes']:>9} {env['steps']:>7} {env['steps_per_s']:>9.0f} {env['click_ms']:>9.3f} "
          f"{env['search_step_ms']:>10.2f} {env['mean_reward']:>7.3f}")  # fmt: skip
    print(f"Search (Lucene-equal BM25; {search['products']} products)")
    print(f"  {'generate s':>10} {'index s':>8} {'cached s':>9} {'mean ms':>8} {'p50 ms':>7} {'p95 ms':>7}")
    s = search
    print(f"  {s['generate_s']:>10.1f} {s['index_s']:>8.1f} {s['index_cached_s']:>9.1f} "
          f"{s['query_ms_mean']:>8.2f} {s['query_ms_p50']:>7.2f} {s['query_ms_p95']:>7.2f}")  # fmt: skip
    return results


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
