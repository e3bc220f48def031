"""WebShop: constructing a `WebShopEnv(click_item_name=True)` over the 5,000-product catalogue, with the
item-name dictionaries built per environment (as before) and shared on the Shop (`Shop.item_names`).

    python -m benchmarks.bench_webshop_env_init          # 5,000 products
    python -m benchmarks.bench_webshop_env_init --quick  # 200 products

Both ways are timed in the same process, in alternating rounds (the machine is shared and noisy): the ratio
is what to read. "Per env" rebuilds the two dictionaries exactly as `WebShopEnv.__init__` did before the
cache; "shared" is today's constructor after the shop's first environment filled the cache.
"""

from __future__ import annotations

import statistics
import sys
import tempfile
import time
from pathlib import Path

from gendgrl.envs.webshop import Shop, WebShopEnv, load_catalogue, write_catalogue


def _per_env_dictionaries(shop: Shop) -> tuple[dict, dict]:
    """What every click_item_name environment built for itself before `Shop.item_names`."""
    asin_to_name = {p["asin"].lower(): p["Title"].lower() for p in shop.catalogue.products}
    return asin_to_name, {v: k for k, v in asin_to_name.items()}


def _per_env(shop: Shop) -> WebShopEnv:
    env = WebShopEnv(shop, click_item_name=False)
    env.click_item_name = True
    env._asin_to_name, env._name_to_asin = _per_env_dictionaries(shop)
    return env


def _time(make, shop: Shop, n: int) -> float:
    start = time.perf_counter()
    for _ in range(n):
        make(shop)
    return (time.perf_counter() - start) / n


def main(quick: bool = False, rounds: int = 7) -> dict:
    num_products = 200 if quick else 5000
    per_round = 20 if quick else 10
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        catalogue = load_catalogue(write_catalogue(tmp / "catalogue", num_products=num_products, seed=0))
        shop = Shop(catalogue, cache_dir=tmp / "search", tagger="heuristic")
        start = time.perf_counter()
        first = WebShopEnv(shop, click_item_name=True)  # fills the shop's cache
        first_s = time.perf_counter() - start
        # the shared dictionaries are the ones a per-env build gives
        assert (first._asin_to_name, first._name_to_asin) == _per_env_dictionaries(shop)
        per_env, shared = [], []
        for _ in range(rounds):
            per_env.append(_time(_per_env, shop, per_round))
            shared.append(_time(lambda s: WebShopEnv(s, click_item_name=True), shop, per_round))
    result = {
        "products": num_products,
        "rounds": rounds,
        "envs_per_round": per_round,
        "per_env_ms": 1000 * statistics.median(per_env),
        "shared_ms": 1000 * statistics.median(shared),
        "first_env_with_cache_fill_ms": 1000 * first_s,
        "ratio_per_env_over_shared": statistics.median(p / s for p, s in zip(per_env, shared)),
    }
    print(
        f"{num_products} products: WebShopEnv(click_item_name=True) {result['per_env_ms']:.2f} ms per env "
        f"(dictionaries per env) vs {result['shared_ms']:.3f} ms (shared on the Shop): "
        f"{result['ratio_per_env_over_shared']:.0f}x; first env (fills the cache) "
        f"{result['first_env_with_cache_fill_ms']:.2f} ms"
    )
    return result


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
