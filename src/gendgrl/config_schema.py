"""Every user-settable value, declared once: its type and range (:data:`SCHEMA`), checked at start-up.

`gendgrl-train` (:func:`gendgrl.config_checks.validate`), `gendgrl-collect`, `gendgrl-ppo` and every
multirun, the launchers' dry run included (:class:`CheckSweepValues`, a Hydra callback that runs before any
store is prepared or job submitted), call :func:`check_values` on the composed config before any file is
written. A bad value is a :class:`~gendgrl.errors.ConfigError` of one line, ``<key>=<value>: must be
<range> (<what it is>)``; the entry points print it and exit 2.

**Adding a key**: add one line to :data:`SCHEMA` (its dotted key, as in the composed config, and a rule:
:func:`Int`, :func:`Float`, :func:`Choice`, :func:`Bool`, :func:`IntList`). A key that is absent from a
config is not checked, so one table serves the three entry points, every algorithm and every launcher:
``algo.module.<name>`` is the Procgen model's constructor parameter of whichever algorithm has it (CQL's
``alpha``, IQL's ``beta``, BCQ's ``threshold``, ...), ``algo.webshop_module.<name>`` the text model's; both
are tied to the constructors by tests/test_config_schema.py (every parameter a conf/algo file sets has a
rule). What one value cannot say (level splits that overlap, a split after its stop) is checked by
:func:`check_level_splits`.
"""

from __future__ import annotations

import importlib
import logging
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from omegaconf import DictConfig, ListConfig, OmegaConf

from gendgrl.errors import ConfigError

log = logging.getLogger(__name__)

# choices the model constructors read from here (declared once: gendgrl.algos.* import them)
ACTION_SELECTION = ("greedy", "sample", "epsilon_greedy")
TEXT_ACTION_SELECTION = ("greedy", "sample")
TARGET_UPDATES = ("hard", "polyak")
TEXT_TARGET_UPDATES = ("webshop", "hard", "polyak")
ENCODERS = ("impala", "small")
RESIDUAL_BLOCKS = ("official", "textbook")
STEP_SCHEDULES = ("lightning", "original")
# PPO's and the collector's inference precision (auto = bf16 only where native: AMX/AVX512-BF16, GPU >= sm80)
POLICY_PRECISIONS = ("auto", "bf16", "fp32")
# `eval_action_selection` (conf/train.yaml): the rule every evaluation of a run acts by (gendgrl.evaluation)
EVAL_ACTION_SELECTION = ("auto", "algorithm", "greedy", "sample", "epsilon_greedy")
# `final_eval.train_levels`: the levels the "train" split is evaluated on
TRAIN_LEVELS = ("data", "split")
SYNTHETIC_FRAMES = ("pattern", "random")
# evaluation seeds are seed * 1000 + 17 + split index, and procgen's rand_seed is an int32
MAX_SEED = (2**31 - 1 - 1017) // 1000
MAX_LEVEL = 2**31 - 1  # procgen level seeds are int32 (gendgrl.envs.procgen.MAX_LEVEL)
_ABSENT = object()
_INTERVAL = re.compile(r"^\s*([\[(])\s*(-?inf|[-+0-9.e]+)\s*,\s*(-?inf|[-+0-9.e]+)\s*([\])])\s*$")


