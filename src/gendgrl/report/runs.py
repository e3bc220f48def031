"""Find the runs under some folders, finished or not, tell their settings apart, check each sweep is complete.

A run folder is one with a results.json (finished), or with a `.hydra/` or config_resolved.yaml but no
results.json (failed, still running, or its results were deleted). Runs are grouped into blocks, one per
(experiment, dataset) (`report.experiment` of conf/experiment/*.yaml; the dataset's name otherwise).

A run's **setting** is its algorithm (a variant file is its own algorithm), its **variant** and its point x
on a scaling curve (`report.x`, when the block has several). The variant is every value that differs
between the runs of one algorithm in a block: all of a run's configuration (config_resolved.yaml, and the
overrides it was started with) is compared, not a fixed set of keys, so a swept alpha, a hand-given learning
rate or an edited config file each make their own variant, labelled by what differs (`cql α=4`). Left out
are only the values that name the cell (game, seed), say where files go (paths, loggers), or do not change
what is learnt (threads, progress bars). Two finished runs of one cell are duplicates: they differ in
nothing but their folder (the job number of a repeated sweep), and the report says which it uses.

A block's expected grid is every setting x every game x every seed seen in it; a cell of that grid without
a finished run is missing or unfinished, and is never averaged over silently.
"""

from __future__ import annotations

import json
import math
import os
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from omegaconf import OmegaConf

import gendgrl  # noqa: F401  (registers the config resolvers the run configs use)
from gendgrl.utils import atomic_write_bytes, atomic_write_json, recorded_path

ONLINE = "online"  # the dataset name of runs without one (PPO)
# Config keys that are never part of a variant: the cell (game, seed), the grouping (algorithm, dataset,
# experiment), where things are written, and what does not change what is learnt. NOT_SETTINGS_BELOW are
# left out with everything below them.
NOT_SETTINGS = frozenset(
    {
        "seed",
        "env.game",
        "algo",  # the override algo=<name> (algo.* are the algorithm's values)
        "algo.name",
        "algo.family",
        "dataset",
        "dataset.name",
        "experiment",
        "command",
        "task_name",
        "threads",
        "env_threads",
        "trainer.accelerator",  # where it ran (auto and cpu resolve alike on a CPU): not what it learnt
        "trainer.devices",
        "device",
        "ckpt_path",
        "overwrite",
        "resume",
        "log_every_updates",
        "protocol.dir_suffix",
        "dataset.fetch_hint",
        "dataset.in_memory",
        "trainer.enable_progress_bar",
        "trainer.default_root_dir",
        "trainer.log_every_n_steps",
    }
)
NOT_SETTINGS_BELOW = (
    "report",
    "paths",
    "hydra",
    "logger",
    "preemption",
    "callbacks.progress_bar",
    "callbacks.learning_rate_monitor",
)
# Short names in labels: the last part of a key, these in Greek as the paper writes them
# the paper's column order: settings sort by it (setting_order), tables and figures follow; other algorithms
# (and PPO) come after
ALGO_ORDER = ("bc", "bct", "dt", "bcq", "cql", "iql")
GREEK = {"alpha": "α", "beta": "β", "gamma": "γ", "tau": "τ", "epsilon": "ε", "lambda": "λ"}
MISSING = "∅"  # a key one run's config does not have (e.g. below a callback another run removed)


class IncompleteSweepError(RuntimeError):
    pass


class ReportInputError(ValueError):
    """A folder or file the report cannot read; the message names it and what to do."""


