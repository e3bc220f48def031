"""The WebShop text environment: a shop (catalogue, goals, search) and a gymnasium-style episode over it.

`Shop` is the original's SimServer (loaded once, shared by environments); `WebShopEnv` is WebAgentTextEnv
plus, as options, what the baselines' `WebEnv` wrapper adds (valid action lists, reward x10, a 100-step limit,
'click[item - <title>]' actions). Actions are strings: ``search[keywords]`` (allowed from any page, as in the
original) and ``click[text]`` for a clickable of the current page; anything else is a no-op (reward 0, same
page).
"""

from __future__ import annotations

import functools
import itertools
import random
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

from gendgrl.envs.webshop import pages
from gendgrl.envs.webshop.catalogue import Catalogue, load_catalogue
from gendgrl.envs.webshop.generator import cache_root, default_catalogue_dir
from gendgrl.envs.webshop.goals import GoalSet, GoalSplit, build_goals
from gendgrl.envs.webshop.reward import get_reward
from gendgrl.envs.webshop.search import SEARCH_RETURN_N, BM25Search, SearchEngine
from gendgrl.envs.webshop.tagger import DEFAULT_TAGGER, Tagger, get_tagger

PRODUCT_WINDOW = 10  # products per results page
OBSERVATION_MODES = ("text_rich", "text", "html", "url")
_ACTION = re.compile(r"(.+)\[(.+)\]")  # the original's parse_action


def parse_action(action: str) -> tuple[str, str | None]:
    """'click[Buy Now]' -> ('click', 'Buy Now'); no brackets -> (action, None). Same regex as the original."""
    m = _ACTION.match(action)
    return (action, None) if m is None else (m.group(1), m.group(2))


class Shop:
    """Catalogue + sampled prices + goals + search engine + tagger, shared by any number of environments."""

    assigned_instruction_text: str | None = None  # the original server's: shown by every session reset

    def __init__(
        self,
        catalogue: Catalogue,
        *,
        human_goals: bool = True,
        price_seed: int = 0,
        search_engine: SearchEngine | None = None,
        tagger: str | Tagger = DEFAULT_TAGGER,
        cache_dir: str | Path | None = None,
    ):
        self.catalogue = catalogue
        self.goals: GoalSet = build_goals(catalogue.products, human_goals, price_seed)
        if len(self.goals) == 0:
            kind = "human instructions (items_human_ins.json)" if human_goals else "synthetic instructions"
            raise ValueError(f"the catalogue yields no goals: it has no {kind} with attributes")
        if search_engine is None:
            search_dir = Path(cache_dir) if cache_dir is not None else cache_root() / "search"
            search_engine = BM25Search.build(catalogue.products, cache_dir=search_dir)
        self.search_engine = search_engine
        self.tagger = get_tagger(tagger)

    @classmethod
    def from_dir(cls, directory: str | Path, *, num_products: int | None = None, human_goals: bool = True,
                 **kwargs) -> Shop:  # fmt: skip
        """Load WebShop's files (real or generated) from `directory`."""
        return cls(load_catalogue(directory, num_products=num_products, human_goals=human_goals),
                   human_goals=human_goals, **kwargs)  # fmt: skip

    @classmethod
    def default(cls, **kwargs) -> Shop:
        """The generated demo catalogue (5,000 products), written to the cache on first use."""
        return cls.from_dir(default_catalogue_dir(), **kwargs)

    @property
    def product_prices(self) -> dict[str, float]:
        return self.goals.product_prices

    # The original SimServer's names for what agents read off `env.server`.
    @property
    def all_products(self) -> list[dict]:
        return self.catalogue.products

    @property
    def product_item_dict(self) -> dict[str, dict]:
        """asin -> product."""
        return self.catalogue.by_asin

    @functools.cached_property
    def user_sessions(self) -> SessionTable:
        """session id -> the session dict (goal, done, keywords, page, asin, asins, options, actions, and
        after the purchase reward and verbose_info) of every WebAgentTextEnv session over this shop."""
        return SessionTable()

    @functools.cached_property
    def item_names(self) -> tuple[dict[str, str], dict[str, str]]:
        """(lower asin -> lower title, lower title -> lower asin) for 'click[item - <title>]' actions; built
        once per shop, so the environments and web-app sessions over it share the two dictionaries."""
        asin_to_name = {p["asin"].lower(): p["Title"].lower() for p in self.catalogue.products}
        return asin_to_name, {v: k for k, v in asin_to_name.items()}

    def describe(self) -> dict:
        """What a result depends on, for run records: catalogue hash, goal settings, search index, tagger."""
        return {
            "catalogue": self.catalogue.fingerprint(),
            "products": len(self.catalogue),
            "goals": len(self.goals),
            "human_goals": self.goals.human_goals,
            "price_seed": self.goals.price_seed,
            "search": f"{type(self.search_engine).__name__}:{getattr(self.search_engine, 'key', '')}",
            "tagger": self.tagger.name,
        }

    def products_for(self, keywords: list[str], rng: random.Random) -> list[dict]:
        """The original's get_top_n_product_from_keywords, debug prefixes included (<r>, <a>, <c>, <q>)."""
        products = self.catalogue.products
        head = keywords[0] if keywords else ""
        if head == "<r>":
            return rng.sample(products, k=min(SEARCH_RETURN_N, len(products)))
        if head == "<a>":  # the original crashes here (no attribute index passed); we use the catalogue's
            asins = self.catalogue.attribute_to_asins.get(" ".join(keywords[1:]).strip(), set())
            return [p for p in products if p["asin"] in asins]
        if head == "<c>":
            category = keywords[1].strip() if len(keywords) > 1 else ""
            return [p for p in products if p["category"] == category]
        if head == "<q>":
            query = " ".join(keywords[1:]).strip()
            return [p for p in products if p["query"] == query]
        by_asin = self.catalogue.by_asin
        asins = self.search_engine.search(" ".join(keywords), k=SEARCH_RETURN_N)
        return [by_asin[a] for a in asins if a in by_asin]


