"""The paper's numbers from finished runs: per-game mean ± std over seeds, and per setting the interquartile
mean (IQM) and mean of min-max normalized returns over all runs x games with an interval, train, validation
and test, and the generalization gap (train - test).

Two intervals (`--interval`): `ci95`, 95% stratified-bootstrap confidence intervals (rliable; the default),
or `iqr`, the paper's error bars: "the 75-th and 25th percentiles computed over 3 model seeds", the 25th and
75th percentiles over seeds of each seed's IQM (mean) over games.

The bootstrap needs the same seeds in every game. A complete sweep has them; with --allow-incomplete, a
setting's matrix keeps the games that have a finished run and the seeds finished in all of those games, and
every run or game it leaves out is listed in `dropped`.
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from typing import Any

import numpy as np

from gendgrl.report.runs import Run, format_x, setting_label, setting_order

SPLITS = ("train", "val", "test")
INTERVALS = ("ci95", "iqr")


def interval_text(interval: str, reps: int | None = None) -> str:
    """What an interval is, for captions and titles."""
    if interval == "iqr":
        return "25th-75th percentiles over seeds (the paper's error bars)"
    reps_text = f", {reps} resamples" if reps else ""
    return f"95% stratified-bootstrap CI (rliable{reps_text})"


def interval_short(interval: str) -> str:
    return "25-75% over seeds" if interval == "iqr" else "95% CI"


def interval_estimates(matrix: np.ndarray, reps: int, seed: int, interval: str = "ci95") -> dict[str, Any]:
    """IQM and mean of a (runs x games) score matrix with intervals: 95% stratified-bootstrap CIs via rliable
    (`ci95`; each matrix is bootstrapped from the same seed, so its intervals do not depend on what else is
    in the report), or the 25th and 75th percentiles of the per-seed (per-row) IQMs and means (`iqr`)."""
    # rliable (through arch, scipy and pandas) takes seconds to import: only a report that aggregates pays it
    from rliable import library as rly
    from rliable import metrics

    if interval not in INTERVALS:
        raise ValueError(f"interval {interval!r}: choose one of {', '.join(INTERVALS)}")
    if interval == "iqr":
        iqms = [metrics.aggregate_iqm(row[None, :]) for row in matrix]
        means = [float(np.mean(row)) for row in matrix]
        return {
            "iqm": float(metrics.aggregate_iqm(matrix)),
            "iqm_ci": [float(v) for v in np.percentile(iqms, [25, 75])],
            "mean": float(metrics.aggregate_mean(matrix)),
            "mean_ci": [float(v) for v in np.percentile(means, [25, 75])],
            "interval": interval,
        }

    # rliable 1.2 draws its resamples from numpy's global RNG (StratifiedBootstrap.update_indices calls
    # np.random.choice), whatever random_state says: seed that for reproducible intervals, then restore it.
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        with warnings.catch_warnings():  # arch: "random_state is deprecated" (rliable 1.2 passes one)
            warnings.simplefilter("ignore", FutureWarning)
            points, intervals = rly.get_interval_estimates(
                {"m": matrix},
                lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)]),
                reps=reps,
                random_state=np.random.RandomState(seed),
            )
    finally:
        np.random.set_state(state)
    point, bounds = points["m"], intervals["m"]
    return {
        "iqm": float(point[0]),
        "iqm_ci": [float(bounds[0, 0]), float(bounds[1, 0])],
        "mean": float(point[1]),
        "mean_ci": [float(bounds[0, 1]), float(bounds[1, 1])],
        "interval": interval,
    }


def hierarchical_interval(episodes_per_seed: list[np.ndarray], resamples: int = 2000, seed: int = 0):
    """Mean over seeds of each seed's mean, and its 95% interval from resampling seeds, then episodes."""
    rng = np.random.default_rng(seed)
    k = len(episodes_per_seed)
    means = np.empty(resamples)
    for b in range(resamples):
        means[b] = _resampled_mean(rng, episodes_per_seed, rng.integers(k, size=k))
    return _center_and_bounds(episodes_per_seed, means)


