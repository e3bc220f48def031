"""A training run's folder: start-up step 3 (gendgrl.train), after the values and the hardware are checked.

:func:`prepare_run_folder` claims the folder for this process, applies ``overwrite=true``, finds a finished
run and the checkpoint to resume; later, the store a run trains on is recorded here (``store.json`` and every
checkpoint). Nothing here holds training logic, and nothing imports the steps above it.

The run folder (``paths.output_dir``) holds ``results.json``, ``config_resolved.yaml``, ``checkpoints/``,
``tensorboard/``, ``curve.json`` and Hydra's ``.hydra/`` and ``train.log``; ``overwrite=true`` removes the
first five (the current run's Hydra files stay).

Run folders are named by what the run is (conf/hydra/default.yaml): game, dataset, algorithm (or variant),
then the overrides that set anything else (`overrides_dirname`, the `gendgrl_overrides` resolver), then the
seed. Two runs that differ in a hyperparameter never share a folder, and the same command finds its folder
again (``ckpt_path=last``).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import logging
import math
import os
import re
import shlex
import shutil
import time
import zipfile
from pathlib import Path
from typing import Any, NamedTuple

from omegaconf import DictConfig, OmegaConf

from gendgrl.errors import ConfigError  # also imported from here, where it was defined before

log = logging.getLogger(__name__)
# what a previous run left that a fresh run must not mix with its own (TensorBoard appends event files)
RUN_ARTIFACTS = (
    "results.json", "config_resolved.yaml", "checkpoints", "tensorboard", "store.json", "curve.json",
    "invocations.json",
)  # fmt: skip
INVOCATIONS = "invocations.json"  # when each invocation of the run began (record_invocation)
STORE_RECORD = "store.json"  # the store a run trains on: a resumed run must train on the same one


class RunFolderBusy(ConfigError):
    """Another live process trains in the run folder: its folder and its log are not this process's."""


# ------------------------------------------------------------------------------------------ run folder names

# Override keys a run folder's name leaves out: what its path already says (game, dataset, algorithm,
# protocol suffix, seed), and what does not change what is learnt (with everything below them, e.g.
# paths.data_dir). ckpt_path=last and preemption.signals are added to every job by the slurm launchers: a
# requeued run must find its own folder.
# Where a run executes is not what it learns: a resume with trainer.accelerator=cpu finds its folder.
NOT_IN_FOLDER_NAME = (
    "algo", "dataset", "env.game", "seed", "protocol", "ckpt_path", "overwrite", "threads", "env_threads",
    "trainer.accelerator", "trainer.devices", "device",
)  # fmt: skip
NOT_IN_FOLDER_NAME_BELOW = (
    "paths",
    "hydra",
    "logger",
    "preemption",
    "trainer.enable_progress_bar",
    "callbacks.progress_bar",
    "callbacks.learning_rate_monitor",
)
MAX_FOLDER_NAME = 64  # longer names are cut here and get a hash of the whole
_SAFE = re.compile(r"[^A-Za-z0-9._=,+:\-\[\]{}@]")


def _override_key(override: str) -> str:
    return override.split("=", 1)[0].lstrip("+~")


def _named_key(key: str) -> bool:
    below = any(key == k or key.startswith(k + ".") for k in NOT_IN_FOLDER_NAME_BELOW)
    return key not in NOT_IN_FOLDER_NAME and not below


def overrides_dirname(overrides: list[str], only_keys: list[str] | None = None) -> str:
    """The part of a run folder's name that its overrides make: ``""`` (none left), else ``/<k=v,...>``.

    `overrides` are the job's (Hydra's ``hydra.overrides.task``). Keys in NOT_IN_FOLDER_NAME(_BELOW) are
    left out; with `only_keys` (a multirun: the keys the experiment sweeps), only those count. The items are
    sorted (the same overrides in another order are the same run); characters unsafe in a path (``/``,
    spaces) become ``_``, and a name cut at MAX_FOLDER_NAME or changed that way ends in 8 hex digits of the
    full text's SHA-1, so different overrides never share a name.
    """
    items = []
    for override in overrides:
        key = _override_key(str(override))
        if not _named_key(key):
            continue
        if only_keys is not None and key not in only_keys:
            continue
        items.append(str(override))
    if not items:
        return ""
    full = ",".join(sorted(items))
    name = _SAFE.sub("_", full)
    if name != full or len(name) > MAX_FOLDER_NAME:
        digest = hashlib.sha1(full.encode()).hexdigest()[:8]
        name = f"{name[: MAX_FOLDER_NAME - 9]}-{digest}"
    return "/" + name