@dataclass
class Run:
    path: Path
    algo: str
    dataset: str
    game: str
    seed: int
    experiment: str
    curve: str | None = None
    x: float | None = None
    x_label: str | None = None  # `report.x_label`: the curve's axis
    title: str | None = None  # `report.title`: the curve's figure title (an ablation's own)
    protocol: str = "default"
    family: str = ""  # the algorithm's family (`algo.family`: cql for a variant file of cql)
    overrides: list[str] = field(default_factory=list)
    settings: dict[str, str] = field(default_factory=dict)  # key -> JSON text of its value
    results: dict[str, Any] | None = None  # None: no results.json
    variant: str = ""  # the label of what differs, e.g. "α=4"
    variant_items: dict[str, str] = field(default_factory=dict)  # full key -> value text
    variant_order: tuple = ()
    x_varies: bool = False  # the block has runs at several x: x is part of the setting

    @property
    def finished(self) -> bool:
        return self.results is not None

    @property
    def block(self) -> tuple[str, str]:
        return (self.experiment, self.dataset)

    @property
    def setting(self) -> tuple[str, str, float | None]:
        return (self.algo, self.variant, self.x if self.x_varies else None)

    def split(self, name: str) -> dict[str, Any] | None:
        return (self.results or {}).get("splits", {}).get(name)


def setting_label(setting: tuple[str, str, float | None]) -> str:
    """`cql`, `cql α=4`, `cql α=4 @ 500`."""
    algo, variant, x = setting
    label = algo + (f" {variant}" if variant else "")
    return label + (f" @ {format_x(x)}" if x is not None else "")


def format_x(x: float | None) -> str:
    if x is None:
        return ""
    if x >= 1e6:
        return f"{x / 1e6:.3g}M"  # 1M, 5M, 10M; a collected dataset's 1,000,123 transitions is 1M too
    if x >= 1e4:
        return f"{x / 1e3:.3g}k"
    return f"{x:g}"


# ------------------------------------------------------------------------------------------ reading