def hierarchical_difference_interval(
    first_per_seed: list[np.ndarray],
    second_per_seed: list[np.ndarray],
    resamples: int = 2000,
    seed: int = 0,
):
    """Mean over seeds of each seed's `first` mean minus its `second` mean (a run's train - test gap), and
    its 95% interval: resampling seeds (the same seeds for both, so a run's two evaluations stay paired),
    then each side's episodes within each picked seed, independently."""
    if len(first_per_seed) != len(second_per_seed):
        raise ValueError(f"{len(first_per_seed)} seeds against {len(second_per_seed)}: pair each seed's two")
    rng = np.random.default_rng(seed)
    k = len(first_per_seed)
    differences = np.empty(resamples)
    for b in range(resamples):
        picked = rng.integers(k, size=k)
        differences[b] = _resampled_mean(rng, first_per_seed, picked) - _resampled_mean(
            rng, second_per_seed, picked
        )
    per_seed = [np.asarray(a) - np.asarray(b).mean() for a, b in zip(first_per_seed, second_per_seed)]
    return _center_and_bounds(per_seed, differences)


def _resampled_mean(rng: np.random.Generator, episodes_per_seed: list[np.ndarray], picked) -> float:
    """The mean over the `picked` seeds (repeats allowed) of each one's mean over its resampled episodes."""
    return float(
        np.mean([rng.choice(episodes_per_seed[i], len(episodes_per_seed[i])).mean() for i in picked])
    )


def _center_and_bounds(episodes_per_seed: list[np.ndarray], resampled: np.ndarray):
    center = float(np.mean([np.mean(e) for e in episodes_per_seed]))
    return center, float(np.quantile(resampled, 0.025)), float(np.quantile(resampled, 0.975))


def _mean_std(values: list[float]) -> tuple[float, float]:
    return float(np.mean(values)), float(np.std(values))


def setting_fields(run: Run) -> dict[str, Any]:
    """What every row says about its setting."""
    return {
        "experiment": run.block[0],
        "dataset": run.block[1],
        "algo": run.algo,
        "family": run.family,
        "variant": run.variant,
        "variant_items": run.variant_items,
        "protocol": run.protocol,
        "x": run.setting[2],
        "setting": setting_label(run.setting),
        "order": setting_order(run.algo, run.variant_order, run.setting[2]),
    }


def per_game_rows(runs: list[Run]) -> list[dict[str, Any]]:
    """One row per (block, setting, game, split): raw and normalized returns over the finished seeds."""
    cells: dict[tuple, list[Run]] = defaultdict(list)
    for run in runs:
        cells[(run.block, run.setting, run.game)].append(run)
    rows = []
    for (_, _, game), group in sorted(cells.items(), key=lambda kv: _sort_key(kv[0], kv[1])):
        group = sorted(group, key=lambda r: r.seed)
        cell = {**setting_fields(group[0]), "game": game}
        seeds = [r.seed for r in group]
        for split in SPLITS:
            values = [r.split(split) for r in group]
            if any(v is None for v in values):
                continue
            mean, std = _mean_std([v["mean"] for v in values])
            normalized = [v["normalized_mean"] for v in values]
            rows.append(
                {
                    **cell,
                    "split": split,
                    "seeds": seeds,
                    "return_mean": mean,
                    "return_std": std,
                    "normalized_mean": float(np.mean(normalized)),
                    "normalized_std": float(np.std(normalized)),
                    "one_trajectory_runs": sum(one_trajectory(r, split) for r in group),
                    "dataset_return": _dataset_return(group),
                }
            )
        gaps = [r.split("train")["mean"] - r.split("test")["mean"] for r in group if _has(r, "train", "test")]
        if len(gaps) == len(group):
            mean, std = _mean_std(gaps)
            normalized_gaps = [
                r.split("train")["normalized_mean"] - r.split("test")["normalized_mean"] for r in group
            ]
            rows.append(
                {
                    **cell,
                    "split": "gap",
                    "seeds": seeds,
                    "return_mean": mean,
                    "return_std": std,
                    "normalized_mean": float(np.mean(normalized_gaps)),
                    "normalized_std": float("nan"),
                    "one_trajectory_runs": sum(one_trajectory(r, "gap") for r in group),
                    "dataset_return": None,
                }
            )
    return rows