@dataclass(frozen=True)
class Rule:
    """What a key accepts. `kind`: int, float, bool, choice, int_list or float_list."""

    kind: str
    meaning: str = ""
    low: float = -math.inf
    high: float = math.inf
    low_open: bool = False
    high_open: bool = False
    choices: tuple[Any, ...] | str = ()  # a tuple, or "module:NAME" read when first needed
    null: str | None = None  # what null means, when it is allowed
    also: tuple[Any, ...] = ()  # values allowed outside the range (e.g. -1: no limit)
    float_ok: bool = False  # an int key that also takes a whole float (1e6 transitions)
    when: tuple[str, Any] | None = None  # (key, value): the rule holds only where that key has that value

    def applies(self, cfg: DictConfig | None) -> bool:
        return self.when is None or cfg is None or OmegaConf.select(cfg, self.when[0]) == self.when[1]

    def valid_choices(self) -> tuple[Any, ...]:
        if isinstance(self.choices, str):
            module, name = self.choices.split(":")
            return tuple(getattr(importlib.import_module(module), name))
        return self.choices

    def accepts(self, value: Any) -> bool:
        if value is None:
            return self.null is not None
        if value in self.also and not isinstance(value, bool):
            return True
        if self.kind == "bool":
            return isinstance(value, bool)
        if self.kind == "choice":
            return isinstance(value, str) and value in self.valid_choices()
        if self.kind in ("int_list", "float_list"):
            items = list(value) if isinstance(value, list | tuple | ListConfig) else None
            return bool(items) and all(self._in_range(v, integer=self.kind == "int_list") for v in items)
        return self._in_range(value, integer=self.kind == "int")

    def _in_range(self, value: Any, integer: bool) -> bool:
        if isinstance(value, bool) or not isinstance(value, int | float):
            return False
        if integer and not isinstance(value, int) and not (self.float_ok and float(value).is_integer()):
            return False
        if not math.isfinite(value):
            return False
        above = value > self.low if self.low_open else value >= self.low
        below = value < self.high if self.high_open else value <= self.high
        return above and below

    def describe(self) -> str:
        """e.g. ``a finite number in (0, 1] (the learning rate)``, ``an integer >= 1, or null (...)``"""
        if self.kind == "bool":
            text = "true or false"
        elif self.kind == "choice":
            text = "one of " + ", ".join(map(str, self.valid_choices()))
        else:
            what = {
                "int": "an integer",
                "float": "a finite number",
                "int_list": "a list of integers",
                "float_list": "a list of numbers",
            }
            text = f"{what[self.kind]} {self._interval()}".rstrip()
        if self.meaning:
            text += f" ({self.meaning})"
        text += "".join(f", or {value}" for value in self.also)
        if self.null is not None:
            text += f", or null ({self.null})"
        return text

    def _interval(self) -> str:
        def bound(x: float) -> str:
            if math.isinf(x):
                return "inf"
            return str(int(x)) if x.is_integer() else f"{x:g}"  # 2147483647, not 2.14748e+09

        if math.isinf(self.low) and math.isinf(self.high):
            return ""
        if math.isinf(self.high):
            return f"> {bound(self.low)}" if self.low_open else f">= {bound(self.low)}"
        left, right = "(" if self.low_open else "[", ")" if self.high_open else "]"
        return f"in {left}{bound(self.low)}, {bound(self.high)}{right}"

    def problem(self, key: str, value: Any) -> str | None:
        """The one-line message for a bad `value` of `key`, or None when it is accepted."""
        if self.accepts(value):
            return None
        shown = "null" if value is None else repr(value)
        return f"{key}={shown}: must be {self.describe()}"


def _interval(text: str) -> dict[str, Any]:
    match = _INTERVAL.match(text)
    if not match:
        raise ValueError(f"not an interval: {text!r} (write e.g. '[1, inf)' or '(0, 1]')")
    left, low, high, right = match.groups()
    return {"low": float(low), "high": float(high), "low_open": left == "(", "high_open": right == ")"}


def Int(interval: str = "[1, inf)", meaning: str = "", **more: Any) -> Rule:  # noqa: N802 - a rule's name
    return Rule("int", meaning, **_interval(interval), **more)


def Float(interval: str, meaning: str = "", **more: Any) -> Rule:  # noqa: N802
    return Rule("float", meaning, **_interval(interval), **more)


def Choice(choices: tuple[Any, ...] | str, meaning: str = "", **more: Any) -> Rule:  # noqa: N802
    return Rule("choice", meaning, choices=choices, **more)


def Bool(meaning: str = "") -> Rule:  # noqa: N802
    return Rule("bool", meaning)


def IntList(interval: str = "[1, inf)", meaning: str = "", **more: Any) -> Rule:  # noqa: N802
    return Rule("int_list", meaning, **_interval(interval), **more)


