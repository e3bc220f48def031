"""Replay a recorded WebShop episode (a person's or an agent's) page by page, and recompute its reward.

The episode file holds text states and actions, not pages, so the replay steps a fresh environment through the
recorded actions from the episode's goal and shows the pages it produces. Each replayed state is compared with
the recorded one: a difference means the shop differs from the one that recorded the episode (another
catalogue, price seed, search index or tagger), and the replay says from which step on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache

from gendgrl.data.webshop_episodes import WebShopEpisode, process_goal
from gendgrl.envs.webshop import pages
from gendgrl.envs.webshop.env import Shop, WebShopEnv, parse_action
from gendgrl.webapp.shopping import shopping_env


class ReplayError(ValueError):
    """An episode that cannot be replayed on this shop (its goal is not one of the shop's goals)."""


@dataclass
class Frame:
    page: pages.Page  # the page the action was taken on (or, last, the page after the last action)
    state: str  # the replayed text_rich state
    recorded_state: str | None  # None on the last frame (the page after the purchase is not stored)
    action: str | None  # the recorded action taken on this page; None on the last frame
    reward: float | None  # the recorded reward of that step
    on_page: bool = True  # False: the action names nothing on this page (the environment ignored it)
    mark: str | None = None  # the clickable the action clicks, to mark on the page
    query: str | None = None  # the search the action types

    @property
    def matches(self) -> bool:
        return self.recorded_state is None or self.recorded_state == self.state


@dataclass
class Replay:
    goal_index: int
    goal: dict
    frames: list[Frame] = field(default_factory=list)
    purchased: bool = False
    reward: float = 0.0  # the replayed reward in [0, 1]
    reward_info: dict | None = None
    bought: dict | None = None  # {'asin', 'options'} of the purchase
    reward_scale: float = 10.0
    recorded_total: float | None = None  # the sum of the recorded rewards (None if the file has none)

    @property
    def diverged_at(self) -> int | None:
        """The first step whose replayed page differs from the recorded one, if any."""
        return next((i for i, f in enumerate(self.frames) if not f.matches), None)

    @property
    def reward_matches(self) -> bool | None:
        if self.recorded_total is None:
            return None
        return math.isclose(self.recorded_total, self.reward * self.reward_scale, abs_tol=1e-9)


def search_page_state(instruction_text: str) -> str:
    return pages.to_text_rich(pages.search_page("0", instruction_text), set())


@lru_cache(maxsize=4)
def _goals_by_instruction(shop: Shop) -> dict[str, list[tuple[int, str]]]:
    """process_goal(search page) -> [(goal index, search page)], built once per shop."""
    index: dict[str, list[tuple[int, str]]] = {}
    for i, goal in enumerate(shop.goals.goals):
        state = search_page_state(goal["instruction_text"])
        index.setdefault(process_goal(state), []).append((i, state))
    return index


def find_goal(shop: Shop, episode: WebShopEpisode) -> int:
    """The goal index an episode was recorded on: its 'goal_index' if it has one, else the goal whose search
    page is its first state (WebShop files name the goal only through that page)."""
    first = episode.states[0]
    if "goal_index" in episode.extra:
        index = episode.extra["goal_index"]
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < len(shop.goals):
            raise ReplayError(
                f"the episode's goal_index {index!r} is not a goal of this shop (0..{len(shop.goals) - 1}); "
                "replay it with the catalogue that recorded it"
            )
        return index
    key = process_goal(first)
    candidates = _goals_by_instruction(shop).get(key, [])
    exact = [
        i for i, state in candidates if state == first
    ]  # the price limit too, when several share the text
    if exact or candidates:
        return (exact or [i for i, _ in candidates])[0]
    raise ReplayError(
        f"the episode's instruction {key[:80]!r} is none of this shop's {len(shop.goals)} goals; replay it "
        "with the catalogue that recorded it (gendgrl-webshop serve --catalogue DIR)"
    )


def _target(env: WebShopEnv, action: str) -> tuple[bool, str | None, str | None]:
    """(is the action on the current page, the clickable to mark, the query to show) for the replay view."""
    name, arg = parse_action(action)
    arg = None if arg is None else arg.lower()
    page = env.page
    if name == "search" and arg:
        return True, None, arg
    if name != "click" or arg is None:
        return False, None, None
    if arg.startswith("item - "):
        catalogue = env.shop.catalogue
        for text, clickable in page.clickables.items():
            if clickable.kind == "link":
                if catalogue.by_asin[catalogue.by_lower_asin[text]]["Title"].lower() == arg[7:]:
                    return True, text, None
        return False, None, None
    return arg in page.clickables and arg != "search", arg, None


def replay(shop: Shop, episode: WebShopEpisode, *, show_attrs: bool = False) -> Replay:
    goal_index = find_goal(shop, episode)
    env = shopping_env(shop, step_limit=None, show_attrs=show_attrs)
    env.reset(goal_index)
    result = Replay(goal_index, env.goal, reward_scale=env.reward_scale, recorded_total=episode.total_reward)
    rewards = episode.rewards or [None] * len(episode)
    for recorded_state, action, reward in zip(episode.states, episode.actions, rewards):
        on_page, mark, query = _target(env, action)
        result.frames.append(Frame(env.page, env.state_text, recorded_state, action, reward, on_page, mark,
                                   query))  # fmt: skip
        if result.purchased:  # the original ends the episode at the purchase: nothing after it to step
            continue
        _, r, terminated, _, info = env.step(action)
        if terminated:
            result.purchased, result.reward = True, r / env.reward_scale
            result.reward_info = info["reward_info"]
            result.bought = {"asin": info["asin"], "options": info["options"]}
    result.frames.append(Frame(env.page, env.state_text, None, None, None))
    return result
