"""Find the runs under some folders, finished or not, and check that each sweep is complete.

A run folder is one with a results.json (finished), or with a `.hydra/` or config_resolved.yaml but no
results.json (failed, still running, or its results were deleted). Runs are grouped into blocks, one per
(experiment, dataset) (`report.experiment` of conf/experiment/*.yaml; the dataset's name otherwise); a block's
expected grid is every setting (algorithm, hyperparameter variant, scaling x) x every game x every seed seen
in the block. A cell of that grid without a finished run is missing or unfinished, and is never averaged over
silently.
"""

from __future__ import annotations

import json
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omegaconf import OmegaConf

import gendgrl  # noqa: F401  (registers the config resolvers the run configs use)

ONLINE = "online"  # the dataset name of runs without one (PPO)
# Overrides that name a cell of the grid or do not change what is learnt: never a hyperparameter variant.
NOT_VARIANT_KEYS = frozenset({"env.game", "seed", "algo", "ckpt_path", "overwrite", "threads", "experiment"})
NOT_VARIANT_PREFIXES = ("hydra", "paths.", "trainer.enable_progress_bar", "~callbacks.progress_bar")


class IncompleteSweepError(RuntimeError):
    pass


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
    protocol: str = "default"
    overrides: list[str] = field(default_factory=list)
    results: dict[str, Any] | None = None  # None: no results.json
    variant: str = ""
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
    algo, variant, x = setting
    label = algo + (f" [{variant}]" if variant else "")
    return label + (f" @ {format_x(x)}" if x is not None else "")


def format_x(x: float | None) -> str:
    if x is None:
        return ""
    if x >= 1e6:
        return f"{x / 1e6:.3g}M"  # 1M, 5M, 10M; a collected dataset's 1,000,123 transitions is 1M too
    if x >= 1e4:
        return f"{x / 1e3:.3g}k"
    return f"{x:g}"


def _read_config(folder: Path) -> Any:
    for name in ("config_resolved.yaml", ".hydra/config.yaml"):
        if (folder / name).exists():
            return OmegaConf.load(folder / name)
    return OmegaConf.create({})


def _select(cfg: Any, key: str, default: Any = None) -> Any:
    try:
        value = OmegaConf.select(cfg, key, default=default, throw_on_missing=False)
    except Exception:  # an interpolation that only resolves inside the Hydra job
        return default
    return default if value is None else value


class ReportInputError(ValueError):
    """A folder or file the report cannot read; the message names it and what to do."""


def _read_run(folder: Path) -> Run:
    results_path = folder / "results.json"
    try:
        results = json.loads(results_path.read_text()) if results_path.exists() else None
    except (ValueError, UnicodeDecodeError) as exc:  # results are written atomically: edited or damaged
        raise ReportInputError(
            f"{results_path} is not valid JSON ({exc}); delete it (the run then counts as unfinished) "
            "or rerun that run with overwrite=true"
        ) from None
    cfg = _read_config(folder)
    overrides_path = folder / ".hydra" / "overrides.yaml"
    overrides = list(OmegaConf.load(overrides_path)) if overrides_path.exists() else []
    r = results or {}
    dataset = (r.get("dataset") or {}).get("name") if results else _select(cfg, "dataset.name")
    algo = r.get("algo") or _select(cfg, "algo.name") or _select(cfg, "task_name", "?")
    dataset = dataset or ONLINE
    x = _select(cfg, "report.x")
    curve = _select(cfg, "report.curve")
    if curve and x is None and results and results.get("dataset"):
        x = results["dataset"].get("num_transitions")  # a data-size point without a selection cut
    return Run(
        path=folder,
        algo=str(algo),
        dataset=str(dataset),
        game=str((r.get("env") or {}).get("game") or _select(cfg, "env.game", "?")),
        seed=int(r.get("seed", _select(cfg, "seed", -1))),
        experiment=str(_select(cfg, "report.experiment") or dataset),
        curve=curve,
        x=None if x is None else float(x),
        protocol=str(r.get("protocol") or _select(cfg, "protocol.name", "default")),
        overrides=[str(o) for o in overrides],
        results=results,
    )


def find_runs(roots: list[str | Path]) -> list[Run]:
    """Every run folder under `roots` (a run folder itself, a multirun folder, or any folder above)."""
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
    runs = [_read_run(f) for f in sorted(folders)]
    _assign_variants(runs)
    return runs


