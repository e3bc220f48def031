"""DataModules: one abstraction over EpisodeStores that serves what an algorithm asks for.

`batch_kind="transitions"` -> (s, a, r, s', done) minibatches (BC, BCQ, CQL, IQL);
`batch_kind="windows"` -> context windows for BCT/DT (`gendgrl.data.windows`).
A raw folder of episode files is converted to a store on first use; afterwards only the store is read.
"""

from __future__ import annotations

import itertools
import json
import logging
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import lightning as L

from gendgrl.data import store as store_lib
from gendgrl.data.convert import convert_episodes
from gendgrl.data.episodes import EPISODE_SUFFIXES
from gendgrl.data.locking import store_lock
from gendgrl.data.sampler import TransitionSampler
from gendgrl.data.transfer import move_batch
from gendgrl.utils import atomic_write_json

log = logging.getLogger(__name__)


class DatasetNotFoundError(FileNotFoundError):
    pass


def _has_files(directory: Path | None) -> bool:
    return directory is not None and directory.is_dir() and any(directory.iterdir())


def _synthetic_args(spec: dict[str, Any]) -> dict[str, Any]:
    args = dict(spec)
    levels = args.get("levels")
    if isinstance(levels, dict):
        args["levels"] = list(range(int(levels["start"]), int(levels["stop"])))
    return args


def synthetic_recipe(spec: dict[str, Any]) -> dict[str, Any]:
    """`dataset.synthetic` as a store records it (JSON types, sorted keys), to compare with the config."""
    return json.loads(json.dumps(dict(spec), sort_keys=True, default=list))


def _synthetic_marker(raw_dir: Path) -> Path:
    return raw_dir.with_name(f"{raw_dir.name}.synthetic.json")


def _check_generated_only(raw_dir: Path) -> None:
    """Regenerating replaces `raw_dir`: only a folder of episode files (what this builds) may go."""
    if not raw_dir.exists():
        return
    others = [p.name for p in raw_dir.iterdir() if not p.name.lower().endswith(EPISODE_SUFFIXES)]
    if not raw_dir.is_dir() or others:
        raise store_lib.StoreError(
            f"the synthetic dataset's raw_dir {raw_dir} holds files that are not generated episodes "
            f"({', '.join(others[:3]) or 'it is a file'}); regenerating it would delete them: point "
            "dataset.raw_dir at another folder, or move them"
        )


def collect_command(spec: dict[str, Any], raw_dir: Path, store_dir: Path, log_dir: Path) -> list[str]:
    """The `collect.py` run that makes a dataset on first use (`dataset.collect`): its recipe, game and
    checkpoint, writing the episodes into `raw_dir` and its log into `log_dir`, plus `overrides`. The caller
    converts them into `store_dir` under the store's lock, which it holds while this runs (so it builds no
    store itself)."""
    import sys

    missing = [key for key in ("recipe", "game", "checkpoint") if not spec.get(key)]
    if missing:
        raise ValueError(f"dataset.collect needs {', '.join(missing)} (it has {sorted(spec)})")
    sources = []
    if spec.get("sources"):  # the recipe's sources replaced: "final" (the checkpoint) or checkpoint files
        items = [f"{{checkpoint:{_quoted(s['checkpoint'])},fraction:{float(s['fraction'])}}}"
                 for s in spec["sources"]]  # fmt: skip
        sources = [f"recipe.sources=[{','.join(items)}]"]
    return [
        sys.executable, "-m", "gendgrl.collect", f"recipe={spec['recipe']}", f"env.game={spec['game']}",
        f"checkpoint={_quoted(spec['checkpoint'])}", f"out_dir={_quoted(raw_dir)}",
        f"store_dir={_quoted(store_dir)}", "build_store=false", f"seed={spec.get('seed', 0)}",
        "progress=false", f"hydra.run.dir={_quoted(log_dir)}", *sources,
        *[str(o) for o in spec.get("overrides") or []],
    ]  # fmt: skip


