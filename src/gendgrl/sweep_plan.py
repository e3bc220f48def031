"""A sweep's plan from a few composed configs, not every job's: its values checked, its GPU-hours estimated.

Composing one job's config takes a Hydra pass (~0.2 s); a 480-run grid composed job by job is minutes before
its plan prints. Neither question needs every job:

- **Values** (:func:`covering_jobs`, :func:`check_swept_values`): the jobs that together hold every distinct
  swept value (each `key=value` of the grid at least once: for a grid, as many jobs as its longest list) are
  composed and checked by :func:`validate_composed` (`gendgrl.config_checks.validate`, for training sweeps).
- **GPU-hours** (:func:`estimate_gpu_hours`): a run's training time is samples per epoch x epochs / the
  samples per second its algorithm reached on the GPU kind (benchmarks/bench_gpu.py's committed result,
  benchmarks/results/gpu.json). Only the overrides that can change those numbers (config groups, `dataset.*`,
  `trainer.*`, `algo.epochs`, `algo.batch_size`) tell runs apart, so a grid over games and seeds composes
  one config per algorithm. Samples per epoch: `dataset.steps_per_epoch` x the batch, else the dataset's
  `selection.num_transitions`, else the size of its release category (:data:`RELEASE_TRANSITIONS`).
  Epochs are the `trainer.max_epochs` bound (early stopping ends runs sooner); validation rollouts come on
  top.
"""

from __future__ import annotations

import json
import logging
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

log = logging.getLogger(__name__)

#: where `python -m benchmarks.bench_gpu` writes its GPU result, in a checkout of the project
GPU_RESULT = Path(__file__).resolve().parents[2] / "benchmarks" / "results" / "gpu.json"
#: transitions per game of each release category (gendgrl.download.DESCRIPTIONS)
RELEASE_TRANSITIONS = {
    "1M_E": 1_000_000,
    "1M_S": 1_000_000,
    "10M": 10_000_000,
    "25M": 25_000_000,
    "level_1_E": 100_000,
    "level_1_S": 100_000,
    "level_40_E": 100_000,
    "level_40_S": 100_000,
}
#: value overrides that can change a run's samples per epoch, epochs or measured rate (config groups too)
SIZE_PREFIXES = ("dataset.", "trainer.", "algo.epochs", "algo.batch_size")
#: keys without a dot that are values or groups that never change a run's size
NOT_SIZE_KEYS = frozenset(
    {"seed", "threads", "ckpt_path", "overwrite", "task_name", "logger", "callbacks", "paths", "report"}
)


def override_key(override: str) -> str:
    """`+algo.module.alpha=1` -> `algo.module.alpha`; `algo@x=bc` -> `algo`."""
    return override.split("=", 1)[0].lstrip("+~").split("@")[0]


def covering_jobs(jobs: Sequence[Sequence[str]]) -> list[list[str]]:
    """A few of `jobs` that together hold every distinct override of all of them (greedy set cover)."""
    uncovered = {o for job in jobs for o in job}
    chosen: list[list[str]] = []
    while uncovered:
        best = max(jobs, key=lambda job: len(uncovered.intersection(job)))
        chosen.append(list(best))
        uncovered.difference_update(best)
    return chosen


def validate_composed(cfg: Any) -> None:
    """Checks one composed job config before anything is submitted: the values train.py checks at start-up
    (gendgrl.config_checks.validate), for training sweeps."""
    if cfg.hydra.job.config_name != "train":  # PPO and collection sweeps check their values in their job
        return
    from gendgrl.config_checks import validate

    validate(cfg)


def check_swept_values(config: Any, config_loader: Any, jobs: Sequence[Sequence[str]]) -> int:
    """Compose and validate the jobs of :func:`covering_jobs`: every distinct swept value is composed and
    checked at least once. Returns how many configs were composed. A bad value raises, naming its job."""
    from gendgrl.errors import ConfigError

    chosen = covering_jobs(jobs)
    for overrides in chosen:
        cfg = config_loader.load_sweep_config(config, list(overrides))
        try:
            validate_composed(cfg)
        except ConfigError as err:
            raise ConfigError(f"the sweep's job with {' '.join(overrides)}: {err}") from None
        if cfg.hydra.job.config_name == "train":  # the estimate then composes only sizes not seen here
            _SIZES[_sweep_key(config), size_overrides(overrides)] = run_size(cfg)
    return len(chosen)


# ----- the GPU-hours estimate -----------------------------------------------------------------------
@dataclass(frozen=True)
class RunSize:
    algo: str
    family: str
    samples_per_epoch: int | None
    epochs: int
    lacking: str | None = None  # why samples_per_epoch is unknown


