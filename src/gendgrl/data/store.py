"""EpisodeStore: a folder of episode files converted once into memory-mappable arrays.

Store folder (plain files, every array a self-describing ``.npy``)::

    frames.npy       uint8 (N, 64, 64, 3) HWC: the T frames s_0..s_{T-1} of each episode, written once.
                     s' of transition i is frame i+1 of the same episode, or a zero frame at the episode's
                     end (or at a done), so no next-frame copy is stored.
    actions.npy      int64 (N,)        rewards.npy   float32 (N,)       dones.npy   bool (N,)
    episode_ids.npy  int32 (N,)        timesteps.npy int32 (N,)         (for DT/BCT context windows)
    episodes.npz     per episode: start, length, level, ret (sum of rewards), source (file name)
    meta.json        format_version, game, num_episodes, num_transitions, frame_shape, source_dir, skipped

Conversion (:func:`convert_episodes`, ``gendgrl-dataset convert``) streams: one episode in memory at a time,
arrays pre-sized from the lengths in the file names and written sequentially. It builds the store in a hidden
folder next to the destination and renames it at the end, so an interrupted conversion never leaves a half
store; rerunning the same command resumes from the last progress marker (``progress.json``) in that folder.
Concurrent conversions of one store (a sweep's jobs on first use) take turns under a file lock
(`gendgrl.data.locking`): one builds, the others wait and open its result. Every episode is checked on the
way in (`gendgrl.data.episodes`: integer actions in [0, 15), finite rewards and pixels; here: 64x64x3 frames,
the name's length and return equal to the contents), and :meth:`EpisodeStore.open` checks that the files
agree with ``meta.json`` and that the values are in range, naming the damaged file and the rebuild command.

Sampling: :class:`TransitionSampler` draws random minibatches with one vectorized gather per batch; frames
stay uint8 until :func:`to_float_chw` on the training device.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import torch

from gendgrl.data.episodes import (
    EPISODE_SUFFIXES,
    NUM_ACTIONS,
    EpisodeError,
    EpisodeFormatError,
    load_episode,
    parse_episode_name,
)
from gendgrl.data.locking import store_lock
from gendgrl.utils import atomic_write_json

FORMAT_VERSION = 1
FRAME_SHAPE = (64, 64, 3)  # Procgen's observations; the models are built for this size
PROCGEN_GAMES = (
    "bigfish", "bossfight", "caveflyer", "chaser", "climber", "coinrun", "dodgeball", "fruitbot",
    "heist", "jumper", "leaper", "maze", "miner", "ninja", "plunder", "starpilot",
)  # fmt: skip
# per-transition arrays besides frames: name -> dtype
TRANSITION_ARRAYS = {
    "actions": np.int64,
    "rewards": np.float32,
    "dones": np.bool_,
    "episode_ids": np.int32,
    "timesteps": np.int32,
}
SELECTION_ORDERS = ("random", "top_return")
_CHECKPOINT_BYTES = 256 * 2**20  # progress marker at least every 256 MB of frames


class StoreError(ValueError):
    """A store cannot be built or opened; the message says why and what to do."""


# ---------------------------------------------------------------------------------------------- .npy files


def _read_npy_header(f) -> tuple[tuple, np.dtype, int, int]:
    """(shape, dtype, data offset, header prefix size) of an open .npy file."""
    version = np.lib.format.read_magic(f)
    read = np.lib.format.read_array_header_1_0 if version == (1, 0) else np.lib.format.read_array_header_2_0
    shape, fortran_order, dtype = read(f)
    if fortran_order:
        raise StoreError(f"{f.name}: Fortran-ordered arrays are not supported")
    return shape, dtype, f.tell(), 10 if version == (1, 0) else 12


class _NpyAppender:
    """Appends rows to a pre-sized .npy file with sequential writes, so memory stays flat."""

    def __init__(self, path: Path, dtype, row_shape: tuple, capacity: int, start_row: int | None = None):
        self.path, self.dtype, self.row_shape = path, np.dtype(dtype), tuple(row_shape)
        self.row_bytes = self.dtype.itemsize * math.prod(self.row_shape)
        if start_row is None:  # new file: header + sparse data area of `capacity` rows
            np.lib.format.open_memmap(path, mode="w+", dtype=self.dtype, shape=(capacity, *self.row_shape))
            start_row = 0
        self.file = open(path, "r+b")  # noqa: SIM115 (closed in close())
        shape, _, self.offset, _ = _read_npy_header(self.file)
        if shape[1:] != self.row_shape or start_row > shape[0]:
            raise StoreError(f"{path}: unexpected shape {shape} while resuming; delete the folder and rerun")
        self.capacity, self.rows = shape[0], start_row
        self.file.seek(self.offset + start_row * self.row_bytes)

    def append(self, rows: np.ndarray) -> None:
        rows = np.ascontiguousarray(rows, dtype=self.dtype)
        if rows.shape[1:] != self.row_shape or self.rows + len(rows) > self.capacity:
            raise StoreError(f"{self.path}: cannot append {rows.shape} at row {self.rows} of {self.capacity}")
        self.file.write(rows.data)
        self.rows += len(rows)

    def flush(self, fsync: bool = False) -> None:
        self.file.flush()
        if fsync:
            os.fsync(self.file.fileno())

    def finish(self) -> None:
        """Shrink the file to the rows written (skipped episodes leave unused capacity) and close it."""
        self.flush()
        if self.rows != self.capacity:
            self.file.seek(0)
            _, _, offset, prefix = _read_npy_header(self.file)
            header = repr(
                {
                    "descr": np.lib.format.dtype_to_descr(self.dtype),
                    "fortran_order": False,
                    "shape": (self.rows, *self.row_shape),
                }
            )
            space = offset - prefix - 1  # keep the header length, so the data offset does not move
            self.file.seek(prefix)
            self.file.write((header.ljust(space) + "\n").encode("latin1"))
            self.file.truncate(offset + self.rows * self.row_bytes)
        self.flush(fsync=True)
        self.close()

    def close(self) -> None:
        self.file.close()


class _StoreWriter:
    """Appends whole episodes to the arrays of a store folder under construction."""

    def __init__(self, folder: Path, capacity: int, state: dict | None = None):
        self.folder, self.capacity = folder, capacity
        self.appenders: dict[str, _NpyAppender] = {}
        self.table: dict[str, list] = {"start": [], "length": [], "level": [], "ret": [], "source": []}
        self.frame_shape: tuple | None = None
        if state is not None:  # resume: reopen the files at the recorded row
            self.table = {key: list(values) for key, values in state["table"].items()}
            self._open(tuple(state["frame_shape"]), start_row=state["rows"])

    @property
    def rows(self) -> int:
        return self.appenders["frames"].rows if self.appenders else 0

    def _open(self, frame_shape: tuple, start_row: int | None) -> None:
        rows_left = self.capacity - (start_row or 0)
        row_bytes = math.prod(frame_shape) + sum(np.dtype(d).itemsize for d in TRANSITION_ARRAYS.values())
        free = shutil.disk_usage(self.folder).free
        if rows_left * row_bytes > free:
            raise StoreError(
                f"the store needs {rows_left * row_bytes / 1e9:.1f} GB more in {self.folder.parent}, but "
                f"only {free / 1e9:.1f} GB are free; free some space or choose a STORE_DIR on another disk"
            )
        self.frame_shape = frame_shape
        specs = {"frames": (np.uint8, frame_shape)} | {name: (d, ()) for name, d in TRANSITION_ARRAYS.items()}
        for name, (dtype, row_shape) in specs.items():
            self.appenders[name] = _NpyAppender(
                self.folder / f"{name}.npy", dtype, row_shape, self.capacity, start_row
            )

    def append(self, episode: dict, level: int, source: str) -> None:
        """`episode` is the canonical dict of :func:`load_episode` (T+1 frames; the last one is dropped)."""
        frames = episode["observations"]
        if self.frame_shape is None:
            self._open(tuple(frames.shape[1:]), start_row=None)
        length = len(episode["actions"])
        episode_id = len(self.table["start"])
        self.table["start"].append(self.rows)
        self.table["length"].append(length)
        self.table["level"].append(int(level))
        self.table["ret"].append(float(episode["rewards"].sum(dtype=np.float64)))
        self.table["source"].append(source)
        self.appenders["frames"].append(frames[:length])
        for key in ("actions", "rewards", "dones"):
            self.appenders[key].append(episode[key])
        self.appenders["episode_ids"].append(np.full(length, episode_id, dtype=np.int32))
        self.appenders["timesteps"].append(np.arange(length, dtype=np.int32))

    def state(self) -> dict | None:
        if self.frame_shape is None:
            return None  # nothing written yet
        for appender in self.appenders.values():
            appender.flush(fsync=True)  # data on disk before the marker that points past it
        return {"rows": self.rows, "frame_shape": list(self.frame_shape), "table": self.table}

    def finish(self, meta: dict) -> None:
        for appender in self.appenders.values():
            appender.finish()
        np.savez(
            self.folder / "episodes.npz",
            start=np.asarray(self.table["start"], dtype=np.int64),
            length=np.asarray(self.table["length"], dtype=np.int64),
            level=np.asarray(self.table["level"], dtype=np.int64),
            ret=np.asarray(self.table["ret"], dtype=np.float64),
            source=np.asarray(self.table["source"], dtype=str),
        )
        meta = {
            "format_version": FORMAT_VERSION,
            **meta,
            "num_episodes": len(self.table["start"]),
            "num_transitions": self.rows,
            "frame_shape": list(self.frame_shape),
            "frame_dtype": "uint8",
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        atomic_write_json(self.folder / "meta.json", meta)

    def close(self) -> None:
        for appender in self.appenders.values():
            appender.close()


def _temp_folder(store_dir: Path) -> Path:
    return store_dir.parent / f".{store_dir.name}.converting"


def _publish(temp: Path, store_dir: Path, overwrite: bool) -> None:
    """Move the finished temp folder into place (replacing an old store only when asked)."""
    (temp / "progress.json").unlink(missing_ok=True)
    if store_dir.exists():
        if not overwrite:
            raise StoreError(f"{store_dir} already exists; delete it or pass --overwrite / overwrite=True")
        old = store_dir.parent / f".{store_dir.name}.old"
        shutil.rmtree(old, ignore_errors=True)
        os.replace(store_dir, old)
        os.replace(temp, store_dir)
        shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(temp, store_dir)


def _check_destination(store_dir: Path, overwrite: bool, src_dir: Path | None = None) -> None:
    if store_dir.exists() and not overwrite:
        raise StoreError(f"{store_dir} already exists; delete it or pass --overwrite / overwrite=True")
    if src_dir is not None and src_dir.resolve().is_relative_to(store_dir.resolve()):
        # publishing replaces store_dir as a whole: the source episodes would be deleted with it
        raise StoreError(
            f"the store folder {store_dir} is (or holds) the source folder {src_dir}: writing the store "
            "there would delete the episode files; choose a store folder outside the source folder"
        )
    if overwrite and store_dir.is_dir() and not is_store(store_dir) and any(store_dir.iterdir()):
        # --overwrite replaces a store; a typo'd path (data/, ~) must not be deleted as if it were one
        raise StoreError(
            f"{store_dir} is a non-empty folder that is not an episode store (no meta.json); --overwrite "
            "replaces only a store: choose a new or empty store folder (or delete this one yourself)"
        )
    for parent in store_dir.absolute().parents:  # the first one that exists must be a folder we can use
        if parent.exists():
            if not parent.is_dir():
                raise StoreError(
                    f"cannot create the store {store_dir}: {parent} is a file, not a folder; "
                    "choose another store folder (or move the file)"
                )
            break


def game_from_path(path: Path) -> str | None:
    """The Procgen game named by the folder or one of its parents (`.../expert/coinrun`), if any."""
    for part in (path.resolve(), *path.resolve().parents):
        if part.name.lower() in PROCGEN_GAMES:
            return part.name.lower()
    return None


# ---------------------------------------------------------------------------------------------- conversion


def _list_episode_files(src_dir: Path) -> list[os.DirEntry]:
    if not src_dir.is_dir():
        raise StoreError(f"source folder {src_dir} does not exist or is not a folder")
    with os.scandir(src_dir) as it:
        entries = [e for e in it if e.name.endswith(EPISODE_SUFFIXES) and not e.name.startswith(".")]
    files = [e for e in entries if e.is_file()]
    if not files:
        with os.scandir(src_dir) as it:
            subdirs = sorted(e.name for e in it if e.is_dir() and not e.name.startswith("."))
        hint = f" It has subfolders {subdirs[:5]}: pass one of them (one game per store)." if subdirs else ""
        raise StoreError(
            f"no episode files (*.npz, *.npy) in {src_dir}.{hint} Episode files are named "
            "<timestamp>_<index>_<length>_<level>_<return>.npz"
        )
    return files


def convert_episodes(
    src_dir: str | os.PathLike,
    store_dir: str | os.PathLike,
    skip_bad: bool = False,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    checkpoint_every: int = 1000,
    exist_ok: bool = False,
) -> EpisodeStore:
    """Convert a folder of episode files (non-recursive) into a store at `store_dir`; returns it opened.

    Safe to run from several processes at once (a sweep's first use): one builds under the store's lock
    (`gendgrl.data.locking`), the others wait; with `exist_ok` they then open the finished store, without
    it they report that it exists. The store appears by an atomic rename, complete or not at all.

    Checks first, before anything is written: every file name parses (lengths pre-size the arrays). Then
    streams the files in (timestamp, index) order, checking each against its name and the first episode's
    frame shape. Without `skip_bad` the first bad file raises an EpisodeError naming it, and the partial
    build is removed. With `skip_bad` bad files are skipped and listed in ``meta["skipped"]``. Episodes of
    length 0 are always skipped (they hold no transition). Any other interruption (Ctrl-C, a crash, a full
    disk) keeps the hidden build folder, and rerunning the same conversion resumes from its last progress
    marker (written every `checkpoint_every` files or 256 MB of frames); a changed source folder restarts it.
    `progress(files_done, files_total)` is called after each file.
    """
    src_dir, store_dir = Path(src_dir), Path(store_dir)
    if not (exist_ok and is_store(store_dir)):
        _check_destination(store_dir, overwrite, src_dir)
    store_dir.parent.mkdir(parents=True, exist_ok=True)
    with store_lock(store_dir):
        if exist_ok and not overwrite and is_store(store_dir):
            return EpisodeStore.open(store_dir)  # built meanwhile by another process
        _check_destination(store_dir, overwrite, src_dir)
        return _convert(src_dir, store_dir, skip_bad, overwrite, progress, checkpoint_every)


def _convert(src_dir, store_dir, skip_bad, overwrite, progress, checkpoint_every) -> EpisodeStore:
    """The body of :func:`convert_episodes`, run under the store's lock."""

    # 1. Cheap pass over names: parse all of them before touching the destination.
    plan, skipped = [], []
    for entry in _list_episode_files(src_dir):
        try:
            name = parse_episode_name(entry.name)
        except EpisodeError as exc:
            if not skip_bad:
                raise
            skipped.append({"file": entry.name, "reason": str(exc)})
            continue
        if name.length == 0:
            skipped.append({"file": entry.name, "reason": "empty episode (length 0)"})
            continue
        stat = entry.stat()
        plan.append(
            (
                name.timestamp, name.index, entry.name, name.length, name.level, stat.st_size,
                stat.st_mtime_ns, name.ret,
            )
        )  # fmt: skip
    if not plan:
        raise StoreError(f"no usable episode files in {src_dir} ({len(skipped)} skipped: {skipped[:3]})")
    plan.sort()
    capacity = sum(item[3] for item in plan)
    fingerprint = hashlib.sha256(
        json.dumps([str(src_dir.resolve()), skip_bad, FORMAT_VERSION, plan, skipped]).encode()
    ).hexdigest()

    # 2. Resume a matching interrupted build, or start over.
    temp = _temp_folder(store_dir)
    state = None
    if (temp / "progress.json").exists():
        try:
            state = json.loads((temp / "progress.json").read_text())
        except (OSError, ValueError):
            state = None
        if state is not None and state.get("fingerprint") != fingerprint:
            state = None
    if state is None:
        shutil.rmtree(temp, ignore_errors=True)
        temp.mkdir(parents=True)
        state = {"fingerprint": fingerprint, "files_done": 0, "skipped": skipped, "writer": None}

    writer = _StoreWriter(temp, capacity, state["writer"])
    skipped = state["skipped"]
    start = state["files_done"]
    bytes_since_marker = 0
    try:
        for done in range(start, len(plan)):
            _, _, file_name, length, level, _, _, name_return = plan[done]
            path = src_dir / file_name
            try:
                episode = load_episode(path)
                if len(episode["actions"]) != length:
                    raise EpisodeFormatError(
                        path,
                        f"the name says length {length} but the file holds {len(episode['actions'])} steps; "
                        "rename or re-extract the file, or skip bad files (--skip-bad)",
                    )
                shape = episode["observations"].shape[1:]
                if shape != FRAME_SHAPE:
                    raise EpisodeFormatError(
                        path,
                        f"frames have shape {shape}; Procgen frames are {FRAME_SHAPE} (HWC, or CHW in the "
                        "file): the file is not a Procgen episode: remove it or skip bad files (--skip-bad)",
                    )
                total = float(episode["rewards"].sum(dtype=np.float64))
                if abs(total - name_return) > max(0.01, 1e-4 * abs(total)):  # names keep 2 decimals
                    raise EpisodeFormatError(
                        path,
                        f"the name says return {name_return:g} but the rewards sum to {total:.4g}; the name "
                        "or the contents are wrong: re-extract the file or skip bad files (--skip-bad)",
                    )
            except EpisodeError as exc:
                if not skip_bad:
                    raise
                skipped.append({"file": file_name, "reason": str(exc)})
            else:
                writer.append(episode, level, file_name)
                bytes_since_marker += episode["observations"][:-1].nbytes
            if progress is not None:
                progress(done + 1, len(plan))
            if (done + 1 - start) % checkpoint_every == 0 or bytes_since_marker >= _CHECKPOINT_BYTES:
                marker = {"fingerprint": fingerprint, "files_done": done + 1, "skipped": skipped}
                atomic_write_json(temp / "progress.json", marker | {"writer": writer.state()})
                bytes_since_marker = 0
        if writer.rows == 0:
            raise StoreError(
                f"no valid episodes in {src_dir}: all {len(skipped)} files were skipped: {skipped[:3]}"
            )
        writer.finish(
            {
                "game": game_from_path(src_dir),
                "source_dir": str(src_dir.resolve()),
                "num_skipped": len(skipped),
                "skipped": skipped,
            }
        )
    except (EpisodeError, StoreError):
        writer.close()
        shutil.rmtree(temp, ignore_errors=True)  # bad input: nothing to resume
        raise
    except BaseException:
        writer.close()  # interrupted: keep the folder and its progress marker for a rerun
        raise
    _publish(temp, store_dir, overwrite)
    return EpisodeStore.open(store_dir)


convert = convert_episodes


def is_store(path: str | os.PathLike) -> bool:
    """True if `path` is a finished store folder (cheap: looks for its meta.json)."""
    return (Path(path) / "meta.json").is_file()


def write_store(
    store_dir: str | os.PathLike,
    episodes: Iterable[tuple[dict, int, str]],
    num_transitions: int,
    game: str | None = None,
    source_dir: str | None = None,
    overwrite: bool = False,
) -> EpisodeStore:
    """Write a store directly from (canonical episode dict, level, source name) tuples, no episode files.

    `num_transitions` pre-sizes the arrays (the sum of episode lengths; fewer is fine). Atomic like
    :func:`convert_episodes`, without resume. Used for synthetic stores and benchmarks.
    """
    store_dir = Path(store_dir)
    _check_destination(store_dir, overwrite)
    store_dir.parent.mkdir(parents=True, exist_ok=True)
    with store_lock(store_dir):  # the build folder is shared by name with any concurrent writer
        _check_destination(store_dir, overwrite)
        return _write_store(store_dir, episodes, num_transitions, game, source_dir, overwrite)


def _write_store(store_dir, episodes, num_transitions, game, source_dir, overwrite) -> EpisodeStore:
    temp = _temp_folder(store_dir)
    shutil.rmtree(temp, ignore_errors=True)
    temp.mkdir(parents=True)
    writer = _StoreWriter(temp, num_transitions)
    try:
        for episode, level, source in episodes:
            writer.append(episode, level, source)
        if writer.rows == 0:
            raise StoreError("write_store got no episodes with transitions")
        writer.finish({"game": game, "source_dir": source_dir, "num_skipped": 0, "skipped": []})
    except BaseException:
        writer.close()
        shutil.rmtree(temp, ignore_errors=True)
        raise
    _publish(temp, store_dir, overwrite)
    return EpisodeStore.open(store_dir)


# ---------------------------------------------------------------------------------------------- the store


def _rebuild_hint(path: Path, meta: dict | None) -> str:
    source = (meta or {}).get("source_dir") or "SRC_DIR"
    return f"the store is damaged: rebuild it with `gendgrl-dataset convert {source} {path} --overwrite`"


def _check_consistent(path: Path, meta: dict, arrays: dict, episodes: EpisodeTable) -> None:
    """Every array has meta's row count, the frames meta's shape, and the values are in range."""
    n = meta.get("num_transitions")
    for name, array in arrays.items():
        if len(array) != n:
            raise StoreError(
                f"{path / name}.npy has {len(array)} rows, meta.json says {n}; {_rebuild_hint(path, meta)}"
            )
    if list(arrays["frames"].shape[1:]) != list(meta.get("frame_shape", [])):
        raise StoreError(
            f"{path}/frames.npy has frames {arrays['frames'].shape[1:]}, meta.json says "
            f"{meta.get('frame_shape')}; {_rebuild_hint(path, meta)}"
        )
    ends = episodes.start + episodes.length
    if len(episodes) != meta.get("num_episodes") or (len(episodes) and int(ends.max()) > n):
        raise StoreError(f"{path}/episodes.npz does not match meta.json; {_rebuild_hint(path, meta)}")
    # the values conversion checks, for stores built before it did (reads 12 bytes per transition)
    if not np.isfinite(arrays["rewards"]).all():
        raise StoreError(
            f"{path} holds NaN/inf rewards (they make every loss NaN); {_rebuild_hint(path, meta)}"
        )
    actions = arrays["actions"]
    if len(actions) and (int(actions.min()) < 0 or int(actions.max()) >= NUM_ACTIONS):
        raise StoreError(
            f"{path} holds actions outside Procgen's 0..{NUM_ACTIONS - 1} "
            f"({int(actions.min())}..{int(actions.max())}); {_rebuild_hint(path, meta)}"
        )


@dataclass(frozen=True)
class EpisodeTable:
    start: np.ndarray  # int64 (E,) first transition of each episode
    length: np.ndarray  # int64 (E,)
    level: np.ndarray  # int64 (E,)
    ret: np.ndarray  # float64 (E,) sum of rewards
    source: np.ndarray  # str (E,) file the episode came from

    def __len__(self) -> int:
        return len(self.start)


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


class EpisodeStore:
    """An opened store folder. Arrays are read-only memory maps unless opened with ``in_memory=True``."""

    def __init__(self, path: Path, meta: dict, arrays: dict[str, np.ndarray], episodes: EpisodeTable):
        self.path, self.meta, self.episodes = path, meta, episodes
        self.frames: np.ndarray = arrays["frames"]
        self.actions: np.ndarray = arrays["actions"]
        self.rewards: np.ndarray = arrays["rewards"]
        self.dones: np.ndarray = arrays["dones"]
        self.episode_ids: np.ndarray = arrays["episode_ids"]
        self.timesteps: np.ndarray = arrays["timesteps"]
        self._has_next: np.ndarray | None = None

    @classmethod
    def open(cls, path: str | os.PathLike, in_memory: bool = False) -> EpisodeStore:
        """Open a store; ``in_memory=True`` reads all arrays into RAM (12.3 GB per 1M transitions)."""
        path = Path(path)
        meta_path = path / "meta.json"
        if not meta_path.exists():
            hint = " (an interrupted conversion; rerun it to resume)" if _temp_folder(path).exists() else ""
            if path.suffix == ".jsonl" and path.is_file():  # a WebShop episode file, not a store
                raise StoreError(
                    f"{path} is a WebShop episode file, not a store. Convert it with "
                    f"`gendgrl-dataset convert --format webshop {path} STORE_DIR`, then `info STORE_DIR`"
                )
            raise StoreError(
                f"{path} is not an episode store: no meta.json{hint}. Create one with "
                f"`gendgrl-dataset convert SRC_DIR {path}`"
            )
        try:
            meta = json.loads(meta_path.read_text())
            if not isinstance(meta, dict):
                raise ValueError(f"a JSON {type(meta).__name__}, not an object")
        except (OSError, ValueError) as exc:
            raise StoreError(f"{meta_path} is corrupt ({exc}); {_rebuild_hint(path, None)}") from None
        if meta.get("format_version") != FORMAT_VERSION:
            raise StoreError(
                f"{path} has store format {meta.get('format_version')}, this gendgrl reads {FORMAT_VERSION}; "
                "convert the episode files again"
            )
        mode = None if in_memory else "r"
        arrays = {}
        for name in ("frames", *TRANSITION_ARRAYS):
            file = path / f"{name}.npy"
            try:
                arrays[name] = np.load(file, mmap_mode=mode, allow_pickle=False)
            except Exception as exc:  # missing, truncated (mmap longer than the file), a bad header
                raise StoreError(
                    f"{file} is missing or damaged ({type(exc).__name__}: {exc}); {_rebuild_hint(path, meta)}"
                ) from None
        try:
            with np.load(path / "episodes.npz", allow_pickle=False) as table:
                episodes = EpisodeTable(
                    **{key: table[key] for key in ("start", "length", "level", "ret", "source")}
                )
        except Exception as exc:
            raise StoreError(
                f"{path / 'episodes.npz'} is missing or damaged ({type(exc).__name__}: {exc}); "
                f"{_rebuild_hint(path, meta)}"
            ) from None
        _check_consistent(path, meta, arrays, episodes)
        return cls(path, meta, arrays, episodes)

    convert = staticmethod(convert_episodes)

    def __repr__(self) -> str:
        return (
            f"EpisodeStore({str(self.path)!r}, game={self.game}, episodes={self.num_episodes}, "
            f"transitions={self.num_transitions})"
        )

    @property
    def num_transitions(self) -> int:
        return len(self.actions)

    @property
    def num_episodes(self) -> int:
        return len(self.episodes)

    @property
    def frame_shape(self) -> tuple:
        return tuple(self.frames.shape[1:])

    @property
    def game(self) -> str | None:
        return self.meta.get("game")

    @property
    def has_next(self) -> np.ndarray:
        """bool (N,): transition i has a real next frame (i+1); False at a done or at the episode's end."""
        if self._has_next is None:
            is_last = np.zeros(self.num_transitions, dtype=bool)
            is_last[self.episodes.start + self.episodes.length - 1] = True
            self._has_next = ~(np.asarray(self.dones) | is_last)
        return self._has_next

    def episode(self, episode_id: int) -> dict:
        """Views of one episode's arrays: frames (T, H, W, 3), actions, rewards, dones."""
        start, length = int(self.episodes.start[episode_id]), int(self.episodes.length[episode_id])
        rows = slice(start, start + length)
        return {
            "frames": self.frames[rows],
            "actions": self.actions[rows],
            "rewards": self.rewards[rows],
            "dones": self.dones[rows],
        }

    # ------------------------------------------------------------------------------------------ selection

    def select(
        self,
        levels: Iterable[int] | Mapping | None = None,
        episodes_per_level: int | None = None,
        num_transitions: int | None = None,
        how: str = "random",
        seed: int = 0,
        whole_episodes: bool = False,
    ) -> Selection:
        """Choose episodes; filters apply in this order: `levels`, `episodes_per_level`, `num_transitions`.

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
        table = self.episodes
        candidates = np.arange(len(table), dtype=np.int64)
        if isinstance(levels, Mapping):
            levels = range(int(levels["start"]), int(levels["stop"]))
        if levels is not None:
            wanted = np.unique(np.asarray(list(levels), dtype=np.int64))
            candidates = candidates[np.isin(table.level, wanted)]
            if len(candidates) == 0:
                shown = wanted[:10].tolist() + (["..."] if len(wanted) > 10 else [])
                raise ValueError(
                    f"no episodes on levels {shown}; this store has levels {int(table.level.min())}.."
                    f"{int(table.level.max())} ({len(np.unique(table.level))} distinct)"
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

    # ------------------------------------------------------------------------------------------ statistics

    def statistics(self, selection: Selection | None = None, bins: int = 10) -> dict:
        """JSON-friendly statistics: episodes/transitions per level, episode lengths, return distribution."""
        if selection is None:
            episodes, lengths = np.arange(self.num_episodes), self.episodes.length
        else:
            episodes, lengths = selection.episodes, selection.lengths
        levels, returns = self.episodes.level[episodes], self.episodes.ret[episodes]
        unique, inverse = np.unique(levels, return_inverse=True)
        per_level_episodes = np.bincount(inverse, minlength=len(unique))
        per_level_transitions = np.bincount(inverse, weights=lengths, minlength=len(unique))
        counts, edges = np.histogram(returns, bins=bins)
        quantiles = (0.05, 0.25, 0.5, 0.75, 0.95)
        return {
            "game": self.game,
            "num_episodes": int(len(episodes)),
            "num_transitions": int(lengths.sum()),
            "frame_shape": list(self.frame_shape),
            "num_levels": int(len(unique)),
            "per_level": {
                str(int(level)): {"episodes": int(n), "transitions": int(t)}
                for level, n, t in zip(unique, per_level_episodes, per_level_transitions)
            },
            "episode_length": {
                "mean": float(lengths.mean()),
                "min": int(lengths.min()),
                "max": int(lengths.max()),
            },
            "returns": {
                "mean": float(returns.mean()),
                "std": float(returns.std()),
                "min": float(returns.min()),
                "max": float(returns.max()),
                "quantiles": {str(q): float(v) for q, v in zip(quantiles, np.quantile(returns, quantiles))},
                "histogram": {"counts": counts.tolist(), "edges": edges.tolist()},
            },
            "num_skipped": int(self.meta.get("num_skipped", 0)),
        }


# ---------------------------------------------------------------------------------------------- sampling


def to_float_chw(frames: torch.Tensor) -> torch.Tensor:
    """uint8 (B, H, W, C) -> float32 (B, C, H, W) in [0, 1]; a permuted view, so channels_last for free."""
    if frames.dim() == 3:
        return frames.permute(2, 0, 1).float().div_(255)
    return frames.permute(0, 3, 1, 2).float().div_(255)


class ShuffledBatches:
    """Shared iteration contract of the samplers: each pass is one epoch of minibatches without replacement,
    in an order drawn from (seed, epoch); the epoch advances after every pass and ``set_epoch(e)`` pins it
    (e.g. when resuming). Subclasses set `num_items` and implement `_batch(positions)`."""

    num_items: int
    batch_size: int
    seed: int
    drop_last: bool
    epoch: int = 0

    def __len__(self) -> int:
        n = self.num_items
        return n // self.batch_size if self.drop_last else -(-n // self.batch_size)

    _skip: int = 0

    def set_epoch(self, epoch: int, skip: int = 0) -> None:
        """Pin the next pass to `epoch`, starting after its first `skip` batches (a mid-epoch resume)."""
        self.epoch, self._skip = epoch, skip

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        epoch, skip = self.epoch, self._skip  # taken now, not at the first next()
        self.epoch, self._skip = epoch + 1, 0
        return self._pass(epoch, skip)

    def _pass(self, epoch: int, skip: int) -> Iterator[dict[str, torch.Tensor]]:
        order = np.random.default_rng([self.seed, epoch]).permutation(self.num_items)
        for b in range(skip, len(self)):
            yield self._batch(order[b * self.batch_size : (b + 1) * self.batch_size])

    def _batch(self, positions: np.ndarray) -> dict[str, torch.Tensor]:
        raise NotImplementedError


class TransitionSampler(ShuffledBatches):
    """Random minibatches of transitions (s, a, r, s', done), one epoch without replacement per iteration.

    Each pass over the sampler is one epoch in an order drawn from (seed, epoch); the epoch counter advances
    after every pass, and ``set_epoch(e)`` pins it (e.g. when resuming). Batches are dicts of torch tensors:
    observations / next_observations uint8 (B, H, W, 3) (next is a zero frame at a done or episode end),
    actions int64 (B,), rewards float32 (B,), dones float32 (B,), indices int64 (B,) (store rows). Rows within
    a batch are sorted (for locality); their order carries no meaning.
    """

    def __init__(
        self,
        store: EpisodeStore,
        selection: Selection | None = None,
        batch_size: int = 256,
        seed: int = 0,
        drop_last: bool = False,
    ):
        if batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {batch_size}")
        self.store, self.batch_size, self.seed, self.drop_last = store, batch_size, seed, drop_last
        indices = np.arange(store.num_transitions) if selection is None else selection.indices
        self.indices = np.ascontiguousarray(indices, dtype=np.int64)
        if len(self.indices) == 0 or (drop_last and len(self.indices) < batch_size):
            raise ValueError(f"{len(self.indices)} transitions cannot fill a batch of {batch_size}")
        self.epoch = 0
        self._has_next = store.has_next

    @property
    def num_items(self) -> int:
        return len(self.indices)

    def _batch(self, positions: np.ndarray) -> dict[str, torch.Tensor]:
        return self.gather(self.indices[positions])

    def gather(self, indices: np.ndarray) -> dict[str, torch.Tensor]:
        """The batch for the given store rows: one gather fetches s and s' for all of them."""
        rows = np.sort(np.asarray(indices, dtype=np.int64))
        batch = len(rows)
        has_next = self._has_next[rows]
        # numpy fancy indexing: single-threaded (no OpenMP stalls on busy cores) and as fast as index_select
        frames = self.store.frames[np.concatenate([rows, np.where(has_next, rows + 1, rows)])]
        frames[batch:][~has_next] = 0  # no next frame: zeros, like the official zero_out_last_obs
        frames = torch.from_numpy(frames)
        return {
            "observations": frames[:batch],
            "next_observations": frames[batch:],
            "actions": torch.from_numpy(self.store.actions[rows]),
            "rewards": torch.from_numpy(self.store.rewards[rows]),
            "dones": torch.from_numpy(self.store.dones[rows].astype(np.float32)),
            "indices": torch.from_numpy(rows),
        }