def FloatList(interval: str, meaning: str = "") -> Rule:  # noqa: N802
    return Rule("float_list", meaning, **_interval(interval))


def _models(name: str, rule: Rule) -> dict[str, Rule]:
    """The same rule for the Procgen model (algo.module) and the WebShop text model (algo.webshop_module)."""
    return {f"algo.module.{name}": rule, f"algo.webshop_module.{name}": rule}


PROCGEN = ("env.name", "procgen")
WEBSHOP = ("env.name", "webshop")
LR = Float("(0, 1]", "the learning rate; the paper's runs use 1e-5 to 5e-4")
GAMMA = Float("[0, 1]", "the discount factor; the paper's 0.99")
EPSILON = Float("[0, 1]", "the chance of a random action under epsilon_greedy")
TAU = Float("(0, 1]", "polyak: θ' ← τθ + (1−τ)θ' every update")

# key (as in the composed config) -> its rule. Keys a config does not have are not checked.
SCHEMA: dict[str, Rule] = {
    # ----- run (train.py, collect.py, PPO)
    "seed": Int(f"[0, {MAX_SEED}]", "evaluation seeds are seed x 1000 + 17 + split, an int32"),
    "threads": Int(meaning="torch threads", null="one per CPU this process may use"),
    "env_threads": Int(meaning="procgen's stepping threads", null="min(4, cores)"),
    "overwrite": Bool("start the run folder again"),
    "resume": Bool("continue an unfinished PPO run"),
    "final_eval.episodes": Int(meaning="evaluation episodes per split; the paper evaluates 100"),
    "final_eval.num_envs": Int(meaning="parallel evaluation environments"),
    "final_eval.checkpoint": Choice(("best", "last"), "best by val/return, or the last epoch's"),
    "final_eval.action_selection": Choice(("sample", "greedy"), "how PPO acts in its final evaluation"),
    "final_eval.train_levels": Choice(
        TRAIN_LEVELS, "data: the training levels the data covers; split: all of env.splits.train"
    ),
    "final_eval.also_action_selection": Choice(
        ACTION_SELECTION,
        "a second final evaluation of the same checkpoint, on the same splits and levels, by this rule",
        null="none",
    ),
    "eval_action_selection": Choice(
        EVAL_ACTION_SELECTION, "auto: each algorithm's own, sampling on one level; or one rule for all"
    ),
    # ----- environment
    "env.name": Choice(("procgen", "webshop")),
    "env.game": Choice("gendgrl.envs.procgen:GAMES", "a Procgen game", when=PROCGEN),
    "env.distribution_mode": Choice(
        "gendgrl.envs.procgen:DISTRIBUTION_MODES", "the paper uses easy", when=PROCGEN
    ),
    "env.normalization": Choice("gendgrl.envs.procgen:NORMALIZATION", "return constants", when=PROCGEN),
    "env.max_episode_steps": Int(meaning="steps before an evaluation episode is cut", null="the game's own"),
    "env.num_actions": Int(meaning="procgen has 15", when=PROCGEN),  # WebShop: each page has its own
    "env.test_levels_may_overlap": Bool("true: test levels may also be train/val levels (single-level)"),
    "env.val_levels_may_overlap": Bool("true: validation levels may also be train levels (single-level)"),
    "env.num_products": Int(
        meaning="the catalogue's products", null="all of the real catalogue", when=WEBSHOP
    ),
    "env.catalogue_seed": Int("[0, inf)", "seeds the generated catalogue", when=WEBSHOP),
    "env.price_seed": Int("[0, inf)", "seeds the prices", when=WEBSHOP),
    "env.human_goals": Bool("the paper's human instructions"),
    "env.step_limit": Int(meaning="steps before a WebShop episode ends without a purchase", when=WEBSHOP),
    "env.reduce_actions": Bool("the baselines' cut of long action lists during rollouts"),
    "env.eval_goals": Int(meaning="final-evaluation goals per split", null="all", when=WEBSHOP),
    "env.val_goals": Int(meaning="validation goals during training", null="all", when=WEBSHOP),
    # ----- algorithm (conf/algo/*.yaml, algo_env, algo_dataset)
    "algo.batch_size": Int(meaning="transitions per batch"),
    "algo.epochs": Int("[1, inf)", "the epoch budget; -1: until early stopping", also=(-1,)),
    "algo.bf16_validated": Bool("whether precision=auto may choose bf16"),
    "algo.precision": Choice("gendgrl.hardware:PRECISIONS", "trainer precision"),
    **_models("lr", LR),
    **_models("gamma", GAMMA),
    **_models("epsilon", EPSILON),
    **_models("tau", TAU),
    **_models("target_update_freq", Int(meaning="updates between target copies")),
    **_models("alpha", Float("[0, inf)", "CQL's weight of E[logsumexp Q - Q(s, a_data)]")),
    **_models("threshold", Float("[0, 1)", "BCQ keeps a' where G(a'|s) / max G > threshold")),
    **_models("weight_decay", Float("[0, inf)", "AdamW's weight decay")),
    "algo.module.num_actions": Int(meaning="the game's action count", when=PROCGEN),
    "algo.module.hidden": Int(meaning="units of the hidden layer"),
    "algo.module.residual_block": Choice(RESIDUAL_BLOCKS),
    "algo.module.encoder": Choice(ENCODERS, "impala = the paper's; small = tests"),
    "algo.module.action_selection": Choice(ACTION_SELECTION),
    "algo.module.target_update": Choice(TARGET_UPDATES),
    "algo.module.scale_pixels": Bool("frames / 255"),
    "algo.module.channels_last": Bool("NHWC convolutions"),
    "algo.module.beta": Float("[0, inf)", "IQL's inverse temperature of exp(beta * A)"),
    "algo.module.expectile": Float("(0, 1)", "IQL's expectile of V"),
    "algo.module.max_weight": Float("(0, inf)", "IQL's clip of the advantage weights"),
    "algo.module.context_len": Int(meaning="steps in a transformer's window; the paper uses 5, 10 or 30"),
    "algo.module.n_layer": Int(meaning="transformer layers"),
    "algo.module.n_head": Int(meaning="attention heads (n_embd must be a multiple)"),
    "algo.module.n_embd": Int(meaning="embedding width"),
    "algo.module.cnn_channels": IntList(meaning="the Nature CNN's three stage channels"),
    "algo.module.dropout": Float("[0, 1)", "dropout probability"),
    "algo.module.max_timestep": Int(meaning="timesteps with their own embedding"),
    "algo.module.betas": FloatList("[0, 1)", "AdamW's betas"),
    "algo.module.grad_clip": Float("(0, inf)", "gradient norm clip", null="no clipping"),
    "algo.module.warmup_tokens": Int("[0, inf)", "tokens of linear warm-up", float_ok=True),
    "algo.module.decay_tokens": Int(
        meaning="tokens to the floor", null="6 x transitions x context", float_ok=True
    ),
    "algo.module.lr_floor": Float("[0, 1]", "the cosine schedule's floor, x lr"),
    "algo.module.return_multiplier": Float("(0, inf)", "R_0 = max data return x this"),
    "algo.module.target_return": Float("(-inf, inf)", "DT's R_0", null="from return_multiplier"),
    "algo.module.rtg_scale": Float("(0, inf)", "returns-to-go are divided by it"),
    "algo.module.return_loss_weight": Float("[0, inf)", "weight of the next-return MSE (DT only)"),
    "algo.webshop_module.encoder_layers": Int(meaning="the encoder's first N layers", null="all of them"),
    "algo.webshop_module.action_selection": Choice(TEXT_ACTION_SELECTION),
    "algo.webshop_module.target_update": Choice(TEXT_TARGET_UPDATES),
    "algo.webshop_module.lr_schedule": Choice(("linear", "constant")),
    "algo.webshop_module.step_schedule": Choice(STEP_SCHEDULES),
    "algo.webshop_module.rollout_action_tokens": Int("[1, 512]", "tokens an action is cut to when acting"),
    # ----- data and training loop
    "dataset.batch_size": Int(meaning="transitions per batch"),
    "dataset.steps_per_epoch": Int(meaning="training steps per epoch", null="one pass over the data"),
    "dataset.selection.num_transitions": Int(meaning="transitions drawn", null="all", float_ok=True),
    "dataset.selection.episodes_per_level": Int(meaning="episodes kept per level", null="all"),
    # a {start, stop} range instead of a list is checked by check_level_splits
    "dataset.selection.levels": IntList(f"[0, {MAX_LEVEL}]", "the levels kept", null="all"),
    "dataset.selection.how": Choice(
        "gendgrl.data.selection:SELECTION_ORDERS", "random episodes, or the highest returns first"
    ),
    "dataset.selection.whole_episodes": Bool("keep the last episode whole (the official DT loader)"),
    "dataset.synthetic.num_episodes": Int(meaning="synthetic episodes"),
    "dataset.synthetic.min_len": Int(meaning="the shortest synthetic episode, in steps"),
    "dataset.synthetic.max_len": Int(meaning="the longest synthetic episode, in steps (>= min_len)"),
    "dataset.synthetic.seed": Int("[0, inf)", "seeds the synthetic episodes"),
    "dataset.synthetic.frames": Choice(SYNTHETIC_FRAMES, "the synthetic frames' content"),
    # dataset.synthetic.levels (a count, a list or a {start, stop} range) is checked by check_relations
    "dataset.in_memory": Bool("read the whole store into memory"),
    "dataset.skip_bad": Bool("convert on first use without the episode files that fail the checks"),
    "trainer.accumulate_grad_batches": Int(meaning="batches per optimizer step"),
    "trainer.log_every_n_steps": Int(meaning="steps between logged metrics"),
    "trainer.num_sanity_val_steps": Int("[0, inf)", "Lightning's sanity validation batches", also=(-1,)),
    "trainer.deterministic": Rule(
        "bool", "deterministic algorithms; warn: warn where there are none", also=("warn",)
    ),
    "trainer.enable_progress_bar": Bool("Lightning's progress bar"),
    "callbacks.webshop_evaluation.every_n_epochs": Int(meaning="epochs between WebShop validations"),
    "trainer.max_epochs": Int(
        "[1, inf)", "a run of 0 epochs has no checkpoint to evaluate; -1: until early stopping", also=(-1,)
    ),
    "callbacks.online_evaluation.episodes": Int(meaning="validation episodes per evaluation"),
    "callbacks.online_evaluation.num_envs": Int(meaning="parallel validation environments"),
    "callbacks.online_evaluation.every_n_epochs": Int(meaning="epochs between validations"),
    "callbacks.early_stopping.patience": Int("[0, inf)", "evaluations without improvement"),
    "callbacks.early_stopping.min_delta": Float("[0, inf)", "the improvement that counts"),
    # ----- collect.py
    "num_envs": Int(meaning="parallel collecting environments"),
    "action_selection": Choice(("sample", "greedy"), "how the behaviour policy acts"),
    "format": Choice(("npz", "npy"), "the episode container"),
    "obs_layout": Choice(("hwc", "chw")),
    "obs_dtype": Choice(("uint8", "float32")),
    "compress": Bool("compress the episode files"),
    "finish_running": Bool("keep the episodes running at the size limit"),
    "build_store": Bool("convert the episodes into a store right away"),
    "progress": Bool("show a progress bar"),
    "precision": Choice(POLICY_PRECISIONS, "the policy's precision (collect.py, PPO)"),
    "recipe.num_transitions": Int(meaning="transitions to collect", null="episodes_per_level", float_ok=True),
    "recipe.episodes_per_level": Int(meaning="episodes per level", null="num_transitions"),
    # ----- PPO (conf/ppo.yaml)
    "log_every_updates": Int(meaning="updates between log lines"),
    "ppo.total_env_steps": Int(meaning="environment steps", float_ok=True),
    "ppo.num_envs": Int(meaning="parallel environments"),
    "ppo.num_steps": Int(meaning="rollout length per environment"),
    "ppo.num_minibatches": Int(meaning="minibatches per update epoch"),
    "ppo.update_epochs": Int(meaning="epochs per rollout"),
    "ppo.gamma": GAMMA,
    "ppo.gae_lambda": Float("[0, 1]", "GAE's lambda"),
    "ppo.clip_coef": Float("(0, inf)", "the policy ratio's clip"),
    "ppo.clip_value": Bool("clip the value loss"),
    "ppo.ent_coef": Float("[0, inf)", "entropy bonus weight"),
    "ppo.vf_coef": Float("[0, inf)", "value loss weight"),
    "ppo.lr": LR,
    "ppo.adam_eps": Float("(0, 1)", "Adam's epsilon"),
    "ppo.max_grad_norm": Float("(0, inf)", "gradient norm clip"),
    "ppo.normalize_returns": Bool("normalize returns"),
    "model.channels": IntList(meaning="IMPALA stage channels"),
    "model.hidden": Int(meaning="units of the hidden layer"),
    "model.residual_block": Choice(RESIDUAL_BLOCKS),
    "checkpoint.every_updates": Int(meaning="updates between scored checkpoints"),
    "checkpoint.score_episodes": Int(meaning="episodes that score a checkpoint"),
    "checkpoint.score_num_envs": Int(meaning="parallel scoring environments"),
    # ----- multirun launchers (conf/hydra/launcher/*.yaml): checked by CheckSweepValues
    "hydra.launcher.n_jobs": Int("[1, inf)", "runs at a time on this machine; -1: one per CPU", also=(-1,)),
    "hydra.launcher.gpus_per_node": Int("[0, inf)", "GPUs per job", null="none"),
    "hydra.launcher.nodes": Int(meaning="nodes per job", null="1"),
    "hydra.launcher.cpus_per_task": Int(meaning="CPUs per job", null="the cluster's default"),
    "hydra.launcher.mem_gb": Float("(0, inf)", "memory per job", null="the cluster's default"),
    "hydra.launcher.timeout_min": Float("(0, inf)", "a job's time limit in minutes"),
    "hydra.launcher.array_parallelism": Int(meaning="jobs of the sweep running at once"),
    "hydra.launcher.max_array_size": Int(meaning="the cluster's MaxArraySize", null="read from scontrol"),
    "hydra.launcher.runs_per_gpu": Int(meaning="runs packed into one job per GPU"),
    "hydra.launcher.max_num_timeout": Int("[0, inf)", "requeues after a time limit"),
    "hydra.launcher.signal_delay_s": Int("[0, inf)", "seconds between the signal and the kill"),
    "hydra.launcher.dry_run": Bool("print the plan, submit nothing"),
}


