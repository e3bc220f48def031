"""Choosing episodes from a store: by level, episodes per level, and a transition budget (the official
loaders' rules). No data is copied: a :class:`Selection` is episode ids, their lengths and row indices."""

from __future__ import annotations

import warnings
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

SELECTION_ORDERS = ("random", "top_return")


class SelectionError(ValueError):
    """A selection the store cannot give (levels it has no episode on): one line for the user, exit 2."""


@dataclass(frozen=True)
class Selection:
    """Episodes chosen from a store and the transitions they contribute (no data is copied)."""

    episodes: np.ndarray  # int64 (K,) episode ids, ascending
    lengths: np.ndarray  # int64 (K,) transitions taken from each (the last one may be cut)
    indices: np.ndarray  # int64 (M,) transition indices into the store, ascending

    @property
    def num_episodes(self) -> int:
        return len(self.episodes)

    @property
    def num_transitions(self) -> int:
        return len(self.indices)


def _ranges(starts: np.ndarray, lengths: np.ndarray) -> np.ndarray:
    """Concatenation of arange(s, s + n) for each (s, n), vectorized."""
    offsets = np.cumsum(lengths) - lengths
    return np.arange(int(lengths.sum()), dtype=np.int64) + np.repeat(starts - offsets, lengths)


def select_episodes(
    store,
    levels: Iterable[int] | Mapping | None = None,
    episodes_per_level: int | None = None,
    num_transitions: int | None = None,
    how: str = "random",
    seed: int = 0,
    whole_episodes: bool = False,
) -> Selection:
    """Choose episodes of `store`; filters apply in this order: `levels`, `episodes_per_level`,
    `num_transitions`.

    `levels`: level seeds to keep, as any iterable or ``{"start": a, "stop": b}`` (the config form).
    `how` ranks the episodes the last two filters take from: "random" (a permutation drawn from `seed`)
    or "top_return" (highest return first, ties by file order), the official BC loader's rule.
    `num_transitions` takes ranked whole episodes until the total reaches it and **cuts the last episode**
    so the selection has exactly that many transitions, as the official loader does (its first steps are
    kept). ``whole_episodes=True`` keeps the last episode whole instead (>= num_transitions; the DT
    loader's rule). Asking for more transitions than there are warns and takes all.
    """
    if how not in SELECTION_ORDERS:
        raise ValueError(f"how must be one of {SELECTION_ORDERS}, got {how!r}")
    table = store.episodes
    candidates = np.arange(len(table), dtype=np.int64)
    if isinstance(levels, Mapping):
        levels = range(int(levels["start"]), int(levels["stop"]))
    if levels is not None:
        wanted = np.unique(np.asarray(list(levels), dtype=np.int64))
        candidates = candidates[np.isin(table.level, wanted)]
        if len(candidates) == 0:
            shown = wanted[:10].tolist() + (["..."] if len(wanted) > 10 else [])
            raise SelectionError(
                f"dataset.selection.levels: no episode on levels {shown} in the store "
                f"{getattr(store, 'path', '')}, which has levels {int(table.level.min())}.."
                f"{int(table.level.max())} ({len(np.unique(table.level))} distinct): select levels it has, "
                "or another dataset"
            )
    if how == "random":
        ranked = np.random.default_rng(seed).permutation(candidates)
    else:
        ranked = candidates[np.argsort(-table.ret[candidates], kind="stable")]
    if episodes_per_level is not None:
        if episodes_per_level < 1:
            raise ValueError(f"episodes_per_level must be >= 1, got {episodes_per_level}")
        by_level = np.lexsort((np.arange(len(ranked)), table.level[ranked]))  # rank order within a level
        levels_sorted = table.level[ranked][by_level]
        first = np.searchsorted(levels_sorted, levels_sorted, side="left")
        keep = by_level[np.arange(len(ranked)) - first < episodes_per_level]
        ranked = ranked[np.sort(keep)]
    lengths = table.length[ranked].copy()
    if num_transitions is not None:
        if num_transitions < 1:
            raise ValueError(f"num_transitions must be >= 1, got {num_transitions}")
        total = np.cumsum(lengths)
        if total[-1] < num_transitions:
            warnings.warn(
                f"asked for {num_transitions} transitions, there are {int(total[-1])}: taking all",
                stacklevel=2,
            )
        else:
            last = int(np.searchsorted(total, num_transitions))  # first episode reaching the target
            ranked, lengths = ranked[: last + 1], lengths[: last + 1]
            if not whole_episodes:
                lengths[-1] -= int(total[last]) - num_transitions
    ascending = np.argsort(ranked)
    episodes, lengths = ranked[ascending], lengths[ascending]
    return Selection(episodes, lengths, _ranges(table.start[episodes], lengths))
