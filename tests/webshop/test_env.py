"""WebShopEnv episodes on the 200-product fixture: scripted purchases, no-ops, baseline options, errors."""

import pytest

from gendgrl.envs.webshop import GoalSplit, WebShopEnv, parse_action


def _find_and_open(env, max_pages=5):
    """Search the goal product's name and page through the results until it shows up; open it."""
    goal = env.goal
    env.step(f"search[{goal['name']}]")
    for _ in range(max_pages):
        if goal["asin"].lower() in env.available_actions()["clickables"]:
            return env.step(f"click[{goal['asin'].lower()}]")
        env.step("click[next >]")
    raise AssertionError(f"{goal['asin']} not found in {max_pages} pages")


def _goals_with_options(shop):
    return [i for i, g in enumerate(shop.goals.goals) if g["goal_options"]]


def test_scripted_purchase_earns_one(shop):
    env = WebShopEnv(shop)
    for index in _goals_with_options(shop)[:10]:
        env.reset(index)
        _find_and_open(env)
        for option in env.goal["goal_options"]:
            env.step(f"click[{option}]")
        obs, reward, terminated, truncated, info = env.step("click[buy now]")
        assert reward == 1.0 and terminated and not truncated, info["reward_info"]
        assert info["asin"] == env.goal["asin"] and info["reward_info"]["tagger"] == "heuristic-v1"
        assert obs.startswith("Thank you for shopping with us!")


def test_a_wrong_option_earns_less(shop):
    env = WebShopEnv(shop)
    index = _goals_with_options(shop)[0]
    env.reset(index)
    _find_and_open(env)
    goal, product = env.goal, shop.catalogue.by_asin[env.goal["asin"]]
    for option in goal["goal_options"]:
        env.step(f"click[{option}]")
    # Replace the first goal option's group by a value that does not match it.
    name = next(n for n, values in product["options"].items() if goal["goal_options"][0] in values)
    wrong = next(
        v
        for v in product["options"][name]
        if v != goal["goal_options"][0] and not set(v.split()) & set(goal["goal_options"][0].split())
    )
    env.step(f"click[{wrong}]")
    _, reward, terminated, _, info = env.step("click[buy now]")
    n = len(goal["attributes"]) + len(goal["goal_options"]) + 1
    assert terminated and reward == pytest.approx((n - 1) / n) and info["reward_info"]["r_option"] < 1


def test_invalid_actions_are_no_ops(shop):
    env = WebShopEnv(shop)
    obs, _ = env.reset(0)
    for action in (
        "",
        "click",
        "click[]",
        "search[]",
        "foo[bar]",
        "click[search]",
        "click[buy now]",
        "click[nothing here]",
        "CLICK[back to search]",
        "[x]",
        "click[search",
    ):
        assert not env.accepts(action), action  # what WebShop conversion refuses in a demonstration
        obs2, reward, terminated, truncated, info = env.step(action)
        assert (obs2, reward, terminated, truncated) == (obs, 0.0, False, False), action
        assert info["page"] == "search"
    assert env.accepts("search[shampoo]") and env.accepts("click[search]") is False
    env.step("search[shampoo]")
    results = env.observation
    assert not env.accepts("search[hoodie]")  # step() acts on it, but no results page offers a search
    assert env.accepts("click[back to search]") and env.accepts("click[Back to Search]")
    assert not env.accepts("click[b0nonexistent]") and not env.accepts("click[< prev]")
    env.step("click[b0nonexistent]")
    assert env.observation == results
    env.step("click[< prev]")  # not shown on page 1
    assert env.observation == results
    assert parse_action("click[Buy Now]") == ("click", "Buy Now") and parse_action("noop") == ("noop", None)


def test_search_works_from_any_page_and_back_to_search_resets(shop):
    env = WebShopEnv(shop)
    env.reset(0)
    _find_and_open(env)
    product = shop.catalogue.by_asin[env.goal["asin"]]
    if product["options"]:
        env.step(f"click[{next(iter(product['options'].values()))[0]}]")
    env.step("search[hoodie]")  # from the item page, as in the original
    assert env.page_kind == "results" and "Page 1 (Total results:" in env.observation
    env.step("click[back to search]")
    assert env.page_kind == "search" and env._session.options == {} and env._session.asins == set()


def test_options_and_prev_round_trip(shop):
    env = WebShopEnv(shop)
    index = _goals_with_options(shop)[0]
    env.reset(index)
    _find_and_open(env)
    option = env.goal["goal_options"][0]
    env.step(f"click[{option}]")
    env.step("click[description]")
    env.step("click[< prev]")
    assert f"You have clicked {option}." in env.observation  # sub page -> item page keeps options
    env.step("click[< prev]")
    assert env.page_kind == "results"
    env.step(f"click[{env.goal['asin'].lower()}]")
    assert "You have clicked" not in env.observation  # item -> results resets options, as in the original


