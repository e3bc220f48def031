"""WebShop datasets: conversion with goal mapping and reward replay, the info CLI, transitions; the expert."""

import copy
import json

import pytest

from gendgrl.data.cli import main as dataset_cli
from gendgrl.data.webshop import WebShopStore, WebShopStoreError, convert_webshop
from gendgrl.data.webshop_episodes import read_episodes, write_episodes
from gendgrl.data.webshop_module import WebShopDataModule, build_transitions, reduce_action_set
from gendgrl.envs.webshop.expert import ExpertNoise, ScriptedExpert, recording_env
from gendgrl.envs.webshop.queries import generated_query_map, make_query_fn, rule_query
from gendgrl.envs.webshop.rollout import RandomClickPolicy, evaluate, summarize


def test_expert_succeeds_without_noise_and_noise_lowers_reward(shop):
    env = recording_env(shop)
    goals = list(range(len(shop.goals)))
    clean = summarize([ScriptedExpert(seed=0).run(env, g, record=False) for g in goals])
    assert clean["success_rate"] == 100.0  # every goal's product is reachable in this catalogue
    scores = {}
    for knob in ("wrong_option", "skip_option", "distractor"):
        expert = ScriptedExpert(ExpertNoise(**{knob: 1.0}), seed=0)
        scores[knob] = summarize([expert.run(env, g, record=False) for g in goals])["score"]
    assert all(score < 95.0 for score in scores.values()), scores
    half = ScriptedExpert(ExpertNoise(distractor=0.5), seed=0)
    assert scores["distractor"] < summarize([half.run(env, g, record=False) for g in goals])["score"] < 100
    with pytest.raises(ValueError, match="wrong_option=1.5 must be a probability"):
        ExpertNoise(wrong_option=1.5)


def test_expert_beats_random_click(shop):
    env = recording_env(shop)
    goals = list(shop.goals.splits()["test"].indices()) + list(shop.goals.splits()["validation"].indices())
    random_click = evaluate(RandomClickPolicy(0), env, goals, rule_query)
    human = summarize([ScriptedExpert(ExpertNoise.human(), seed=1).run(env, g) for g in goals])
    assert human["score"] > random_click["score"] + 20


def test_conversion_maps_goals_and_replays_rewards(shop, expert_episodes, tmp_path):
    src = tmp_path / "demos.jsonl"
    # the human file has no rewards: they are collected by replaying the actions
    write_episodes(src, [e.__class__.from_record({k: v for k, v in e.to_record().items() if k != "rewards"})
                         for e in expert_episodes])  # fmt: skip
    meta = convert_webshop(src, tmp_path / "store", shop=shop)
    store = WebShopStore(tmp_path / "store")
    assert meta["rewards_replayed"] == len(expert_episodes)
    assert [e.rewards for e in store.episodes] == [e.rewards for e in expert_episodes]
    assert store.goal_indices == list(shop.goals.splits()["train"].indices())[:30]  # the goals played
    with pytest.raises(WebShopStoreError, match="already holds a WebShop store"):
        convert_webshop(src, tmp_path / "store", shop=shop)

    # a tampered state no longer replays: named, or skipped with --skip-bad
    record = copy.deepcopy(expert_episodes[0].to_record())  # to_record shares the session fixture's lists
    del record["rewards"]
    record["states"][1] = record["states"][1].replace("Page 1", "Page 7")
    src.write_text(json.dumps(record) + "\n" + expert_episodes[1].to_json() + "\n")
    with pytest.raises(WebShopStoreError, match=r"demos.jsonl:1: does not replay: step 1"):
        convert_webshop(src, tmp_path / "bad", shop=shop)
    meta = convert_webshop(src, tmp_path / "bad", shop=shop, skip_bad=True)
    assert meta["num_episodes"] == 1 and meta["skipped"][0]["line"] == 1