def _overrides_resolver(overrides: Any, sweep_params: Any = None, mode: str = "run") -> str:
    """`${gendgrl_overrides:${hydra.overrides.task},${hydra.sweeper.params},run|sweep|study}` in conf/hydra.

    `study` (conf/experiment/mini_all.yaml): every override except the experiment and the keys it sweeps,
    whose values the rest of the folder's path names; so a part of the study, or the same command run again,
    finds the same folders, and any other override makes its own."""
    overrides = list(overrides or [])
    keys = [str(k) for k in (sweep_params or {})]
    if mode == "sweep":  # a multirun's folder is its command: its jobs are told apart by the swept keys
        return overrides_dirname(overrides, only_keys=keys)
    if mode == "study":
        named = {"experiment", *keys}
        return overrides_dirname([o for o in overrides if _override_key(str(o)) not in named])
    return overrides_dirname(overrides)


OmegaConf.register_new_resolver("gendgrl_overrides", _overrides_resolver, replace=True)


def task_overrides() -> list[str]:
    """The overrides of this Hydra job (command line and sweep), as given; [] outside Hydra (tests, the API).
    results.json records them."""
    try:
        from hydra.core.hydra_config import HydraConfig

        return [str(o) for o in HydraConfig.get().overrides.task]
    except ValueError:
        return []


def _user_errors() -> tuple[type[BaseException], ...]:
    from gendgrl.callbacks.finite_loss import NonFiniteLossError
    from gendgrl.data.episodes import EpisodeError
    from gendgrl.data.modules import DatasetNotFoundError
    from gendgrl.data.selection import SelectionError
    from gendgrl.data.store import StoreError

    return (ConfigError, DatasetNotFoundError, EpisodeError, SelectionError, StoreError, NonFiniteLossError)


def check_checkpoint(path: str | Path) -> str:
    """`path` must be a checkpoint written by a training run (Lightning's zip with loops and weights)."""
    path = Path(path)
    hint = "pass a .ckpt from a run's checkpoints/ folder, or ckpt_path=last to resume this run folder"
    if not path.is_file():
        raise ConfigError(f"ckpt_path {path} does not exist or is not a file; {hint}")
    if not zipfile.is_zipfile(path):
        raise ConfigError(f"ckpt_path {path} is not a checkpoint (not a torch zip file); {hint}")
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=False, mmap=True)
    except Exception as exc:  # a truncated zip, a foreign pickle
        raise ConfigError(f"ckpt_path {path} cannot be read ({type(exc).__name__}: {exc}); {hint}") from None
    missing = [k for k in ("state_dict", "loops", "epoch", "global_step") if k not in state]
    if not isinstance(state, dict) or missing:
        raise ConfigError(f"ckpt_path {path} is not a training checkpoint (it lacks {missing}); {hint}")
    return str(path)


def check_checkpoint_fits(path: str | Path, module: Any) -> None:
    """The checkpoint's weights must be this model's (same algorithm and architecture): checked before
    training, not left to a RuntimeError of missing/unexpected keys inside Lightning's restore."""
    import torch

    weights = torch.load(path, map_location="cpu", weights_only=False, mmap=True)["state_dict"]
    expected = module.state_dict()
    missing = sorted(set(expected) - set(weights))
    unexpected = sorted(set(weights) - set(expected))
    shapes = [k for k in set(expected) & set(weights) if tuple(expected[k].shape) != tuple(weights[k].shape)]
    if missing or unexpected or shapes:
        found = (("missing", missing), ("unexpected", unexpected), ("other shape", sorted(shapes)))
        detail = "; ".join(
            f"{what}: {', '.join(keys[:3])}{' ...' if len(keys) > 3 else ''}" for what, keys in found if keys
        )
        raise ConfigError(
            f"ckpt_path {path} holds another model's weights ({detail}): it was written by another "
            f"algorithm or architecture than {type(module).__name__}; pass a checkpoint of this algorithm, "
            "or no ckpt_path"
        )


# ------------------------------------------------------------------------------------------ start-up step 3


class RunStart(NamedTuple):
    """What start-up step 3 found in the run folder: the checkpoint to resume (None: a fresh run) and, for a
    finished run resumed with ckpt_path=last, its results (nothing is trained again)."""

    ckpt_path: str | None
    finished: dict | None = None


