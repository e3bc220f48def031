"""The paper's episode files: one file per episode, read, written and named.

File name: ``<timestamp>_<index>_<length>_<level>_<return>.<npz|npy>``, e.g.
``20230329T092246_3161_1154_45_40.00.npz`` = episode #3161, 1154 steps, level seed 45, return 40.00.

Contents (episode of T steps): ``observations`` T+1 frames (the last one is the first frame of the next
episode, Procgen auto-resets), ``actions`` (T,) or (T, 1), ``rewards`` (T,) or (T, 1), ``dones`` (T,).
Two containers exist:

* ``.npz`` archives, written by the official collector (float32 CHW frames, ``np.savez_compressed``);
* ``.npy`` files holding a *pickled dict* -- the released archives use these.

Security: a pickle can run any code while it is read, so a pickled ``.npy`` is read with a restricted
unpickler that builds only numpy arrays, dtypes and scalars inside plain dicts, lists and numbers; a file
that asks for anything else (``os.system``, any other class or function) is refused with its name, before
anything runs. ``.npz`` files are always read with ``allow_pickle=False``; pass ``allow_pickle=False`` to
:func:`load_episode` to refuse ``.npy`` files altogether.

Values are checked where they enter: integer actions in [0, 15) (Procgen's action set), finite rewards,
dones 0 or 1, whole-number pixels in 0..255, non-negative levels in the name. The store's conversion also
checks the frames are 64x64x3 and that the name's length and return agree with the contents
(`gendgrl.data.convert`).

Whatever is on disk, :func:`load_episode` returns one canonical dict: observations uint8 (T+1, H, W, 3) HWC,
actions int64 (T,), rewards float32 (T,), dones bool (T,).
"""

from __future__ import annotations

import io
import math
import os
import pickle
import tempfile
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

import numpy as np

from gendgrl.utils import new_file_mode

EPISODE_SUFFIXES = (".npz", ".npy")
REQUIRED_KEYS = ("observations", "actions", "rewards", "dones")
NAME_FORMAT = "<timestamp>_<index>_<length>_<level>_<return>.npz, e.g. 20230329T092246_3161_1154_45_40.00.npz"
_NAME_HINT = f"expected the paper's naming {NAME_FORMAT}; rename the file or skip bad files (--skip-bad)"
TIMESTAMP_FORMAT = "%Y%m%dT%H%M%S"
NUM_ACTIONS = 15  # Procgen's fixed set of button combinations, the same for every game
# the only globals a released episode's pickle needs: how numpy rebuilds arrays, dtypes and scalars
_SAFE_GLOBALS = {
    (module, name)
    for module in ("numpy.core.multiarray", "numpy._core.multiarray")
    for name in ("_reconstruct", "scalar")
} | {("numpy", "ndarray"), ("numpy", "dtype")}


class EpisodeError(ValueError):
    """A bad episode file. `path` names it; the message says what is wrong and what to do."""

    def __init__(self, path: str | os.PathLike, message: str):
        self.path = Path(path)
        super().__init__(f"{self.path}: {message}")


class EpisodeNameError(EpisodeError):
    """The file name does not follow the paper's naming."""


class EpisodeFormatError(EpisodeError):
    """The file cannot be read, or its arrays have the wrong keys, shapes or values."""


@dataclass(frozen=True)
class EpisodeName:
    timestamp: str
    index: int
    length: int
    level: int
    ret: float


def _strip_suffix(name: str) -> str:
    for suffix in EPISODE_SUFFIXES:
        if name.lower().endswith(suffix):  # .NPZ too (archives made on case-insensitive file systems)
            return name[: -len(suffix)]
    return name


def parse_episode_name(name: str | os.PathLike) -> EpisodeName:
    """Parse ``<timestamp>_<index>_<length>_<level>_<return>[.npz|.npy]`` (a bare name or a path).

    Like the official loaders, fields are read from the right, so a timestamp containing ``_`` still parses.
    """
    stem = _strip_suffix(Path(name).name)
    parts = stem.split("_")
    if len(parts) < 5 or not parts[0]:
        raise EpisodeNameError(name, f"the name has too few '_'-separated fields: {_NAME_HINT}")
    timestamp = "_".join(parts[:-4])
    try:
        index, length, level = int(parts[-4]), int(parts[-3]), int(parts[-2])
        ret = float(parts[-1])
    except ValueError:
        raise EpisodeNameError(
            name, f"index, length and level must be integers and the return a number: {_NAME_HINT}"
        ) from None
    if index < 0 or length < 0 or level < 0 or not math.isfinite(ret):
        raise EpisodeNameError(name, f"negative index/length/level or non-finite return: {_NAME_HINT}")
    from gendgrl.envs.procgen import MAX_LEVEL  # (imports gymnasium: only where names are parsed)

    if level >= MAX_LEVEL:  # Procgen's level seeds are int32: no such level can have been played
        raise EpisodeNameError(name, f"level {level} is outside Procgen's [0, {MAX_LEVEL}): {_NAME_HINT}")
    return EpisodeName(timestamp, index, length, level, ret)