def _variant_items(run: Run) -> dict[str, str]:
    items = {}
    for o in run.overrides:
        key, _, value = o.partition("=")
        if key in NOT_VARIANT_KEYS or key.startswith(NOT_VARIANT_PREFIXES):
            continue
        items[key] = value
    if run.protocol != "default":
        items["protocol"] = run.protocol
    return items


def _assign_variants(runs: list[Run]) -> None:
    """A run's variant: the overrides that differ between runs of the same algorithm in its block (the
    hyperparameters of a sweep). Runs on a scaling curve differ by their x instead."""
    blocks: dict[tuple, set] = defaultdict(set)
    for run in runs:
        if run.x is not None:
            blocks[run.block].add(run.x)
    for run in runs:
        xs = blocks[run.block]
        run.x_varies = len(xs) > 1
        if run.x is None and len(xs) == 1:  # an unfinished run of a one-point block (x from its dataset)
            run.x = next(iter(xs))
    groups: dict[tuple, list[Run]] = defaultdict(list)
    for run in runs:
        groups[(run.block, run.algo)].append(run)
    for group in groups.values():
        if any(r.curve for r in group):
            continue
        items = [_variant_items(r) for r in group]
        keys = sorted({k for it in items for k in it})
        varying = [k for k in keys if len({it.get(k) for it in items}) > 1]
        for run, it in zip(group, items):
            run.variant = " ".join(f"{k}={it[k]}" for k in varying if k in it)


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
class Completeness:
    cells: list[Cell]
    duplicates: list[str]

    @property
    def problems(self) -> list[Cell]:
        return [c for c in self.cells if c.status != "finished"]

    @property
    def complete(self) -> bool:
        return not self.problems

    def to_dict(self) -> dict[str, Any]:
        return {
            "complete": self.complete,
            "expected": len(self.cells),
            "finished": sum(c.status == "finished" for c in self.cells),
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
        }


def check_completeness(runs: list[Run]) -> tuple[Completeness, list[Run]]:
    """The grid of every block and the status of each cell; returns it with the runs to use (one finished run
    per cell; duplicates are reported and the first path kept)."""
    by_block: dict[tuple[str, str], list[Run]] = defaultdict(list)
    for run in runs:
        by_block[run.block].append(run)
    cells, duplicates, used = [], [], []
    for block, block_runs in sorted(by_block.items()):
        settings = sorted({r.setting for r in block_runs}, key=lambda s: (s[0], s[1], s[2] or 0))
        games = sorted({r.game for r in block_runs})
        seeds = sorted({r.seed for r in block_runs})
        index: dict[tuple, list[Run]] = defaultdict(list)
        for run in block_runs:
            index[(run.setting, run.game, run.seed)].append(run)
        for setting in settings:
            for game in games:
                for seed in seeds:
                    found = index.get((setting, game, seed), [])
                    finished = [r for r in found if r.finished]
                    if finished:
                        used.append(finished[0])
                        if len(finished) > 1:
                            duplicates.append(
                                f"{setting_label(setting)} on {game}, seed {seed}: {len(finished)} finished "
                                f"runs; using {finished[0].path}, ignoring "
                                + ", ".join(str(r.path) for r in finished[1:])
                            )
                        cells.append(Cell(block, setting, game, seed, "finished", finished[0].path))
                    elif found:
                        cells.append(Cell(block, setting, game, seed, "unfinished", found[0].path))
                    else:
                        cells.append(Cell(block, setting, game, seed, "missing"))
    return Completeness(cells, duplicates), used


def require_complete(completeness: Completeness, limit: int = 30) -> None:
    if completeness.complete:
        return
    problems = completeness.problems
    lines = [c.describe() for c in problems[:limit]]
    if len(problems) > limit:
        lines.append(f"... and {len(problems) - limit} more (all in completeness.json)")
    raise IncompleteSweepError(
        f"the sweep is incomplete: {len(problems)} of {len(completeness.cells)} runs missing or unfinished:"
        + "\n  "
        + "\n  ".join(lines)
        + "\nFinish (or requeue) them, or pass --allow-incomplete to report what is there "
        "(it lists what it drops)."
    )
