"""What the scripted demonstrators (the goal-knowing expert, the page reader) share: one decision per kind of
page, a wandering click at the noise's rate, and whole episodes. Each subclass plans an episode
(`new_plan`) and decides on search, results and item pages; its noise must have a `random_click` rate."""

from __future__ import annotations

import random
from typing import Any

from gendgrl.envs.webshop.env import WebShopEnv
from gendgrl.envs.webshop.rollout import EpisodeResult, run_episode


class Demonstrator:
    """`decide(env) -> action`, a Decider for `rollout.run_episode`; one instance per episode stream."""

    def __init__(self, noise: Any, seed: int = 0):
        self.noise = noise
        self.rng = random.Random(seed)
        self._plan: dict = {}

    def new_plan(self, env: WebShopEnv) -> dict:
        """The episode's state, made at its first step."""
        raise NotImplementedError

    def decide(self, env: WebShopEnv) -> str:
        if env.steps == 0:
            self._plan = self.new_plan(env)
        kind = env.page_kind
        valid = env.valid_actions()
        if kind != "search" and self.rng.random() < self.noise.random_click:
            wander = [a for a in valid if a != "click[buy now]" and not a.startswith("click[item - ")]
            if wander:
                return self.rng.choice(wander)
        if kind == "search":
            return self._search(env)
        if kind == "results":
            return self._results(env, valid)
        if kind == "item":
            return self._item(env, valid)
        if kind == "sub":
            return "click[< prev]"
        return valid[0]

    def _search(self, env: WebShopEnv) -> str:
        raise NotImplementedError

    def _results(self, env: WebShopEnv, valid: list[str]) -> str:
        raise NotImplementedError

    def _item(self, env: WebShopEnv, valid: list[str]) -> str:
        raise NotImplementedError

    def run(self, env: WebShopEnv, goal_index: int, record: bool = True) -> EpisodeResult:
        return run_episode(env, goal_index, self.decide, record=record)