def prepare_run_folder(cfg: DictConfig, out: Path) -> RunStart:
    """Claim `out` for this process (before anything is removed or logged), apply ``overwrite=true``, and
    decide what the run does: return a finished run's results, resume a checkpoint, or start fresh. A folder
    that holds another run's results or checkpoints without ``ckpt_path``/``overwrite`` is refused."""
    # one process per run folder, before overwrite may remove anything and before this process logs a line
    # (a refused second run writes nothing into the live run's train.log)
    claim_run_folder(out)
    overwrite = bool(cfg.get("overwrite", False))
    results_path = out / "results.json"
    if overwrite:
        if cfg.ckpt_path is not None:
            raise ConfigError("overwrite=true starts the run again, ckpt_path resumes one: pass only one")
        clean_run_folder(out)  # old checkpoints, TensorBoard events and results go
    if results_path.exists():
        if cfg.ckpt_path == "last":
            log.info("%s exists: the run is complete", results_path)
            return RunStart(None, json.loads(results_path.read_text()))
        raise ConfigError(
            f"{out} already holds a finished run (results.json). Use another seed or output folder, "
            "or pass overwrite=true to train it again."
        )
    if cfg.ckpt_path is None:
        checkpoints = out / "checkpoints"
        if checkpoints.is_dir() and any(checkpoints.iterdir()):
            raise ConfigError(
                f"{out}/checkpoints already has checkpoints: pass ckpt_path=last to resume, "
                "or overwrite=true to start again"
            )
        return RunStart(None)
    if cfg.ckpt_path == "last":  # no usable last.ckpt but other checkpoints: names the one to pass
        return RunStart(last_checkpoint(out / "checkpoints"))
    return RunStart(check_checkpoint(cfg.ckpt_path))


def _checkpoint_problem(path: Path) -> tuple[str | None, int | None]:
    """(what is wrong with the checkpoint file, or None; the epoch it was saved at, when readable)."""
    if not zipfile.is_zipfile(path):
        return "not a complete checkpoint: truncated (a kill while it was written?) or not a torch file", None
    import torch

    try:
        state = torch.load(path, map_location="cpu", weights_only=False, mmap=True)
    except Exception as exc:
        return f"cannot be read: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}", None
    missing = [
        k
        for k in ("state_dict", "loops", "epoch", "global_step")
        if not isinstance(state, dict) or k not in state
    ]
    if missing:
        return f"not a training checkpoint (it lacks {missing})", None
    return None, int(state["epoch"])


def _newest_good(folder: Path, besides: Path) -> tuple[Path, int] | None:
    candidates = [p for p in folder.glob("*.ckpt") if p != besides and not p.name.startswith(".")]
    for path in sorted(candidates, key=lambda p: p.stat().st_mtime, reverse=True):
        problem, epoch = _checkpoint_problem(path)
        if problem is None:
            return path, epoch
    return None


def last_checkpoint(folder: Path) -> str | None:
    """What `ckpt_path=last` resumes in a run's `checkpoints/` folder: its `last.ckpt`, or None for a fresh
    run. When there is no usable last.ckpt but other checkpoints, a ConfigError names the one to pass."""
    last = folder / "last.ckpt"
    instead = "start again: overwrite=true instead of ckpt_path=last"
    if last.exists():
        problem, _ = _checkpoint_problem(last)
        if problem is None:
            return str(last)
        good = _newest_good(folder, last)
        if good is None:
            raise ConfigError(
                f"ckpt_path=last: {last} is {problem}, and there is no other good checkpoint: {instead}"
            )
        raise ConfigError(
            f"ckpt_path=last: {last} is {problem}; resume from the newest good checkpoint (saved at epoch "
            f"{good[1]}) with ckpt_path={good[0]}, or {instead}"
        )
    # our own temporaries (`.last.ckpt.<pid>.tmp`) of a process killed mid-save: the run folder is claimed by
    # this process (runs.claim_run_folder), so no other process is writing them
    for stale in folder.glob(".last.ckpt.*.tmp"):
        stale.unlink(missing_ok=True)
    others = sorted(p.name for p in folder.iterdir()) if folder.is_dir() else []
    if not others:
        log.warning("ckpt_path=last but %s does not exist: starting from scratch", last)
        return None
    good = _newest_good(folder, last)
    if good is None:
        raise ConfigError(
            f"ckpt_path=last: {folder} has no last.ckpt and no good checkpoint (it holds "
            f"{', '.join(others[:5])}): {instead}"
        )
    raise ConfigError(
        f"ckpt_path=last: {folder} has no last.ckpt, but a checkpoint saved at epoch {good[1]}: resume from "
        f"it with ckpt_path={good[0]}, or {instead}"
    )


