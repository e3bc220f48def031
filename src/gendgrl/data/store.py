"""EpisodeStore: a folder of episode files converted once into memory-mappable arrays.

Store folder (plain files, every array a self-describing ``.npy``)::

    frames.npy       uint8 (N, 64, 64, 3) HWC: the T frames s_0..s_{T-1} of each episode, written once.
                     s' of transition i is frame i+1 of the same episode, or a zero frame at the episode's
                     end (or at a done), so no next-frame copy is stored.
    actions.npy      int64 (N,)        rewards.npy   float32 (N,)       dones.npy   bool (N,)
    episode_ids.npy  int32 (N,)        timesteps.npy int32 (N,)         (for DT/BCT context windows)
    episodes.npz     per episode: start, length, level, ret (sum of rewards), source (file name)
    meta.json        format_version, game, num_episodes, num_transitions, frame_shape, source_dir, skipped,
                     checksums (of every array's bytes, recorded at conversion)

Conversion (:func:`gendgrl.data.convert.convert_episodes`, ``gendgrl-dataset convert``) streams one episode
at a time into arrays pre-sized from the lengths in the file names. It builds the store in a hidden folder
next to the destination and renames it at the end, so an interrupted conversion never leaves a half store;
rerunning the same command resumes from the last progress marker (``progress.json``) in that folder.
Concurrent conversions of one store (a sweep's jobs on first use) take turns under a file lock
(`gendgrl.data.locking`): one builds, the others wait and open its result. Every episode is checked on the
way in (`gendgrl.data.episodes`: integer actions in [0, 15), finite rewards and pixels; 64x64x3 frames, the
name's length and return equal to the contents), and :meth:`EpisodeStore.open` checks that the files agree
with ``meta.json`` and that the values are in range, naming the damaged file and the rebuild command.

Integrity: opening checks shapes and value ranges only (it must stay instant). The contents are covered by
checksums, computed while the store is written (xxh3_64 of each ``.npy``'s data bytes after its header, and
of ``episodes.npz``): :func:`verify_store` (``gendgrl-dataset verify STORE``, ``info --verify``) reads every
file again and names the ones that changed. xxh3 is used because it is ~10x faster than sha256 and 4-5x
faster than zlib's crc32 here (2 GB/s on one core: ``benchmarks/bench_checksums.py``), so verifying is bound
by the disk; it detects damage, not deliberate tampering. Stores written before checksums were recorded
say so.

Selection: :func:`gendgrl.data.selection.select_episodes`. Sampling: `gendgrl.data.sampler.TransitionSampler`
draws minibatches with one vectorized gather per batch; frames stay uint8 until `to_float_chw` on the device.
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from gendgrl.data.episodes import NUM_ACTIONS
from gendgrl.data.selection import Selection, select_episodes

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


CHECKSUM_ALGORITHM = "xxh3_64"
_CHECKSUM_CHUNK = 8 * 2**20


class StoreError(ValueError):
    """A store cannot be built or opened; the message says why and what to do."""


class StoreNotVerifiable(StoreError):
    """The store records no checksums (written before they were): there is nothing to verify against."""


# ---------------------------------------------------------------------------------------------- checksums


def new_checksum(algorithm: str = CHECKSUM_ALGORITHM):
    """A streaming hasher (``update(bytes)``, ``hexdigest()``) for `algorithm`."""
    if algorithm != CHECKSUM_ALGORITHM:
        raise StoreError(
            f"checksum algorithm {algorithm!r} is not known to this gendgrl (it writes and reads "
            f"{CHECKSUM_ALGORITHM}); the store was written by another version"
        )
    import xxhash  # only conversion and verification need it

    return xxhash.xxh3_64()


def npy_data_offset(path: str | os.PathLike) -> int:
    """Where the data of a .npy file starts (after its magic and header)."""
    with open(path, "rb") as f:
        major, _ = np.lib.format.read_magic(f)
        if major not in (1, 2):
            raise ValueError(f"{path}: .npy format version {major} (this gendgrl writes 1 and 2)")
        getattr(np.lib.format, f"read_array_header_{major}_0")(f)
        return f.tell()


def file_checksum(path: str | os.PathLike, offset: int = 0, algorithm: str = CHECKSUM_ALGORITHM) -> str:
    """Checksum of the bytes of `path` from `offset` to its end, read in 8 MB blocks (memory stays flat)."""
    hasher = new_checksum(algorithm)
    buffer = bytearray(_CHECKSUM_CHUNK)
    view = memoryview(buffer)
    with open(path, "rb", buffering=0) as f:
        f.seek(offset)
        while n := f.readinto(buffer):
            hasher.update(view[:n])
    return hasher.hexdigest()


STORE_FILES = (*(f"{name}.npy" for name in ("frames", *TRANSITION_ARRAYS)), "episodes.npz", "meta.json")
# what a checksums block covers; blocks written before it was recorded cover .npy data bytes only
WHOLE_FILES = "whole-files"


def npy_header_bytes(path: Path) -> bytes:
    """The magic and header of a .npy file (everything before its data)."""
    offset = npy_data_offset(path)
    with open(path, "rb") as f:
        return f.read(offset)


def npy_checksum(header: bytes, data_digest: str, algorithm: str = CHECKSUM_ALGORITHM) -> str:
    """A .npy file's checksum: of its header bytes, joined to the checksum of its data bytes. Covers every
    byte of the file, and conversion can compute it from the data checksum it streams while writing."""
    hasher = new_checksum(algorithm)
    hasher.update(header)
    return f"{hasher.hexdigest()}+{data_digest}"


def meta_checksum(meta: dict, algorithm: str = CHECKSUM_ALGORITHM) -> str:
    """meta.json's checksum: of its contents without the checksums block (which cannot hold its own)."""
    hasher = new_checksum(algorithm)
    content = {key: value for key, value in meta.items() if key != "checksums"}
    hasher.update(json.dumps(content, sort_keys=True).encode())
    return hasher.hexdigest()