def test_baseline_options(shop):
    env = WebShopEnv.baseline(shop, split=shop.goals.splits()["train"])
    obs, info = env.reset()
    assert info["goal_index"] in shop.goals.splits()["train"]
    goal = env.goal
    assert info["valid_actions"][0] == f"search[{goal['query']}]"
    assert info["valid_actions"][-1] == f"search[{goal['instruction_text'].lower()}]"
    obs, reward, *_ = env.step(f"search[{goal['name']}]")
    items = [a for a in env.valid_actions() if a.startswith("click[item - ")]
    assert items and all(a[13:-1] == a[13:-1].lower() for a in items)
    assert env.valid_actions() == env.valid_actions()  # the random reduction is fixed per page
    target = f"click[item - {goal['name'].lower()}]"
    if target in items:
        env.step(target)  # item-name clicks map back to the asin
        assert env.page_kind == "item"
        for option in goal["goal_options"]:
            env.step(f"click[{option}]")
        _, reward, terminated, _, _ = env.step("click[buy now]")
        assert terminated and reward == pytest.approx(10.0)


def test_reduce_actions_keeps_lists_short(shop):
    env = WebShopEnv(shop, reduce_actions=True)
    env.reset(0)
    env.step("search[shampoo]")
    big = next(
        p for p in shop.catalogue.products if sum(map(len, p["options"].values())) > 14
    )  # 20+ clickables
    env._session.asin = big["asin"]
    env._item_page()
    valid = env.valid_actions()
    assert len(valid) <= 20 and valid[:6] == [
        f"click[{c}]" for c in env.available_actions()["clickables"][:6]
    ]


def test_step_limit_truncates(shop):
    env = WebShopEnv(shop, step_limit=3)
    env.reset(0)
    for _ in range(3):
        _, reward, terminated, truncated, _ = env.step("click[nothing]")
    assert (reward, terminated, truncated) == (0.0, False, True)
    with pytest.raises(RuntimeError, match="call reset"):
        env.step("click[nothing]")


def test_reset_checks_goal_indices(shop):
    n = len(shop.goals)
    env = WebShopEnv(shop, split=GoalSplit("test", 0, 4))
    with pytest.raises(IndexError, match=f"goals 0..{n - 1}"):
        WebShopEnv(shop).reset(n)
    with pytest.raises(ValueError, match=r"outside split 'test' \[0, 4\)"):
        env.reset(10)
    with pytest.raises(TypeError, match="int"):
        env.reset(True)
    with pytest.raises(ValueError, match="does not fit"):
        WebShopEnv(shop, split=GoalSplit("big", 0, n + 1))
    with pytest.raises(ValueError, match="observation_mode"):
        WebShopEnv(shop, observation_mode="pixels")
    with pytest.raises(RuntimeError, match="reset"):
        WebShopEnv(shop).step("search[x]")
    with pytest.raises(TypeError, match="string"):
        env.reset(0)
        env.step(None)
    seen = [
        WebShopEnv(shop, split=GoalSplit("test", 0, 4), seed=s).reset()[1]["goal_index"] for s in range(8)
    ]
    assert set(seen) <= {0, 1, 2, 3} and seen == [
        WebShopEnv(shop, split=GoalSplit("test", 0, 4), seed=s).reset()[1]["goal_index"] for s in range(8)
    ]


def test_rule_baseline_first_item_then_buy(shop):
    """test.py's rule policy (first item, then buy) runs on every test goal and scores in [0, 1]."""
    split = shop.goals.splits()["test"]
    env = WebShopEnv.baseline(shop, split=split)
    for index in split.indices():
        _, info = env.reset(index)
        env.step(info["valid_actions"][-1])  # search with the instruction, like --bart 0
        items = [a for a in env.valid_actions() if a.startswith("click[item - ")]
        env.step(items[0])
        _, reward, terminated, _, info = env.step("click[buy now]")
        assert (
            terminated
            and 0.0 <= reward <= 10.0
            and set(info["reward_info"]) >= {"r_type", "r_att", "r_price"}
        )


def test_lower_case_asins_in_a_file_still_open(tmp_path):
    from gendgrl.envs.webshop import Catalogue, Shop
    from gendgrl.envs.webshop.catalogue import clean_product

    raw = {
        "asin": "b0lower001",
        "name": "Plain Mug",
        "category": "furniture",
        "query": "mug",
        "product_category": "Home › Kitchen › Mugs",
        "pricing": "$8.00",
        "customization_options": None,
    }
    human = [{"instruction": "i want a mug", "instruction_attributes": ["mug"], "instruction_options": []}]
    shop = Shop(Catalogue([clean_product(raw, None, human)]), cache_dir=tmp_path, tagger="heuristic")
    env = WebShopEnv(shop)
    env.reset(0)
    env.step("search[mug]")
    env.step("click[b0lower001]")
    assert env.page_kind == "item"
    _, reward, terminated, _, _ = env.step("click[buy now]")
    assert terminated and reward == 1.0