_claimed: dict[str, int] = {}  # run folder -> the descriptor holding its lock, for this process's life


def claim_run_folder(out: str | Path) -> None:
    """Only one process trains in a run folder at a time.

    Two (a job submitted twice, a requeue overlapping its old job) would interleave checkpoints
    (``epoch000-v1.ckpt``), resume from each other's ``last.ckpt`` and overwrite each other's results.json,
    and ``overwrite=true`` would delete a live run's files. An exclusive ``flock`` on
    ``<parent>/.<name>.run.lock`` is held until the process ends (the kernel releases it on any death, so a
    killed run never blocks its resume); the same process may claim the folder again.
    """
    out = Path(out)
    key = str(out.resolve())
    if key in _claimed:
        return
    out.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(out.parent / f".{out.name}.run.lock", os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise RunFolderBusy(
            f"another process (pid {holder}) is training in {out}: wait for it to end (then resume with "
            "ckpt_path=last), or pass another paths.output_dir or seed"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, str(os.getpid()).encode(), 0)
    _claimed[key] = fd


def stop_logging_into(folder: str | Path) -> None:
    """Close the log files this process writes inside `folder` (Hydra's `train.log`): a run refused because
    another process trains there must not write its error into that run's log."""
    folder = Path(folder).resolve()
    for handler in list(logging.getLogger().handlers):
        name = getattr(handler, "baseFilename", None)
        if name and Path(name).resolve().is_relative_to(folder):
            logging.getLogger().removeHandler(handler)
            handler.close()


def clean_run_folder(out: Path) -> list[str]:
    """Remove what a previous run left in `out` (see RUN_ARTIFACTS); returns the names removed."""
    removed = []
    for name in RUN_ARTIFACTS:
        target = out / name
        if target.is_dir() and not target.is_symlink():
            shutil.rmtree(target)
        elif target.exists() or target.is_symlink():
            target.unlink()
        else:
            continue
        removed.append(name)
    if removed:
        log.info("overwrite=true: removed %s from %s", ", ".join(removed), out)
    return removed


def remove_unstarted_run_folder(cfg: DictConfig) -> None:
    """Remove the folder Hydra made for a single run refused before it started: it holds only Hydra's
    `.hydra/` and the log, and left behind it would count as an unfinished run in `gendgrl-report`. With
    `paths.output_dir` set elsewhere, Hydra's own run folder goes too, and so do the parents this left empty
    (outputs/train/<game>/<dataset>/<algo>/<overrides>/), up to `paths.log_dir`. A sweep's job folder stays:
    its log tells the sweep's owner why that job failed."""
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        hydra_cfg = HydraConfig.get()
        if hydra_cfg.mode != RunMode.RUN:
            return
    except ValueError:  # not under Hydra: nothing was made for the run
        return
    stop = Path(OmegaConf.select(cfg, "paths.log_dir", default=".") or ".").resolve()
    for out in {Path(cfg.paths.output_dir).resolve(), Path(hydra_cfg.runtime.output_dir).resolve()}:
        if not out.is_dir():
            continue
        entries = list(out.iterdir())
        if not all(e.name == ".hydra" or (e.is_file() and e.suffix == ".log") for e in entries):
            continue
        shutil.rmtree(out, ignore_errors=True)
        if str(out) in _claimed:  # its lock file, held by this process, is in the parent
            (out.parent / f".{out.name}.run.lock").unlink(missing_ok=True)
        parent = out.parent
        while parent != stop and parent.is_relative_to(stop):
            try:
                parent.rmdir()  # only an empty folder
            except OSError:
                break
            parent = parent.parent


def resume_command(cfg: DictConfig) -> str:
    """The command that resumes this run: the same overrides plus ckpt_path=last."""
    try:
        from hydra.core.hydra_config import HydraConfig

        hydra_cfg = HydraConfig.get()
        overrides = [o for o in hydra_cfg.overrides.task if not o.lstrip("+~").startswith("ckpt_path=")]
        # a user's --config-dir (their variant files), and overrides quoted for the shell as typed
        config_dirs = [
            f"--config-dir {shlex.quote(str(s.path))}"
            for s in hydra_cfg.runtime.config_sources
            if s.provider == "command-line"
        ]
        return " ".join(["gendgrl-train", *config_dirs, *map(shlex.quote, overrides), "ckpt_path=last"])
    except ValueError:  # not under Hydra (tests, the API)
        return f"the same command with ckpt_path=last (run folder {cfg.paths.output_dir})"


def check_store_game(datamodule: Any, cfg: DictConfig) -> None:
    """The game recorded in the store must be the game the run evaluates on (`env.game`)."""
    store = getattr(datamodule, "store", None)
    game = getattr(store, "game", None)
    if cfg.env.name != "procgen" or store is None:
        return
    if game is None:
        log.warning("the store %s records no game; assuming it holds %s", store.path, cfg.env.game)
    elif game != cfg.env.game:
        raise ConfigError(
            f"the store {store.path} holds {game} episodes but env.game={cfg.env.game}: pass "
            f"env.game={game}, or a dataset of {cfg.env.game}"
        )


STORE_IN_CHECKPOINT = "gendgrl_store"  # the same record inside every checkpoint (store.json may be deleted)


def _store_record(store: Any) -> dict:
    """The store by its contents (the recorded checksums of its arrays and episode table), where it was, and
    the recipe it was built from (a synthetic store's `dataset.synthetic`). meta.json is left out of the
    contents: it holds the build time, and the same data rebuilt is the same store."""
    from gendgrl.utils import recorded_path

    files = dict(store.meta["checksums"]["files"])
    files.pop("meta.json", None)
    contents = hashlib.sha256(json.dumps(files, sort_keys=True).encode()).hexdigest()[:16]
    record = {"store_dir": recorded_path(store.path), "contents": contents}
    if store.meta.get("recipe") is not None:
        record["recipe"] = store.meta["recipe"]
    return record


def recorded_store(out: Path, ckpt_path: str | None) -> dict | None:
    """The store a resumed run trained on: its run folder's store.json, else the record its checkpoint
    carries (None for a run of an older version that recorded neither)."""
    try:
        then = json.loads((out / STORE_RECORD).read_text())
        if isinstance(then, dict) and then.get("contents"):
            return then
    except (OSError, ValueError):
        pass
    if ckpt_path is None:
        return None
    import torch

    try:
        state = torch.load(ckpt_path, map_location="cpu", weights_only=False, mmap=True)
    except Exception:  # noqa: BLE001 - check_checkpoint has refused unreadable checkpoints already
        return None
    then = state.get(STORE_IN_CHECKPOINT) if isinstance(state, dict) else None
    return then if isinstance(then, dict) and then.get("contents") else None


def check_resume_recipe(out: Path, ckpt_path: str | None, datamodule: Any) -> None:
    """Before any store is built or rebuilt: a resumed run's `dataset.synthetic` must be the recipe of the
    store it trained on. Otherwise preparing the data would first rebuild the shared synthetic store (other
    runs' data) and only then find it is not the run's; refused here naming the keys that differ."""
    source = getattr(datamodule, "source", None)
    spec = getattr(source, "synthetic", None)
    if ckpt_path is None or not spec:
        return
    from gendgrl.datasets import synthetic_recipe

    then = ((recorded_store(out, ckpt_path) or {}).get("recipe") or {}).get("synthetic")
    if not isinstance(then, dict):
        return  # a run of an older version: the contents are compared once the store is open
    now = synthetic_recipe(spec)
    differ = sorted(key for key in set(then) | set(now) if then.get(key) != now.get(key))
    if differ:
        shown = "; ".join(f"{key}: {then.get(key)} then, {now.get(key)} now" for key in differ)
        again = " ".join(f"dataset.synthetic.{key}={json.dumps(then.get(key))}" for key in differ)
        raise ConfigError(
            "ckpt_path resumes a run trained on another synthetic store: dataset.synthetic differs "
            f"({shown}); resuming would rebuild the store and continue on other data. Pass the run's "
            f"values again ({again}), or start a new run (another output folder, or overwrite=true)"
        )


def check_same_store(out: Path, datamodule: Any, ckpt_path: str | None) -> dict | None:
    """A resumed run (`ckpt_path`) trains on the store it started on, named in the run folder's store.json
    and in its checkpoints; another store (other data folder, a rebuilt or changed store) is refused,
    naming both. A fresh run, or one whose store.json is gone, records it. Returns the record (for the
    checkpoints), None for a store without checksums."""
    store = getattr(datamodule, "store", None)
    if store is None or not store.meta.get("checksums"):
        return None
    record, path = _store_record(store), out / STORE_RECORD
    if ckpt_path is not None:  # resuming
        then = recorded_store(out, ckpt_path)
        if then is not None and then.get("contents") != record["contents"]:
            raise ConfigError(
                f"ckpt_path resumes a run trained on the store {then.get('store_dir')} (contents "
                f"{then.get('contents')}), but this run's store is {record['store_dir']} (contents "
                f"{record['contents']}): resuming would continue on other data. Pass the run's dataset and "
                "paths.data_dir again, or start a new run (another output folder, or overwrite=true)"
            )
        if path.is_file():
            return record
    from gendgrl.utils import atomic_write_json

    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, record)
    return record