def test_cli_convert_and_info(shop, catalogue_dir, expert_episodes, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("GENDGRL_CACHE", str(tmp_path / "cache"))  # the CLI's search index
    src = tmp_path / "demos.jsonl"
    write_episodes(src, expert_episodes)
    store = tmp_path / "store"
    args = ["convert", "--format", "webshop", str(src), str(store), "--catalogue", str(catalogue_dir),
            "--tagger", "heuristic"]  # fmt: skip
    assert dataset_cli(args) == 0
    assert dataset_cli(["info", str(store), "--json"]) == 0
    stats = json.loads(capsys.readouterr().out.split("\n", 1)[1])
    assert stats["num_episodes"] == 30 and stats["episodes_per_split"]["train"] == 30
    assert stats["num_choice_steps"] == sum(
        len(e.choice_steps()) for e in read_episodes(store / "episodes.jsonl")
    )
    assert dataset_cli(["info", str(store)]) == 0
    assert "choice steps" in capsys.readouterr().out
    (tmp_path / "bad.jsonl").write_text('{"states": ["x"]}\n')
    assert dataset_cli(["convert", "--format", "webshop", str(tmp_path / "bad.jsonl"), str(tmp_path / "s2"),
                        "--catalogue", str(catalogue_dir), "--tagger", "heuristic"]) == 2  # fmt: skip
    assert "missing available_actions" in capsys.readouterr().err


def test_conversion_accepts_bare_clickable_names(shop, expert_episodes, tmp_path):
    # the human demonstrations list clickables as bare names ('back to search', 'b088061052')
    def bare(actions):
        return [a[len("click[") : -1] if a.startswith("click[") else a for a in actions]

    records = [{**e.to_record(), "available_actions": [bare(a) for a in e.available_actions]}
               for e in expert_episodes]  # fmt: skip
    src = tmp_path / "human.jsonl"
    src.write_text("".join(json.dumps(r) + "\n" for r in records))
    meta = convert_webshop(src, tmp_path / "store", shop=shop)
    assert meta["num_episodes"] == len(expert_episodes) and not meta["skipped"]
    store = WebShopStore(tmp_path / "store")  # stored as the environment offers them: click[...]
    assert [e.available_actions for e in store.episodes] == [e.available_actions for e in expert_episodes]
    assert build_transitions(store.episodes) == build_transitions(expert_episodes)


def test_a_store_keeps_the_goal_list_it_was_converted_with(
    shop, catalogue_dir, expert_episodes, tmp_path, capsys, monkeypatch
):
    monkeypatch.setenv("GENDGRL_CACHE", str(tmp_path / "cache"))
    src = tmp_path / "demos.jsonl"
    write_episodes(src, expert_episodes)
    # a human_goals.json of another shop: the same instructions in another order, and more goals, so goal i
    # of this shop is goal j != i there (the episodes' training goals come first: that list's test goals)
    instructions = [
        g["instruction_text"].split(", and price lower than")[0].lower() for g in shop.goals.goals
    ]
    start = shop.goals.splits()["train"].start
    other = instructions[start:] + instructions[:start] + [f"i need product number {i}" for i in range(40)]
    goals_file = tmp_path / "human_goals.json"
    goals_file.write_text(json.dumps(other))
    store_dir = tmp_path / "store"
    convert = ["convert", "--format", "webshop", str(src), str(store_dir), "--catalogue", str(catalogue_dir),
               "--tagger", "heuristic", "--goals", str(goals_file)]  # fmt: skip
    assert dataset_cli(convert) == 0
    capsys.readouterr()
    env = {"catalogue": str(catalogue_dir), "tagger": "heuristic", "cache_dir": str(tmp_path / "search")}

    # training on this shop's splits would read the indices with the wrong list: refused before any work
    module = WebShopDataModule("demos", str(store_dir), env, encoder="tiny")
    with pytest.raises(WebShopStoreError) as err:
        module.check_available()
    message = str(err.value)
    assert f"{goals_file} ({len(other)} goals" in message and f"{len(shop.goals)} goals" in message
    assert "dataset.train_split=null" in message and "the shop the demonstrations were recorded in" in message

    # train_split=null trains on every episode; per split, what is used equals what `info` reports
    module = WebShopDataModule("demos", str(store_dir), env, encoder="tiny", train_split=None)
    module.setup()
    used = module.statistics()
    assert dataset_cli(["info", str(store_dir), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert used["num_episodes"] == info["num_episodes"] == len(expert_episodes)
    assert used["episodes_per_split"] == info["episodes_per_split"]
    assert used["transitions_per_split"] == info["transitions_per_split"]
    assert sum(used["transitions_per_split"].values()) == used["num_transitions"]
    assert info["episodes_per_split"]["train"] < len(expert_episodes)  # the other list's splits differ


def test_transitions_follow_the_original_get_data(expert_episodes):
    import random

    actions = [f"click[{i}]" for i in range(30)]
    reduced, label = reduce_action_set(actions, 25, random.Random(0))
    assert len(reduced) == 17 and reduced[:6] == actions[:6] and reduced[label] == "click[25]"
    transitions = build_transitions(expert_episodes)
    assert len(transitions) == sum(len(e.choice_steps()) for e in expert_episodes)
    last = [t for t in transitions if t["done"] == 1.0]
    assert len(last) == len(expert_episodes) and all(t["next_state"] == t["state"] for t in last)


def test_queries():
    instruction = "I am looking for a long lasting red lipstick, and price lower than 30.00 dollars"
    assert rule_query(instruction) == "long lasting red lipstick"
    assert make_query_fn("instruction")(instruction) == instruction.lower()
    table = {"i am looking for a long lasting red lipstick": ["red lipstick"]}
    assert make_query_fn("lookup", table)(instruction) == "red lipstick"
    assert (
        make_query_fn("lookup", table)("find me a blue chair") == "blue chair"
    )  # not in the table: the rule
    goals = [{"instruction_text": instruction, "attributes": ["long lasting"], "query": "lipstick"}]
    assert generated_query_map(goals) == {
        "i am looking for a long lasting red lipstick": ["long lasting lipstick", "lipstick"]
    }
    with pytest.raises(ValueError, match="needs env.query.checkpoint"):
        make_query_fn("seq2seq")
    with pytest.raises(FileNotFoundError, match="is not a folder"):
        make_query_fn("seq2seq", checkpoint="/nonexistent/bart")


def _tampered(expert_episodes, change) -> list[dict]:
    """The first expert episode changed by `change(record)`, then two good ones."""
    records = [copy.deepcopy(e.to_record()) for e in expert_episodes[:3]]
    change(records[0])
    return records


def _set_action(record, step, action):
    record["actions"][step] = action
    record["action_idxs"][step] = -1  # not one of the offered actions


def _set_reward(record, value):
    record["rewards"][-1] = value


def _other_state(record, other):
    record["states"][1] = other["states"][1]


@pytest.mark.parametrize(
    "case, change, message",
    [
        ("a click that is on no page", lambda r: _set_action(r, 1, "click[no such button]"),
         r"step 1: the action 'click\[no such button\]' is not valid on that page"),
        ("an action the env does not know", lambda r: _set_action(r, 1, "fly[to the moon]"),
         r"step 1: the action 'fly\[to the moon\]' is not valid"),
        ("a reward of 1000", lambda r: _set_reward(r, 1000.0),
         r"step \d+: the recorded reward 1000 is not the environment's 10"),
        ("a reward of -5", lambda r: _set_reward(r, -5.0),
         r"step \d+: the recorded reward -5 is not the environment's 10"),
    ],
)  # fmt: skip
def test_conversion_replays_every_line_and_refuses_what_does_not_replay(
    shop, expert_episodes, tmp_path, case, change, message
):
    """Issue 32: lines with rewards were stored unchecked (actions on no page, rewards of 1000, states of
    other episodes, duplicates). Every line is replayed: refused naming the line and step, or skipped and
    listed with --skip-bad."""
    src = tmp_path / "demos.jsonl"
    src.write_text("".join(json.dumps(r) + "\n" for r in _tampered(expert_episodes, change)))
    with pytest.raises(WebShopStoreError, match=rf"demos.jsonl:1: does not replay: {message}"):
        convert_webshop(src, tmp_path / "store", shop=shop)
    assert not (tmp_path / "store").exists()
    meta = convert_webshop(src, tmp_path / "store", shop=shop, skip_bad=True)
    assert meta["num_episodes"] == 2 and [s["line"] for s in meta["skipped"]] == [1]


def test_conversion_refuses_a_state_from_another_episode_and_a_duplicate_line(
    shop, expert_episodes, tmp_path
):
    src = tmp_path / "demos.jsonl"
    other = expert_episodes[5].to_record()
    src.write_text(
        "".join(json.dumps(r) + "\n" for r in _tampered(expert_episodes, lambda r: _other_state(r, other)))
    )
    with pytest.raises(
        WebShopStoreError, match=r"demos.jsonl:1: does not replay: step 1: the recorded state is not"
    ):
        convert_webshop(src, tmp_path / "store", shop=shop)
    write_episodes(src, [expert_episodes[0], expert_episodes[1], expert_episodes[0]])
    with pytest.raises(WebShopStoreError, match=r"demos.jsonl:3: the same episode as line 1"):
        convert_webshop(src, tmp_path / "store", shop=shop)
    meta = convert_webshop(src, tmp_path / "store", shop=shop, skip_bad=True)
    assert meta["num_episodes"] == 2 and [s["line"] for s in meta["skipped"]] == [3]
    assert meta["repeats"] == 0

    # a recipe's rollouts repeat goals and episodes: kept and counted (the DataModule's generated files)
    meta = convert_webshop(src, tmp_path / "store", shop=shop, allow_repeats=True, overwrite=True)
    assert meta["num_episodes"] == 3 and meta["repeats"] == 1 and meta["skipped"] == []
    # a left-out repeat was not a reward collected by replay
    records = [e.to_record() for e in expert_episodes[:2]]
    bare = [{k: v for k, v in r.items() if k != "rewards"} for r in (records[0], records[1], records[0])]
    src.write_text("".join(json.dumps(r) + "\n" for r in bare))
    meta = convert_webshop(src, tmp_path / "store", shop=shop, skip_bad=True, overwrite=True)
    assert meta["num_episodes"] == 2 and meta["rewards_replayed"] == 2


def test_convert_cli_keeps_repeats_only_when_asked(
    catalogue_dir, expert_episodes, tmp_path, capsys, monkeypatch
):
    monkeypatch.setenv("GENDGRL_CACHE", str(tmp_path / "cache"))  # the CLI's search index
    src = tmp_path / "demos.jsonl"
    write_episodes(src, [expert_episodes[0], expert_episodes[0]])
    args = ["convert", "--format", "webshop", str(src), str(tmp_path / "store"), "--catalogue",
            str(catalogue_dir), "--tagger", "heuristic"]  # fmt: skip
    assert dataset_cli(args) == 2
    assert "demos.jsonl:2: the same episode as line 1 (a duplicate line)" in capsys.readouterr().err
    assert not (tmp_path / "store").exists()
    assert dataset_cli([*args, "--keep-repeats"]) == 0
    assert "1 repeat an earlier line" in capsys.readouterr().out
