"""A person's shopping session: the environment's state machine, one request at a time, recorded as episode.

Each request names one control of the page it was rendered from (see envs/webshop/pages.py): ``click=<text>``
from a button, product link or option radio, or ``search_query=<words>`` from the search form, plus the
``step`` number that page was rendered at. `ShoppingSession.act` checks both against the current page before
the environment sees anything, so a tampered form, a stale page (the browser's back button, a double submit)
or a control that is not on the page is refused with a message and changes nothing.

The episode is recorded the way `envs/webshop/rollout.py` records an agent's: the text_rich state of every
page before the purchase, the baseline's valid actions offered there (``[]`` on the search page), the index of
the action taken (-1 for a search), and the rewards as the baseline wrapper returns them (x10). It is written
only when the person buys, as one line appended under a lock (`append_episode`): an abandoned or evicted
session writes nothing, and concurrent sessions never interleave their lines.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

from gendgrl.data.webshop_episodes import SEARCH_STEP, WebShopEpisode, append_episode
from gendgrl.envs.webshop.env import Shop, WebShopEnv

_SHARED = threading.Lock()  # the shop's search index and tagger serve every session: one step at a time


def is_index(text: str) -> bool:
    """ASCII digits only: str.isdigit() also accepts '²' and other digits that int() refuses."""
    return text.isascii() and text.isdigit()


class ActionRefused(ValueError):
    """A request that does not name an action of the current page; `status` is the HTTP status to answer."""

    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


def shopping_env(shop: Shop, *, step_limit: int | None = 100, show_attrs: bool = False) -> WebShopEnv:
    """The environment a person shops in: the baseline's (x10 reward, item-name actions, 100 steps) without
    its random cut of long action lists, so the recorded lists hold every control the person saw."""
    return WebShopEnv(shop, step_limit=step_limit, reward_scale=10.0, click_item_name=True,
                      reduce_actions=False, show_attrs=show_attrs)  # fmt: skip


def offered_action(env: WebShopEnv, click: str) -> str:
    """The valid-action spelling of a click: products as 'click[item - <title>]' when the env offers those."""
    clickable = env.page.clickables[click]
    if clickable.kind == "link" and env.click_item_name:
        product = env.shop.catalogue.by_asin[env.shop.catalogue.by_lower_asin[click]]
        return f"click[item - {product['Title'].lower()}]"
    return f"click[{click}]"


@dataclass
class Saved:
    """Where a finished session's episode went."""

    path: Path | None  # None: recording is off
    episodes: int | None = None  # how many episodes the file held right after this one was appended
    error: str | None = None  # recording was on, but appending failed (the file is left as it was)