def check_value(key: str, value: Any, cfg: DictConfig | None = None) -> None:
    """Raise the ConfigError of `key` for a bad `value` (keys without a rule accept anything); `cfg` is
    the config a rule's `when` is read from."""
    rule = SCHEMA.get(key)
    message = rule.problem(key, value) if rule is not None and rule.applies(cfg) else None
    if message:
        raise ConfigError(message)


def check_values(cfg: DictConfig, keys: Iterable[str] | None = None) -> None:
    """Every rule of :data:`SCHEMA` whose key `cfg` has (the hydra.launcher keys only where the config
    carries Hydra's node), then the level splits; the first bad value is a ConfigError."""
    for key in SCHEMA if keys is None else keys:
        value = OmegaConf.select(cfg, key, default=_ABSENT)
        if value is _ABSENT or isinstance(value, DictConfig):
            continue  # e.g. collect.py's `checkpoint` (a file) is not PPO's checkpoint group
        check_value(key, value, cfg)
    check_level_splits(cfg)
    check_relations(cfg)


# ------------------------------------------------------------------------------------------ relations


# the keys of dataset.synthetic: write_synthetic_episodes' parameters but its folder (a test checks both)
SYNTHETIC_KEYS = (
    "num_episodes", "levels", "min_len", "max_len", "seed", "fmt", "obs_layout", "obs_dtype", "compress",
    "frames", "frame_shape",
)  # fmt: skip