class SessionTable(dict):
    """The original server's `user_sessions`: session id -> session dict. An environment's current session
    is read live from it (`WebShopEnv.session`); a session it has left is kept as it ended."""

    def __getitem__(self, session_id: str) -> dict:
        value = super().__getitem__(session_id)
        return value.session if isinstance(value, WebShopEnv) else value

    def get(self, session_id, default=None):
        return self[session_id] if session_id in self else default

    def values(self):
        return [self[k] for k in self]

    def items(self):
        return [(k, self[k]) for k in self]

    def open(self, session_id: str, env: WebShopEnv) -> None:
        """`env` now plays `session_id`: earlier sessions of `env` are frozen as they ended."""
        for key in [k for k, v in dict.items(self) if v is env]:
            dict.__setitem__(self, key, env.session)
        dict.__setitem__(self, session_id, env)


@dataclass
class _Session:
    goal_index: int
    goal: dict
    keywords: list[str] | None = None
    page: int | None = None
    asin: str | None = None
    asins: set[str] = field(default_factory=set)
    options: dict[str, str] = field(default_factory=dict)
    actions: Counter = field(default_factory=Counter)
    results: list[dict] = field(default_factory=list)
    done: bool = False  # set at the purchase, with its reward and reward details (the original's)
    reward: float | None = None
    verbose_info: dict | None = None