def format_episode_name(
    timestamp: str | None, index: int, length: int, level: int, ret: float, fmt: str = "npz"
) -> str:
    """The paper's file name; `timestamp` None means now. The return is written with 2 decimals."""
    if fmt not in ("npz", "npy"):
        raise ValueError(f"fmt must be 'npz' or 'npy', got {fmt!r}")
    if timestamp is None:
        timestamp = datetime.now().strftime(TIMESTAMP_FORMAT)
    ret = float(ret) + 0.0  # turns -0.0 into 0.0 so no "-0.00" appears in names
    return f"{timestamp}_{int(index)}_{int(length)}_{int(level)}_{ret:.2f}.{fmt}"


# ---------------------------------------------------------------------------------------------- reading


def _read_raw(path: Path, allow_pickle: bool) -> dict:
    """np.load the file into a plain dict of arrays, turning every read failure into EpisodeFormatError."""
    suffix = path.suffix.lower()
    if suffix not in EPISODE_SUFFIXES:
        raise EpisodeFormatError(
            path, f"unknown episode file type {suffix!r}; expected one of {EPISODE_SUFFIXES}"
        )
    if suffix == ".npy" and not allow_pickle:
        raise EpisodeFormatError(
            path, "a .npy episode is a pickled dict, and allow_pickle=False; only load .npy files you trust"
        )
    try:
        if suffix == ".npz":
            with np.load(path, allow_pickle=False) as archive:
                missing = [key for key in REQUIRED_KEYS if key not in archive.files]
                if missing:
                    raise EpisodeFormatError(path, f"missing keys {missing}; found {sorted(archive.files)}")
                return {key: archive[key] for key in REQUIRED_KEYS}  # skips any extra members
        loaded = _read_npy_restricted(path)  # a pickled dict in a .npy: the released archives
        if isinstance(loaded, np.ndarray) and loaded.dtype == object and loaded.shape == ():
            loaded = loaded.item()
    except (FileNotFoundError, EpisodeFormatError):
        raise
    except Exception as exc:  # zip, zlib, pickle and numpy header errors all mean "unreadable"
        raise EpisodeFormatError(
            path,
            f"cannot read the file ({type(exc).__name__}: {exc}); it is truncated or corrupt: "
            "re-download or re-extract it, or skip bad files (--skip-bad / skip_bad=True)",
        ) from exc
    if not isinstance(loaded, dict):
        raise EpisodeFormatError(
            path, f".npy episode must hold a pickled dict, found {type(loaded).__name__}"
        )
    return loaded


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file, path: Path):
        super().__init__(file, encoding="latin1")  # what np.load uses for Python 2 era pickles
        self.path = path

    def find_class(self, module: str, name: str):
        if (module, name) not in _SAFE_GLOBALS:
            raise EpisodeFormatError(
                self.path,
                f"refused: the file's pickle asks for {module}.{name}, and an episode holds only numpy "
                "arrays in a dict; it is not an episode file (or was tampered with): delete it",
            )
        return super().find_class(module, name)


def _read_npy_restricted(path: Path) -> object:
    """np.load of a .npy, unpickling object arrays with :class:`_RestrictedUnpickler` (no code runs)."""
    with open(path, "rb") as f:
        version = np.lib.format.read_magic(f)
        read_header = getattr(np.lib.format, f"read_array_header_{version[0]}_0")
        shape, fortran_order, dtype = read_header(f)
        if not dtype.hasobject:
            f.seek(0)
            return np.lib.format.read_array(f, allow_pickle=False)
        data = f.read()
    return _RestrictedUnpickler(io.BytesIO(data), path).load()


