"""Config values that would otherwise fail late (a traceback after the run folder is written) or be ignored.

`gendgrl.train.validate` calls :func:`check_config_values` before anything is loaded or written, after the
value table (gendgrl.config_schema: every value's type and range); a bad value is a `ConfigError` (one
line, exit 2). Checked here:

* `algo.webshop_module.encoder_layers`: no more than the encoder has;
* the keys under `algo`, so a typo in a `+` key is refused instead of ignored. The extension points, the
  keys that may be added with `+`, are:

  - under `algo`: the keys of :data:`ALGO_KEYS` (what the project reads from an algorithm's config);
  - under `algo.module` / `algo.webshop_module`: any parameter of the constructor of its `_target_` (and
    of the classes that constructor passes ``**kwargs`` to), e.g. ``+algo.module.max_weight=50`` for IQL,
    and Hydra's instantiation keys (``_target_``, ``_convert_``, ...). A class of your own (``_target_``)
    brings its own parameters; one whose constructor takes ``**kwargs`` all the way up accepts any key.

The batch size is checked against the data once it is loaded (:func:`check_batch_size`): larger than the
selected transitions, every batch is the whole selection; that is said in a warning (not an error: a small
selection, e.g. one episode per level, may be meant). `ckpt_path=last` is resolved by
:func:`last_checkpoint`, which names the file to pass when there is no usable `last.ckpt`.
"""

from __future__ import annotations

import difflib
import inspect
import logging
import zipfile
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gendgrl.runs import ConfigError

log = logging.getLogger(__name__)

# the keys of an algorithm's config (conf/algo/*.yaml, algo_family, algo_env, algo_dataset) and what they are
ALGO_KEYS = {
    "name": "the algorithm's name (run folders, the report)",
    "family": "the base algorithm of a variant (conf/algo_family)",
    "batch_size": "transitions per batch",
    "epochs": "the epoch budget",
    "precision": "trainer precision (auto, 32-true, bf16-mixed, 16-mixed)",
    "bf16_validated": "whether precision=auto may choose bf16",
    "module": "the LightningModule: _target_ and its constructor's parameters",
    "webshop_module": "the text model on env=webshop",
}
MODULE_KEYS = ("module", "webshop_module")
HYDRA_KEYS = frozenset({"_target_", "_convert_", "_recursive_", "_partial_", "_args_"})


def check_config_values(cfg: DictConfig) -> None:
    """Every check of this module that needs no data (see the module doc); the values' types and ranges
    are gendgrl.config_schema's."""
    check_algo_keys(cfg)
    layers = OmegaConf.select(cfg, "algo.webshop_module.encoder_layers", default=None)
    if layers is not None:  # an integer >= 1 (config_schema): no more than the encoder has
        from gendgrl.models.text import encoder_layer_count

        encoder = str(OmegaConf.select(cfg, "algo.webshop_module.encoder", default="minilm"))
        try:
            available = encoder_layer_count(encoder)
        except (ImportError, OSError, KeyError, ValueError):
            available = None  # a missing encoder is said where it is loaded, with what to install
        if available is not None and layers > available:
            raise ConfigError(
                f"algo.webshop_module.encoder_layers={layers}: encoder {encoder!r} has {available} "
                f"layer{'s' if available != 1 else ''}; choose 1 to {available}, or null for all of them"
            )


def constructor_parameters(cls: type) -> set[str] | None:
    """The keyword parameters `cls(...)` accepts, following ``**kwargs`` up the classes it is passed to;
    None when ``**kwargs`` reaches a class outside the project's (anything may be accepted)."""
    names: set[str] = set()
    for klass in cls.__mro__:
        init = klass.__dict__.get("__init__")
        if init is None:
            continue
        if not str(getattr(klass, "__module__", "")).startswith("gendgrl"):
            return None  # e.g. LightningModule(*args, **kwargs): cannot tell
        parameters = list(inspect.signature(init).parameters.values())[1:]  # without self
        named = (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)
        names |= {p.name for p in parameters if p.kind in named}
        if not any(p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters):
            return names
    return None


def check_algo_keys(cfg: DictConfig) -> None:
    """Keys under `algo` that nothing reads (a typo'd `+algo.learning_rat=0.1`) are refused."""
    from hydra.utils import get_class

    algo = cfg.get("algo")
    if algo is None:
        return
    for key in algo.keys():
        if key not in ALGO_KEYS:
            close = difflib.get_close_matches(str(key), list(ALGO_KEYS), n=1)
            hint = f"did you mean algo.{close[0]}? " if close else ""
            raise ConfigError(
                f"algo.{key}: not a key of an algorithm's config (a typo?); {hint}its keys are "
                f"{', '.join(ALGO_KEYS)}; the model's values go under algo.module (e.g. algo.module.lr)"
            )
    for name in MODULE_KEYS:
        module = algo.get(name)
        if not OmegaConf.is_dict(module) or "_target_" not in module:
            continue
        try:
            cls = get_class(module._target_)
        except Exception as exc:  # ImportError, a name that is not there
            raise ConfigError(
                f"algo.{name}._target_={module._target_!r} cannot be imported ({exc})"
            ) from None
        accepted = constructor_parameters(cls)
        if accepted is None:
            continue
        for key in module.keys():
            if key in HYDRA_KEYS or key in accepted:
                continue
            close = difflib.get_close_matches(str(key), sorted(accepted), n=1)
            hint = f"did you mean algo.{name}.{close[0]}? " if close else ""
            raise ConfigError(
                f"algo.{name}.{key}: {cls.__name__} has no parameter {key!r} (a typo?); {hint}its "
                f"parameters are {', '.join(sorted(accepted))}"
            )


def check_batch_size(datamodule: Any, cfg: DictConfig) -> None:
    """A batch larger than the selected data is the whole selection every time: said, once, as a warning."""
    selection = getattr(datamodule, "selection", None)
    batch = getattr(datamodule, "batch_size", None)
    if selection is None or not isinstance(batch, int):
        return
    available = int(selection.num_transitions)
    if batch > available:
        log.warning(
            "the batch size %d (algo.batch_size) is larger than the %d transitions selected from %s: every "
            "batch is all %d of them; pass algo.batch_size=%d or less to draw minibatches",
            batch, available, getattr(datamodule, "store_dir", "the dataset"), available, available,
        )  # fmt: skip


# ------------------------------------------------------------------------------------------ ckpt_path=last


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
