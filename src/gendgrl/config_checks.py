"""Start-up step 1 (gendgrl.train): every check of a composed training config that needs no data, no hardware
and no file, before anything is loaded or written. A bad value is a `ConfigError` (one line, exit 2).

:func:`validate` runs, in order:

* the value table (gendgrl.config_schema: every value's type and range, the level splits);
* what needs the classes: the algorithm supports the env, the dataset is the env's, `dataset.batch_kind` is
  the algorithm's, `final_eval.splits` are defined, WebShop's `env.search`/`env.tagger` (and no
  `final_eval.also_action_selection`: Procgen's only);
* what a run config cannot be: an experiment of another command, a variant with its base's name, unknown
  preemption signals;
* `algo.webshop_module.encoder_layers`: no more than the encoder has;
* the keys under `algo`, so a typo in a `+` key is refused instead of ignored. The extension points, the
  keys that may be added with `+`, are:

  - under `algo`: the keys of :data:`ALGO_KEYS` (what the project reads from an algorithm's config);
  - under `algo.module` / `algo.webshop_module`: any parameter of the constructor of its `_target_` (and
    of the classes that constructor passes ``**kwargs`` to), e.g. ``+algo.module.max_weight=50`` for IQL,
    and Hydra's instantiation keys (``_target_``, ``_convert_``, ...). A class of your own (``_target_``)
    brings its own parameters; one whose constructor takes ``**kwargs`` all the way up accepts any key.

Once the data is open (step 4), :func:`check_batch_size` compares the batch size with it: larger than the
selected transitions, every batch is the whole selection; that is said in a warning (not an error: a small
selection, e.g. one episode per level, may be meant).
"""

from __future__ import annotations

import difflib
import inspect
import logging
from typing import Any

from hydra.utils import get_class
from omegaconf import DictConfig, OmegaConf

from gendgrl import config_schema
from gendgrl.errors import ConfigError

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


def validate(cfg: DictConfig) -> type:
    """Start-up step 1: everything that can be checked without data, hardware or files; returns the
    algorithm's class."""
    config_schema.check_values(cfg)  # every value's type and range, the level splits (one table)
    if cfg.env.name == "webshop":  # env.search, env.tagger: before any catalogue is loaded
        from gendgrl.envs.webshop.factory import WebShopConfigError, check_env

        try:
            check_env(cfg.env)
        except WebShopConfigError as err:
            raise ConfigError(str(err)) from err
        also = OmegaConf.select(cfg, "final_eval.also_action_selection")
        if also is not None:  # WebShop's final evaluation is played once: the key would be silently ignored
            raise ConfigError(
                f"final_eval.also_action_selection={also}: a second final evaluation by one rule is for "
                "Procgen runs only (WebShop's is played once, by algo.webshop_module.action_selection); "
                "leave it null"
            )
    algo_cls = get_class(module_config(cfg)._target_)
    if cfg.env.name not in algo_cls.supported_envs:
        raise ConfigError(
            f"algorithm {cfg.algo.name!r} does not support env {cfg.env.name!r} "
            f"(it supports: {', '.join(algo_cls.supported_envs)})"
        )
    webshop_data = str(cfg.dataset.get("_target_", "")).endswith(("webshop_data", "WebShopDataModule"))
    if webshop_data != (cfg.env.name == "webshop"):
        raise ConfigError(
            f"dataset {cfg.dataset.name!r} is {'a' if webshop_data else 'not a'} WebShop dataset but env "
            f"is {cfg.env.name!r}: pair env=webshop with dataset=webshop_*, Procgen datasets with env=procgen"
        )
    kind = cfg.dataset.get("batch_kind")
    if kind is not None and kind != algo_cls.batch_kind:  # the algorithm's batches: not a user's choice
        raise ConfigError(
            f"dataset.batch_kind={kind!r}: must be null (train.py sets it from the algorithm: "
            f"{cfg.algo.name} trains on {algo_cls.batch_kind}); leave it out"
        )
    for split in cfg.final_eval.splits:
        if split not in cfg.env.splits:
            raise ConfigError(f"final_eval.splits has {split!r}; env.splits defines {list(cfg.env.splits)}")
    check_run_config(cfg)  # an experiment of another command, a variant's name, signals
    check_config_values(cfg)  # typo'd keys under algo, encoder_layers against the encoder
    return algo_cls


def module_config(cfg: DictConfig) -> DictConfig:
    """The algorithm's LightningModule config: `algo.module`, or on WebShop the text model's
    `algo.webshop_module` (set by conf/algo_env/<algo>_webshop.yaml)."""
    if cfg.env.name != "webshop":
        return cfg.algo.module
    # protocol=paper's WebShop values create algo.webshop_module for any algorithm: without a _target_ it
    # is not a text model, and the algorithm has none
    if cfg.algo.get("webshop_module") is None or "_target_" not in cfg.algo.webshop_module:
        why = (
            "its loss needs a fixed action space, and each WebShop state has its own action set"
            if cfg.algo.name == "iql"
            else "one WebShop state is up to 512 tokens, so a causal transformer's context cannot hold "
            "several (state, action) pairs"
        )
        raise ConfigError(
            f"algorithm {cfg.algo.name!r} does not support env 'webshop' (it supports: bc, bcq, cql); as in "
            f"the paper it is left out: {why}"
        )
    return cfg.algo.webshop_module


def check_run_config(cfg: DictConfig) -> None:
    """What the value table cannot say: an experiment of another command, a
    variant's name, the preemption signals."""
    command = cfg.get("command")
    if command and command != "gendgrl-train":  # e.g. conf/experiment/ppo_reference.yaml
        experiment = OmegaConf.select(cfg, "report.experiment") or "<experiment>"
        raise ConfigError(
            f"experiment={experiment} is not trained offline: run it with `{command} -m "
            f"+experiment={experiment}`"
        )
    check_algo_name(cfg)
    from gendgrl.callbacks.preemption import parse_signals

    try:
        parse_signals(list(OmegaConf.select(cfg, "preemption.signals") or []))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def check_algo_name(cfg: DictConfig) -> None:
    """A variant file (conf/algo/<name>.yaml with ``defaults: [<base>, _self_]``) needs its own `name`:
    with its base's, its runs would share the base's run folders and its rows in the report."""
    try:
        from hydra.core.hydra_config import HydraConfig

        choice = HydraConfig.get().runtime.choices.get("algo")
    except ValueError:  # not under Hydra (tests, the API)
        return
    name = OmegaConf.select(cfg, "algo.name")
    if choice and str(choice).rsplit("/", 1)[-1] != name:
        raise ConfigError(
            f"algo={choice}: its file sets name: {name!r}, another algorithm's name; a variant needs its "
            f"own, e.g. `name: {str(choice).rsplit('/', 1)[-1]}` in algo/{choice}.yaml (below its defaults)"
        )


def check_config_values(cfg: DictConfig) -> None:
    """The keys under `algo` and the encoder's layers (see the module doc); the values' types and ranges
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