def check_relations(cfg: DictConfig) -> None:
    """What ties two values together, or a value of several forms: checked with the table, before any file
    is written (these used to surface as tracebacks in the model's or the dataset's constructor)."""
    module = OmegaConf.select(cfg, "algo.module")
    if isinstance(module, DictConfig):
        n_head, n_embd = module.get("n_head"), module.get("n_embd")
        if isinstance(n_head, int) and isinstance(n_embd, int) and n_head > 0 and n_embd % n_head:
            raise ConfigError(
                f"algo.module.n_head={n_head}: must divide algo.module.n_embd={n_embd} (each head gets "
                f"n_embd / n_head dimensions); e.g. algo.module.n_head={_divisor_near(n_embd, n_head)}"
            )
        channels = module.get("cnn_channels")
        if channels is not None and len(channels) != 3:
            raise ConfigError(
                f"algo.module.cnn_channels={list(channels)}: must be a list of 3 integers >= 1 "
                "(the Nature CNN's three stage channels)"
            )
    synthetic = OmegaConf.select(cfg, "dataset.synthetic")
    if isinstance(synthetic, DictConfig):
        unknown = sorted(set(synthetic) - set(SYNTHETIC_KEYS))
        if unknown:  # write_synthetic_episodes' parameters: another key would fail after the rebuild began
            raise ConfigError(
                f"dataset.synthetic.{unknown[0]}: not a parameter of the synthetic episodes (a typo?); they "
                f"are {', '.join(SYNTHETIC_KEYS)}"
            )
        low, high = synthetic.get("min_len"), synthetic.get("max_len")
        if isinstance(low, int) and isinstance(high, int) and low > high:
            raise ConfigError(
                f"dataset.synthetic.min_len={low}: must be at most dataset.synthetic.max_len={high} "
                "(episode lengths are drawn from [min_len, max_len])"
            )
        levels = synthetic.get("levels")
        key = "dataset.synthetic.levels"
        if OmegaConf.is_dict(levels):
            _split_range(key, levels)
        elif OmegaConf.is_list(levels):
            _check_list(key, levels)
        elif levels is not None:
            message = Int(meaning="levels 0..N-1").problem(key, levels)
            if message:
                raise ConfigError(message + ", or a list of levels, or {start, stop}")


