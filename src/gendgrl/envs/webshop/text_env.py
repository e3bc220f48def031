"""WebShop's own interface over this shop, so agents written for WebShop run against it unchanged.

`WebAgentTextEnv` has the names, arguments and return values of WebShop's
web_agent_site/envs/web_agent_text_env.py, and `WebEnv` those of the baselines' wrapper
(baseline_models/env.py, what gen_dgrl's BC/BCQ/CQL test.py rolls out). Importing this module registers
'WebAgentTextEnv-v0' with gymnasium, and with gym when it is installed:

    import gymnasium as gym                  # or: import gym
    import gendgrl.envs.webshop.text_env     # registers WebAgentTextEnv-v0
    env = gym.make("WebAgentTextEnv-v0", observation_mode="text_rich", num_products=1000)
    obs, info = env.reset(session=0)         # info is None; an int session is that goal's index
    obs, reward, done, info = env.step("search[red lipstick]")   # reward in [0, 1]; done at the purchase
    env.unwrapped.get_available_actions()    # {"has_search_bar": bool, "clickables": [...]}
    env.unwrapped.get_instruction_text()

    env = WebEnv(webenv_args()[0], split="test")  # train_rl.parse_args()'s values
    obs, info = env.reset(0)
    obs, reward, done, info = env.step(info["valid"][-1])        # reward x10; info["valid"]: next actions

What an agent reads besides: `env.server` (the `Shop`) has the SimServer's `user_sessions`,
`product_item_dict`, `all_products`, `product_prices`, `goals` and `assigned_instruction_text`;
`env.browser` (`SimBrowser`) its `current_url`, `page_source`, `session_id`, `get`, `click`, `search`;
`env.text_to_clickable` and `env.convert_html_to_text(html, simple)` are the env's. `SimServer(...)` returns
a `Shop` to share.

Where it differs from the original, and why:
* `file_path` is the folder of WebShop's three files (or items_shuffle.json in it); None = the generated
  catalogue (`num_products` products, 5,000 by default). `server` is a `Shop` (the SimServer): pass one to
  share it between environments, as the original shares its server.
* `get_image()` returns zeros: no image features exist for these catalogues (the paper ran image=0).
* A string session (or none) samples a goal by weight, seeded by `seed` (the original: unseeded); a known
  session string does not resume that session.
* After the purchase every action is a no-op (the original lets a search continue the finished session).
* The valid actions of one page are computed once (the original re-samples its >20 reduction on each call,
  so `info['valid']` and its item ranks could disagree).
"""

from __future__ import annotations

import argparse
import functools
import random
import string
from collections import defaultdict
from pathlib import Path
from typing import Any

import gymnasium

from gendgrl.envs.webshop import pages
from gendgrl.envs.webshop.env import Shop, WebShopEnv, parse_action
from gendgrl.envs.webshop.reward import get_reward

ENV_ID = "WebAgentTextEnv-v0"
_ENV_KEYS = ("price_seed", "tagger", "search", "cache_dir", "catalogue_seed")  # passed to the shop


def _make_shop(file_path: str | Path | None, kwargs: dict) -> Shop:
    from gendgrl.envs.webshop.factory import make_shop

    folder = None
    if file_path is not None:
        path = Path(file_path).expanduser()
        folder = str(path.parent if path.is_file() else path)
    env = {"catalogue": folder, "num_products": kwargs.get("num_products"),
           "human_goals": bool(kwargs.get("human_goals")),  # the original's default: synthetic goals
           **{k: kwargs[k] for k in _ENV_KEYS if kwargs.get(k) is not None}}  # fmt: skip
    return make_shop(env)


