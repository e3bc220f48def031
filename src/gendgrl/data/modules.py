"""DataModules: one abstraction over EpisodeStores that serves what an algorithm asks for.

`batch_kind="transitions"` -> (s, a, r, s', done) minibatches (BC, BCQ, CQL, IQL);
`batch_kind="windows"` -> context windows for BCT/DT (`gendgrl.data.windows`).
A DataModule only opens a store: what makes a missing one (a release folder converted, a collection recipe, a
synthetic build) is its `source`, given by `gendgrl.datasets` (the `_target_` of conf/dataset/*.yaml).
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Protocol

import lightning as L

from gendgrl.data import store as store_lib
from gendgrl.data.sampler import TransitionSampler
from gendgrl.data.transfer import move_batch


class DatasetNotFoundError(FileNotFoundError):
    pass


class StoreSource(Protocol):
    """What makes a DataModule's store when it is missing (`gendgrl.datasets`)."""

    def check_available(self) -> None:
        """Cheap, at start-up: the store is there or can be made, else DatasetNotFoundError / StoreError."""

    def prepare(self) -> None:
        """After `check_available`: the store exists afterwards (made under its lock if it was missing)."""


def missing_store(
    name: str, looked: list[str], what: str = "store", fetch_hint: str = ""
) -> DatasetNotFoundError:
    """The one line for a dataset that is nowhere and cannot be made: `looked[0]` the store folder, then what
    else was looked for ("no episode files in ..."), and how to get it."""
    hint = f"\nTo get it: {fetch_hint}" if fetch_hint else ""
    return DatasetNotFoundError(
        f"dataset {name!r} not found: no {what} at {looked[0]}"
        + "".join(f" and {other}" for other in looked[1:])
        + f". Set paths.data_dir (or $GENDGRL_DATA_DIR) to where your datasets live.{hint}"
    )


class _Epochs:
    """Iterable handed to Lightning: reseeds the sampler from the trainer's epoch, so resumed runs see the
    same data order, and optionally cuts a continuing stream into fixed-size epochs.

    It is stateful for Lightning (`state_dict` / `load_state_dict` land in every checkpoint): a checkpoint
    records the epoch being served and how many of its batches were trained on, so a run resumed from a
    mid-epoch checkpoint serves exactly the rest of that epoch (Lightning resumes its batch counter there).
    """

    def __init__(self, datamodule: OfflineDataModule, sampler: Any, steps_per_epoch: int | None):
        self.datamodule = datamodule
        self._sampler = sampler  # not `.sampler`: Lightning would call its set_epoch
        self.steps_per_epoch = steps_per_epoch
        self._serving = 0  # the epoch of the latest iterator
        self._resume: tuple[int, int] | None = None  # (epoch, batches done) from a checkpoint

    def _epoch(self) -> int:
        # epochs finished, counted as Lightning's sampler epoch is; unlike `current_epoch` it is already
        # advanced when a run resumes from an end-of-epoch checkpoint
        trainer = self.datamodule.trainer
        return trainer.fit_loop.epoch_progress.current.processed if trainer is not None else 0

    def __len__(self) -> int:
        return self.steps_per_epoch or len(self._sampler)

    def state_dict(self) -> dict[str, int]:
        trainer = self.datamodule.trainer
        done = trainer.fit_loop.epoch_loop.batch_progress.current.processed if trainer is not None else 0
        return {"epoch": self._serving, "batches_done": int(done)}

    def load_state_dict(self, state: dict[str, int]) -> None:
        epoch, done = int(state["epoch"]), int(state["batches_done"])
        self._resume = (epoch + 1, 0) if done >= len(self) else (epoch, done)

    def __iter__(self) -> Iterator[dict]:
        epoch, skip = self._resume if self._resume is not None else (self._epoch(), 0)
        self._resume, self._serving = None, epoch
        if not self.steps_per_epoch:
            self._sampler.set_epoch(epoch, skip=skip)
            return iter(self._sampler)

        # A fixed number of batches per "epoch", drawn from passes reseeded by pass index.
        def stream() -> Iterator[dict]:
            start = epoch * self.steps_per_epoch + skip
            per_pass = len(self._sampler)
            for pass_index in itertools.count(start // per_pass):
                first = start - pass_index * per_pass if pass_index == start // per_pass else 0
                self._sampler.set_epoch(pass_index, skip=first)
                yield from self._sampler

        return itertools.islice(stream(), self.steps_per_epoch - skip)


class OfflineDataModule(L.LightningDataModule):
    def __init__(
        self,
        name: str,
        store_dir: str,
        batch_size: int = 256,
        batch_kind: str | None = "transitions",  # None (conf/dataset's, train.py sets it): transitions
        context_len: int | None = None,
        selection: dict[str, Any] | None = None,
        in_memory: bool = False,
        steps_per_epoch: int | None = None,
        seed: int = 0,
        category: str = "",
        source: StoreSource | None = None,
    ):
        super().__init__()
        self.name = name
        self.store_dir = Path(store_dir)
        self.batch_size = batch_size
        batch_kind = batch_kind or "transitions"
        self.batch_kind = batch_kind
        self.context_len = context_len
        self.selection_config = dict(selection or {})
        self.in_memory = in_memory
        self.steps_per_epoch = steps_per_epoch
        self.seed = seed
        self.category = category
        self.source = source  # None: the store must be there already
        self.store: store_lib.EpisodeStore | None = None
        self.selection = None
        if batch_kind not in ("transitions", "windows"):
            raise ValueError(f"unknown batch_kind {batch_kind!r}; choose 'transitions' or 'windows'")

    # Cheap check for start-up, before anything is loaded.
    def check_available(self) -> None:
        if self.source is not None:
            self.source.check_available()
        elif not store_lib.is_store(self.store_dir):
            raise missing_store(self.name, [str(self.store_dir)])

    def prepare_data(self) -> None:
        self.check_available()
        if self.source is not None:
            self.source.prepare()

    def setup(self, stage: str | None = None) -> None:
        if self.store is not None:
            return
        self.prepare_data()
        try:
            store = store_lib.EpisodeStore.open(self.store_dir, in_memory=self.in_memory)
        except store_lib.StoreError as exc:  # a damaged file found by opening: verify names all of them
            raise store_lib.StoreError(store_lib.with_verify_hint(str(exc), self.store_dir)) from None
        store_lib.check_recorded(store)  # checksums present, headers, sizes and meta.json as recorded
        self.store = store
        self.selection = self.store.select(seed=self.seed, **self.selection_config)

    def make_sampler(self):
        if self.batch_kind == "windows":
            from gendgrl.data.windows import WindowSampler

            return WindowSampler(
                self.store,
                self.selection,
                batch_size=self.batch_size,
                context_len=self.context_len,
                seed=self.seed,
            )
        return TransitionSampler(self.store, self.selection, batch_size=self.batch_size, seed=self.seed)

    def train_dataloader(self):
        self.setup()
        return _Epochs(self, self.make_sampler(), self.steps_per_epoch)

    def transfer_batch_to_device(self, batch: Any, device: Any, dataloader_idx: int) -> Any:
        if device.type == "cuda":  # uint8 frames, pinned memory, non-blocking copy (gendgrl.data.transfer)
            return move_batch(batch, device)
        return super().transfer_batch_to_device(batch, device, dataloader_idx)

    def statistics(self) -> dict[str, Any]:
        self.setup()
        return self.store.statistics(self.selection)
