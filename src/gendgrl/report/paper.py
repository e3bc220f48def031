"""`--compare paper`: the paper's own per-game numbers beside a report's.

The numbers are typed from the paper's appendix tables into gendgrl/paper_results/procgen.json (each with the
table it came from): train and test returns of every algorithm on 1M expert (5 seeds) and 1M mixed (3 seeds)
data, and the average return of each dataset. A run's dataset name picks the table (procgen_expert_1m,
procgen_mixed_1m). The difference is shown in units of the paper's std over seeds: |z| > 2 is far from the
paper's spread (with 3-5 seeds, the std itself is rough).
"""

from __future__ import annotations

import json
from functools import cache
from importlib import resources
from typing import Any

PAPER_FILE = "procgen.json"


@cache
def paper_results() -> dict[str, Any]:
    return json.loads(resources.files("gendgrl.paper_results").joinpath(PAPER_FILE).read_text())


def paper_value(dataset: str, split: str, game: str, algo: str) -> dict[str, Any] | None:
    for table in paper_results()["tables"].values():
        if table["dataset"] == dataset and table["split"] == split:
            cell = table["games"].get(game, {}).get(algo)
            return None if cell is None else {**cell, "table": table["table"], "seeds": table["seeds"]}
    return None


def paper_dataset_return(dataset: str, game: str) -> dict[str, Any] | None:
    returns = paper_results()["dataset_returns"]
    column = returns["used_for"].get(dataset)
    if column is None or game not in returns["games"]:
        return None
    return {"mean": returns["games"][game][column], "table": returns["table"], "column": column}


def compare(per_game: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows of (dataset, game, algo, split): ours, the paper's, and (ours - paper) / paper std."""
    rows, datasets_seen = [], {}
    for row in per_game:
        if row["split"] not in ("train", "test") or row["variant"] or row["x"] is not None:
            continue
        paper = paper_value(row["dataset"], row["split"], row["game"], row["algo"])
        if paper is None:
            continue
        std = paper["std"]
        rows.append(
            {
                "dataset": row["dataset"],
                "game": row["game"],
                "algo": row["algo"],
                "split": row["split"],
                "ours_mean": row["return_mean"],
                "ours_std": row["return_std"],
                "ours_seeds": len(row["seeds"]),
                "paper_mean": paper["mean"],
                "paper_std": std,
                "paper_seeds": paper["seeds"],
                "z": (row["return_mean"] - paper["mean"]) / std if std > 0 else None,
                "table": paper["table"],
            }
        )
        if row["dataset_return"] is not None:
            datasets_seen.setdefault((row["dataset"], row["game"]), row["dataset_return"])
    for (dataset, game), ours in sorted(datasets_seen.items()):
        paper = paper_dataset_return(dataset, game)
        if paper is not None:
            rows.append(
                {
                    "dataset": dataset,
                    "game": game,
                    "algo": "dataset",
                    "split": "data",
                    "ours_mean": ours,
                    "ours_std": None,
                    "ours_seeds": None,
                    "paper_mean": paper["mean"],
                    "paper_std": None,
                    "paper_seeds": None,
                    "z": None,
                    "table": f"{paper['table']} ({paper['column']})",
                }
            )
    return rows