class WebAgentTextEnv(gymnasium.Env):
    """WebShop's text environment (observation_mode 'html' | 'text' | 'text_rich' | 'url').

    kwargs as the original's: get_image, filter_goals (a function (index, goal) -> bool), limit_goals,
    num_products, human_goals, session, session_prefix, show_attrs, num_prev_obs, num_prev_actions; and
    this project's: seed, price_seed, tagger, search, cache_dir, catalogue_seed (the shop), and the
    valid-action options that `WebEnv` sets (click_item_name, reduce_actions, search_queries).
    """

    metadata = {"render_modes": ["human"]}

    def __init__(self, observation_mode: str = "html", file_path: str | Path | None = None,
                 server: Shop | None = None, **kwargs: Any):  # fmt: skip
        super().__init__()
        self.observation_mode = observation_mode
        self.kwargs = kwargs
        self.file_path = file_path
        self.server = server if server is not None else _make_shop(file_path, kwargs)
        self.rng = random.Random(kwargs.get("seed", 0))
        self.shop_env = WebShopEnv(
            self.server, observation_mode=observation_mode, show_attrs=bool(kwargs.get("show_attrs", False)),
            click_item_name=bool(kwargs.get("click_item_name", False)),
            reduce_actions=bool(kwargs.get("reduce_actions", False)),
            search_queries=kwargs.get("search_queries"), seed=kwargs.get("seed", 0),
        )  # fmt: skip
        self.goal_ids = self._select_goals(kwargs.get("filter_goals"), kwargs.get("limit_goals", -1))
        self.session = kwargs.get("session")
        self.session_prefix = kwargs.get("session_prefix")
        self.num_prev_obs = kwargs.get("num_prev_obs", 0)
        self.num_prev_actions = kwargs.get("num_prev_actions", 0)
        self.prev_obs: list[str] = []
        self.prev_actions: list[str] = []
        self.instruction_text: str | None = None
        self.last_info: dict = {}  # the shop environment's info of the last step (reward details)
        self.reset()

    def _select_goals(self, filter_goals, limit_goals: int) -> list[int]:
        """The goals sessions index: the shop's, kept by `filter_goals(i, goal)`, then `limit_goals` of
        them drawn by weight without repeats (the original's SimServer does both)."""
        goals = self.server.goals
        ids = [i for i in range(len(goals)) if filter_goals is None or filter_goals(i, goals[i])]
        if not ids:
            raise ValueError("filter_goals kept none of the shop's goals")
        if limit_goals != -1 and limit_goals < len(ids):
            chosen: list[int] = []
            while len(chosen) < limit_goals:
                pick = self.rng.choices(ids, weights=[goals[i]["weight"] for i in ids])[0]
                if pick not in chosen:
                    chosen.append(pick)
            ids = chosen
        return ids

    # ----- the original's API ------------------------------------------------------------------------
    def step(self, action: str):
        """(observation, reward, done, info=None). `search[keywords]` runs from any page; `click[x]` when
        x is one of the page's clickables (never 'search'); anything else changes nothing."""
        name, arg = parse_action(action)
        arg = arg.lower() if arg is not None else None
        reward, done = 0.0, False
        finished = self.shop_env.page_kind == "done"
        if not finished and (
            (name == "search" and arg)
            or (name == "click" and arg != "search" and arg in self.get_available_actions()["clickables"])
        ):
            _, reward, done, _, self.last_info = self.shop_env.step(action)
        observation = self.observation
        self.prev_actions.append(action)
        state = self._with_history(observation)
        self.prev_obs.append(observation)
        return state, float(reward), bool(done), None

    def _with_history(self, observation: str) -> str:
        """The observation after up to num_prev_actions actions and num_prev_obs observations, oldest first,
        joined by ' [SEP] ' (the original's `num_prev_*` memory; 0 and 0 in the paper)."""
        newest_first = [observation]
        for back in range(1, max(self.num_prev_obs, self.num_prev_actions) + 1):
            if back <= min(self.num_prev_actions, len(self.prev_actions)):
                newest_first.append(self.prev_actions[-back])
            if back <= min(self.num_prev_obs, len(self.prev_obs)):
                newest_first.append(self.prev_obs[-back])
        return " [SEP] ".join(reversed(newest_first))

    def get_available_actions(self) -> dict:
        """{'has_search_bar': bool, 'clickables': [lower-cased button and product texts, option values]}."""
        return self.shop_env.available_actions()

    def get_image(self):
        """The page's 512-d image feature: zeros (no image features exist for these catalogues)."""
        import torch

        return torch.zeros(512)

    def get_instruction_text(self) -> str:
        return self.shop_env.goal["instruction_text"]

    @property
    def observation(self) -> str:
        return self.shop_env.observation

    @property
    def state(self) -> dict:
        page = self.shop_env.page
        return {"url": page.url, "html": pages.to_html(page), "instruction_text": self.instruction_text}

    def reset(self, session: int | str | None = None, instruction_text: str | None = None):
        """(observation, None). An int session is the index of its goal (among the selected goals)."""
        if session is not None:
            self.session = str(session)
            goal = self.goal_ids[session] if isinstance(session, int) else self._sample_goal()
        else:
            self.session = "".join(self.rng.choices(string.ascii_lowercase, k=10))
            goal = self._sample_goal()
        if self.session_prefix is not None:
            self.session = self.session_prefix + self.session
        self.server.user_sessions.open(self.session, self.shop_env)
        self.shop_env.reset(goal)
        assigned = getattr(self.server, "assigned_instruction_text", None)
        if assigned is not None:
            self.shop_env.assign_instruction(assigned)
        self.last_info = {}
        self.instruction_text = self.get_instruction_text() if instruction_text is None else instruction_text
        observation = self.observation
        self.prev_obs, self.prev_actions = [observation], []
        return observation, None

    def _sample_goal(self) -> int:
        goals = self.server.goals
        return self.rng.choices(self.goal_ids, weights=[goals[i]["weight"] for i in self.goal_ids])[0]

    @property
    def text_to_clickable(self) -> dict[str, pages.Clickable]:
        """The page's clickables by lower-cased text (the original maps them to BeautifulSoup tags; here
        each says what it is: a button, a product link or an option radio)."""
        return dict(self.shop_env.page.clickables)

    @functools.cached_property
    def browser(self) -> SimBrowser:
        return SimBrowser(self)

    def convert_html_to_text(self, html: str, simple: bool = False) -> str:
        """The original's observation of an html page: its visible texts joined by ' [SEP] ' (simple), or
        the text_rich form (buttons, options, product links marked; clicked ones as [clicked button])."""
        try:
            from bs4 import BeautifulSoup
            from bs4.element import Comment
        except ImportError:  # a dev dependency: the observation itself never needs it
            raise ImportError(
                "convert_html_to_text parses html with BeautifulSoup, as the original does: pip install "
                "beautifulsoup4==4.15.0 (env.observation gives the same text without it)"
            ) from None

        hidden = {"style", "script", "head", "title", "meta", "[document]"}
        texts = [t for t in BeautifulSoup(html, "html.parser").find_all(string=True)
                 if t.parent.name not in hidden and not isinstance(t, Comment) and t != "\n"]  # fmt: skip
        if simple:
            return " [SEP] ".join(t.strip() for t in texts)
        url, visited = self.state["url"], self.shop_env.session["asins"]
        observation = ""
        for t in texts:
            if t.parent.name == "button":
                line = f"[button] {t} [button_]"
            elif t.parent.name == "label" and f'"{t}"' in url:  # a selected option: its value in the url
                line = f"  [clicked button] {t} [clicked button_]"
                observation = f"You have clicked {t}.\n" + observation
            elif t.parent.name == "label":
                line = f"  [button] {t} [button_]"
            elif t.parent.get("class") == ["product-link"]:
                line = (
                    f"\n[clicked button] {t} [clicked button_]"
                    if t in visited
                    else f"\n[button] {t} [button_]"
                )
            else:
                line = str(t)
            observation += line + "\n"
        return observation

    def render(self, mode: str = "human"):
        pass

    def close(self):
        pass


