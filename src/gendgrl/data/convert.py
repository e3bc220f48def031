"""Building stores: :func:`convert_episodes` streams a folder of episode files into a store folder, atomically
and resumably; :func:`write_store` writes one from episodes in memory (synthetic data, benchmarks). The store
format is described in :mod:`gendgrl.data.store`."""

from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import shutil
from collections.abc import Callable, Iterable
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

from gendgrl.data.episodes import (
    EPISODE_SUFFIXES,
    EpisodeError,
    EpisodeFormatError,
    load_episode,
    parse_episode_name,
)
from gendgrl.data.locking import store_lock
from gendgrl.data.store import (
    CHECKSUM_ALGORITHM,
    FORMAT_VERSION,
    FRAME_SHAPE,
    PROCGEN_GAMES,
    TRANSITION_ARRAYS,
    WHOLE_FILES,
    EpisodeStore,
    StoreError,
    _temp_folder,
    file_checksum,
    is_store,
    meta_checksum,
    new_checksum,
    npy_checksum,
    npy_header_bytes,
)
from gendgrl.utils import atomic_write_json, format_bytes

_CHECKPOINT_BYTES = 256 * 2**20  # progress marker at least every 256 MB of frames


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
    """Appends rows to a pre-sized .npy file with sequential writes, so memory stays flat, and checksums the
    rows as they pass (`checksum`: the data bytes of the finished file, see `gendgrl.data.store`)."""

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
        self.hasher = new_checksum()
        if start_row:  # resuming: the rows already written count too
            self.file.seek(self.offset)
            left = start_row * self.row_bytes
            while left and (block := self.file.read(min(left, 8 * 2**20))):
                self.hasher.update(block)
                left -= len(block)
        self.file.seek(self.offset + start_row * self.row_bytes)

    def append(self, rows: np.ndarray) -> None:
        rows = np.ascontiguousarray(rows, dtype=self.dtype)
        if rows.shape[1:] != self.row_shape or self.rows + len(rows) > self.capacity:
            raise StoreError(f"{self.path}: cannot append {rows.shape} at row {self.rows} of {self.capacity}")
        self.file.write(rows.data)
        self.hasher.update(rows.data)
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
                f"the store needs {format_bytes(rows_left * row_bytes)} more in {self.folder.parent}, but "
                f"only {format_bytes(free)} are free; free some space or choose a STORE_DIR on another disk"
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
        checksums = {}
        for name, appender in self.appenders.items():
            appender.finish()
            header = npy_header_bytes(appender.path)  # as finish() left it: the final shape
            checksums[f"{name}.npy"] = npy_checksum(header, appender.hasher.hexdigest())
        np.savez(
            self.folder / "episodes.npz",
            start=np.asarray(self.table["start"], dtype=np.int64),
            length=np.asarray(self.table["length"], dtype=np.int64),
            level=np.asarray(self.table["level"], dtype=np.int64),
            ret=np.asarray(self.table["ret"], dtype=np.float64),
            source=np.asarray(self.table["source"], dtype=str),
        )
        checksums["episodes.npz"] = file_checksum(self.folder / "episodes.npz")
        meta = {
            "format_version": FORMAT_VERSION,
            **meta,
            "num_episodes": len(self.table["start"]),
            "num_transitions": self.rows,
            "frame_shape": list(self.frame_shape),
            "frame_dtype": "uint8",
            "created": datetime.now(UTC).isoformat(timespec="seconds"),
        }
        checksums["meta.json"] = meta_checksum(meta)  # of everything above, so an edited game is damage
        # every file whole (a .npy's header too); gendgrl-dataset verify reads them all again
        meta["checksums"] = {"algorithm": CHECKSUM_ALGORITHM, "covers": WHOLE_FILES, "files": checksums}
        atomic_write_json(self.folder / "meta.json", meta)

    def close(self) -> None:
        for appender in self.appenders.values():
            try:
                appender.close()
            except OSError:  # a full disk fails the final flush too; the error being handled says why
                pass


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


