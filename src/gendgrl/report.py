"""Aggregate many run folders (a Hydra multirun) into the paper's numbers.

    gendgrl-report multirun/train/2026-12-13_10-00-00            # every results.json below
    gendgrl-report outputs/train --out report/ --reps 50000

Per (algorithm, dataset, game, split): mean and std of the run means across seeds. Per (algorithm, dataset,
split): the interquartile mean (IQM) of min-max normalized returns over all runs x games, with stratified
bootstrap confidence intervals (rliable), the mean normalized return, and the generalization gap
(train - test). Writes report.json and report.md atomically.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from gendgrl.utils import atomic_write_bytes, atomic_write_json


def load_results(root: str | Path) -> list[dict[str, Any]]:
    paths = sorted(Path(root).rglob("results.json"))
    if not paths:
        raise FileNotFoundError(f"no results.json under {root}: point at a run or multirun folder")
    runs = []
    for path in paths:
        run = json.loads(path.read_text())
        run["_path"] = str(path)
        runs.append(run)
    return runs


def _score_matrix(runs: list[dict], split: str, games: list[str]) -> np.ndarray:
    """(num_seeds, num_games) normalized means; seeds missing for a game are dropped to the common count."""
    per_game = {
        g: [r["splits"][split]["normalized_mean"] for r in runs if r["env"]["game"] == g] for g in games
    }
    n = min(len(v) for v in per_game.values())
    return np.array([per_game[g][:n] for g in games]).T


def aggregate(runs: list[dict[str, Any]], reps: int = 10_000, seed: int = 0) -> dict[str, Any]:
    from rliable import library as rly
    from rliable import metrics

    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for run in runs:
        dataset = (run.get("dataset") or {}).get("name", "online")  # PPO runs have no dataset
        groups[(run["algo"], dataset)].append(run)
    per_game, aggregates = [], []
    for (algo, dataset), group in sorted(groups.items()):
        games = sorted({r["env"]["game"] for r in group})
        splits = sorted(set.intersection(*(set(r["splits"]) for r in group)))
        for game in games:
            game_runs = [r for r in group if r["env"]["game"] == game]
            for split in splits:
                means = np.array([r["splits"][split]["mean"] for r in game_runs])
                normalized = np.array([r["splits"][split]["normalized_mean"] for r in game_runs])
                per_game.append(
                    {
                        "algo": algo,
                        "dataset": dataset,
                        "game": game,
                        "split": split,
                        "seeds": len(game_runs),
                        "return_mean": float(means.mean()),
                        "return_std": float(means.std()),
                        "normalized_mean": float(normalized.mean()),
                    }
                )
        summary = {"algo": algo, "dataset": dataset, "games": games, "splits": {}}
        for split in splits:
            scores = _score_matrix(group, split, games)
            point, interval = rly.get_interval_estimates(
                {algo: scores},
                lambda x: np.array([metrics.aggregate_iqm(x), metrics.aggregate_mean(x)]),
                reps=reps,
                random_state=np.random.RandomState(seed),
            )
            summary["splits"][split] = {
                "runs": int(scores.shape[0]),
                "iqm": float(point[algo][0]),
                "iqm_ci": [float(interval[algo][0, 0]), float(interval[algo][1, 0])],
                "mean": float(point[algo][1]),
                "mean_ci": [float(interval[algo][0, 1]), float(interval[algo][1, 1])],
            }
        if "train" in summary["splits"] and "test" in summary["splits"]:
            summary["generalization_gap"] = {
                "iqm": summary["splits"]["train"]["iqm"] - summary["splits"]["test"]["iqm"],
                "mean": summary["splits"]["train"]["mean"] - summary["splits"]["test"]["mean"],
            }
        aggregates.append(summary)
    normalizations = sorted({r.get("normalization", "?") for r in runs})
    return {"runs": len(runs), "normalization": normalizations, "per_game": per_game, "aggregate": aggregates}


def to_markdown(report: dict[str, Any]) -> str:
    lines = [f"# Report ({report['runs']} runs; normalization: {', '.join(report['normalization'])})", ""]
    lines += [
        "| algo | dataset | split | runs | IQM (95% CI) | mean | gap (train-test IQM) |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in report["aggregate"]:
        gap = s.get("generalization_gap", {}).get("iqm")
        for split, v in s["splits"].items():
            ci = f"{v['iqm']:.3f} [{v['iqm_ci'][0]:.3f}, {v['iqm_ci'][1]:.3f}]"
            gap_text = f"{gap:.3f}" if gap is not None and split == "test" else ""
            row = [s["algo"], s["dataset"], split, str(v["runs"]), ci, f"{v['mean']:.3f}", gap_text]
            lines.append("| " + " | ".join(row) + " |")
    lines += [
        "",
        "| algo | dataset | game | split | seeds | return (mean ± std) | normalized |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in report["per_game"]:
        lines.append(
            f"| {g['algo']} | {g['dataset']} | {g['game']} | {g['split']} | {g['seeds']} | "
            f"{g['return_mean']:.2f} ± {g['return_std']:.2f} | {g['normalized_mean']:.3f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("root", help="a run folder or a multirun folder holding results.json files")
    parser.add_argument(
        "--out", default=None, help="where to write report.json and report.md (default: ROOT)"
    )
    parser.add_argument("--reps", type=int, default=10_000, help="bootstrap replications (50000 for figures)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    args = parser.parse_args(argv)
    report = aggregate(load_results(args.root), reps=args.reps, seed=args.seed)
    out = Path(args.out or args.root)
    atomic_write_json(out / "report.json", report)
    markdown = to_markdown(report)
    atomic_write_bytes(out / "report.md", markdown.encode())
    print(markdown)


if __name__ == "__main__":
    main()