class SimBrowser:
    """The original's simulated browser over an environment: `current_url`, `page_source` (html),
    `session_id`; `get` starts a session, `click` and `search` act on the page and return
    {'reward', 'done'} (bypassing the environment's history of observations, as the original's do)."""

    def __init__(self, env: WebAgentTextEnv):
        self.env = env
        self.server = env.server

    @property
    def current_url(self) -> str:
        return self.env.shop_env.page.url

    @property
    def page_source(self) -> str:
        return pages.to_html(self.env.shop_env.page)

    @property
    def session_id(self) -> str | None:
        return self.env.session

    def get(self, url: str, session_id: str | None = None, session_int: int | None = None) -> None:
        """A new session: `session_int` names its goal; else `session_id` (or the url's last part)."""
        self.env.reset(
            session_int if session_int is not None else (session_id or url.rstrip("/").split("/")[-1])
        )

    def click(self, clickable_name: str, text_to_clickable: dict | None = None) -> dict:
        return self._act(f"click[{clickable_name}]")

    def search(self, keywords: str | list[str]) -> dict:
        return self._act(f"search[{keywords if isinstance(keywords, str) else ' '.join(keywords)}]")

    def _act(self, action: str) -> dict:
        if self.env.shop_env.page_kind == "done":
            return {"reward": 0.0, "done": False}
        _, reward, done, _, self.env.last_info = self.env.shop_env.step(action)
        return {"reward": float(reward), "done": bool(done)}