def size_overrides(job: Sequence[str]) -> tuple[str, ...]:
    """The overrides of `job` that can change its size or rate (see the module doc)."""
    keep = []
    for o in job:
        key = override_key(o)
        if "." in key:
            if key.startswith(SIZE_PREFIXES):
                keep.append(o)
        elif key not in NOT_SIZE_KEYS and not key.startswith("hydra"):
            keep.append(o)
    return tuple(keep)


def run_size(cfg: Any) -> RunSize:
    """Samples per epoch and epochs of one composed training config."""
    from omegaconf import OmegaConf

    dataset = cfg.dataset
    steps = OmegaConf.select(dataset, "steps_per_epoch")
    selected = OmegaConf.select(dataset, "selection.num_transitions")
    category = str(OmegaConf.select(dataset, "category", default=""))
    lacking = None
    if steps:
        samples = int(steps) * int(cfg.algo.batch_size)
    elif selected:
        samples = int(selected)
    elif category in RELEASE_TRANSITIONS:
        samples = RELEASE_TRANSITIONS[category]
    else:
        samples = None
        lacking = (
            f"the size of dataset {dataset.name!r} (category {category!r}: not a release category, "
            "and no dataset.selection.num_transitions)"
        )
    family = str(OmegaConf.select(cfg, "algo.family", default=cfg.algo.name))
    return RunSize(str(cfg.algo.name), family, samples, int(cfg.trainer.max_epochs), lacking)


#: sizes of the configs composed for validation, by (sweep, size overrides): the estimate reuses them
_SIZES: dict[tuple[tuple[str, ...], tuple[str, ...]], RunSize] = {}


def _sweep_key(config: Any) -> tuple[str, ...]:
    from omegaconf import OmegaConf

    params = OmegaConf.select(config, "hydra.sweeper.params") or {}
    return (*config.hydra.overrides.task, *(f"{k}={v}" for k, v in params.items()))


def run_sizes(config: Any, config_loader: Any, jobs: Sequence[Sequence[str]]) -> list[RunSize]:
    """Every job's size, composing one config per distinct combination of size overrides (none for those
    :func:`check_swept_values` composed already)."""
    sweep, sizes = _sweep_key(config), []
    for job in jobs:
        key = (sweep, size_overrides(job))
        if key not in _SIZES:
            _SIZES[key] = run_size(config_loader.load_sweep_config(config, list(job)))
        sizes.append(_SIZES[key])
    return sizes


def load_gpu_rates(path: Path) -> tuple[str, dict[str, float]]:
    """(GPU name, train samples/s per algorithm) from bench_gpu's result; raises FileNotFoundError or
    ValueError (the message says what is wrong)."""
    result = json.loads(Path(path).read_text())
    device = str(result.get("device", ""))
    if not result.get("machine", {}).get("gpu") and "cpu" in device.lower():
        raise ValueError(f"{path} was measured on the CPU ({device}), not on a GPU")
    rates = {a: float(e["samples_per_s"]) for a, e in result.get("algos", {}).items() if "samples_per_s" in e}
    return device, rates


def _hours(h: float) -> str:
    return f"{h:,.0f}" if h >= 10 else f"{h:.1f}"


def estimate_gpu_hours(sizes: Sequence[RunSize], gpu_result: Path | str | None = None) -> str:
    """One line: the sweep's GPU-hours from its runs' sizes and the measured rates (one run per GPU), or
    what it lacks."""
    path = Path(gpu_result) if gpu_result else GPU_RESULT
    how = "run `python -m benchmarks.bench_gpu` on the jobs' GPU kind, or set hydra.launcher.gpu_benchmark"
    try:
        device, rates = load_gpu_rates(path)
    except FileNotFoundError:
        return f"GPU-hours estimate: lacks a GPU measurement: {path} does not exist; {how}"
    except (ValueError, KeyError, TypeError) as err:
        return f"GPU-hours estimate: lacks a GPU measurement: {err}; {how}"
    lacking = sorted({s.lacking for s in sizes if s.lacking})
    if lacking:
        return f"GPU-hours estimate: lacks {'; '.join(lacking)}"
    unmeasured = sorted({s.algo for s in sizes if s.algo not in rates and s.family not in rates})
    if unmeasured:
        return (
            f"GPU-hours estimate: lacks the samples/s of {', '.join(unmeasured)} on {device} in {path.name} "
            f"(measured: {', '.join(sorted(rates)) or 'none'}); {how}"
        )
    hours: Counter[str] = Counter()
    for s in sizes:
        rate = rates.get(s.algo, rates.get(s.family))
        hours[s.algo] += s.samples_per_epoch * s.epochs / rate / 3600
    per_algo = ", ".join(f"{a} {_hours(h)}" for a, h in hours.most_common())
    return (
        f"GPU-hours: about {_hours(sum(hours.values()))} estimated ({per_algo}): transitions x max_epochs / "
        f"train samples/s on {device} ({path.name}); early stopping ends runs sooner, validation rollouts "
        "come on top"
    )
