"""The generated shop is as hard as the real WebShop: look-alike products that differ in the attributes,
options and price an instruction asks for, ranked beside the goal by search, so the rule baseline scores
about its 45.6 on the real shop, random clicking less, a heuristic that reads titles, prices and options far
more, and the scripted expert (which knows the goal) near 100.

`benchmarks/bench_webshop_baselines.py` measures the same with the spaCy tagger and three random seeds; here
the heuristic tagger keeps the test free of optional dependencies (on this shop they give the same scores)."""

from collections import defaultdict

import pytest

from benchmarks.bench_webshop_baselines import Reader
from gendgrl.envs.webshop import Shop, WebShopEnv, load_catalogue, write_catalogue
from gendgrl.envs.webshop.expert import ExpertNoise, ScriptedExpert
from gendgrl.envs.webshop.generator import (
    _MARKETING,
    _MARKETING_ANY,
    CATEGORIES,
    DEFAULT_PRODUCTS,
    generate_records,
    seller_spelling,
)
from gendgrl.envs.webshop.queries import rule_query
from gendgrl.envs.webshop.reward import get_attribute_reward, token_set_ratio
from gendgrl.envs.webshop.rollout import (
    RandomClickPolicy,
    choice_decider,
    rule_decider,
    run_episode,
    summarize,
)

REAL_RULE_SCORE = 45.6  # WebShop (Yao et al. 2022), Table 2: search the instruction, buy the first result


@pytest.fixture(scope="module")
def default_shop(tmp_path_factory):
    """The default generated shop (5,000 products, seed 0), as `Shop.default()` builds it."""
    directory = write_catalogue(tmp_path_factory.mktemp("default") / "catalogue", DEFAULT_PRODUCTS, seed=0)
    return Shop(load_catalogue(directory), cache_dir=tmp_path_factory.mktemp("search"), tagger="heuristic")


def _score(shop: Shop, goals: list[int], decide, seed: int = 0) -> float:
    env = WebShopEnv.baseline(shop, seed=seed)
    return summarize([run_episode(env, g, decide) for g in goals])["score"]


def test_baselines_on_the_default_shop_score_as_on_the_real_one(default_shop):
    goals = list(default_shop.goals.splits()["test"].indices())
    rule = _score(default_shop, goals, rule_decider)
    expert = _score(default_shop, goals, ScriptedExpert(ExpertNoise(), seed=0).decide)
    random_click = _score(default_shop, goals, choice_decider(RandomClickPolicy(0), rule_query))
    reader = _score(default_shop, goals, Reader().decide)
    print(f"random {random_click:.1f}, rule {rule:.1f}, reader {reader:.1f}, expert {expert:.1f} "
          f"on {len(goals)} test goals")  # fmt: skip
    assert abs(rule - REAL_RULE_SCORE) < 6, rule
    assert expert >= 90, expert
    assert random_click < rule - 3, (random_click, rule)
    # reading titles, prices and options pays: a policy that learns to read can beat the rule by far
    assert rule + 15 < reader < expert, (rule, reader, expert)


def test_search_ranks_look_alikes_that_miss_what_the_instruction_asks(default_shop):
    """For every test goal the instruction's first results page holds a product of the goal's type that
    lacks an asked attribute; for many, a sibling listing of the goal (same brand and type); for most, a
    same-type product over the price limit."""
    catalogue, goals = default_shop.catalogue, default_shop.goals
    indices = list(goals.splits()["test"].indices())
    missing, sibling, over_budget = 0, 0, 0
    for i in indices:
        goal = goals[i]
        brand = catalogue.by_asin[goal["asin"]]["Title"].split()[0]
        page = [
            catalogue.by_asin[a] for a in default_shop.search_engine.search(goal["instruction_text"].lower())
        ]
        alike = [p for p in page[:10] if p["asin"] != goal["asin"] and p["query"] == goal["query"]]
        missing += any(get_attribute_reward(p, goal)[0] < 1 for p in alike)
        sibling += any(p["Title"].split()[0] == brand for p in alike)
        over_budget += any(default_shop.product_prices[p["asin"]] > goal["price_upper"] for p in alike)
    assert missing >= 0.95 * len(indices)
    assert sibling >= 0.2 * len(indices)
    assert over_budget >= 0.5 * len(indices)


def test_families_of_listings_differ_in_attributes_options_and_price():
    products, attributes, _ = generate_records(1000, seed=0)
    families = defaultdict(list)
    for p in products[:-2]:  # the last two are the loader's bad-asin records
        families[(p["brand"], p["query"].strip().lower())].append(p)
    siblings = [f for f in families.values() if len({p["asin"] for p in f}) > 1]
    assert len(siblings) > 100
    differ = defaultdict(int)
    for family in siblings:
        differ["attributes"] += len({tuple(sorted(attributes[p["asin"]]["attributes"])) for p in family}) > 1
        differ["options"] += len({str(p["customization_options"]) for p in family}) > 1
        differ["price"] += len({p["pricing"] for p in family}) > 1
    assert all(n >= 0.9 * len(siblings) for n in differ.values()), dict(differ)


def test_text_names_properties_the_attribute_list_lacks_and_the_reward_does_not_count(default_shop):
    """Descriptions mention unlisted properties in sellers' spelling ('gluten-free'): search matches their
    words, the reward (which reads the attributes file and verbatim mentions) does not take them."""
    found = 0
    for product in default_shop.catalogue.products[:300]:
        pool = CATEGORIES[product["category"]]["attributes"]
        for attribute in pool:
            spelled = seller_spelling(attribute)
            if attribute in product["Attributes"] or spelled is None:
                continue
            if spelled in product["Description"].lower():
                goal = {"attributes": [attribute]}
                assert get_attribute_reward(product, goal) == (0.0, 0)
                found += 1
    assert found > 300


def test_vocabulary_cannot_grant_an_attribute_by_accident():
    """Look-alike attributes, sellers' spellings and boilerplate never match an attribute under the reward's
    rules (fuzzy > 85 against the list, verbatim substring in the text), so they stay hard negatives."""
    for category, spec in CATEGORIES.items():
        pool = spec["attributes"]
        assert len(set(pool)) == len(pool), category
        for a in pool:
            for b in pool:
                assert a == b or (token_set_ratio(a, b) <= 85 and a not in b), (category, a, b)
            texts = [s.lower() for s in _MARKETING[category] + _MARKETING_ANY]
            texts += [seller_spelling(b) or "" for b in pool]
            assert not any(a in text for text in texts), (category, a)


def test_titles_are_unique_so_item_clicks_name_one_product(default_shop):
    titles = [p["Title"].lower() for p in default_shop.catalogue.products]
    assert len(set(titles)) == len(titles)