def training_callbacks(cfg: DictConfig, out: Path, store_record: dict | None = None) -> list:
    """Callbacks every run has: preemption checkpoints, exact-resume RNG states, the NaN/inf-loss stop, the
    loss-growth watch (results.json "loss_growth"), and the store's record in every checkpoint."""
    from gendgrl.callbacks.finite_loss import LossGrowth, StopOnNonFiniteLoss
    from gendgrl.callbacks.preemption import DEFAULT_SIGNALS, ExactResume, Preemption

    signals = cfg.get("preemption", {}).get("signals", DEFAULT_SIGNALS)
    checkpoints = out / "checkpoints"
    callbacks = [
        Preemption(checkpoints, signals=list(signals or []), resume_hint=resume_command(cfg)),
        ExactResume(),
        StopOnNonFiniteLoss(str(checkpoints)),
        LossGrowth(),
    ]
    if store_record is not None:
        callbacks.append(_store_in_checkpoints(store_record))
    return callbacks


def _store_in_checkpoints(record: dict) -> Any:
    import lightning as L

    class StoreInCheckpoints(L.Callback):
        """Writes the store's record into each checkpoint: a resume checks it even without store.json."""

        def on_save_checkpoint(self, trainer: Any, pl_module: Any, checkpoint: dict) -> None:
            checkpoint[STORE_IN_CHECKPOINT] = record

    return StoreInCheckpoints()


