"""The WebShop DataModule: (state, offered actions, chosen action) transitions from a WebShop store
(`gendgrl.data.webshop`), as the original's loaders build them, in seeded minibatches. It only opens the
store: what makes a missing one (a recipe's rollouts, a conversion) is its `source`, from `gendgrl.datasets`.
Kept apart from the store so that `gendgrl-dataset` never imports Lightning."""

from __future__ import annotations

import random
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Protocol

import lightning as L
import numpy as np
import torch

from gendgrl.data.modules import StoreSource, _Epochs, missing_store
from gendgrl.data.webshop import (
    MAX_ACTIONS,
    NEXT_ACTION_SETS,
    WebShopStore,
    WebShopStoreError,
    _read_meta,
    catalogue_fingerprint,
    is_webshop_store,
    shop_goal_list,
    store_goal_list,
    store_splits,
)
from gendgrl.data.webshop_episodes import STEP_KINDS, WebShopEpisode, step_kind


def reduce_action_set(actions: list[str], label: int, rng: random.Random) -> tuple[list[str], int]:
    """More than 20 actions: the first 6, 10 random others and the label, in their order (the original's)."""
    if len(actions) <= MAX_ACTIONS:
        return actions, label
    keep = list(range(6)) + rng.sample(range(6, len(actions)), 10)
    if label not in keep:
        keep.append(label)
    keep.sort()
    return [actions[i] for i in keep], keep.index(label)


def build_transitions(episodes: list[WebShopEpisode], seed: int = 0) -> list[dict]:
    rng = random.Random(seed)
    transitions = []
    for e in episodes:
        last = len(e) - 1
        for i in e.choice_steps():
            actions, label = reduce_action_set(e.available_actions[i], e.action_idxs[i], rng)
            nxt = min(i + 1, last)
            transitions.append({
                "state": e.states[i], "actions": actions, "label": label, "reward": float(e.rewards[i]),
                "next_state": e.states[nxt], "next_actions": e.available_actions[nxt] or actions,
                "done": float(i == last), "kind": STEP_KINDS.index(step_kind(actions[label])),
                "action_kinds": [STEP_KINDS.index(step_kind(a)) for a in actions],
            })  # fmt: skip
    return transitions


class _Batches:
    """Shuffled minibatches of tokenized transitions; reseeded per epoch (the `_Epochs` sampler contract)."""

    def __init__(self, items: list[dict], batch_size: int, seed: int, next_action_set: str):
        self.items, self.batch_size, self.seed = items, batch_size, seed
        self.next_action_set = next_action_set
        self.epoch, self.skip = 0, 0

    def set_epoch(self, epoch: int, skip: int = 0) -> None:
        """The next pass is epoch `epoch`'s order, without its first `skip` batches (a mid-epoch resume)."""
        self.epoch, self.skip = epoch, skip

    def __len__(self) -> int:
        return (len(self.items) + self.batch_size - 1) // self.batch_size

    def __iter__(self) -> Iterator[dict]:
        order = np.random.default_rng([self.seed, self.epoch]).permutation(len(self.items))
        for start in range(self.skip * self.batch_size, len(order), self.batch_size):
            yield self.collate([self.items[i] for i in order[start : start + self.batch_size]])

    def collate(self, items: list[dict]) -> dict[str, torch.Tensor]:
        from gendgrl.models.text import pad_ids

        batch = {}
        batch["state_ids"], batch["state_mask"] = pad_ids([t["state"] for t in items])
        batch["next_state_ids"], batch["next_state_mask"] = pad_ids([t["next_state"] for t in items])
        batch["action_ids"], batch["action_mask"] = pad_ids([a for t in items for a in t["actions"]])
        batch["sizes"] = torch.tensor([len(t["actions"]) for t in items])
        if self.next_action_set == "next":
            batch["next_action_ids"], batch["next_action_mask"] = pad_ids(
                [a for t in items for a in t["next_actions"]]
            )
            batch["next_sizes"] = torch.tensor([len(t["next_actions"]) for t in items])
        batch["labels"] = torch.tensor([t["label"] for t in items])
        batch["kinds"] = torch.tensor([t["kind"] for t in items])  # STEP_KINDS of the labels
        # STEP_KINDS of every candidate action, flat as action_ids: what kind of action a policy chose
        batch["action_kinds"] = torch.tensor(
            [k for t in items for k in t.get("action_kinds", ())], dtype=torch.long
        )
        batch["rewards"] = torch.tensor([t["reward"] for t in items], dtype=torch.float32)
        batch["dones"] = torch.tensor([t["done"] for t in items], dtype=torch.float32)
        return batch