def _check_list(key: str, levels: Any) -> None:
    message = IntList(f"[0, {MAX_LEVEL}]", "the levels").problem(key, list(levels))
    if message:
        raise ConfigError(message)


def _divisor_near(n: int, k: int) -> int:
    return min((d for d in range(1, n + 1) if n % d == 0), key=lambda d: (abs(d - k), -d))


# ------------------------------------------------------------------------------------------ level splits


def _split_range(key: str, spec: Any) -> tuple[int, int] | None:
    """[start, stop) of a Procgen level split, its values checked; None for an any-level split."""
    if not OmegaConf.is_dict(spec) and not isinstance(spec, dict):
        raise ConfigError(f"{key}={spec!r}: must be a level range {{start: <level>, stop: <level or null>}}")
    start, stop = spec.get("start"), spec.get("stop")
    bounds = Rule("int", low=0, high=MAX_LEVEL)
    if not bounds.accepts(start):
        raise ConfigError(f"{key}.start={start!r}: must be an integer in [0, {MAX_LEVEL}] (the first level)")
    if stop is not None and not bounds.accepts(stop):
        raise ConfigError(
            f"{key}.stop={stop!r}: must be an integer in [1, {MAX_LEVEL}], or null (every level from start)"
        )
    stop = MAX_LEVEL if stop is None else stop
    if not start < stop:
        raise ConfigError(
            f"{key}: start={start} must be below stop={spec.get('stop')} (the levels are [start, stop)); "
            f"e.g. {key}.stop={start + 1} or {key}.stop=null"
        )
    return None if spec.get("any_level", False) else (start, stop)


