"""Roll a policy out on WebShop goals: one episode loop shared by evaluation, the expert and data collection.

A *decider* maps the environment's current page to an action string. Model policies see what the paper's
agents see: on the search page the query comes from a query function (the choice models never search), on
every other page the policy picks one of `env.valid_actions()`:

    decider = choice_decider(policy, make_query_fn("rule"))   # policy.choose(state, actions) -> index
    result = run_episode(env, goal_index, decider)             # EpisodeResult: reward, steps, episode
    summary = evaluate(policy, env, goal_indices, query_fn)    # score (mean reward x 100), success rate

Recorded episodes are in the original JSONL shape (gendgrl.data.webshop_episodes): the text_rich state of
every page before the purchase, `available_actions` = the valid actions offered (`[]` on search pages, as
WebShop's collector logs them), `action_idxs` (-1 for searches) and the per-step rewards as the environment
returns them (the baseline wrapper's x10).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from gendgrl.data.webshop_episodes import SEARCH_STEP, WebShopEpisode
from gendgrl.envs.webshop.env import WebShopEnv

Decider = Callable[[WebShopEnv], str]


class ChoicePolicy(Protocol):
    def choose(self, state: str, actions: list[str]) -> int:
        """Index into `actions` of the action to take in `state` (a text_rich page)."""


@dataclass
class EpisodeResult:
    goal_index: int
    reward: float  # the environment's reward in [0, 1] (before the wrapper's x10)
    steps: int
    purchased: bool
    episode: WebShopEpisode | None = None

    @property
    def success(self) -> bool:
        return self.reward == 1.0


def choice_decider(policy: ChoicePolicy, query_fn: Callable[[str], str]) -> Decider:
    def decide(env: WebShopEnv) -> str:
        if env.page_kind == "search":
            return f"search[{query_fn(env.goal['instruction_text'])}]"
        actions = env.valid_actions()
        return actions[policy.choose(env.state_text, actions)]

    return decide


def run_episode(env: WebShopEnv, goal_index: int, decide: Decider, record: bool = False) -> EpisodeResult:
    """One episode on `goal_index`; stops at the purchase or at the env's step limit (baseline: 100)."""
    env.reset(goal_index)
    states, available, idxs, actions, rewards = [], [], [], [], []
    reward, purchased, steps = 0.0, False, 0
    while True:
        search_page = env.page_kind == "search"
        offered = [] if search_page else env.valid_actions()
        state = env.state_text if record else ""
        action = decide(env)
        _, r, terminated, truncated, info = env.step(action)
        steps += 1
        if record:
            states.append(state)
            available.append(offered)
            idxs.append(offered.index(action) if action in offered else SEARCH_STEP)
            actions.append(action)
            rewards.append(float(r))
        if terminated:
            reward, purchased = float(r) / env.reward_scale, True
            break
        if truncated or env.step_limit is None and steps >= 100:
            break
    episode = WebShopEpisode(states, available, idxs, actions, rewards) if record else None
    return EpisodeResult(goal_index, reward, steps, purchased, episode)


def summarize(results: list[EpisodeResult]) -> dict:
    """The paper's WebShop metrics: score = mean reward x 100, success rate = % of episodes with reward 1."""
    rewards = np.array([r.reward for r in results], dtype=float)
    return {
        "episodes": len(results),
        "score": float(rewards.mean() * 100) if len(rewards) else float("nan"),
        "success_rate": float(np.mean([r.success for r in results]) * 100) if results else float("nan"),
        "mean_reward": float(rewards.mean()) if len(rewards) else float("nan"),
        "purchase_rate": float(np.mean([r.purchased for r in results]) * 100) if results else float("nan"),
        "mean_steps": float(np.mean([r.steps for r in results])) if results else float("nan"),
        "rewards": rewards.tolist(),
        "goal_indices": [r.goal_index for r in results],
    }


def evaluate(
    policy: ChoicePolicy,
    env: WebShopEnv,
    goal_indices: Iterable[int],
    query_fn: Callable[[str], str],
    progress: bool = False,
) -> dict:
    """Roll `policy` out once on each goal; returns `summarize` of the episodes."""
    decide = choice_decider(policy, query_fn)
    goal_indices = list(goal_indices)
    results = []
    for n, goal_index in enumerate(goal_indices, start=1):
        results.append(run_episode(env, goal_index, decide))
        if progress and n % 50 == 0:
            print(f"  {n}/{len(goal_indices)} goals", flush=True)
    return summarize(results)


class RandomClickPolicy:
    """The random-click baseline: a uniformly random valid action on every page (after the query)."""

    def __init__(self, seed: int = 0):
        self.rng = np.random.default_rng(seed)

    def choose(self, state: str, actions: list[str]) -> int:
        return int(self.rng.integers(len(actions)))


def rule_decider(env: WebShopEnv) -> str:
    """Search the instruction, click the first result, buy; back to search on an empty results page."""
    kind, valid = env.page_kind, env.valid_actions()
    if kind == "search":
        return valid[-1]  # search[<instruction, lower-cased>]
    if kind == "results":
        items = [a for a in valid if a.startswith("click[item - ")]
        return items[0] if items else "click[back to search]"
    if kind == "item":
        return "click[buy now]"
    return "click[< prev]"