def _frames_to_hwc_uint8(path: Path, obs: np.ndarray) -> np.ndarray:
    """(N, H, W, 3) or (N, 3, H, W), uint8 or float in 0..255 -> C-contiguous uint8 (N, H, W, 3)."""
    obs = np.asarray(obs)
    if obs.ndim != 4 or 3 not in (obs.shape[1], obs.shape[3]):
        raise EpisodeFormatError(
            path,
            f"observations have shape {obs.shape}; expected (T+1, 64, 64, 3) HWC or (T+1, 3, 64, 64) CHW",
        )
    if obs.dtype != np.uint8:
        if not (np.issubdtype(obs.dtype, np.floating) or np.issubdtype(obs.dtype, np.integer)):
            raise EpisodeFormatError(path, f"observations have dtype {obs.dtype}; expected uint8 or float")
        if np.issubdtype(obs.dtype, np.floating) and not np.isfinite(obs).all():
            raise EpisodeFormatError(
                path,
                "observations hold NaN or inf pixels; re-extract the file or skip bad files (--skip-bad)",
            )
        if obs.size:
            lo, hi = obs.min(), obs.max()
            if lo < 0 or hi > 255:
                raise EpisodeFormatError(
                    path, f"observation values span [{lo}, {hi}]; expected pixels in 0..255"
                )
        pixels = obs.astype(np.uint8)
        if np.issubdtype(obs.dtype, np.floating):  # the cast truncates fractions: they must not be there
            fractional = pixels != obs
            if fractional.any():
                if hi <= 1.0:
                    raise EpisodeFormatError(
                        path,
                        "observations look normalized to [0, 1]; episode files must hold pixels in 0..255",
                    )
                where = np.unravel_index(int(np.flatnonzero(fractional)[0]), obs.shape)
                raise EpisodeFormatError(
                    path,
                    f"observations hold fractional pixel values ({obs[where]:g} in frame {where[0]}); "
                    "Procgen frames are whole numbers 0..255: re-extract the file or skip bad files "
                    "(--skip-bad)",
                )
        obs = pixels
    if obs.shape[3] != 3:  # CHW
        obs = obs.transpose(0, 2, 3, 1)
    return np.ascontiguousarray(obs)


def _vector(path: Path, raw: dict, key: str, length: int, dtype) -> np.ndarray:
    arr = np.asarray(raw[key])
    if arr.ndim == 2 and arr.shape[1] == 1:
        arr = arr[:, 0]
    if arr.shape != (length,):
        raise EpisodeFormatError(
            path, f"{key} has shape {arr.shape}; expected ({length},) or ({length}, 1), one per action"
        )
    return np.ascontiguousarray(arr, dtype=dtype)


def _actions(path: Path, actions: np.ndarray) -> np.ndarray:
    """Integer-valued actions in [0, NUM_ACTIONS) -> int64; fractional or out-of-range ones are named."""
    if actions.dtype == np.bool_ or not (
        np.issubdtype(actions.dtype, np.integer) or np.issubdtype(actions.dtype, np.floating)
    ):
        raise EpisodeFormatError(
            path,
            f"actions have dtype {actions.dtype}; expected integers 0..14 (or skip bad files: --skip-bad)",
        )
    if np.issubdtype(actions.dtype, np.floating):
        fractional = ~np.isfinite(actions) | (actions != np.floor(actions))
        if fractional.any():
            step = int(np.flatnonzero(fractional)[0])
            raise EpisodeFormatError(
                path,
                f"action {actions[step]} at step {step} is not an integer; actions are Procgen's 0..14: "
                "re-extract the file or skip bad files (--skip-bad)",
            )
    outside = (actions < 0) | (actions >= NUM_ACTIONS)
    if outside.any():
        step = int(np.flatnonzero(outside)[0])
        raise EpisodeFormatError(
            path,
            f"action {actions[step]} at step {step} is outside Procgen's {NUM_ACTIONS} actions (0..14); "
            "the file is not a Procgen episode: re-extract it or skip bad files (--skip-bad)",
        )
    return actions.astype(np.int64)


def _dones(path: Path, dones: np.ndarray) -> np.ndarray:
    """0/1 (float32 in the official files) or bool -> bool; any other value (7.0, NaN, -1) is named."""
    if dones.dtype == np.bool_:
        return dones
    if not (np.issubdtype(dones.dtype, np.integer) or np.issubdtype(dones.dtype, np.floating)):
        raise EpisodeFormatError(path, f"dones have dtype {dones.dtype}; expected 0/1 or bool")
    bad = ~((dones == 0) | (dones == 1))
    if bad.any():
        step = int(np.flatnonzero(bad)[0])
        raise EpisodeFormatError(
            path,
            f"dones has {dones[step]} at step {step}; a done flag is 0 or 1: the file is not a Procgen "
            "episode (or is damaged): re-extract it or skip bad files (--skip-bad)",
        )
    return dones != 0