def _shown(levels: tuple[int, int]) -> str:
    return f"[{levels[0]}, {'inf' if levels[1] == MAX_LEVEL else levels[1]})"


def check_level_splits(cfg: DictConfig) -> None:
    """Procgen level splits: each 0 <= start < stop, and test levels disjoint from train and val ones,
    unless the test is the official any-level one (protocol=paper: env.splits.test.any_level=true) or
    `env.test_levels_may_overlap=true` says so (the single-level experiments test on their training level),
    and validation levels disjoint from train ones unless `env.val_levels_may_overlap=true`.
    A collection recipe's levels (`recipe.levels`) and a selection's range (`dataset.selection.levels`)
    get the same order check."""
    selected = OmegaConf.select(cfg, "dataset.selection.levels")
    if OmegaConf.is_dict(selected):  # a list is SCHEMA's
        _split_range("dataset.selection.levels", selected)
    env = cfg.get("env")
    if env is None or env.get("name") != "procgen":
        return
    splits = env.get("splits") or {}
    ranges = {name: _split_range(f"env.splits.{name}", spec) for name, spec in splits.items()}
    if OmegaConf.select(cfg, "recipe.levels") is not None:
        _split_range("recipe.levels", cfg.recipe.levels)
    train, val = ranges.get("train"), ranges.get("val")
    if train is not None and val is not None and _overlap(train, val):
        if not env.get("val_levels_may_overlap", False):
            raise ConfigError(
                f"env.splits.val={_shown(val)} overlaps env.splits.train={_shown(train)}: the checkpoint "
                "would be selected on levels it trained on; pass "
                f"env.splits.val.start={train[1]} (and a stop above it), or "
                "env.val_levels_may_overlap=true to mean it (the single-level experiments validate on "
                "their training level)"
            )
    test = ranges.get("test")
    if test is None or env.get("test_levels_may_overlap", False):
        return
    for other in ("train", "val"):
        levels = ranges.get(other)
        if levels is not None and _overlap(test, levels):
            first_unseen = max(r[1] for name, r in ranges.items() if r is not None and name != "test")
            raise ConfigError(
                f"env.splits.test={_shown(test)} overlaps env.splits.{other}={_shown(levels)}: a "
                "generalization gap needs test levels never trained on; pass "
                f"env.splits.test.start={first_unseen}, or protocol=paper (the official any-level test), "
                "or env.test_levels_may_overlap=true to mean it"
            )