def _yaml(path: Path) -> Any:
    return yaml.load(path.read_text(), Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def _read_config(folder: Path) -> Any:
    """config_resolved.yaml as plain values (PyYAML's C loader: a sweep has thousands of them), else
    .hydra/config.yaml (with interpolations) as an OmegaConf config, else {}. A file that is not a YAML
    mapping is a ReportInputError naming it."""
    resolved = folder / "config_resolved.yaml"
    hydra_config = folder / ".hydra" / "config.yaml"
    path = resolved if resolved.exists() else hydra_config if hydra_config.exists() else None
    if path is None:
        return {}
    try:
        cfg = _yaml(path) if path == resolved else OmegaConf.load(path)
    except (yaml.YAMLError, UnicodeDecodeError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ReportInputError(f"{path} is not valid YAML ({first}); {_FIX}") from None
    if cfg is None:
        return {}
    if not (isinstance(cfg, dict) or OmegaConf.is_dict(cfg)):
        raise ReportInputError(f"{path} holds a YAML {type(cfg).__name__}, not a run's config; {_FIX}")
    return cfg


def _select(cfg: Any, key: str, default: Any = None) -> Any:
    if isinstance(cfg, dict):
        value: Any = cfg
        for part in key.split("."):
            value = value.get(part) if isinstance(value, dict) else None
        return default if value is None else value
    try:
        value = OmegaConf.select(cfg, key, default=default, throw_on_missing=False)
    except Exception:  # an interpolation that only resolves inside the Hydra job
        return default
    return default if value is None else value


_UNRESOLVED = object()


def _resolved(node: Any) -> Any:
    """A config as plain values, resolving what resolves (.hydra/config.yaml of an unfinished run keeps
    interpolations such as ${hydra:...} that only resolve inside its job: those are left out)."""
    if not OmegaConf.is_config(node):
        return node
    try:
        return OmegaConf.to_container(node, resolve=True)
    except Exception:
        pass
    if OmegaConf.is_dict(node):
        out = {}
        for key in node.keys():
            try:
                out[key] = _resolved(node[key])
            except Exception:
                out[key] = _UNRESOLVED
        return out
    return _UNRESOLVED


def _flatten(value: Any, prefix: str, out: dict[str, Any]) -> None:
    if isinstance(value, dict) and value:
        for key, child in value.items():
            _flatten(child, f"{prefix}{key}.", out)
    elif value is not _UNRESOLVED:
        out[prefix[:-1]] = value


def _left_out(key: str) -> bool:
    return key in NOT_SETTINGS or any(key == k or key.startswith(k + ".") for k in NOT_SETTINGS_BELOW)


def _parse_override_value(text: str) -> Any:
    try:
        return int(text)
    except ValueError:
        pass
    try:
        return float(text)
    except ValueError:
        return text


def _settings(cfg: Any, overrides: list[str], protocol: str) -> dict[str, str]:
    """Every value that makes the run what it is: key -> its JSON text. The config's leaves, plus the
    overrides it does not show (runs without a full config)."""
    flat: dict[str, Any] = {}
    _flatten(_resolved(cfg), "", flat)
    flat.setdefault("protocol.name", protocol)  # hand-made or older runs: results.json's
    for override in overrides:
        key, _, value = override.partition("=")
        deleted = key.startswith("~")
        key = key.lstrip("+~")
        covered = key in flat or any(k.startswith(key + ".") for k in flat)
        if key and not covered:
            flat[key] = "(removed)" if deleted else _parse_override_value(value)
    out = {}
    for key, value in flat.items():
        if _left_out(key) or (isinstance(value, str) and os.sep in value):  # a path: where, not what
            continue
        out[key] = json.dumps(value, sort_keys=True, default=str)
    return out


RESULTS_SCHEMA_VERSIONS = (1,)  # what gendgrl.train and online/ppo write; files without one are older
_FIX = "delete it (the run then counts as unfinished) or rerun that run with overwrite=true"
SPLIT_NUMBERS = ("mean", "normalized_mean")  # what every split of a finished run has (the report reads them)


def _finite_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _read_results(path: Path) -> dict[str, Any] | None:
    """A run's results.json, or None when there is none. Refuses (ReportInputError, one line naming the
    file and the key) what cannot be a finished run's: invalid JSON, an unknown schema_version, no
    `splits`, a split without its mean or normalized_mean, NaN/inf or non-numeric returns, an empty
    `returns` list, a seed that is not an integer, an `env` or `dataset` that is not a mapping, an `algo`
    that is not a name."""
    if not path.exists():
        return None
    fix = _FIX
    try:
        results = json.loads(path.read_text())
    except (ValueError, UnicodeDecodeError) as exc:  # results are written atomically: edited or damaged
        raise ReportInputError(f"{path} is not valid JSON ({exc}); {fix}") from None
    if not isinstance(results, dict):
        raise ReportInputError(f"{path} holds a JSON {type(results).__name__}, not a run's results; {fix}")
    version = results.get("schema_version", 1)
    if version not in RESULTS_SCHEMA_VERSIONS:
        raise ReportInputError(
            f"{path} has schema_version {version!r}; this gendgrl-report reads version "
            f"{', '.join(map(str, RESULTS_SCHEMA_VERSIONS))} (written by another gendgrl?): report it with "
            f"that version, or {fix}"
        )
    splits = results.get("splits")
    if not isinstance(splits, dict) or not splits or not all(isinstance(v, dict) for v in splits.values()):
        what = "has no 'splits'" if splits is None else f"'splits' is {splits!r}, not"
        raise ReportInputError(
            f"{path}: {what} a mapping of split names to their results (a finished run has at least one); "
            f"{fix}"
        )
    check_splits(path, splits, results)
    seed = results.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise ReportInputError(f"{path}: seed is {seed!r}, not an integer; {fix}")
    for key in ("env", "dataset"):  # the report reads env.game and dataset.name from them
        if results.get(key) is not None and not isinstance(results[key], dict):
            raise ReportInputError(f"{path}: {key} is {results[key]!r}, not a mapping; {fix}")
    if results.get("algo") is not None and not isinstance(results["algo"], str):
        raise ReportInputError(f"{path}: algo is {results['algo']!r}, not an algorithm's name; {fix}")
    return results


def check_splits(path: Path, splits: dict[str, Any], results: dict[str, Any], where: str = "splits") -> None:
    """The checks of `_read_results` on each split of `splits` (a mapping of split names to mappings), its
    messages naming `where`.<split>: also for a second evaluation's splits (`also_evaluated.splits`)."""
    fix = _FIX
    for name, split in splits.items():
        for key in SPLIT_NUMBERS:
            if key not in split:
                raise ReportInputError(f"{path}: {where}.{name} has no {key}; {fix}")
        for key in ("mean", "normalized_mean", "std", "returns"):
            value = split.get(key, 0.0)
            if not all(_finite_number(v) for v in (value if isinstance(value, list) else [value])):
                shown = "a list with NaN/inf or non-numbers" if isinstance(value, list) else repr(value)
                raise ReportInputError(
                    f"{path}: {where}.{name}.{key} is {shown}; a finished run's returns are finite numbers "
                    f"(the file was edited or damaged): {fix}"
                )
        if split.get("returns") == []:
            raise ReportInputError(
                f"{path}: {where}.{name}.returns is empty beside a mean of {split['mean']!r}: a mean of no "
                f"episodes (the file was edited or damaged); {fix}"
            )
        returns = split.get("returns")
        if isinstance(returns, list) and returns:
            _check_mean_of_returns(path, f"{where}.{name}", split["mean"], returns, results)
            if "episodes" in split and split["episodes"] != len(returns):
                raise ReportInputError(
                    f"{path}: {where}.{name}.episodes is {split['episodes']!r} beside {len(returns)} returns "
                    f"(the file was edited or damaged); {fix}"
                )
            raw = split.get("return_mean")  # the episode returns' own mean (Procgen and WebShop alike)
            if raw is not None and not (
                _finite_number(raw) and math.isclose(raw, math.fsum(returns) / len(returns), abs_tol=1e-6)
            ):
                raise ReportInputError(
                    f"{path}: {where}.{name}.return_mean is {raw!r}, but its {len(returns)} returns' mean is "
                    f"{math.fsum(returns) / len(returns):.6g} (the file was edited or damaged); {fix}"
                )
        if split.get("std", 0.0) < 0:
            raise ReportInputError(f"{path}: {where}.{name}.std is {split['std']!r}, below 0; {fix}")


def _check_mean_of_returns(path: Path, name: str, mean: float, returns: list, results: dict) -> None:
    """A split's mean is its returns' mean (WebShop: the score, 100 x the mean reward, and its returns are
    the baselines' x10 episode returns, so the mean is 10 x theirs)."""
    webshop = results.get("normalization") == "webshop_reward" or (
        isinstance(results.get("env"), dict) and results["env"].get("name") == "webshop"
    )
    expected = math.fsum(returns) / len(returns) * (10.0 if webshop else 1.0)
    if not math.isclose(mean, expected, rel_tol=1e-6, abs_tol=1e-6):
        scale = " x 10 (WebShop's score is 100 x the mean reward)" if webshop else ""
        raise ReportInputError(
            f"{path}: {name}.mean is {mean!r}, but the mean of its {len(returns)} returns is "
            f"{expected:.6g}{scale}: the file was edited or damaged; {_FIX}"
        )


def _read_run(folder: Path) -> Run:
    results_path = folder / "results.json"
    results = _read_results(results_path)
    resolved = folder / "config_resolved.yaml"
    if results is not None and not resolved.exists():
        # gendgrl.train and PPO write it before training (with or without a .hydra/ folder): without it the
        # run's settings are unknown, and it would look like another setting (the good runs "missing")
        raise ReportInputError(
            f"{resolved} is missing beside its results.json: the run's settings are unknown; restore it, "
            "or rerun that run with overwrite=true"
        )
    cfg = _read_config(folder)
    overrides_path = folder / ".hydra" / "overrides.yaml"
    r = results or {}
    if r.get("overrides") is not None:  # results.json records them (gendgrl.train)
        overrides = [str(o) for o in r["overrides"]]
    else:
        overrides = [str(o) for o in _yaml(overrides_path) or []] if overrides_path.exists() else []
    dataset = (r.get("dataset") or {}).get("name") if results else _select(cfg, "dataset.name")
    algo = r.get("algo") or _select(cfg, "algo.name") or _select(cfg, "task_name", "?")
    dataset = dataset or ONLINE
    protocol = str(r.get("protocol") or _select(cfg, "protocol.name", "default"))
    x = _select(cfg, "report.x")
    curve = _select(cfg, "report.curve")
    if curve and x is None and results and results.get("dataset"):
        x = results["dataset"].get("num_transitions")  # a data-size point without a selection cut
    return Run(
        path=folder,
        algo=str(algo),
        dataset=str(dataset),
        game=str((r.get("env") or {}).get("game") or _select(cfg, "env.game", "?")),
        seed=_seed(r.get("seed", _select(cfg, "seed", -1)), folder),
        experiment=str(_select(cfg, "report.experiment") or dataset),
        curve=curve,
        x=None if x is None else float(x),
        x_label=_select(cfg, "report.x_label"),
        title=_select(cfg, "report.title"),
        protocol=protocol,
        family=str(_select(cfg, "algo.family") or algo),
        overrides=overrides,
        settings=_settings(cfg, overrides, protocol),
        results=results,
    )


def _seed(value: Any, folder: Path) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ReportInputError(
            f"{folder / 'config_resolved.yaml'}: seed is {value!r}, not an integer; {_FIX}"
        )
    return value


def find_runs(roots: list[str | Path], skipped: list[str] | None = None) -> list[Run]:
    """Every run folder under `roots` (a run folder itself, a multirun folder, or any folder above).

    A run whose files cannot be read (ReportInputError) is left out and its one-line reason appended to
    `skipped`; without `skipped` the first one is raised. When every run is unreadable, that is raised."""
    folders: set[Path] = set()
    for root in map(Path, roots):
        if not root.exists():
            raise FileNotFoundError(f"{root} does not exist: point at a run or multirun folder")
        for pattern, up in (("results.json", 1), ("config_resolved.yaml", 1), (".hydra/overrides.yaml", 2)):
            for path in root.rglob(pattern):
                folder = path.parents[up - 1]
                if ".submitit" not in folder.parts:
                    folders.add(folder)
    if not folders:
        raise FileNotFoundError(
            f"no run folders (results.json, .hydra/) under {', '.join(map(str, roots))}: "
            "point at a run or multirun folder"
        )
    runs, reasons = [], []
    for folder in sorted(folders):
        try:
            runs.append(_read_run(folder))
        except ReportInputError as exc:
            if skipped is None:
                raise
            reasons.append(str(exc))
    if reasons and not runs:
        raise ReportInputError(
            f"no readable run: {len(reasons)} skipped: "
            + "; ".join(reasons[:3])
            + (" ..." * (len(reasons) > 3))
        )
    if skipped is not None:
        skipped += reasons
    assign_variants(runs)
    return runs


# ------------------------------------------------------------------------------------------ variants


def _short_name(key: str) -> str:
    parts = key.split(".")
    if len(parts) > 1 and parts[-1] == "name":  # protocol.name -> protocol
        parts = parts[:-1]
    return GREEK.get(parts[-1], parts[-1])


def _display(text: str) -> str:
    value = json.loads(text) if text != MISSING else MISSING
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if value is None:
        return "null"
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(",", ":"))


def _order_value(text: str) -> tuple:
    value = json.loads(text) if text != MISSING else None
    if isinstance(value, int | float) and not isinstance(value, bool):
        return (0, float(value), "")
    return (1, 0.0, str(value))


def _varying_keys(group: list[Run]) -> list[str]:
    """The keys whose values tell the runs of `group` (one algorithm in one block) apart, one per way of
    splitting them: a key another explains (dataset.batch_size follows algo.batch_size, a protocol switches
    several values at once) is dropped unless it was given as an override itself."""
    keys = sorted({k for r in group for k in r.settings})
    xs = {r.x for r in group}
    varying = []
    for key in keys:
        values = [r.settings.get(key, MISSING) for r in group]
        if len(set(values)) < 2:
            continue
        if all(v == str(r.seed) or v == json.dumps(r.game) for v, r in zip(values, group)):
            continue  # a copy of the run's seed or game (callbacks.online_evaluation.seed, dataset.seed)
        if len(xs) > 1 and _follows_x(key, values, group):
            continue  # the scaling curve's x itself, or a value that moves with it
        varying.append(key)
    overridden = {o.partition("=")[0].lstrip("+~") for r in group for o in r.overrides}
    overridden -= {"algo", "dataset", "env", "experiment", "sweep"}  # choices that name the whole group

    def given(key: str) -> bool:
        return any(key == o or key.startswith(o + ".") for o in overridden)

    by_split: dict[tuple, list[str]] = defaultdict(list)
    for key in varying:
        values = [group[i].settings.get(key, MISSING) for i in range(len(group))]
        first: dict[str, int] = {}
        by_split[tuple(first.setdefault(v, len(first)) for v in values)].append(key)
    kept = []
    for same in by_split.values():
        explicit = [k for k in same if given(k) and not k.endswith(".dir_suffix")]
        present = [k for k in same if all(k in r.settings for r in group)]
        kept += explicit or [min(present or same, key=lambda k: (len(k), k))]
    return sorted(kept)


def _follows_x(key: str, values: list[str], group: list[Run]) -> bool:
    """`key` is the curve's x (its value is x) or moves with it one to one and was never given by hand."""
    if all(_order_value(v)[:2] == (0, r.x) for v, r in zip(values, group) if r.x is not None):
        return True
    if any(o.partition("=")[0].lstrip("+~") == key for r in group for o in r.overrides):
        return False
    by_x: dict[float | None, set[str]] = defaultdict(set)
    by_value: dict[str, set] = defaultdict(set)
    for v, r in zip(values, group):
        by_x[r.x].add(v)
        by_value[v].add(r.x)
    return all(len(s) == 1 for s in by_x.values()) and all(len(s) == 1 for s in by_value.values())


def assign_variants(runs: list[Run]) -> None:
    """Each run's variant: the values that differ between the runs of its algorithm in its block (and x,
    when the block holds several points of a scaling curve)."""
    xs_per_block: dict[tuple, set] = defaultdict(set)
    for run in runs:
        if run.x is not None:
            xs_per_block[run.block].add(run.x)
    for run in runs:
        xs = xs_per_block[run.block]
        run.x_varies = len(xs) > 1
        if run.x is None and len(xs) == 1:  # an unfinished run of a one-point block (x from its dataset)
            run.x = next(iter(xs))
    groups: dict[tuple, list[Run]] = defaultdict(list)
    for run in runs:
        groups[(run.block, run.algo)].append(run)
    for group in groups.values():
        keys = _varying_keys(group)
        shorts = [_short_name(k) for k in keys]
        labels = [s if shorts.count(s) == 1 else k for k, s in zip(keys, shorts)]  # alpha twice: full keys
        for run in group:
            values = [run.settings.get(k, MISSING) for k in keys]
            run.variant_items = {k: _display(v) for k, v in zip(keys, values)}
            run.variant = " ".join(f"{lab}={_display(v)}" for lab, v in zip(labels, values))
            run.variant_order = tuple(_order_value(v) for v in values)


def setting_order(algo: str, variant_order: tuple, x: float | None) -> tuple:
    rank = ALGO_ORDER.index(algo) if algo in ALGO_ORDER else len(ALGO_ORDER)
    return (rank, algo, variant_order, x or 0)


# ------------------------------------------------------------------------------------------ completeness


@dataclass
class Cell:
    block: tuple[str, str]
    setting: tuple[str, str, float | None]
    game: str
    seed: int
    status: str  # finished | unfinished | missing
    path: Path | None = None

    def describe(self) -> str:
        where = f" ({self.path})" if self.path else ""
        return (
            f"{'/'.join(self.block)}: {setting_label(self.setting)} on {self.game}, seed {self.seed}: "
            f"{self.status}{where}"
        )


@dataclass
class Duplicate:
    """Finished runs of one cell that differ in nothing but their folders."""

    cell: Cell
    used: Path
    others: list[Path]
    rule: str  # first | newest

    def describe(self) -> str:
        return (
            f"{'/'.join(self.cell.block)}: {setting_label(self.cell.setting)} on {self.cell.game}, seed "
            f"{self.cell.seed}: {len(self.others) + 1} finished runs with the same settings (they differ "
            f"only in their folders); using {self.used} ({self.rule}), not {', '.join(map(str, self.others))}"
        )


@dataclass
class Completeness:
    cells: list[Cell]
    duplicate_runs: list[Duplicate] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)  # unreadable runs (find_runs), never counted
    settings_per_block: dict[tuple, int] = field(default_factory=dict)
    games_per_block: dict[tuple, int] = field(default_factory=dict)
    seeds_per_block: dict[tuple, int] = field(default_factory=dict)

    @property
    def duplicates(self) -> list[str]:
        return [d.describe() for d in self.duplicate_runs]

    @property
    def problems(self) -> list[Cell]:
        return [c for c in self.cells if c.status != "finished"]

    @property
    def complete(self) -> bool:
        return not self.problems and not self.skipped

    def grid(self) -> list[str]:
        """Per block: settings x games x seeds = expected runs."""
        out = []
        for block, n in sorted(self.settings_per_block.items()):
            games, seeds = self.games_per_block[block], self.seeds_per_block[block]
            finished = sum(c.status == "finished" for c in self.cells if c.block == block)
            out.append(
                f"{'/'.join(block)}: {n} setting{'s' * (n != 1)} x {games} game{'s' * (games != 1)} x "
                f"{seeds} seed{'s' * (seeds != 1)} = {n * games * seeds} runs, {finished} finished"
            )
        return out

    def to_dict(self) -> dict[str, Any]:
        return {
            "complete": self.complete,
            "expected": len(self.cells),
            "finished": sum(c.status == "finished" for c in self.cells),
            "grid": self.grid(),
            "problems": [
                {
                    "experiment": c.block[0],
                    "dataset": c.block[1],
                    "setting": setting_label(c.setting),
                    "game": c.game,
                    "seed": c.seed,
                    "status": c.status,
                    "path": str(c.path) if c.path else None,
                }
                for c in self.problems
            ],
            "duplicates": self.duplicates,
            "skipped": self.skipped,
        }


