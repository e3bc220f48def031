"""The page-reading demonstrator: it acts on the page alone, picks the visible best match, pages on only when
nothing visible matches; and the label statistics its datasets record."""

import json

import pytest

from gendgrl.envs.webshop.expert import recording_env
from gendgrl.envs.webshop.queries import rule_query
from gendgrl.envs.webshop.reader import (
    PageReader,
    ReaderNoise,
    label_statistics,
    option_choice,
    price_limit,
    ranked_results,
    shown_price,
)
from gendgrl.envs.webshop.rollout import RandomClickPolicy, evaluate, run_episode, summarize


class PageOnly:
    """What a person sees of the env: the page and its actions, never the goal (the target product)."""

    def __init__(self, env):
        self._env = env

    steps = property(lambda self: self._env.steps)
    page = property(lambda self: self._env.page)
    page_kind = property(lambda self: self._env.page_kind)

    def valid_actions(self):
        return self._env.valid_actions()


def _results_page(env, goal):
    env.reset(goal)
    env.step(f"search[{rule_query(env.goal['instruction_text'])}]")
    assert env.page_kind == "results"
    return env.page.context


def test_the_reader_opens_the_best_visible_match_and_pages_only_when_none_matches(shop):
    env = recording_env(shop)
    goal = shop.goals.splits()["train"].start
    context = _results_page(env, goal)
    ranked = ranked_results(context["products"], context["instruction_text"])
    best_score, best = ranked[0]
    reader = PageReader(ReaderNoise(threshold=0), seed=0)
    reader._plan = {"pages": 0, "options": None, "browsed": False}
    assert reader.decide(PageOnly(env)) == f"click[item - {best['Title'].lower()}]"

    picky = PageReader(ReaderNoise(threshold=min(100.0, best_score + 1), max_pages=2), seed=0)
    picky._plan = {"pages": 0, "options": None, "browsed": False}
    assert best_score < 100 and picky.decide(PageOnly(env)) == "click[next >]"  # nothing good enough here
    env.step("click[next >]")
    last = ranked_results(env.page.context["products"], env.page.context["instruction_text"])[0][1]
    assert picky.decide(PageOnly(env)) == f"click[item - {last['Title'].lower()}]"  # the last page it reads


def test_the_reader_plays_whole_episodes_from_the_page_alone_and_beats_random_clicking(shop):
    env = recording_env(shop)
    goals = list(shop.goals.splits()["test"].indices()) + list(shop.goals.splits()["validation"].indices())
    reader = PageReader(ReaderNoise.human(), seed=0)

    def decide(e):
        return reader.decide(PageOnly(e))  # an AttributeError here would be a look at the goal

    results = [run_episode(env, g, decide) for g in goals]
    random_click = evaluate(RandomClickPolicy(0), env, goals, rule_query)
    assert summarize(results)["purchase_rate"] == 100.0
    assert summarize(results)["score"] > random_click["score"] + 15


def test_reader_noise_is_checked_and_option_matching_uses_whole_words():
    with pytest.raises(ValueError, match="misread=1.5 must be a probability"):
        ReaderNoise(misread=1.5)
    with pytest.raises(ValueError, match="threshold=120 must be a match score"):
        ReaderNoise(threshold=120)
    instruction = "i am looking for a conditioner with vanilla/almond scent, size full"
    assert option_choice(["vanilla | almond", "lavender"], instruction) == "vanilla | almond"
    assert option_choice(["king", "full", "queen"], instruction) == "full"  # not 'king' in 'looking'
    assert option_choice(["red", "blue"], instruction) is None
    assert (
        shown_price("$133.99 to $205.99") == 133.99
        and price_limit("x, and price lower than 40.00 dollars") == 40
    )


def _results_state(instruction):
    return f"Instruction:\n{instruction}\n[button] Back to Search [button_]\nPage 1 (Total results: 20)\n"


def test_label_statistics_count_next_labels_and_the_page_only_matchers_agreement():
    from gendgrl.data.webshop_episodes import WebShopEpisode

    instruction = "i need a red cotton t-shirt in size large, and price lower than 30.00 dollars"
    page = ["click[back to search]", "click[next >]", "click[item - blue denim jacket]",
            "click[item - red cotton t-shirt for men]"]  # fmt: skip
    item = ["click[back to search]", "click[< prev]", "click[small]", "click[large]", "click[buy now]"]

    def episode(result_labels, option):
        states = (
            ["search page"]
            + [_results_state(instruction)] * len(result_labels)
            + [_results_state(instruction)] * 2
        )
        offered = [[]] + [page] * len(result_labels) + [item, item]
        idxs = (
            [-1] + [page.index(a) for a in result_labels] + [item.index(option), item.index("click[buy now]")]
        )
        actions = ["search[red t-shirt]"] + result_labels + [option, "click[buy now]"]
        return WebShopEpisode(states, offered, idxs, actions, [0.0] * len(actions))

    pages_on = episode(["click[next >]", "click[next >]", "click[item - blue denim jacket]"], "click[small]")
    reads = episode(["click[item - red cotton t-shirt for men]"], "click[large]")
    stats = label_statistics([pages_on, reads])
    assert stats["results_page_steps"] == 4 and stats["next_share"] == 0.5 and stats["product_share"] == 0.5
    assert stats["page_matcher_agreement"] == 0.25  # only the red t-shirt is the matcher's pick
    assert stats["page_matcher_agreement_on_products"] == 0.5
    assert stats["option_steps"] == 2 and stats["option_named_share"] == 0.5  # 'small' is not asked for


def test_the_reader_recipe_records_its_score_and_label_statistics(catalogue_dir, tmp_path):
    from gendgrl.online.webshop_collect import RecipeError, run_recipe

    env_cfg = {"catalogue": str(catalogue_dir), "cache_dir": str(tmp_path / "search"), "tagger": "heuristic"}
    out = tmp_path / "reader.jsonl"
    with pytest.raises(RecipeError, match=r"unknown fields \['distractor'\] for kind 'reader'"):
        run_recipe({"kind": "reader", "episodes": 2, "noise": {"distractor": 0.1}}, env_cfg, out)
    with pytest.raises(RecipeError, match=r"validation_episodes=3 must be >= 0, and 0 when .* 'validation'"):
        run_recipe({"kind": "reader", "episodes": 2, "split": "validation", "validation_episodes": 3},
                   env_cfg, out)  # fmt: skip
    assert not out.exists()
    record = run_recipe({"kind": "reader", "episodes": 8, "noise": "human"}, env_cfg, out)
    written = json.loads((tmp_path / "reader.jsonl.recipe.json").read_text())
    assert written["labels"] == record["labels"] and 0 <= written["labels"]["next_share"] < 0.5
    assert written["purchase_rate"] == 100.0 and 0 < written["score"] <= 100