def _quoted(value: Any, fix: str = "move it, or set paths.data_dir to a plainer folder") -> str:
    """A path as a quoted Hydra override value; one Hydra would misread is refused, naming it."""
    text = str(value)
    if "'" in text or "${" in text or text.endswith("\\"):
        raise store_lib.StoreError(
            f"the path {text!r} cannot be passed to collect.py (it holds a ' or ${{, or ends with a "
            f"backslash): {fix}"
        )
    return f"'{text}'"


# collect.py overrides that change how it runs, not what it collects
_NOT_DATA_OVERRIDES = ("threads", "progress")


def _data_overrides(overrides: Any) -> list[str]:
    kept = [
        str(o) for o in overrides or [] if str(o).split("=", 1)[0].lstrip("+~") not in _NOT_DATA_OVERRIDES
    ]
    return sorted(kept)


def _run_dying_with_parent(command: list[str]) -> int:
    """Run `command`; on Linux it is killed if this process dies first (a killed training job must not leave
    a collector writing into a folder the next run removes)."""
    import subprocess
    import sys

    def die_with_parent() -> None:  # prctl(PR_SET_PDEATHSIG, SIGKILL)
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)

    linux = sys.platform.startswith("linux")
    return subprocess.run(command, preexec_fn=die_with_parent if linux else None).returncode


def collect_checkpoints(spec: dict[str, Any]) -> list[tuple[Path, str]]:
    """The checkpoint files a `dataset.collect` spec reads, each with where it is named: its behaviour
    policy (`checkpoint`) and any source file (`sources[i]`)."""
    named = {str(spec.get("checkpoint")): "checkpoint"}
    for i, source in enumerate(spec.get("sources") or []):
        if str(source.get("checkpoint")) != "final":  # "final" is the behaviour policy
            named.setdefault(str(source.get("checkpoint")), f"sources[{i}]")
    return [(Path(path), role) for path, role in named.items() if path not in ("", "None")]


def collect_fingerprint(spec: dict[str, Any]) -> dict[str, Any]:
    """What a dataset collected on first use was made from: the spec's recipe, game, seed, sources and
    overrides, and the checksum of every checkpoint it read (paths differ between machines)."""
    return {
        "recipe": str(spec["recipe"]),
        "game": str(spec["game"]),
        "seed": int(spec.get("seed", 0)),
        "sources": [
            {
                "checkpoint": "final" if str(s["checkpoint"]) == "final" else f"sources[{i}]",
                "fraction": float(s["fraction"]),
            }
            for i, s in enumerate(spec.get("sources") or [])
        ],  # fmt: skip
        "overrides": _data_overrides(spec.get("overrides")),
        "checkpoints": {
            role: store_lib.file_checksum(path) if path.is_file() else None
            for path, role in collect_checkpoints(spec)
        },
    }


def _fingerprint_path(raw_dir: Path) -> Path:
    return raw_dir.with_name(f"{raw_dir.name}.collect_spec.json")