def _overlap(a: tuple[int, int], b: tuple[int, int]) -> bool:
    return a[0] < b[1] and b[0] < a[1]


# ------------------------------------------------------------------------------------------ multiruns


def sweep_values(config: DictConfig) -> list[tuple[str, Any]]:
    """Every (key, value) the jobs of a multirun set, from the command line and `hydra.sweeper.params`
    (each value of a sweep once: no job is composed)."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    params = OmegaConf.select(config, "hydra.sweeper.params") or {}
    arguments = [f"{k}={v}" for k, v in params.items()] + list(config.hydra.overrides.task)
    pairs = []
    for override in OverridesParser.create().parse_overrides(arguments):
        if override.is_delete():
            continue
        try:
            values = list(override.sweep_iterator()) if override.is_sweep_override() else [override.value()]
        except Exception:  # noqa: BLE001 - e.g. a glob over config groups: groups have no rule here
            continue
        pairs += [(override.key_or_group, v) for v in values]
    return pairs


def check_sweep(config: DictConfig) -> None:
    """A multirun's values, before any store is prepared or job submitted (a dry run included): the
    composed config (its launcher's values, the command line's), then every value of every swept key."""
    check_values(config)
    for key, value in sweep_values(config):
        check_value(key.lstrip("+~"), value, config)


try:
    from hydra.experimental.callback import Callback
except ImportError:  # pragma: no cover - Hydra is a dependency
    Callback = object  # type: ignore[misc,assignment]


class CheckSweepValues(Callback):
    """conf/hydra/default.yaml's first callback: a multirun with a bad value stops with one line, exit 2."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            check_sweep(config)
        except ConfigError as exc:
            log.error("ConfigError: %s", exc)
            raise SystemExit(2) from None