def _pick(finished: list[Run], rule: str) -> Run:
    if rule == "newest":  # the last results.json written
        return max(finished, key=lambda r: ((r.path / "results.json").stat().st_mtime, str(r.path)))
    return finished[0]  # first: in path order (job0 before job4)


def check_completeness(runs: list[Run], duplicates: str = "first") -> tuple[Completeness, list[Run]]:
    """The grid of every block and the status of each cell; returns it with the runs to use: one finished
    run per cell, and of duplicates the first (path order) or the newest (`duplicates`), each reported."""
    by_block: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for run in runs:
        by_block[run.block].append(run)
    completeness = Completeness([])
    used = []
    for block, block_runs in sorted(by_block.items()):
        order = {r.setting: setting_order(r.algo, r.variant_order, r.setting[2]) for r in block_runs}
        settings = sorted(order, key=order.get)
        games = sorted({r.game for r in block_runs})
        seeds = sorted({r.seed for r in block_runs})
        completeness.settings_per_block[block] = len(settings)
        completeness.games_per_block[block] = len(games)
        completeness.seeds_per_block[block] = len(seeds)
        index: dict[tuple, list[Run]] = defaultdict(list)
        for run in sorted(block_runs, key=lambda r: str(r.path)):
            index[(run.setting, run.game, run.seed)].append(run)
        for setting in settings:
            for game in games:
                for seed in seeds:
                    found = index.get((setting, game, seed), [])
                    finished = [r for r in found if r.finished]
                    if finished:
                        chosen = _pick(finished, duplicates)
                        used.append(chosen)
                        cell = Cell(block, setting, game, seed, "finished", chosen.path)
                        if len(finished) > 1:
                            others = [r.path for r in finished if r is not chosen]
                            completeness.duplicate_runs.append(
                                Duplicate(cell, chosen.path, others, duplicates)
                            )
                        completeness.cells.append(cell)
                    elif found:
                        completeness.cells.append(
                            Cell(block, setting, game, seed, "unfinished", found[0].path)
                        )
                    else:
                        completeness.cells.append(Cell(block, setting, game, seed, "missing"))
    return completeness, used