def _shipped_note(checkpoint: Path) -> str:
    from gendgrl import ASSETS_DIR

    assets = Path(ASSETS_DIR).resolve()
    if checkpoint.resolve().parent != assets:
        return ""
    shipped = ", ".join(sorted(p.name for p in assets.glob("ppo_*.pt"))) or "none"
    return f" (not shipped: the shipped policy files are {shipped})"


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
        raw_dir: str | None = None,
        batch_size: int = 256,
        batch_kind: str = "transitions",
        context_len: int | None = None,
        selection: dict[str, Any] | None = None,
        in_memory: bool = False,
        steps_per_epoch: int | None = None,
        seed: int = 0,
        fetch_hint: str = "",
        skip_bad: bool = False,
        category: str = "",
        synthetic: dict[str, Any] | None = None,
        collect: dict[str, Any] | None = None,
    ):
        super().__init__()
        self.name = name
        self.store_dir = Path(store_dir)
        self.raw_dir = Path(raw_dir) if raw_dir else None
        self.batch_size = batch_size
        self.batch_kind = batch_kind
        self.context_len = context_len
        self.selection_config = dict(selection or {})
        self.in_memory = in_memory
        self.steps_per_epoch = steps_per_epoch
        self.seed = seed
        self.fetch_hint = fetch_hint
        self.skip_bad = skip_bad
        self.category = category
        # a dataset generated on first use (random episodes), for smoke runs and tests
        self.synthetic = dict(synthetic) if synthetic else None
        # a dataset collected on first use by `collect.py` from a behaviour policy (e.g. a shipped one)
        self.collect = dict(collect) if collect else None
        self.store: store_lib.EpisodeStore | None = None
        self.selection = None
        if batch_kind not in ("transitions", "windows"):
            raise ValueError(f"unknown batch_kind {batch_kind!r}; choose 'transitions' or 'windows'")

    # Cheap check for start-up, before anything is loaded.
    def check_available(self) -> None:
        if self.collect and (store_lib.is_store(self.store_dir) or _has_files(self.raw_dir)):
            self._check_collected_as_specified()
        if store_lib.is_store(self.store_dir) or self.synthetic:
            return
        if _has_files(self.raw_dir):
            return
        if self.collect:
            for checkpoint, role in collect_checkpoints(self.collect):
                _quoted(checkpoint, f"move it, or name it by a plainer path in dataset.collect ({role})")
                if checkpoint.is_file():
                    continue
                fix = (
                    "and pass dataset.collect.checkpoint=<its final.pt>"
                    if role == "checkpoint"
                    else "and name its checkpoints in dataset.collect.sources (e.g. one with about half the "
                    "final's score: benchmarks/score_policy.py scores them)"
                )
                raise DatasetNotFoundError(
                    f"dataset {self.name!r} is collected on first use from the behaviour policy "
                    f"{checkpoint} ({role}), which does not exist{_shipped_note(checkpoint)}; train one "
                    f"(`python -m gendgrl.online.ppo env.game={self.collect.get('game')}`) {fix}"
                )
            return
        looked = [str(self.store_dir)] + ([str(self.raw_dir)] if self.raw_dir else [])
        hint = f"\nTo get it: {self.fetch_hint}" if self.fetch_hint else ""
        raise DatasetNotFoundError(
            f"dataset {self.name!r} not found: no store at {looked[0]}"
            + (f" and no episode files in {looked[1]}" if len(looked) > 1 else "")
            + f". Set paths.data_dir (or $GENDGRL_DATA_DIR) to where your datasets live.{hint}"
        )

    def _check_collected_as_specified(self) -> None:
        """A dataset collected on first use is reused only if `dataset.collect` still says the same."""
        path = _fingerprint_path(self.raw_dir)
        if not path.is_file():  # collected before fingerprints were recorded, or put there by hand
            return
        recorded, wanted = json.loads(path.read_text()), collect_fingerprint(self.collect)
        recorded["overrides"] = _data_overrides(recorded.get("overrides"))  # as recorded by older versions
        differ = sorted(k for k in set(recorded) | set(wanted) if recorded.get(k) != wanted.get(k))
        if differ:
            shown = "; ".join(f"{k}: {recorded.get(k)} then, {wanted.get(k)} now" for k in differ)
            raise store_lib.StoreError(
                f"dataset {self.name!r} in {self.raw_dir} (store {self.store_dir}) was collected with other "
                f"dataset.collect settings (they differ in: {', '.join(differ)}; {shown}); delete both "
                "folders to collect it again, or set paths.data_dir to another folder"
            )

    def prepare_data(self) -> None:
        self.check_available()
        if store_lib.is_store(self.store_dir) and (not self.synthetic or self._synthetic_store_current()):
            return
        # parallel first use (every job of a sweep): one process builds under the store's lock, the
        # others wait and then open what it published
        try:
            self.store_dir.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:  # a file in the way, no permission
            raise store_lib.StoreError(
                f"cannot create the store {self.store_dir} ({exc}); set paths.data_dir (or "
                "dataset.store_dir) to a folder you can write"
            ) from None
        with store_lock(self.store_dir):
            if self.collect and not store_lib.is_store(self.store_dir) and not _has_files(self.raw_dir):
                import shutil

                # into a side folder, renamed when complete: a failed or killed collection leaves no
                # episodes that a later run would take for the whole dataset
                from gendgrl.collect import manifest_path

                partial = self.raw_dir.with_name(f".{self.raw_dir.name}.partial")
                shutil.rmtree(partial, ignore_errors=True)
                manifest_path(partial).unlink(missing_ok=True)
                log_dir = self.raw_dir.with_name(f"{self.raw_dir.name}.collect")
                command = collect_command(self.collect, partial, self.store_dir, log_dir)
                if _run_dying_with_parent(command) != 0:
                    shutil.rmtree(partial, ignore_errors=True)
                    manifest_path(partial).unlink(missing_ok=True)
                    raise store_lib.StoreError(
                        f"collecting dataset {self.name!r} failed (its log is above); the command was: "
                        + " ".join(command[2:])
                    )
                self.raw_dir.parent.mkdir(parents=True, exist_ok=True)
                # the manifest first: killed in between, the side folder is collected again and its
                # manifest written again
                if manifest_path(partial).is_file():
                    manifest_path(partial).replace(manifest_path(self.raw_dir))
                atomic_write_json(_fingerprint_path(self.raw_dir), collect_fingerprint(self.collect))
                partial.rename(self.raw_dir)
            if self.synthetic:
                self._build_synthetic()  # (or find it built meanwhile by another process)
                return
            convert_episodes(self.raw_dir, self.store_dir, skip_bad=self.skip_bad, exist_ok=True)

    # A synthetic dataset is rebuilt when `dataset.synthetic` changes (rather than refused): it is generated
    # data, so a new recipe is what asking for it means, and nothing of value is replaced.
    def _synthetic_store_current(self) -> bool:
        """The store was built from `dataset.synthetic` as it is now; else log what differs."""
        try:
            recorded = json.loads((self.store_dir / "meta.json").read_text()).get("recipe")
        except (OSError, ValueError):
            return False  # a damaged meta.json: rebuilt (generated data, nothing to keep)
        wanted = {"synthetic": synthetic_recipe(self.synthetic)}
        if recorded == wanted:
            return True
        then = (recorded or {}).get("synthetic") if isinstance(recorded, dict) else None
        if not isinstance(then, dict):
            why = "it records no synthetic recipe (built by an older version, perhaps from a killed build)"
        else:
            now = wanted["synthetic"]
            why = "dataset.synthetic differs: " + "; ".join(
                f"{key}: {then.get(key)} then, {now.get(key)} now"
                for key in sorted(set(then) | set(now))
                if then.get(key) != now.get(key)
            )
        log.warning("rebuilding the synthetic store %s: %s", self.store_dir, why)
        return False

    def _build_synthetic(self) -> None:
        """Episodes generated into a side folder, renamed into place, then a marker recording the recipe; a
        build killed at any point leaves no marker, so the next run generates them again (never reuses a
        part). The store records the recipe too and is published by convert's own rename."""
        if store_lib.is_store(self.store_dir) and self._synthetic_store_current():
            return
        from gendgrl.data.synthetic import write_synthetic_episodes

        recipe = synthetic_recipe(self.synthetic)
        marker = _synthetic_marker(self.raw_dir)
        try:
            complete = json.loads(marker.read_text()) == recipe and self.raw_dir.is_dir()
        except (OSError, ValueError):
            complete = False
        if not complete:
            _check_generated_only(self.raw_dir)
            partial = self.raw_dir.with_name(f".{self.raw_dir.name}.partial")
            shutil.rmtree(partial, ignore_errors=True)
            write_synthetic_episodes(partial, **_synthetic_args(self.synthetic))
            marker.unlink(missing_ok=True)
            shutil.rmtree(self.raw_dir, ignore_errors=True)
            partial.rename(self.raw_dir)
            atomic_write_json(marker, recipe)
        convert_episodes(self.raw_dir, self.store_dir, overwrite=True, recipe={"synthetic": recipe})

    def setup(self, stage: str | None = None) -> None:
        if self.store is not None:
            return
        self.prepare_data()
        store = store_lib.EpisodeStore.open(self.store_dir, in_memory=self.in_memory)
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