class WebShopStoreSource(StoreSource, Protocol):
    """A WebShop store's source also says how a store that no longer fits the env is made again."""

    def remake_note(self) -> str:
        """For a store that no longer fits the env: how it is made again ("" when it is not made here)."""


class WebShopDataModule(L.LightningDataModule):
    """Transitions of one WebShop store for BC/BCQ/CQL; `source` makes the store when it is missing
    (`gendgrl.datasets.WebShopSource`: a JSONL file converted, written first by a recipe when it is missing).

    `train_split`: the goal split whose episodes are trained on (the original keeps goals [1500, N)); null =
    every episode.
    A split is read with the store's goal list, so a store converted with another list than the env's
    (another shop's human_goals.json) is refused when `train_split` is set (`check_goal_list`).
    """

    def __init__(
        self,
        name: str,
        store_dir: str,
        env: dict,
        encoder: str = "minilm",
        batch_size: int = 1,
        train_split: str | None = "train",
        next_action_set: str = "current",
        steps_per_epoch: int | None = None,
        seed: int = 0,
        batch_kind: str = "webshop",
        source: WebShopStoreSource | None = None,
        **_: Any,
    ):
        super().__init__()
        if batch_kind not in ("webshop", "transitions"):  # transitions: sweep_stores' generic preparation
            raise ValueError(f"WebShop data serves (state, action set) transitions, not {batch_kind!r}")
        if next_action_set not in NEXT_ACTION_SETS:
            raise ValueError(f"unknown next_action_set {next_action_set!r}; choose one of {NEXT_ACTION_SETS}")
        self.name, self.store_dir, self.env_cfg = name, Path(store_dir), dict(env)
        self.encoder, self.batch_size, self.train_split = encoder, batch_size, train_split
        self.next_action_set, self.steps_per_epoch, self.seed = next_action_set, steps_per_epoch, seed
        self.source = source  # None: the store must be there already
        self.store: WebShopStore | None = None
        self.keep: list[int] = []
        self.transitions: list[dict] = []
        self.validation_transitions: list[dict] = []

    def check_available(self) -> None:
        if self.source is not None:
            self.source.check_available()
        elif not is_webshop_store(self.store_dir):
            raise missing_store(self.name, [str(self.store_dir)], "WebShop store")
        if is_webshop_store(self.store_dir):
            self.check_goal_list(_read_meta(self.store_dir))  # before the model is built (train.py)

    def shop(self):
        from gendgrl.envs.webshop.factory import make_shop

        return make_shop(self.env_cfg)

    def prepare_data(self) -> None:
        self.check_available()
        if self.source is not None:
            self.source.prepare()

    def splits(self) -> dict:
        from gendgrl.envs.webshop.factory import shop_splits

        return shop_splits(self.shop(), self.env_cfg)

    def goal_list_matches(self, meta: dict) -> bool:
        """Whether the store's goal indices mean the env's goals (the same list, so the same splits)."""
        store, here = store_goal_list(meta), shop_goal_list(self.shop())
        if store["fingerprint"] is None:  # recorded before fingerprints: its shop's goals, by count
            return store["count"] == here["count"] and store["source"] == here["source"]
        return store["fingerprint"] == here["fingerprint"]

    def check_goal_list(self, meta: dict) -> None:
        """Refuse to read a goal split with the wrong goal list: the store's indices are positions in the
        list it was converted with; the env's split boundaries are positions in the env's."""
        if self.train_split is None:
            return  # every episode: the indices are not read
        shop = self.shop()
        made_on = (meta.get("shop") or {}).get("catalogue")
        here = catalogue_fingerprint(shop)
        if made_on is not None and made_on != here:
            again = self.source.remake_note() if self.source is not None else ""
            raise WebShopStoreError(
                f"the store {self.store_dir} was made on catalogue {made_on}, but env is catalogue {here}: "
                "its goal indices would be wrong. Give each catalogue its own env.tag (dataset paths use "
                f"it), or pass dataset.train_split=null to train on every episode{again}"
            )
        if not self.goal_list_matches(meta):
            store, env = store_goal_list(meta), shop_goal_list(shop)
            raise WebShopStoreError(
                f"the store {self.store_dir} maps its episodes to {store['source']} ({store['count']} goals, "
                f"fingerprint {store['fingerprint']}), but env's shop has {env['source']} ({env['count']} "
                f"goals, fingerprint {env['fingerprint']}): an index names another goal in each, so the "
                f"{self.train_split!r} split would keep the wrong episodes. Train on the shop the "
                "demonstrations were recorded in (env.catalogue=<its data folder>, with its own env.tag), "
                "or pass dataset.train_split=null to train on every episode"
            )

    def store_splits(self) -> dict:
        """The splits the store's goal indices fall in: the env's when the goal lists are the same (so
        env.split_stops applies), else the store's own list's default splits (what `info` reports)."""
        meta = self.store.meta
        stops = self.env_cfg.get("split_stops") if self.goal_list_matches(meta) else None
        return store_splits(int(meta["num_goals"]), dict(stops) if stops else None)

    def setup(self, stage: str | None = None) -> None:
        if self.store is not None:
            return
        self.prepare_data()
        store = WebShopStore(self.store_dir)
        self.check_goal_list(store.meta)
        self.store = store
        split, splits = None, None
        if self.train_split is not None:
            splits = self.splits()
            if self.train_split not in splits:
                raise WebShopStoreError(
                    f"dataset.train_split={self.train_split!r} is not a goal split; choose one of "
                    f"{', '.join(splits)} or null (every episode)"
                )
            split = splits[self.train_split]
        self.keep = [i for i, g in enumerate(self.store.goal_indices) if split is None or g in split]
        if not self.keep:
            raise WebShopStoreError(
                f"dataset {self.name!r}: none of its {len(self.store.episodes)} episodes has a goal in the "
                f"{self.train_split!r} split {split}; set dataset.train_split (null = all episodes)"
            )
        transitions = build_transitions([self.store.episodes[i] for i in self.keep], self.seed)
        if not transitions:
            raise WebShopStoreError(
                f"dataset {self.name!r} has no choice steps (action_idxs >= 0) to train on"
            )
        self.transitions = self._tokenize(transitions)
        self.validation_transitions = self._held_out(splits)

    def _held_out(self, splits: dict | None) -> list[dict]:
        """The transitions of the store's episodes on validation goals (never trained on when `train_split`
        is set): BC reports its choice accuracy on them (`val/accuracy_<kind>`). None without a split."""
        if splits is None or "validation" not in splits or self.train_split == "validation":
            return []
        held = [e for e, g in zip(self.store.episodes, self.store.goal_indices) if g in splits["validation"]]
        transitions = build_transitions(held, self.seed)
        return self._tokenize(transitions) if transitions else []

    def validation_batches(self) -> Iterator[dict]:
        """The held-out validation transitions in batches, in a fixed order (empty when there are none)."""
        batches = _Batches(self.validation_transitions, self.batch_size, self.seed, self.next_action_set)
        for start in range(0, len(self.validation_transitions), self.batch_size):
            yield batches.collate(self.validation_transitions[start : start + self.batch_size])

    def _tokenize(self, transitions: list[dict]) -> list[dict]:
        from gendgrl.models.text import MAX_ACTION_TOKENS, MAX_STATE_TOKENS, load_tokenizer, tokenize

        tok = load_tokenizer(self.encoder)
        texts = sorted({t["state"] for t in transitions} | {t["next_state"] for t in transitions})
        state_ids = dict(zip(texts, tokenize(tok, texts, MAX_STATE_TOKENS)))
        actions = sorted({a for t in transitions for a in t["actions"] + t["next_actions"]})
        action_ids = dict(zip(actions, tokenize(tok, actions, MAX_ACTION_TOKENS)))
        return [{**t, "state": state_ids[t["state"]], "next_state": state_ids[t["next_state"]],
                 "actions": [action_ids[a] for a in t["actions"]],
                 "next_actions": [action_ids[a] for a in t["next_actions"]]}
                for t in transitions]  # fmt: skip

    def train_dataloader(self):
        self.setup()
        return _Epochs(self, _Batches(self.transitions, self.batch_size, self.seed, self.next_action_set),
                       self.steps_per_epoch)  # fmt: skip

    @property
    def num_transitions(self) -> int:
        return len(self.transitions)

    def statistics(self) -> dict[str, Any]:
        self.setup()
        stats = self.store.statistics(self.store_splits(), keep=self.keep)  # the episodes trained on
        stats["num_transitions"] = len(self.transitions)
        stats["train_split"] = self.train_split
        return stats