def SimServer(base_url: str = pages.BASE_URL, file_path: str | Path | None = None, filter_goals=None,
              limit_goals: int = -1, num_products: int | None = None, human_goals: bool = False,
              show_attrs: bool = False, **kwargs: Any) -> Shop:  # fmt: skip
    """The original's SimServer(base_url, file_path, filter_goals, limit_goals, num_products, human_goals,
    show_attrs) as a `Shop` to share between environments (`WebAgentTextEnv(server=...)`). The goal filters
    and the Attributes sub-page are the environment's options here, so they are refused on the server."""
    if filter_goals is not None or limit_goals != -1 or show_attrs:
        raise ValueError("SimServer: pass filter_goals, limit_goals and show_attrs to WebAgentTextEnv(...), "
                         "which applies them here; the server holds the shop only")  # fmt: skip
    return _make_shop(file_path, {"num_products": num_products, "human_goals": human_goals, **kwargs})


def webenv_args(**overrides: Any) -> tuple[argparse.Namespace, list[str]]:
    """(options, unknown arguments), the tuple of the original's `parse_known_args()`: the environment
    options of WebShop's train_rl.parse_args() (what test.py builds WebEnv with, `webenv_args()[0]`), except
    extra_search_path: '' (goal_query_predict.json is not shipped; its fallback is the query list)."""
    values = dict(state_format="text_rich", num=None, human_goals=1, get_image=1, num_prev_obs=0,
                  num_prev_actions=0, step_limit=100, click_item_name=1, extra_search_path="", ban_buy=0,
                  go_to_item=0, go_to_search=0, harsh_reward=0)  # fmt: skip
    unknown = set(overrides) - set(values)
    if unknown:
        raise TypeError(f"webenv_args got unknown options {sorted(unknown)}; it has {sorted(values)}")
    return argparse.Namespace(**{**values, **overrides}), []


