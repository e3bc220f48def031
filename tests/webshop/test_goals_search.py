"""Goals (seeded prices, the original's shuffle, splits) and search (BM25, 50 results, cached index)."""

import random

import pytest

from gendgrl.envs.webshop import BM25Search, GoalSplit, build_goals, default_splits
from gendgrl.envs.webshop.catalogue import clean_product
from gendgrl.envs.webshop.goals import PAPER_NUM_GOALS


def test_human_goals_follow_the_original(shop):
    goals = shop.goals
    assert len(goals) > 50 and goals.human_goals
    for goal in goals.goals:
        product = shop.catalogue.by_asin[goal["asin"]]
        price = goals.product_prices[goal["asin"]]
        assert goal["attributes"] and goal["name"] == product["name"] and goal["weight"] == 1
        assert price <= goal["price_upper"] and goal["price_upper"] % 10 == 0
        assert goal["instruction_text"].endswith(f", and price lower than {goal['price_upper']:.2f} dollars")
        assert not goal["instruction_text"].split(", and price")[0].endswith(".")
        lo, hi = product["pricing"][0], product["pricing"][-1]
        assert lo <= price <= hi


def test_prices_are_seeded_and_recorded(shop):
    products = shop.catalogue.products
    a, b, c = (
        build_goals(products, price_seed=0),
        build_goals(products, price_seed=0),
        build_goals(products, price_seed=1),
    )
    assert a.goals == b.goals and a.product_prices == b.product_prices
    assert a.product_prices != c.product_prices
    record = a.record()
    assert record["price_seed"] == 0 and record["shuffle_seed"] == 233 and len(record["goals"]) == len(a)
    assert record["goals"][0]["price"] == a.product_prices[a.goals[0]["asin"]]


def test_shuffle_is_the_originals(shop):
    unshuffled = []
    rng = random.Random(0)
    from gendgrl.envs.webshop.goals import get_human_goals, sample_product_prices

    prices = sample_product_prices(shop.catalogue.products, rng)
    unshuffled = get_human_goals(shop.catalogue.products, prices, rng)
    random.seed(233)
    random.shuffle(unshuffled)  # what the original does, on the global generator
    assert unshuffled == shop.goals.goals


def test_synthetic_goals_enumerate_option_combinations(catalogue_dir, shop):
    from gendgrl.envs.webshop import load_catalogue

    catalogue = load_catalogue(catalogue_dir, human_goals=False)
    goals = build_goals(catalogue.products, human_goals=False)
    expected = 0
    for p in catalogue.products:
        n = 1
        for values in p["options"].values():
            n *= len(values)
        expected += n
    assert len(goals) == expected
    goal = goals.goals[0]
    assert isinstance(goal["goal_options"], dict) and 0 < goal["weight"] <= 1
    if goal["goal_options"]:
        assert " with " in goal["instruction_text"]


def test_splits_scale_with_the_number_of_goals():
    paper = default_splits(PAPER_NUM_GOALS)
    assert (paper["test"].start, paper["test"].stop) == (0, 500)
    assert (paper["validation"].start, paper["validation"].stop) == (500, 1500)
    assert (paper["train"].start, paper["train"].stop) == (1500, PAPER_NUM_GOALS)
    assert (paper["train_eval"].start, paper["train_eval"].stop) == (1500, 2000)
    small = default_splits(2476)
    assert (small["test"].stop, small["validation"].stop) == (102, 307) and small["train"].stop == 2476
    tiny = default_splits(5)
    assert all(len(tiny[name]) >= 1 for name in ("test", "validation", "train"))
    custom = default_splits(100, {"test": 10, "validation": 30})
    assert 9 in custom["test"] and 10 in custom["validation"] and list(custom["train"].indices())[0] == 30
    with pytest.raises(ValueError, match="do not fit"):
        default_splits(100, {"test": 50, "validation": 200})
    with pytest.raises(ValueError, match="start <= stop"):
        GoalSplit("bad", 5, 2)


def test_search_finds_a_product_by_its_name(shop):
    engine = shop.search_engine
    for product in shop.catalogue.products[:30]:
        hits = engine.search(product["name"].lower(), k=50)
        assert 1 <= len(hits) <= 50 and product["asin"] in hits[:10]
    assert engine.search("zzzz qqqq", k=50) == []
    assert engine.search("the and of", k=50) == []  # only Lucene stopwords
    assert len(engine.search("free easy high long lasting", k=50)) == 50  # more than 50 match: the best 50


def _product(asin, name):
    return clean_product(
        {
            "asin": asin,
            "name": name,
            "category": "food",
            "query": "tea",
            "product_category": "Food › Tea",
            "full_description": "",
            "small_description": [],
            "pricing": "$1.00",
            "customization_options": None,
        }
    )


def test_search_ranks_ties_in_index_order_and_caches_the_index(tmp_path):
    products = [
        _product("B0A", "green tea"),
        _product("B0B", "black coffee"),
        _product("B0C", "green tea"),
        _product("B0D", "green green tea"),
    ]
    engine = BM25Search.build(products, cache_dir=tmp_path)
    hits = engine.search("green tea", k=10)
    assert hits == ["B0D", "B0A", "B0C"]  # B0A and B0C tie: by ASIN, as Anserini
    assert engine.search("tea", k=1) == ["B0A"]  # the tie at the k-th place is broken the same way
    assert engine.search("Teas") == ["B0A", "B0C", "B0D"] and engine.search("coffees") == [
        "B0B"
    ]  # Porter stems
    assert len(list(tmp_path.glob("lucene-bm25-*"))) == 1
    again = BM25Search.build(products, cache_dir=tmp_path)  # loads the saved index
    assert again.key == engine.key and again.search("green tea", k=10) == hits
    changed = BM25Search.build(products[:3], cache_dir=tmp_path)
    assert changed.key != engine.key and len(list(tmp_path.glob("lucene-bm25-*"))) == 2


def test_shop_describes_what_results_depend_on(shop):
    info = shop.describe()
    assert info["products"] == 200 and info["goals"] == len(shop.goals) and info["tagger"] == "heuristic-v1"
    assert info["search"].startswith("BM25Search:") and len(info["catalogue"]) == 16