class WebShopEnv:
    """One WebShop episode at a time.

    reset(goal_index) -> (obs, info); step(action) -> (obs, reward, terminated, truncated, info).
    `info` holds 'available_actions' ({'has_search_bar', 'clickables'}), 'valid_actions' (the baseline's
    action list), 'goal_index', 'instruction_text', 'page', and on purchase 'reward_info' and 'asin'.

    Options: `split` (a GoalSplit: the goal range reset samples from and accepts), `observation_mode`,
    `show_attrs` (Attributes sub-page), `step_limit` (truncate after N steps; baseline 100), `reward_scale`
    (baseline 10), `click_item_name` (products as 'click[item - <title>]' in valid_actions; both forms
    accepted),
    `reduce_actions` (the baseline's >20 -> first 6 + 10 random), `search_queries` (instruction -> candidate
    queries for the search page's valid actions, like goal_query_predict.json), `seed` (goal sampling, '<r>',
    action reduction).
    """

    metadata = {"render_modes": []}

    def __init__(
        self,
        shop: Shop,
        *,
        split: GoalSplit | None = None,
        observation_mode: str = "text_rich",
        show_attrs: bool = False,
        step_limit: int | None = None,
        reward_scale: float = 1.0,
        click_item_name: bool = False,
        reduce_actions: bool = False,
        search_queries: dict[str, list[str]] | None = None,
        seed: int | None = 0,
    ):
        if observation_mode not in OBSERVATION_MODES:
            raise ValueError(f"observation_mode must be one of {OBSERVATION_MODES}, got {observation_mode!r}")
        if split is not None and not (0 <= split.start and split.stop <= len(shop.goals)):
            raise ValueError(f"split {split} does not fit the shop's {len(shop.goals)} goals")
        if split is not None and len(split) == 0:
            raise ValueError(f"split {split.name!r} is empty")
        if step_limit is not None and step_limit < 1:
            raise ValueError(f"step_limit must be >= 1 or None, got {step_limit}")
        self.shop, self.split, self.observation_mode = shop, split, observation_mode
        self.show_attrs, self.step_limit, self.reward_scale = show_attrs, step_limit, reward_scale
        self.click_item_name, self.reduce_actions = click_item_name, reduce_actions
        self.search_queries = {k.strip("."): v for k, v in (search_queries or {}).items()}
        self.rng = random.Random(seed)
        self._session: _Session | None = None
        self._page: pages.Page | None = None
        self._valid: tuple | None = None
        self._cum_weights: list[float] | None = None
        self._done = False
        self.steps = 0
        if click_item_name:
            self._asin_to_name, self._name_to_asin = shop.item_names  # shared, read-only

    @classmethod
    def baseline(cls, shop: Shop, split: GoalSplit | None = None, **kwargs) -> WebShopEnv:
        """What the paper's BC/BCQ/CQL see: x10 reward, 100 steps, item-name clicks, action reduction."""
        options = dict(step_limit=100, reward_scale=10.0, click_item_name=True, reduce_actions=True)
        return cls(shop, split=split, **{**options, **kwargs})

    # -----------------------------------------------------------------------------------------------------
    # gymnasium-style API

    def reset(self, goal_index: int | None = None, *, seed: int | None = None, options=None):
        if seed is not None:
            self.rng = random.Random(seed)
        if goal_index is None:
            if self.split is not None:
                goal_index = self.rng.randrange(self.split.start, self.split.stop)
            else:  # the original samples by goal weight (all 1 for human goals)
                if self._cum_weights is None:
                    self._cum_weights = list(itertools.accumulate(g["weight"] for g in self.shop.goals.goals))
                goal_index = self.rng.choices(range(len(self._cum_weights)), cum_weights=self._cum_weights)[0]
        if isinstance(goal_index, bool) or not isinstance(goal_index, int):
            raise TypeError(f"goal_index must be an int, got {goal_index!r}")
        if self.split is not None and goal_index not in self.split:
            raise ValueError(f"goal {goal_index} is outside split {self.split.name!r} "
                             f"[{self.split.start}, {self.split.stop})")  # fmt: skip
        goal = self.shop.goals[goal_index]  # IndexError with the valid range
        self._session = _Session(goal_index, goal)
        self._done = False
        self.steps = 0
        self._to_search_page()
        return self.observation, self._info()

    def assign_instruction(self, text: str) -> None:
        """Show `text` as this episode's instruction (the original server's `assigned_instruction_text`);
        the reward still scores the goal's attributes, options and price. Only before the first step."""
        if self._session is None or self.steps:
            raise RuntimeError("assign_instruction is for a just-reset episode (before its first step)")
        self._session.goal = {**self._session.goal, "instruction_text": text}
        self._valid = None
        self._to_search_page()

    def step(self, action: str):
        if self._session is None:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode is over (terminated or truncated); call reset()")
        if not isinstance(action, str):
            raise TypeError(
                f"an action is a string like 'search[red shoes]' or 'click[buy now]', got {action!r}"
            )
        reward, terminated, info_extra = 0.0, False, {}
        name, arg = self._read(action)
        if name == "search" and arg:
            self._search(arg.split(" "), page=1)
        elif name == "click" and arg in self._page.clickables and arg != "search":
            reward, terminated, info_extra = self._click(arg)
        # else: a no-op, as in the original

        self.steps += 1
        truncated = not terminated and self.step_limit is not None and self.steps >= self.step_limit
        self._done = terminated or truncated
        info = self._info()
        info.update(info_extra)
        return self.observation, reward * self.reward_scale, terminated, truncated, info

    def _read(self, action: str) -> tuple[str, str | None]:
        """(name, lower-cased argument) as step() acts on it; item-name clicks become their ASIN."""
        if (
            self.click_item_name
            and action.startswith("click[item - ")
            and action[13:-1] in self._name_to_asin
        ):
            action = f"click[{self._name_to_asin[action[13:-1]]}]"
        name, arg = parse_action(action)
        return name, arg.lower() if arg is not None else None

    def accepts(self, action: str) -> bool:
        """Whether the current page offers `action`: a search where it has a search bar, a click on one of
        its clickables. step() ignores other clicks, but acts on a search from any page, as the original
        does; no page of the site offers one, so a recorded demonstration cannot hold it."""
        name, arg = self._read(action)
        if name == "search":
            return bool(arg) and self._page.has_search_bar
        return name == "click" and arg in self._page.clickables and arg != "search"

    def close(self):
        pass

    # -----------------------------------------------------------------------------------------------------
    # What a policy or a DataModule reads.

    @property
    def observation(self) -> str:
        page = self._page
        if self.observation_mode == "text_rich":
            return pages.to_text_rich(page, self._session.asins)
        if self.observation_mode == "text":
            return pages.to_text(page)
        if self.observation_mode == "html":
            return pages.to_html(page)
        return page.url

    @property
    def state_text(self) -> str:
        """The current page in text_rich form (what the baselines' models read), whatever the mode."""
        return pages.to_text_rich(self._page, self._session.asins)

    @property
    def page_kind(self) -> str:
        return self._page.kind

    @property
    def page(self) -> pages.Page:
        """The current page (what the web app renders with its own links; see pages.to_html)."""
        return self._page

    def available_actions(self) -> dict:
        return {"has_search_bar": self._page.has_search_bar, "clickables": list(self._page.clickables)}

    def valid_actions(self) -> list[str]:
        """The baseline wrapper's action list: searches on the search page, clicks elsewhere.

        Computed once per page (the random reduction must not change between two calls).
        """
        if self._valid is None or self._valid[0] is not self._page:
            self._valid = (self._page, self._compute_valid_actions())
        return list(self._valid[1])

    def _compute_valid_actions(self) -> list[str]:
        goal = self._session.goal
        if self._page.has_search_bar:
            instruction = goal["instruction_text"]
            if self.search_queries:
                key = instruction.split(", and price lower than")[0]
                texts = self.search_queries.get(key, []) + [instruction.lower()]
            else:
                texts = (
                    [goal["query"]]
                    + [f"{a} {goal['query']}" for a in goal["attributes"]]
                    + [instruction.lower()]
                )
            return [f"search[{t}]" for t in texts]
        valid = []
        for text in self._page.clickables:
            if text == "search":
                continue
            if self.click_item_name and self._page.clickables[text].kind == "link":
                text = "item - " + self._asin_to_name[text]
            valid.append(f"click[{text}]")
            if self.reduce_actions and len(valid) > 20:  # inside the loop, as in the original
                valid = valid[:6] + self.rng.sample(valid[6:], 10)
        return valid or ["finish"]

    @property
    def goal(self) -> dict:
        return self._session.goal

    @property
    def goal_index(self) -> int:
        return self._session.goal_index

    @property
    def session(self) -> dict:
        """The session as the original's SimServer keeps it (`user_sessions[session]`, what WebShop's
        agents read): goal, keywords, page, asin, asins (visited), options (selected), actions (counts)."""
        s = self._session
        session = {"goal": s.goal, "done": s.done, "keywords": s.keywords, "page": s.page, "asin": s.asin,
                   "asins": s.asins, "options": s.options, "actions": s.actions}  # fmt: skip
        if s.done:
            session.update(reward=s.reward, verbose_info=s.verbose_info)
        return session

    # -----------------------------------------------------------------------------------------------------
    # Page transitions (SimServer.receive).

    def _info(self) -> dict:
        return {
            "goal_index": self._session.goal_index,
            "instruction_text": self._session.goal["instruction_text"],
            "page": self._page.kind,
            "url": self._page.url,
            "available_actions": self.available_actions(),
            "valid_actions": self.valid_actions(),
        }

    def _sid(self) -> str:
        return str(self._session.goal_index)

    def _to_search_page(self):
        s = self._session
        s.keywords, s.page, s.asin, s.options = None, None, None, {}
        s.asins, s.actions = set(), Counter()
        self._page = pages.search_page(self._sid(), s.goal["instruction_text"])

    def _search(self, keywords: list[str], page: int):
        s = self._session
        if keywords != s.keywords or keywords[:1] == ["<r>"] or not s.results:
            s.results = self.shop.products_for(keywords, self.rng)
        s.keywords, s.page, s.asin, s.options = keywords, page, None, {}
        s.actions["search"] += 1
        shown = s.results[(page - 1) * PRODUCT_WINDOW : page * PRODUCT_WINDOW]
        self._page = pages.results_page(self._sid(), s.goal["instruction_text"], keywords, page, shown,
                                        len(s.results))  # fmt: skip

    def _item_page(self):
        s = self._session
        product = self.shop.catalogue.by_asin[s.asin]
        self._page = pages.item_page(self._sid(), s.goal["instruction_text"], s.keywords, s.page, product,
                                     s.options, self.show_attrs)  # fmt: skip

    def _click(self, name: str):
        s, kind = self._session, self._page.kind
        clickable = self._page.clickables[name]
        if name == "buy now":
            return self._buy()
        if name == "back to search":
            self._to_search_page()
        elif name == "next >" and kind == "results":
            self._search(s.keywords, s.page + 1)
        elif name == "< prev" and kind == "results":
            self._search(s.keywords, s.page - 1)
        elif name == "< prev" and kind == "sub":
            self._item_page()
        elif name == "< prev" and kind == "item":
            self._search(s.keywords, s.page)
        elif name in ("description", "features", "reviews", "attributes"):
            sub = name.capitalize()
            s.actions[sub] += 1
            product = self.shop.catalogue.by_asin[s.asin]
            self._page = pages.sub_page(self._sid(), s.goal["instruction_text"], s.keywords, s.page, product,
                                        s.options, sub)  # fmt: skip
        else:
            if clickable.kind == "link":
                # The original upper-cases the clicked text; the lookup also serves lower-case asins.
                s.asin = self.shop.catalogue.by_lower_asin.get(name, name.upper())
                s.asins.add(s.asin)
                s.actions["asin"] += 1
            elif clickable.kind == "radio":
                s.options[clickable.option] = name
                s.actions["options"] += 1
            self._item_page()
        return 0.0, False, {}

    def _buy(self):
        s = self._session
        product = self.shop.catalogue.by_asin[s.asin]
        price = self.shop.product_prices[s.asin]
        reward, reward_info = get_reward(
            product, s.goal, price, s.options, verbose=True, tagger=self.shop.tagger
        )
        s.actions["purchase"] += 1
        s.done, s.reward, s.verbose_info = True, reward, reward_info
        self._page = pages.done_page(self._sid(), s.asin, s.options, reward)
        return reward, True, {"reward_info": reward_info, "asin": s.asin, "options": dict(s.options),
                              "price": price}  # fmt: skip