class WebEnv:
    """The baselines' wrapper: valid actions in `info['valid']`, reward x10, done at `step_limit` steps,
    products as 'click[item - <title>]', and a silent look at Description and Features after each click
    on a product (their texts in `info['desc']`, `info['feat']`)."""

    def __init__(
        self, args: argparse.Namespace, split: str, server: Shop | None = None, id: str | None = None
    ):
        if isinstance(args, tuple):  # webenv_args() itself, as parse_known_args() returns it
            args = args[0]
        opt = vars(webenv_args()[0]) | vars(args)
        extra = None
        if opt["extra_search_path"]:
            import json

            extra = json.loads(Path(opt["extra_search_path"]).read_text(encoding="utf-8"))
        self.env = WebAgentTextEnv(
            observation_mode=opt["state_format"], server=server, filter_goals=None, limit_goals=-1,
            num_products=opt["num"], human_goals=opt["human_goals"], get_image=opt["get_image"],
            num_prev_obs=opt["num_prev_obs"], num_prev_actions=opt["num_prev_actions"], session_prefix=id,
            click_item_name=bool(opt["click_item_name"]), reduce_actions=True, search_queries=extra,
        )  # fmt: skip
        goals = self.env.server.goals
        if opt["num"] is None:  # test [0, 500), eval [500, 1500), train [1500, N) on the real goals
            splits = goals.splits()
            names = {"test": "test", "eval": "validation", "train": "train"}
            if split not in names:
                raise ValueError(f"split must be one of {', '.join(names)}, got {split!r}")
            self.goal_idxs = splits[names[split]].indices()
        else:
            self.goal_idxs = range(len(goals))
        self.steps = 0
        self.step_limit = opt["step_limit"]
        self.stats: dict[str, int] = defaultdict(int)  # kept across episodes
        self.click_item_name = bool(opt["click_item_name"])
        self.asin2name, self.name2asin = self.env.server.item_names
        self.attributes_fail: dict[str, int] = defaultdict(int)
        self.attributes_success: dict[str, int] = defaultdict(int)
        self.items_clicked: dict[str, int] = defaultdict(int)
        self.harsh_reward, self.ban_buy = opt["harsh_reward"], opt["ban_buy"]
        self.go_to_item, self.go_to_search = opt["go_to_item"], opt["go_to_search"]
        self.get_image = opt["get_image"]
        self.prev_ob = self.cur_ob = None
        self.item_rank = -1
        self.rng = random.Random(0)

    @property
    def session(self) -> dict:
        """The server's session of this episode: goal, keywords, page, asin, asins, options, actions."""
        return self.env.shop_env.session

    def get_valid_actions(self) -> list[str]:
        valid = self.env.shop_env.valid_actions()
        if self.ban_buy and "click[buy now]" in valid:  # buying only once every option is selected
            product = self.env.server.catalogue.by_asin[self.session["asin"]]
            if len(self.session["options"]) != len(product["options"]):
                valid = [a for a in valid if a != "click[buy now]"] or ["finish"]
        return valid

    def score(self) -> float:
        """The reward buying now would give (0 off item pages)."""
        if "click[description]" not in self.get_valid_actions():
            return 0.0
        shop, session = self.env.server, self.session
        product = shop.catalogue.by_asin[session["asin"]]
        return get_reward(product, session["goal"], shop.product_prices[session["asin"]], session["options"],
                          tagger=shop.tagger)  # fmt: skip

    def step(self, action: str):
        if self.click_item_name and action.startswith("click[item - ") and action[13:-1] in self.name2asin:
            items = [a for a in self.get_valid_actions() if a.startswith("click[item - ")]
            self.item_rank = items.index(action) + 1 if action in items else -1
            action = f"click[{self.name2asin[action[13:-1]]}]"
        ob, reward, done, info = self.env.step(action)
        purchase = dict(self.env.last_info)
        desc = feat = ""
        if action.startswith("click[") and action[6:-1] in self.asin2name:
            self.items_clicked[action[6:-1]] += 1
            desc = self.env.step("click[description]")[0].lower()
            self.env.step("click[< prev]")
            feat = self.env.step("click[features]")[0].lower()
            self.env.step("click[< prev]")
        self.cur_ob, self.prev_ob = ob, self.cur_ob
        info = {} if info is None else info
        self.steps += 1
        if self.step_limit and self.steps >= self.step_limit:
            done = True
        if done:
            zeros = dict.fromkeys(
                ("r_att", "r_option", "r_price", "r_type", "w_att", "w_option", "w_price"), 0.0
            )
            verbose = info["verbose"] = dict(purchase.get("reward_info") or zeros)
            session = self.session
            exact = reward == 1 and session["goal"]["asin"] == session["asin"]
            verbose.update(r_harsh=reward == 1, r_exact=exact, r_norm=reward / self.steps, r_visit=0.0,
                           rank_item=self.item_rank)  # fmt: skip
            if self.harsh_reward:
                reward = float(verbose["r_harsh"])
            for key, count in session["actions"].items():
                self.stats[f"action_{key}"] += count
            self.stats[f"cat_{session['goal']['category']}"] += 1
            for att in session["goal"]["attributes"]:
                if att in verbose.get("purchased_attrs", []):
                    self.attributes_success[att] += 1
                else:
                    self.attributes_fail[att] += 1
        info.update(valid=self.get_valid_actions(), goal=self.env.instruction_text, score=reward * 10,
                    estimate_score=self.score(), prev_ob=self.prev_ob, desc=desc, feat=feat)  # fmt: skip
        if self.get_image:
            info["image_feat"] = self.env.get_image()
        return ob, reward * 10, done, info

    def reset(self, idx: int | None = None):
        if idx is None:
            idx = self.rng.choice(list(self.goal_idxs))
        ob, _ = self.env.reset(idx)
        self.cur_ob, self.prev_ob = ob, None
        self.steps = 0
        info = {"valid": self.get_valid_actions(), "goal": self.env.instruction_text, "score": 0,
                "estimate_score": self.score(), "prev_ob": None, "desc": "", "feat": ""}  # fmt: skip
        if self.go_to_search or self.go_to_item:
            ob, _, _, info = self.step(f"search[{self.session['goal']['name'].lower()}]")
            self.stats["action_go_to_search"] += 1
            asin = self.session["goal"]["asin"].lower()
            if self.go_to_item and asin in self.env.get_available_actions()["clickables"]:
                ob, _, _, info = self.step(f"click[{asin}]")
                self.stats["action_go_to_item"] += 1
        self.item_rank = -1
        return ob, info

    def close(self):
        self.env.close()


def register() -> None:
    """Register WebAgentTextEnv-v0 with gymnasium and, when installed, gym (done on import). The env checker
    and order enforcing are off: the original's step returns gym's old 4-tuple."""
    entry_point = f"{__name__}:WebAgentTextEnv"
    if ENV_ID not in gymnasium.registry:
        gymnasium.register(ENV_ID, entry_point=entry_point, disable_env_checker=True, order_enforce=False)
    from gendgrl import quiet

    try:
        with quiet.gym_notice_hidden():
            import gym  # WebShop's agents use gym (installed here with procgen)
    except ImportError:
        return
    if ENV_ID not in gym.envs.registry:
        gym.envs.registration.register(id=ENV_ID, entry_point=entry_point, disable_env_checker=True,
                                       order_enforce=False)  # fmt: skip


register()
