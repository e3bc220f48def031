"""WebShop datasets: a converted store (episodes + their goal indices) and the DataModule over it.

A store is a folder:
    episodes.jsonl   the episodes in the original record shape, rewards always present, offered actions
                     spelled as the environment offers them (bare clickable names become click[...])
    meta.json        format, version, source, each episode's goal index, the goal list those indices
                     refer to (its source, size and fingerprint), rewards replayed, skipped lines

A store's goal indices mean goals of the list it was converted with (a human_goals.json, or the shop's own
goals). Training keeps the episodes of one goal split, so it refuses a store whose list is not the
environment's (`check_goal_list`): the same index would name another goal there.

Conversion (`convert_webshop`, `gendgrl-dataset convert --format webshop SRC.jsonl DST`) validates every
line, maps each episode to its goal through its first state (`process_goal`, first occurrence, as
`human_goals.index(...)` does) and replays every episode in the environment: each recorded state must be
the page the environment shows there (site name and case ignored, as the original collector does), each
action must do something on that page (a search where there is a search bar, a click on one of its
clickables), and the recorded per-step rewards must be the replayed ones (episodes without rewards get
them). A line that does not replay, or repeats an earlier line, is refused naming the line and step, or
skipped and listed in ``meta["skipped"]`` with ``skip_bad`` (--skip-bad). A recipe's rollouts
(``allow_repeats``) keep their repeats: goals come round again and a deterministic policy plays them the
same way, so identical episodes are that dataset's own; ``meta["repeats"]`` counts them.

The DataModule serves what gen_dgrl's get_data builds: one transition per choice step (action_idxs >= 0)
of the episodes whose goal is in the training split; action sets with more than 20 actions are cut to the
first 6 plus
10 random ones plus the label (seeded); next state = the following state (the same state with done = 1 at the
end); rewards as stored (x10 scale).
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import shutil
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from gendgrl.data.convert import _publish
from gendgrl.data.locking import store_lock
from gendgrl.data.store import StoreError, _temp_folder
from gendgrl.data.webshop_episodes import (
    WebShopEpisode,
    WebShopEpisodeError,
    decode_line,
    iter_episodes,
    parse_line,
    process_goal,
    write_episodes,
)
from gendgrl.utils import atomic_write_json

STORE_FORMAT = "gendgrl-webshop-episodes"
STORE_VERSION = 1
EPISODES_FILE = "episodes.jsonl"
META_FILE = "meta.json"
MAX_ACTIONS = 20  # larger action sets are reduced, as in the original
NEXT_ACTION_SETS = ("current", "next")
SPLIT_NAMES = ("test", "validation", "train")  # the goal splits `info` and results.json count episodes in


class WebShopStoreError(StoreError):
    """A WebShop store cannot be built or opened. A StoreError, so that train.py reports it in one line."""


def is_webshop_store(path: str | Path) -> bool:
    return (Path(path) / META_FILE).is_file() and (Path(path) / EPISODES_FILE).is_file()


# ------------------------------------------------------------------------------------------------ conversion
def goal_lookup(instructions: list[str]) -> dict[str, int]:
    """process_goal(instruction) -> first goal index with it (the original's list.index)."""
    lookup: dict[str, int] = {}
    for i, text in enumerate(instructions):
        lookup.setdefault(process_goal(text), i)
    return lookup


def goal_fingerprint(instructions: Iterable[str]) -> str:
    """A hash of a goal list as episodes are mapped to it: each instruction as `process_goal` spells it."""
    text = json.dumps([process_goal(t) for t in instructions], ensure_ascii=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()[:16]


@functools.lru_cache(maxsize=8)  # shops are cached per process too (factory.make_shop); hashing is not free
def catalogue_fingerprint(shop) -> str:
    return shop.catalogue.fingerprint()


@functools.lru_cache(maxsize=8)
def _shop_goal_list(shop) -> tuple[str, int, str]:
    instructions = [g["instruction_text"] for g in shop.goals.goals]
    return (
        f"the goals of catalogue {catalogue_fingerprint(shop)}",
        len(instructions),
        goal_fingerprint(instructions),
    )


def shop_goal_list(shop) -> dict:
    """The record of a shop's own goal list, as a store's meta.json keeps the list it was converted with."""
    source, count, fingerprint = _shop_goal_list(shop)
    return {"source": source, "count": count, "fingerprint": fingerprint}


def store_goal_list(meta: dict) -> dict:
    """The goal list a store's indices refer to. A store converted before the list was recorded was mapped
    to its shop's goals unless its goal count says otherwise (fingerprint None: compared by count)."""
    if isinstance(meta.get("goals"), dict):
        return meta["goals"]
    shop = meta.get("shop") or {}
    mapped_to_shop = shop.get("goals") == meta["num_goals"]
    source = f"the goals of catalogue {shop.get('catalogue')}" if mapped_to_shop else "a goal list"
    return {"source": source, "count": meta["num_goals"], "fingerprint": None}


def store_splits(num_goals: int, stops: dict | None = None) -> dict:
    """The goal splits (test, validation, train) of a goal list of `num_goals` goals."""
    from gendgrl.envs.webshop.goals import default_splits

    splits = default_splits(num_goals, stops)
    return {name: splits[name] for name in SPLIT_NAMES}


def _site_free(state: str) -> str:
    """The original collector's strip_website: compare pages without case and site name."""
    state = state.lower()
    return state.replace("amazon shopping game\ninstruction:", "").replace("webshop\ninstruction:", "")


def replay_rewards(env, episode: WebShopEpisode, goal_index: int) -> list[float]:
    """Per-step rewards of `episode` replayed on `goal_index`. Raises at the first step that does not replay:
    a recorded state that is not the page the environment shows there (the goal's search page, then the
    page the previous action led to), or an action that does nothing on that page."""
    env.reset(goal_index)
    rewards = []
    for i, action in enumerate(episode.actions):
        if _site_free(env.state_text) != _site_free(episode.states[i]):
            came = f"after {episode.actions[i - 1]!r}" if i else "at the start (the goal's search page)"
            raise WebShopStoreError(
                f"step {i}: the recorded state is not the page the environment shows {came} (a state from "
                "another episode, or a different catalogue, goal order or search index?)"
            )
        if not env.accepts(action):
            raise WebShopStoreError(
                f"step {i}: the action {action!r} is not valid on that page (a {env.page_kind} page: "
                "a search needs the search bar, a click one of the page's buttons or links)"
            )
        _, reward, terminated, truncated, _ = env.step(action)
        rewards.append(float(reward))
        if (terminated or truncated) and i < len(episode.actions) - 1:
            raise WebShopStoreError(f"step {i}: the replayed episode ended before its last action")
    return rewards


def _check_rewards(recorded: list[float], replayed: list[float]) -> None:
    for i, (then, now) in enumerate(zip(recorded, replayed)):
        if not math.isclose(then, now, rel_tol=1e-6, abs_tol=1e-6):
            raise WebShopStoreError(
                f"step {i}: the recorded reward {then:g} is not the environment's {now:g} (rewards are 0, "
                "then 10 x the purchase's score); a file edited or made for another catalogue or goal list"
            )


def convert_webshop(
    src: str | Path,
    dst: str | Path,
    *,
    shop=None,
    instructions: list[str] | None = None,
    skip_bad: bool = False,
    overwrite: bool = False,
    replay_env=None,
    goals_source: str | None = None,
    allow_repeats: bool = False,
) -> dict:
    """Validate, map to goals and complete the rewards of a JSONL file; write the store; return its meta.

    Goals come from `instructions` (e.g. human_goals.json; `goals_source` names it, e.g. its path) or the
    `shop`'s goals; replaying needs a shop. Offered actions are stored in click form (`in_click_form`).
    `allow_repeats`: keep (and count) lines identical to an earlier one, as a recipe's rollouts have them.
    """
    src, dst = Path(src), Path(dst)
    if is_webshop_store(dst) and not overwrite:
        raise WebShopStoreError(f"{dst} already holds a WebShop store; pass --overwrite to replace it")
    if dst.exists() and not dst.is_dir():
        raise WebShopStoreError(f"{dst} is a file; a store is a folder: choose another destination")
    dst.parent.mkdir(parents=True, exist_ok=True)
    # One builder per destination (`store_lock`): a second conversion waits, then finds the store; the
    # store is built in a hidden folder and renamed into place, so a killed conversion leaves the old store
    # (or none), never new episodes beside old goal indices.
    with store_lock(dst):
        if is_webshop_store(dst) and not overwrite:
            raise WebShopStoreError(f"{dst} already holds a WebShop store (written meanwhile by another "
                                    "conversion); pass --overwrite to replace it")  # fmt: skip
        return _convert_webshop(
            src, dst, shop, instructions, skip_bad, overwrite, replay_env, goals_source, allow_repeats
        )


def _convert_webshop(
    src, dst, shop, instructions, skip_bad, overwrite, replay_env, goals_source, allow_repeats
) -> dict:
    """The body of :func:`convert_webshop`, under the destination's lock."""
    if instructions is None:
        if shop is None:
            raise WebShopStoreError(
                "mapping episodes to goals needs the shop (env) or a human_goals.json list"
            )
        goal_list = shop_goal_list(shop)
        instructions = [g["instruction_text"] for g in shop.goals.goals]
    else:
        goal_list = {"source": goals_source or "a goal list", "count": len(instructions),
                     "fingerprint": goal_fingerprint(instructions)}  # fmt: skip
    lookup = goal_lookup(instructions)
    episodes, goal_indices, skipped, replayed, repeats = [], [], [], 0, 0
    seen: dict[str, int] = {}  # an episode's line -> its line number
    shop_lookup = None  # instruction -> the replaying shop's goal index (the goal list may be another)
    for number, parse in _lines_with_numbers(src):
        where = f"{src}:{number}"
        try:
            episode = parse().in_click_form()  # bare clickable names -> click[...], as the env offers them
            goal = lookup.get(episode.instruction)
            if goal is None:
                raise WebShopStoreError(
                    f"{where}: its instruction {episode.instruction[:80]!r} is not one of the "
                    f"{len(instructions)} goals (wrong catalogue or goal list?)"
                )
            if replay_env is None:
                from gendgrl.envs.webshop.expert import recording_env

                if shop is None:
                    raise WebShopStoreError(f"{where}: replaying the episodes needs the shop")
                replay_env = recording_env(shop)
            if shop_lookup is None:  # the replay plays the shop's goal of that instruction
                shop_lookup = goal_lookup([g["instruction_text"] for g in replay_env.shop.goals.goals])
            if episode.instruction not in shop_lookup:
                raise WebShopStoreError(
                    f"{where}: does not replay: its instruction {episode.instruction[:80]!r} is not one of "
                    "the shop's goals (the demonstrations were recorded in another catalogue?)"
                )
            try:  # every line: the actions must be the environment's, the states its pages
                rewards = replay_rewards(replay_env, episode, shop_lookup[episode.instruction])
                if episode.rewards is not None:
                    _check_rewards(episode.rewards, rewards)
            except WebShopStoreError as exc:
                raise WebShopStoreError(f"{where}: does not replay: {exc}") from None
            had_rewards = episode.rewards is not None
            if not had_rewards:
                episode = episode.with_rewards(rewards)
            key = episode.to_json()
            if key in seen and not allow_repeats:
                raise WebShopStoreError(f"{where}: the same episode as line {seen[key]} (a duplicate line)")
            repeats += key in seen
            seen.setdefault(key, number)
            replayed += not had_rewards
        except (WebShopEpisodeError, WebShopStoreError) as exc:
            if not skip_bad:
                raise WebShopStoreError(f"{exc} (or pass --skip-bad to leave such episodes out)") from None
            skipped.append({"line": number, "reason": str(exc)})
            continue
        episodes.append(episode)
        goal_indices.append(goal)
    if not episodes:
        raise WebShopStoreError(
            f"{src}: no usable episodes" + (f" ({len(skipped)} skipped)" if skipped else "")
        )
    temp = _temp_folder(dst)
    shutil.rmtree(temp, ignore_errors=True)  # a killed conversion's leftovers (we hold the lock)
    temp.mkdir()
    meta = {
        "format": STORE_FORMAT,
        "version": STORE_VERSION,
        "source": str(src),
        "num_episodes": len(episodes),
        "num_goals": len(instructions),
        "goals": goal_list,
        "goal_indices": goal_indices,
        "rewards_replayed": replayed,
        "repeats": repeats,
        "skipped": skipped,
        "shop": shop.describe() if shop is not None else None,
    }
    try:
        write_episodes(temp / EPISODES_FILE, episodes)
        atomic_write_json(temp / META_FILE, meta)
        if dst.exists() and not any(dst.iterdir()):
            dst.rmdir()  # an empty folder made beforehand is no store to keep
        _publish(temp, dst, overwrite)
    except StoreError as exc:
        shutil.rmtree(temp, ignore_errors=True)
        raise WebShopStoreError(f"{exc} (it is not a WebShop store)") from None
    except BaseException:
        shutil.rmtree(temp, ignore_errors=True)
        raise
    return meta


def _lines_with_numbers(src: Path) -> Iterator[tuple[int, Any]]:
    """(line number, thunk parsing it) so that a bad line can be skipped without stopping the stream.
    A line that is not UTF-8 is such a bad line too (its thunk raises)."""
    if not src.is_file():
        raise WebShopStoreError(f"{src}: no such file (a WebShop dataset is one .jsonl file)")
    with src.open("rb") as f:
        for number, raw in enumerate(f, start=1):
            where = f"{src}:{number}"
            try:
                line = decode_line(raw, where).removeprefix("\ufeff")  # a BOM: Windows editors write one
            except WebShopEpisodeError as exc:
                yield number, (lambda exc=exc: _raise(exc))
                continue
            if line.strip():
                yield number, (lambda line=line, where=where: parse_line(line, where))


def _raise(exc: Exception):
    raise exc


def _read_meta(path: Path) -> dict:
    """A store's meta.json, checked for what the store reads (a hand-edited or foreign file fails here)."""
    again = (
        "convert the JSONL file again (gendgrl-dataset convert --format webshop SRC.jsonl DST --overwrite)"
    )
    try:
        meta = json.loads((path / META_FILE).read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise WebShopStoreError(f"{path / META_FILE} is not valid JSON ({exc}); {again}") from None
    if not isinstance(meta, dict):
        raise WebShopStoreError(
            f"{path / META_FILE} holds a JSON {type(meta).__name__}, not an object; {again}"
        )
    if meta.get("format") != STORE_FORMAT or meta.get("version") != STORE_VERSION:
        raise WebShopStoreError(f"{path}: unknown store format {meta.get('format')!r} "
                                f"v{meta.get('version')}; {again}")  # fmt: skip
    num_goals, goals = meta.get("num_goals"), meta.get("goal_indices")
    if isinstance(num_goals, bool) or not isinstance(num_goals, int) or num_goals < 1:
        raise WebShopStoreError(f"{path / META_FILE}: num_goals {num_goals!r} is not a goal count; {again}")
    if not isinstance(goals, list) or not all(
        isinstance(g, int) and not isinstance(g, bool) and 0 <= g < num_goals for g in goals
    ):
        raise WebShopStoreError(
            f"{path / META_FILE}: goal_indices must be a list of goal indices in [0, {num_goals}); {again}"
        )
    return meta


class WebShopStore:
    def __init__(self, path: str | Path):
        self.path = Path(path)
        if not is_webshop_store(self.path):
            raise WebShopStoreError(
                f"{self.path} is not a WebShop store (no {META_FILE} + {EPISODES_FILE}); make one with "
                "gendgrl-dataset convert --format webshop SRC.jsonl DST"
            )
        self.meta = _read_meta(self.path)
        try:
            self.episodes = list(iter_episodes(self.path / EPISODES_FILE))
        except WebShopEpisodeError as exc:
            raise WebShopStoreError(f"{exc} (the store is damaged: convert its JSONL file again)") from None
        self.goal_indices = list(self.meta["goal_indices"])
        if len(self.episodes) != len(self.goal_indices):
            raise WebShopStoreError(f"{self.path}: {len(self.episodes)} episodes but "
                                    f"{len(self.goal_indices)} goal indices; convert again")  # fmt: skip

    def statistics(self, splits: dict | None = None, keep: list[int] | None = None) -> dict[str, Any]:
        """Episodes, steps, choice steps, the return distribution (x10 scale) and, with `splits`, per goal
        split the episodes and the transitions (choice steps: one transition each) of the `keep` episodes."""
        keep = range(len(self.episodes)) if keep is None else keep
        episodes = [self.episodes[i] for i in keep]
        returns = np.array([e.total_reward for e in episodes], dtype=float)
        counts, edges = np.histogram(returns, bins=10) if len(returns) else (np.array([]), np.array([]))
        stats = {
            "num_episodes": len(episodes),
            "num_steps": int(sum(len(e) for e in episodes)),
            "num_choice_steps": int(sum(len(e.choice_steps()) for e in episodes)),
            "num_goals": len({self.goal_indices[i] for i in keep}),
            "returns": {
                "mean": float(returns.mean()) if len(returns) else float("nan"),
                "std": float(returns.std()) if len(returns) else float("nan"),
                "min": float(returns.min()) if len(returns) else float("nan"),
                "max": float(returns.max()) if len(returns) else float("nan"),
                "success_rate": float(np.mean(returns == 10.0) * 100) if len(returns) else float("nan"),
                "quantiles": {str(q): float(np.quantile(returns, q)) for q in (0.25, 0.5, 0.75)}
                if len(returns)
                else {},
                "histogram": {"counts": counts.tolist(), "edges": edges.tolist()},
            },
            "rewards_replayed": self.meta.get("rewards_replayed", 0),
            "goal_list": store_goal_list(self.meta),
        }
        if splits:
            inside = {
                name: [i for i in keep if self.goal_indices[i] in split] for name, split in splits.items()
            }
            stats["splits"] = {name: [split.start, split.stop] for name, split in splits.items()}
            stats["episodes_per_split"] = {name: len(ids) for name, ids in inside.items()}
            stats["transitions_per_split"] = {
                name: sum(len(self.episodes[i].choice_steps()) for i in ids) for name, ids in inside.items()
            }
        return stats