def record_invocation(out: Path) -> None:
    """Add this invocation's start to the run folder's invocations.json: a resumed run's time is the sum of
    its invocations' (run_time), measured from what the run wrote, on whatever machines it ran."""
    from gendgrl.utils import atomic_write_json

    path = out / INVOCATIONS
    started = _invocation_starts(path) if path.is_file() else []
    if started is None:  # damaged or edited: a run is never stopped by its time record
        log.warning("%s is unreadable: this run's time counts from this invocation on", path.name)
        started = []
    atomic_write_json(path, {"started": [*started, time.time()]})


def _invocation_starts(path: Path) -> list[float] | None:
    """invocations.json's starts, or None when it is not a list of finite times."""
    try:
        started = json.loads(path.read_text())["started"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    finite = isinstance(started, list) and all(
        isinstance(t, int | float) and not isinstance(t, bool) and math.isfinite(t) for t in started
    )
    return [float(t) for t in started] if finite else None


def run_time(out: Path, finished_at: float) -> dict[str, Any]:
    """The run's time, summed over its invocations: each from its start to the last moment it left a mark
    (a curve point; the final results at `finished_at` for the last). Work an interrupted invocation did after
    its last curve point is not counted, nor is an invocation that left none."""
    started = _invocation_starts(out / INVOCATIONS) or []
    curve = out / "curve.json"
    try:
        marks = [float(p["time"]) for p in json.loads(curve.read_text())["points"]] if curve.is_file() else []
    except (OSError, ValueError, KeyError, TypeError):
        marks = []
    marks.append(finished_at)
    seconds = 0.0
    for i, start in enumerate(started):
        stop = started[i + 1] if i + 1 < len(started) else float("inf")
        seconds += max((t for t in marks if start <= t < stop), default=start) - start
    return {"invocations": len(started), "started": started, "finished_at": finished_at, "seconds": seconds}


def __getattr__(name: str) -> Any:
    # USER_ERRORS: errors whose message says all a user needs (`gendgrl-train` prints them in one line and
    # exits 2). Built when first asked for: its classes' modules import Lightning, which `--help` and
    # `--cfg` never need.
    if name == "USER_ERRORS":
        return _user_errors()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