def normalize_episode(raw: dict, path: str | os.PathLike = "<episode>") -> dict:
    """Check keys and shapes of a raw episode dict and return the canonical dict (see module docstring)."""
    path = Path(path)
    missing = [key for key in REQUIRED_KEYS if key not in raw]
    if missing:
        raise EpisodeFormatError(
            path, f"missing keys {missing}; found {sorted(raw)}, expected {list(REQUIRED_KEYS)}"
        )
    actions = np.asarray(raw["actions"])
    if actions.ndim not in (1, 2):
        raise EpisodeFormatError(path, f"actions have shape {actions.shape}; expected (T,) or (T, 1)")
    length = int(actions.shape[0])
    observations = _frames_to_hwc_uint8(path, raw["observations"])
    if observations.shape[0] != length + 1:
        raise EpisodeFormatError(
            path,
            f"{observations.shape[0]} observation frames for {length} actions; an episode of T steps "
            "stores T+1 frames (the last is the next episode's first frame)",
        )
    actions = _actions(path, _vector(path, raw, "actions", length, None))
    rewards = _vector(path, raw, "rewards", length, np.float32)
    if not np.isfinite(rewards).all():
        bad = np.flatnonzero(~np.isfinite(rewards))
        raise EpisodeFormatError(
            path,
            f"rewards are NaN or inf at steps {bad[:5].tolist()}; a NaN reward makes every loss NaN: "
            "re-extract the file or skip bad files (--skip-bad)",
        )
    dones = _dones(path, _vector(path, raw, "dones", length, None))
    return {"observations": observations, "actions": actions, "rewards": rewards, "dones": dones}


def load_episode(path: str | os.PathLike, allow_pickle: bool = True) -> dict:
    """Read one episode file (``.npz`` archive or pickled-dict ``.npy``) into the canonical dict.

    ``.npy`` files are unpickled (``allow_pickle=True``), which can execute code from the file: use it only
    for files you trust, or pass ``allow_pickle=False`` to refuse them. Raises EpisodeFormatError naming the
    file for unreadable files and wrong keys, shapes or values.
    """
    path = Path(path)
    return normalize_episode(_read_raw(path, allow_pickle), path)


# ---------------------------------------------------------------------------------------------- writing


def save_episode(
    directory: str | os.PathLike,
    observations: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    dones: np.ndarray,
    index: int,
    level: int,
    fmt: str = "npz",
    obs_layout: str = "hwc",
    obs_dtype: str | np.dtype = "uint8",
    timestamp: str | None = None,
    compress: bool = True,
) -> Path:
    """Write one episode in the paper's format and naming; returns the file's path.

    `observations` are T+1 frames in any layout/dtype :func:`load_episode` accepts. The file holds them as
    `obs_layout` ("hwc" or "chw") and `obs_dtype`; ``obs_layout="chw", obs_dtype="float32"`` reproduces the
    official collector, the default (HWC uint8, compressed) is 4x smaller and loads faster. actions (T, 1)
    int64, rewards (T, 1) float32 and dones (T,) float32 0/1 are written as the collector did. The name
    carries length = T and the return (sum of rewards, 2 decimals). ``fmt="npy"`` writes a pickled dict (the
    released archives' container); ``compress`` applies to npz only. The write is atomic: a temporary hidden
    file in `directory`, renamed at the end.
    """
    if fmt not in ("npz", "npy"):
        raise ValueError(f"fmt must be 'npz' or 'npy', got {fmt!r}")
    if obs_layout not in ("hwc", "chw"):
        raise ValueError(f"obs_layout must be 'hwc' or 'chw', got {obs_layout!r}")
    episode = normalize_episode(
        {"observations": observations, "actions": actions, "rewards": rewards, "dones": dones}
    )
    obs = episode["observations"]
    if obs_layout == "chw":
        obs = obs.transpose(0, 3, 1, 2)
    length = len(episode["actions"])
    arrays = {
        "observations": np.ascontiguousarray(obs, dtype=np.dtype(obs_dtype)),
        "actions": episode["actions"].reshape(length, 1),
        "rewards": episode["rewards"].reshape(length, 1),
        "dones": episode["dones"].astype(np.float32),
    }
    ret = float(episode["rewards"].sum(dtype=np.float64))
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / format_episode_name(timestamp, index, length, level, ret, fmt)
    fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, new_file_mode())  # the umask's mode, not mkstemp's 0600
        with os.fdopen(fd, "wb") as f:  # a file object keeps numpy from appending its own suffix
            if fmt == "npy":
                np.save(f, arrays, allow_pickle=True)
            elif compress:
                np.savez_compressed(f, **arrays)
            else:
                np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