def _list_episode_files(src_dir: Path, skip_bad: bool) -> tuple[list[os.DirEntry], list[dict]]:
    """The episode files of `src_dir`, and what is left out of the store (`meta["skipped"]` entries):

    * the `.npy` of an episode that is also there as `.npz` (one episode in both containers): it is
      converted once, from the `.npz`, which needs no unpickling;
    * an entry with an episode's name that is not a file (a dangling symbolic link, a folder): an error
      naming it, or skipped with `skip_bad`.
    """
    if not src_dir.is_dir():
        raise StoreError(f"source folder {src_dir} does not exist or is not a folder")
    with os.scandir(src_dir) as it:
        entries = [e for e in it if _suffix(e.name) in EPISODE_SUFFIXES and not e.name.startswith(".")]
    files, left_out = [], []
    for entry in sorted(entries, key=lambda e: e.name):
        if entry.is_file():
            files.append(entry)
            continue
        if entry.is_symlink():
            what = f"a symbolic link to {os.readlink(entry.path)}, which does not exist"
        else:
            what = "not a file (a folder?)"
        error = EpisodeFormatError(
            src_dir / entry.name,
            f"{what}: restore the episode file, remove the entry, or skip bad files (--skip-bad)",
        )
        if not skip_bad:
            raise error
        left_out.append({"file": entry.name, "reason": str(error)})
    npz_names = {e.name[:-4]: e.name for e in files if _suffix(e.name) == ".npz"}
    for entry in [e for e in files if _suffix(e.name) == ".npy" and e.name[:-4] in npz_names]:
        files.remove(entry)
        twin = npz_names[entry.name[:-4]]
        left_out.append(
            {"file": entry.name, "reason": f"the same episode as {twin} (converted once, from the .npz)"}
        )
    if not files:
        with os.scandir(src_dir) as it:
            subdirs = sorted(e.name for e in it if e.is_dir() and not e.name.startswith("."))
        hint = f" It has subfolders {subdirs[:5]}: pass one of them (one game per store)." if subdirs else ""
        raise StoreError(
            f"no episode files (*.npz, *.npy) in {src_dir}.{hint} Episode files are named "
            "<timestamp>_<index>_<length>_<level>_<return>.npz"
        )
    return files, left_out


def _suffix(name: str) -> str:
    """An episode file's type, case ignored (`.NPZ` from a case-insensitive file system is an `.npz`)."""
    return os.path.splitext(name)[1].lower()


def _episode_digest(episode: dict) -> str:
    """What makes two files one episode: the same frames, actions and rewards (names aside; names alone
    cannot tell, as the paper's (timestamp, index) pairs need not be unique across collectors)."""
    hasher = new_checksum()
    for key in ("observations", "actions", "rewards", "dones"):
        hasher.update(np.ascontiguousarray(episode[key]).data)
    return hasher.hexdigest()


def convert_episodes(
    src_dir: str | os.PathLike,
    store_dir: str | os.PathLike,
    skip_bad: bool = False,
    overwrite: bool = False,
    progress: Callable[[int, int], None] | None = None,
    checkpoint_every: int = 1000,
    exist_ok: bool = False,
    recipe: dict | None = None,
) -> EpisodeStore:
    """Convert a folder of episode files (non-recursive) into a store at `store_dir`; returns it opened.

    Safe to run from several processes at once (a sweep's first use): one builds under the store's lock
    (`gendgrl.data.locking`), the others wait; with `exist_ok` they then open the finished store, without
    it they report that it exists. The store appears by an atomic rename, complete or not at all.

    Checks first, before anything is written: every file name parses (lengths pre-size the arrays). Then
    streams the files in (timestamp, index) order, checking each against its name and the first episode's
    frame shape. Without `skip_bad` the first bad file raises an EpisodeError naming it, and the partial
    build is removed. With `skip_bad` bad files (and entries that are not files, e.g. a dangling link) are
    skipped and listed in ``meta["skipped"]``. Always skipped and listed: episodes of length 0 (they hold no
    transition) and the ``.npy`` of an episode that is also there as ``.npz``. A source file that vanishes
    meanwhile stops the conversion (StoreError, nothing kept). Any other interruption (Ctrl-C, a crash, a
    full disk: a StoreError that says where and how much) keeps the hidden build folder, and rerunning the
    same conversion resumes from its last progress marker (written every `checkpoint_every` files or 256 MB
    of frames); a changed source folder restarts it. Every array is checksummed as it is written
    (``meta["checksums"]``, see `gendgrl.data.store`). `progress(files_done, files_total)` is called after
    each file. `recipe` (what a first-use build was made from, e.g. ``{"synthetic": {...}}``) is recorded as
    ``meta["recipe"]``, so a store made by another recipe can be told apart.
    """
    src_dir, store_dir = Path(src_dir), Path(store_dir)
    if not (exist_ok and is_store(store_dir)):
        _check_destination(store_dir, overwrite, src_dir)
    store_dir.parent.mkdir(parents=True, exist_ok=True)
    with store_lock(store_dir):
        if exist_ok and not overwrite and is_store(store_dir):
            return EpisodeStore.open(store_dir)  # built meanwhile by another process
        _check_destination(store_dir, overwrite, src_dir)
        return _convert(src_dir, store_dir, skip_bad, overwrite, progress, checkpoint_every, recipe)