@dataclass
class ShoppingSession:
    env: WebShopEnv
    goal_index: int
    record_path: Path | None = None
    id: str = field(default_factory=lambda: secrets.token_urlsafe(12))
    states: list[str] = field(default_factory=list)
    available: list[list[str]] = field(default_factory=list)
    idxs: list[int] = field(default_factory=list)
    actions: list[str] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    result: dict | None = None  # set when the episode ends: reward, reward_info, saved, truncated
    lock: threading.Lock = field(default_factory=threading.Lock)
    last_used: float = field(default_factory=time.monotonic)

    @classmethod
    def start(cls, env: WebShopEnv, goal_index: int, record_path: Path | None = None) -> ShoppingSession:
        env.reset(goal_index)
        return cls(env, goal_index, record_path)

    @property
    def step(self) -> int:
        return self.env.steps

    @property
    def finished(self) -> bool:
        return self.result is not None

    def action_for(self, form: dict[str, str]) -> tuple[str, str]:
        """(what the env is stepped with, what the episode records) for a request's fields; raises
        ActionRefused naming what is wrong."""
        step = form.get("step")
        if step is None or not is_index(step):
            raise ActionRefused(
                f"the request has no valid 'step' field (got {step!r}); use the page's controls"
            )
        if self.finished:
            raise ActionRefused("this shopping session is over; start a new one", status=409)
        if int(step) != self.step:
            raise ActionRefused(
                f"this page is out of date: it was shown at step {step}, the session is at step {self.step} "
                "(the browser's back button or a second submit); continue from the current page",
                status=409,
            )
        page = self.env.page
        if "search_query" in form:
            query = " ".join(form["search_query"].split())
            if not page.has_search_bar:
                raise ActionRefused("this page has no search box; click 'Back to Search' to search again")
            if not query:
                raise ActionRefused("the search box is empty; type what you are looking for")
            if "[" in query or "]" in query:
                raise ActionRefused(f"a search cannot contain '[' or ']' (got {query!r})")
            if not query.isprintable():  # a NUL or an escape code would go into the record's states
                raise ActionRefused(f"a search cannot contain control characters (got {query!r})")
            action = f"search[{query}]"
            return action, action
        click = form.get("click")
        if click is None:
            raise ActionRefused("the request names no action (a 'click' or a 'search_query' field)")
        if click not in page.clickables or click == "search":
            shown = ", ".join(repr(c) for c in page.clickables if c != "search") or "none"
            raise ActionRefused(f"{click!r} is not a control of this page; its controls: {shown}")
        return f"click[{click}]", offered_action(self.env, click)

    def act(self, form: dict[str, str]) -> None:
        """Take the action a request names (see module doc); record it; save the episode at the purchase."""
        with self.lock:
            self.last_used = time.monotonic()
            action, recorded = self.action_for(form)
            env = self.env
            offered = [] if env.page.has_search_bar else env.valid_actions()
            state = env.state_text
            with _SHARED:
                _, reward, terminated, truncated, info = env.step(action)
            self.states.append(state)
            self.available.append(offered)
            self.idxs.append(offered.index(recorded) if recorded in offered else SEARCH_STEP)
            self.actions.append(recorded)
            self.rewards.append(float(reward))
            if terminated:
                try:
                    saved = self._save()
                except OSError as err:  # a full disk, a file made read-only: say so, do not answer 500
                    saved = Saved(None, error=f"{self.record_path}: {err.strerror or err}")
                self.result = {"reward": reward / env.reward_scale, "reward_info": info["reward_info"],
                               "saved": saved, "truncated": False}  # fmt: skip
            elif truncated:  # the step limit: nothing bought, nothing recorded
                self.result = {"reward": 0.0, "reward_info": None, "saved": Saved(None), "truncated": True}

    def episode(self) -> WebShopEpisode:
        extra = {"goal_index": self.goal_index}  # process_goal drops the price: this names the goal exactly
        return WebShopEpisode(self.states, self.available, self.idxs, self.actions, self.rewards, extra=extra)

    def _save(self) -> Saved:
        if self.record_path is None:
            return Saved(None)
        append_episode(self.record_path, self.episode())
        return Saved(self.record_path, _count_lines(self.record_path))


def _count_lines(path: Path) -> int:
    with path.open("rb") as f:
        return sum(1 for line in f if line.strip())


class SessionStore:
    """Live sessions by id, at most `capacity`; beyond that the least recently used is dropped (unsaved)."""

    def __init__(self, capacity: int = 256):
        if capacity < 1:
            raise ValueError(f"capacity must be >= 1, got {capacity}")
        self.capacity = capacity
        self._sessions: OrderedDict[str, ShoppingSession] = OrderedDict()
        self._lock = threading.Lock()

    def add(self, session: ShoppingSession) -> None:
        with self._lock:
            self._sessions[session.id] = session
            while len(self._sessions) > self.capacity:
                self._sessions.popitem(last=False)

    def get(self, session_id: str) -> ShoppingSession | None:
        with self._lock:
            session = self._sessions.get(session_id)
            if session is not None:
                self._sessions.move_to_end(session_id)
            return session

    def __len__(self) -> int:
        return len(self._sessions)