def stored_checksum(path: Path, algorithm: str = CHECKSUM_ALGORITHM, covers: str = WHOLE_FILES) -> str:
    """The checksum conversion records for one file of a store (see :func:`npy_checksum`, `meta_checksum`;
    other files whole). ``covers`` other than WHOLE_FILES: the older data-bytes-only checksum of a .npy."""
    if path.name == "meta.json":
        return meta_checksum(json.loads(path.read_text()), algorithm)
    if path.suffix != ".npy":
        return file_checksum(path, 0, algorithm)
    offset = npy_data_offset(path)
    data = file_checksum(path, offset, algorithm)
    if covers != WHOLE_FILES:
        return data
    with open(path, "rb") as f:
        return npy_checksum(f.read(offset), data, algorithm)


def recorded_checksums(path: Path, meta: dict) -> dict:
    """The checksums block of a store's meta.json, checked for shape and completeness (a block that does
    not list every file of the store is damage: removing entries must not make a store verify)."""
    recorded = meta.get("checksums")
    if not recorded:
        raise StoreNotVerifiable(
            f"{path} records no checksums (it was built before stores recorded them), so its contents "
            f"cannot be verified; rebuild it to record them: {_rebuild_command(path, meta)}"
        )
    files = recorded.get("files") if isinstance(recorded, dict) else None
    if (
        not isinstance(files, dict)
        or not isinstance(recorded.get("algorithm"), str)
        or not all(isinstance(v, str) for v in files.values())
    ):
        raise StoreError(
            f'{path}/meta.json: its checksums block is malformed (it must be {{"algorithm": str, '
            f'"files": {{file name: checksum}}}}); {_rebuild_hint(path, meta)}'
        )
    try:
        new_checksum(recorded["algorithm"])  # an unknown algorithm: one line saying so
    except StoreError as exc:
        raise StoreError(f"{path}/meta.json: {exc}") from None
    covers = recorded.get("covers")
    if covers not in (None, WHOLE_FILES):
        raise StoreError(
            f"{path}/meta.json: its checksums block says covers={covers!r}; this gendgrl knows "
            f"{WHOLE_FILES!r}, or no covers key (an older store: .npy data bytes only); "
            f"{_rebuild_hint(path, meta)}"
        )
    expected = STORE_FILES if covers == WHOLE_FILES else STORE_FILES[:-1]
    missing = [name for name in expected if name not in files]
    unknown = sorted(set(files) - set(expected))
    if missing or unknown:
        found = (("lists no checksum for", missing), ("lists files a store has not:", unknown))
        what = "; ".join(f"{label} {', '.join(names)}" for label, names in found if names)
        raise StoreError(f"{path}/meta.json: its checksums block {what}; {_rebuild_hint(path, meta)}")
    return recorded


def verify_store(path: str | os.PathLike) -> dict:
    """Read every file of a store again and compare it with the checksums recorded at conversion.

    Returns ``{"algorithm", "files", "bytes", "seconds", "whole"}`` (``whole``: False for a store whose
    checksums cover the .npy data bytes only, written before they covered headers and meta.json). Raises
    :class:`StoreError` naming every file that differs (and the rebuild command), or a checksums block that
    does not list every file; :class:`StoreNotVerifiable` for a store without checksums.
    """
    path = Path(path)
    meta = _read_meta(path)
    recorded = recorded_checksums(path, meta)  # before opening: a damaged header must be named, not parsed
    covers = recorded.get("covers")
    started, total, damaged = time.perf_counter(), 0, []
    for name, expected in recorded["files"].items():
        file = path / name
        try:
            actual = stored_checksum(file, recorded["algorithm"], covers)
            total += file.stat().st_size
        except (OSError, ValueError) as exc:
            damaged.append(f"{name} ({type(exc).__name__}: {exc})")
            continue
        if actual != expected:
            damaged.append(name)
    if damaged:
        raise StoreError(
            f"{path}: {', '.join(damaged)} {'does' if len(damaged) == 1 else 'do'} not match the checksum "
            f"recorded when the store was built (changed or damaged on disk); rebuild the store with "
            f"{_rebuild_command(path, meta)}"
        )
    EpisodeStore.open(path)  # shapes, row counts and value ranges (old stores: what the checksums miss)
    return {
        "algorithm": recorded["algorithm"],
        "files": len(recorded["files"]),
        "bytes": total,
        "seconds": time.perf_counter() - started,
        "whole": covers == WHOLE_FILES,
    }