def _convert(src_dir, store_dir, skip_bad, overwrite, progress, checkpoint_every, recipe) -> EpisodeStore:
    """The body of :func:`convert_episodes`, run under the store's lock."""

    # 1. Cheap pass over names: parse all of them before touching the destination.
    entries, skipped = _list_episode_files(src_dir, skip_bad)
    plan = []
    for entry in entries:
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
    digests: dict[str, str] = dict(state.get("digests") or {})  # episode contents -> first file
    writer = _StoreWriter(temp, capacity, state["writer"])
    skipped = state["skipped"]
    start = state["files_done"]
    bytes_since_marker = 0
    try:
        for done in range(start, len(plan)):
            _, _, file_name, length, level, _, _, name_return = plan[done]
            path = src_dir / file_name
            try:
                try:
                    episode = load_episode(path)
                except FileNotFoundError:
                    raise StoreError(
                        f"{path} disappeared during the conversion (it was listed when it started): is "
                        "another process moving or deleting the episode files? Rerun the same command once "
                        "the folder is complete (nothing was written)"
                    ) from None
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
                digest = _episode_digest(episode)
                if digest in digests:
                    raise EpisodeFormatError(
                        path,
                        f"holds the same episode as {digests[digest]} (identical frames, actions and "
                        "rewards): one episode stored under two names; remove one of them, or skip bad "
                        "files (--skip-bad keeps the first)",
                    )
                digests[digest] = file_name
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
                marker = {"fingerprint": fingerprint, "files_done": done + 1, "skipped": skipped,
                          "digests": digests}  # fmt: skip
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
                **({"recipe": recipe} if recipe is not None else {}),
            }
        )
    except (EpisodeError, StoreError):
        writer.close()
        shutil.rmtree(temp, ignore_errors=True)  # bad input: nothing to resume
        raise
    except OSError as exc:
        writer.close()  # keep the folder and its progress marker for a rerun
        if exc.errno in (errno.ENOSPC, errno.EDQUOT):
            raise StoreError(_disk_full(temp, store_dir, exc)) from None
        raise
    except BaseException:
        writer.close()  # interrupted: keep the folder and its progress marker for a rerun
        raise
    _publish(temp, store_dir, overwrite)
    return EpisodeStore.open(store_dir)


def _disk_full(temp: Path, store_dir: Path, exc: OSError) -> str:
    """One line for a full disk (or quota) while writing a store: where, how much, and how to go on."""
    written = sum(f.stat().st_blocks * 512 for f in temp.iterdir() if f.is_file()) if temp.is_dir() else 0
    free = shutil.disk_usage(temp if temp.is_dir() else store_dir.parent).free
    return (
        f"the disk is full ({exc.strerror}) while writing the store {store_dir}: its build folder {temp} "
        f"holds {format_bytes(written)}, {format_bytes(free)} are free. Free some space and rerun the same "
        "command (it resumes from the last progress marker), or delete that folder and choose a STORE_DIR "
        "on another disk"
    )


convert = convert_episodes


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
