"""The original WebShop interface: WebAgentTextEnv (gym-registered, WebShop's names and signatures) and the
baselines' WebEnv wrapper (info['valid']), so agents written for WebShop run against this shop unchanged."""

import gymnasium
import pytest

from gendgrl.envs.webshop.env import WebShopEnv
from gendgrl.envs.webshop.text_env import WebAgentTextEnv, WebEnv, webenv_args


def test_text_env_has_the_original_names_and_signatures(shop):
    env = gymnasium.make("WebAgentTextEnv-v0", observation_mode="text_rich", server=shop)
    raw = env.unwrapped
    assert isinstance(raw, WebAgentTextEnv) and raw.observation_mode == "text_rich"
    obs, info = env.reset(session=3)  # an int session picks goal 3, as the original's SimServer does
    assert info is None and obs.startswith("WebShop\nInstruction: \n")
    assert raw.get_instruction_text() == shop.goals[3]["instruction_text"] == raw.instruction_text
    assert raw.get_available_actions() == {"has_search_bar": True, "clickables": ["search"]}
    assert set(raw.state) == {"url", "html", "instruction_text"}

    obs, reward, done, info = env.step(f"search[{shop.goals[3]['query']}]")  # the original's 4-tuple
    assert (reward, done, info) == (0.0, False, None) and "[button] Back to Search [button_]" in obs
    clickables = raw.get_available_actions()["clickables"]
    asin = next(c for c in clickables if c.startswith("b0"))
    assert raw.step("click[no such button]")[0] == obs  # not a clickable: nothing happens
    assert raw.step("click[search]")[0] == obs  # 'search' is never clicked
    obs, reward, done, _ = raw.step(f"click[{asin.upper()}]")  # the argument is lower-cased
    assert "[button] Buy Now [button_]" in obs and not done
    obs, reward, done, info = raw.step("click[buy now]")
    assert done and 0.0 <= reward <= 1.0 and info is None and "Thank you for shopping with us!" in obs
    assert float(raw.get_image().sum()) == 0.0 and raw.get_image().shape == (512,)  # no image features

    simple = WebAgentTextEnv(observation_mode="text", server=shop)
    obs, _ = simple.reset(0)
    assert obs.startswith("WebShop [SEP] Instruction: [SEP] ")
    with pytest.raises(ValueError, match="observation_mode"):
        WebAgentTextEnv(observation_mode="pixels", server=shop)


def test_gym_make_gives_the_same_environment(shop):
    gym = pytest.importorskip("gym")  # WebShop's agents use gym (0.26 here, installed with procgen)
    env = gym.make("WebAgentTextEnv-v0", observation_mode="text_rich", server=shop)
    obs, info = env.reset(session=3)
    assert isinstance(env, WebAgentTextEnv) and info is None  # no wrapper: the original's 4-tuple API
    assert env.step(f"search[{shop.goals[3]['query']}]")[1:] == (0.0, False, None)


def test_history_and_goal_filters_follow_the_original(shop):
    env = WebAgentTextEnv(observation_mode="text", server=shop, num_prev_obs=1, num_prev_actions=1,
                          filter_goals=lambda i, goal: i % 2 == 1)  # fmt: skip
    first, _ = env.reset(session=0)  # goal 0 of the filtered list: the shop's goal 1
    assert env.get_instruction_text() == shop.goals[1]["instruction_text"]
    obs, *_ = env.step("search[red]")
    # state = previous observation [SEP] the action [SEP] the new page, as the original joins its history
    assert obs.startswith(first + " [SEP] search[red] [SEP] Instruction:")


def test_the_original_agent_loop_runs_unchanged(shop):
    """test.py's episode() and predict(rule=True) (no BART: the search is valid_acts[-1]), as written."""

    def predict(obs, info, rule=True):
        valid_acts = info["valid"]
        if valid_acts[0].startswith("search["):
            return valid_acts[-1]
        if rule:
            item_acts = [act for act in valid_acts if act.startswith("click[item - ")]
            if item_acts:
                return item_acts[0]
            assert "click[buy now]" in valid_acts
            return "click[buy now]"

    def episode(env, idx=None):
        obs, info = env.reset(idx)
        for _ in range(100):
            action = predict(obs, info)
            obs, reward, done, info = env.step(action)
            if done:
                return reward
        return 0

    args = webenv_args()[0]
    test_env = WebEnv(args, split="test", server=shop)
    assert list(test_env.goal_idxs) == list(shop.goals.splits()["test"].indices())
    scores = [episode(test_env, idx=i) for i in test_env.goal_idxs]  # the env's x10 scale, as test.py reads

    # the same agent through the project's baseline environment scores the same on every goal
    baseline = WebShopEnv.baseline(shop)
    expected = []
    for goal in test_env.goal_idxs:
        baseline.reset(goal)
        while True:
            valid = baseline.valid_actions()
            items = [a for a in valid if a.startswith("click[item - ")]
            action = (
                valid[-1] if baseline.page_kind == "search" else (items[0] if items else "click[buy now]")
            )
            _, reward, terminated, truncated, _ = baseline.step(action)
            if terminated or truncated:
                expected.append(reward)
                break
    assert scores == expected and any(s > 0 for s in scores)

    obs, info = test_env.reset(test_env.goal_idxs[0])
    assert info["valid"][0].startswith("search[") and info["goal"] == test_env.env.instruction_text
    ob, reward, done, info = test_env.step(info["valid"][-1])
    assert info["valid"] == [a for a in info["valid"] if a.startswith("click[")] and "score" in info
    assert test_env.session["goal"]["instruction_text"] == test_env.env.instruction_text