def one_trajectory(run: Run, split: str) -> bool:
    """Whether the run's episodes of `split` were all one trajectory (results.json's `one_trajectory`): a
    replay, not a sample. The gap is one if either of its splits is."""
    if split == "gap":
        return one_trajectory(run, "train") or one_trajectory(run, "test")
    return bool((run.split(split) or {}).get("one_trajectory"))


def _has(run: Run, *splits: str) -> bool:
    return all(run.split(s) is not None for s in splits)


def _dataset_return(group: list[Run]) -> float | None:
    stats = [(r.results or {}).get("dataset") or {} for r in group]
    means = [s["returns"]["mean"] for s in stats if "returns" in s]
    return float(np.mean(means)) if means else None


def _sort_key(key: tuple, group: list[Run]) -> tuple:
    block, setting, *rest = key
    return (block, setting_order(setting[0], group[0].variant_order, setting[2]), *rest)


def score_matrices(
    runs: list[Run], split: str
) -> tuple[dict[tuple, tuple[np.ndarray, list[str], list[int], Run]], list[str]]:
    """Per (block, setting): the (seeds x games) normalized means of `split`, and what was left out."""
    by_setting: dict[tuple, list[Run]] = defaultdict(list)
    for run in runs:
        if run.split(split) is not None:
            by_setting[(run.block, run.setting)].append(run)
    out, dropped = {}, []
    for key, group in sorted(by_setting.items(), key=lambda kv: _sort_key(kv[0], kv[1])):
        games = sorted({r.game for r in group})
        seeds_per_game = {g: {r.seed for r in group if r.game == g} for g in games}
        common = sorted(set.intersection(*seeds_per_game.values()))
        label = f"{'/'.join(key[0])}: {setting_label(key[1])} ({split})"
        for game in games:
            extra = sorted(seeds_per_game[game] - set(common))
            if extra:
                dropped.append(f"{label}: seeds {extra} of {game} (not finished in every game)")
        if not common:
            dropped.append(f"{label}: no seed finished in every game; no aggregate")
            continue
        value = {(r.game, r.seed): r.split(split)["normalized_mean"] for r in group}
        matrix = np.array([[value[(g, s)] for g in games] for s in common])
        out[key] = (matrix, games, common, group[0])  # a run of the setting: its labels
    return out, dropped


def aggregate_rows(
    runs: list[Run], reps: int, seed: int, interval: str = "ci95"
) -> tuple[list[dict[str, Any]], list[str]]:
    """A row per (block, setting, split) plus a `gap` split: IQM and mean with intervals; and what was left
    out."""
    rows, dropped = [], []
    gap_runs = [r for r in runs if _has(r, "train", "test")]
    matrices_by_split = {}
    for split in SPLITS:
        matrices_by_split[split], d = score_matrices(runs, split)
        dropped += d
    # the gap matrix: per run, normalized train - test (a run's own difference, then aggregated)
    gap_matrices = {}
    train_m, _ = score_matrices(gap_runs, "train")
    test_m, _ = score_matrices(gap_runs, "test")
    for key, (train, games, seeds, run) in train_m.items():
        if key in test_m and test_m[key][1] == games and test_m[key][2] == seeds:
            gap_matrices[key] = (train - test_m[key][0], games, seeds, run)
    matrices_by_split["gap"] = gap_matrices
    by_setting: dict[tuple, list[Run]] = defaultdict(list)
    for run in runs:
        by_setting[(run.block, run.setting)].append(run)
    for split, matrices in matrices_by_split.items():
        for key, (matrix, games, seeds, run) in matrices.items():
            used = [r for r in by_setting[key] if r.game in games and r.seed in seeds]
            rows.append(
                {
                    **setting_fields(run),
                    "x": run.x,  # the block's scaling point, if any (also when it has one only)
                    "x_text": format_x(run.x),
                    "split": split,
                    "games": games,
                    "seeds": seeds,
                    "runs": int(matrix.size),
                    "one_trajectory_runs": sum(one_trajectory(r, split) for r in used),
                    **interval_estimates(matrix, reps, seed, interval),
                }
            )
    return rows, dropped