def check_recorded(store: EpisodeStore) -> None:
    """The cheap part of :func:`verify_store`, for every training run (reads kilobytes, not the frames):
    the store records checksums of every file, each .npy's header and size are the recorded ones, and
    meta.json and episodes.npz match theirs. The message suggests `verify` for the full read."""
    path, meta = store.path, store.meta
    full = f"`gendgrl-dataset verify {path}` reads every file to name all damage"
    try:
        recorded = recorded_checksums(path, meta)
    except StoreNotVerifiable:
        raise StoreError(
            f"{path} records no checksums (built before stores recorded them), so training cannot tell a "
            f"damaged store from a good one; rebuild it: {_rebuild_command(path, meta)}"
        ) from None
    except StoreError as exc:
        raise StoreError(f"{exc} ({full})") from None
    if recorded.get("covers") != WHOLE_FILES:
        raise StoreError(
            f"{path} records checksums of the array data only (built before they covered the .npy headers "
            f"and meta.json), so its headers and meta.json cannot be checked; rebuild it: "
            f"{_rebuild_command(path, meta)}"
        )
    algorithm, files, damaged = recorded["algorithm"], recorded["files"], []
    for name in files:
        file = path / name
        try:
            if name.endswith(".npy"):
                header = npy_header_bytes(file)
                digest = files[name]
                if npy_checksum(header, digest.split("+", 1)[-1], algorithm) != digest:
                    damaged.append(f"{name} (header)")
                    continue
                array = getattr(store, name[: -len(".npy")])
                if file.stat().st_size != len(header) + array.nbytes:
                    damaged.append(f"{name} (size)")
            elif stored_checksum(file, algorithm) != files[name]:
                damaged.append(name)
        except (OSError, ValueError) as exc:
            damaged.append(f"{name} ({type(exc).__name__}: {exc})")
    if damaged:
        raise StoreError(
            f"{path}: {', '.join(damaged)} {'does' if len(damaged) == 1 else 'do'} not match what was "
            f"recorded when the store was built (changed or damaged on disk); {full}, then rebuild it with "
            f"{_rebuild_command(path, meta)}"
        )


def with_verify_hint(message: str, path: str | os.PathLike) -> str:
    """`message` about a damaged store, with what names all of its damage (unless it says so already, or
    the store records no checksums to verify against)."""
    if "gendgrl-dataset verify" in message or "records no checksums" in message or not is_store(path):
        return message
    return f"{message} (`gendgrl-dataset verify {path}` reads every file to name all damage)"


def _temp_folder(store_dir: Path) -> Path:
    return store_dir.parent / f".{store_dir.name}.converting"


def is_store(path: str | os.PathLike) -> bool:
    """True if `path` is a finished store folder (cheap: looks for its meta.json)."""
    return (Path(path) / "meta.json").is_file()


def _rebuild_command(path: Path, meta: dict | None) -> str:
    source = (meta or {}).get("source_dir") or "SRC_DIR"
    return f"`gendgrl-dataset convert {source} {path} --overwrite`"


def _rebuild_hint(path: Path, meta: dict | None) -> str:
    return f"the store is damaged: rebuild it with {_rebuild_command(path, meta)}"


def _check_consistent(path: Path, meta: dict, arrays: dict, episodes: EpisodeTable) -> None:
    """Every array has meta's row count, the frames meta's shape, and the values are in range."""
    n = meta.get("num_transitions")
    expected = {"frames": np.uint8, **TRANSITION_ARRAYS}  # a changed .npy header reads as other numbers
    for name, array in arrays.items():
        if name in expected and array.dtype != np.dtype(expected[name]):
            raise StoreError(
                f"{path / name}.npy holds {array.dtype}, the format says {np.dtype(expected[name])}; "
                f"{_rebuild_hint(path, meta)}"
            )
        if not array.flags.c_contiguous and array.size > 1:  # a flipped fortran_order: scrambled frames
            raise StoreError(
                f"{path / name}.npy is Fortran-ordered (its header was changed: stores are written "
                f"C-ordered); {_rebuild_hint(path, meta)}"
            )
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


def _read_meta(path: Path) -> dict:
    """A store's meta.json, as a dict, or a StoreError saying what the folder is instead."""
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
    return meta


@dataclass(frozen=True)
class EpisodeTable:
    start: np.ndarray  # int64 (E,) first transition of each episode
    length: np.ndarray  # int64 (E,)
    level: np.ndarray  # int64 (E,)
    ret: np.ndarray  # float64 (E,) sum of rewards
    source: np.ndarray  # str (E,) file the episode came from

    def __len__(self) -> int:
        return len(self.start)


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
        meta = _read_meta(path)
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
    # store.select(levels, episodes_per_level, num_transitions, how, seed, whole_episodes) -> Selection
    select = select_episodes  # gendgrl.data.selection: the official loaders' selection rules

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