def require_complete(completeness: Completeness, limit: int = 30) -> None:
    if completeness.complete:
        return
    problems = completeness.problems
    lines = [f"skipped (unreadable): {reason}" for reason in completeness.skipped[:limit]]
    lines += [c.describe() for c in problems[: max(0, limit - len(lines))]]
    more = len(problems) + len(completeness.skipped) - len(lines)
    if more > 0:
        lines.append(f"... and {more} more (all in completeness.json)")
    skipped = f", {len(completeness.skipped)} unreadable" if completeness.skipped else ""
    raise IncompleteSweepError(
        f"the sweep is incomplete: {len(problems)} of {len(completeness.cells)} runs missing or unfinished"
        f"{skipped}:"
        + "\n  "
        + "\n  ".join(lines)
        + "\nExpected: "
        + "; ".join(completeness.grid())
        + "\nFinish (or requeue) them, or pass --allow-incomplete to report what is there "
        "(it lists what it drops)."
    )


def copy_run_files(source: Path, target: Path, record: dict[str, Any] | None, names: tuple[str, ...]) -> None:
    """Commit a run's small files: `names` copied from `source` into `target` (each replaced in one rename)
    beside a `run.json` of what a report reads from the run's config, so it is rebuilt from the copy (no
    run.json when `record` is None: the report reads all it needs from the copied files)."""
    if target.resolve() == source.resolve():
        return
    target.mkdir(parents=True, exist_ok=True)
    if record is not None:
        atomic_write_json(target / "run.json", record)
    for name in names:
        if (source / name).is_file():  # whole files only, even with two reports at once
            atomic_write_bytes(target / name, (source / name).read_bytes())


def curve_runs(
    root: Path, run_record, error: type[Exception], keep=lambda curve: True
) -> list[dict[str, Any]]:
    """Every run folder under `root` with a `curve.json` that `keep` accepts: its folder, curve, the record
    `run_record(folder)` reads from its config, and its results (None while it runs). A file that cannot
    be read is an `error` naming the file."""
    runs = []
    for curve_path in sorted(Path(root).rglob("curve.json")):
        folder = curve_path.parent
        reading = curve_path  # the file a damaged run's message names
        try:
            curve = json.loads(curve_path.read_text())
            if not keep(curve):
                continue
            points = sorted(curve["points"], key=lambda p: p["updates"])
            reading = folder / ("run.json" if (folder / "run.json").is_file() else "config_resolved.yaml")
            record = run_record(folder)
            reading = folder / "results.json"
            results = json.loads(reading.read_text()) if reading.is_file() else None
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
            raise error(f"{recorded_path(reading)}: unreadable run ({type(err).__name__}: {err})") from None
        runs.append({"folder": folder, **record, "curve": curve, "points": points, "results": results})
    return runs
