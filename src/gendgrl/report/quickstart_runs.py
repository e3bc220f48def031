"""The quickstart across seeds and precisions: one table of several `quickstart.json` files.

    python -m gendgrl.report.quickstart_runs outputs/qs/*/quickstart.json --out docs/results/quickstart

Each file is copied to `<out>/runs/<precision>_seed<k>.json` (its plot path dropped), with its BC runs'
results.json as `<precision>_seed<k>_levels<N>/results.json`, and `<out>/table.md`
lists, per run: the CPU and the precision BC trained in, BC's gap from the fewest and from the most levels
with their 95% intervals, whether the intervals are apart (the few-level one above), the behaviour policy's
gap on the few levels (the levels' own share), and the wall and CPU minutes. From the committed copies:

    python -m gendgrl.report.quickstart_runs docs/results/quickstart/runs/*.json --out docs/results/quickstart
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from gendgrl.utils import atomic_write_bytes, atomic_write_json


class QuickstartRunsError(ValueError):
    """A file that is not a quickstart summary, named with what is missing."""


def load(path: Path) -> dict[str, Any]:
    try:
        summary = json.loads(path.read_text())
        rows = summary["rows"]
        summary["precision"]["resolved"], summary["machine"]["cpu"]["summary"]  # noqa: B018 (presence)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise QuickstartRunsError(f"{path}: not a quickstart.json ({type(exc).__name__}: {exc})") from None
    if "seed" not in summary:  # written before the summary recorded it: BC's results.json holds it
        summary["seed"] = _seed_from_results(path, summary)
    if "levels" not in summary:
        summary["levels"] = sorted(int(n) for n in summary["runs"])
    if not any(r["policy"].startswith("BC") for r in rows):
        raise QuickstartRunsError(f"{path}: no BC row")
    return summary


def bc_results(path: Path, summary: dict[str, Any]) -> dict[str, Path]:
    """Each BC run's results.json beside a quickstart.json (level count -> file); none for a committed copy,
    which has no plot to locate its run folder by."""
    if "plot" not in summary:
        return {}
    root = Path(summary["plot"]).parent  # the recorded run folder; the file may have moved with its folder
    found = {
        n: path.parent / Path(run["results"]).relative_to(root)
        for n, run in summary["runs"].items()
        if "results" in run
    }
    return {n: f for n, f in found.items() if f.is_file()}


def _seed_from_results(path: Path, summary: dict[str, Any]) -> int:
    for results in bc_results(path, summary).values():
        return int(json.loads(results.read_text())["seed"])
    raise QuickstartRunsError(f"{path}: no seed recorded and no BC results.json beside it")


def _row(summary: dict[str, Any], policy: str, levels: int) -> dict[str, Any]:
    for row in summary["rows"]:
        if row["policy"].startswith(policy) and row["train_levels"] == levels:
            return row
    raise QuickstartRunsError(f"no {policy} row for {levels} levels")


def _fmt(stat: list[float]) -> str:
    mean, low, high = stat
    return f"{mean:.2f} [{low:.2f}, {high:.2f}]"


def table(summaries: list[dict[str, Any]]) -> str:
    lines = [
        "| seed | CPU | precision | BC gap, few levels | BC gap, many levels | apart | PPO gap, few levels"
        " | wall min | CPU min |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for s in sorted(summaries, key=lambda s: (s["precision"]["resolved"], s["seed"])):
        few, many = min(s["levels"]), max(s["levels"])
        bc_few, bc_many = _row(s, "BC", few)["gap"], _row(s, "BC", many)["gap"]
        apart = "yes" if few != many and bc_few[1] > bc_many[2] else "no"
        lines.append(
            f"| {s['seed']} | {s['machine']['cpu']['summary']} | {s['precision']['resolved']} | "
            f"{_fmt(bc_few)} ({few}) | {_fmt(bc_many)} ({many}) | {apart} | "
            f"{_fmt(_row(s, 'PPO', few)['gap'])} | {s['seconds'] / 60:.1f} | {s['cpu_seconds'] / 60:.1f} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m gendgrl.report.quickstart_runs", description=__doc__)
    parser.add_argument("files", nargs="+", type=Path, help="quickstart.json files")
    parser.add_argument("--out", type=Path, required=True, help="folder for table.md and runs/")
    args = parser.parse_args(argv)
    try:
        summaries = [load(p) for p in args.files]
    except QuickstartRunsError as exc:
        parser.exit(2, f"{parser.prog}: error: {exc}\n")
    names = [f"{s['precision']['resolved']}_seed{s['seed']}" for s in summaries]
    if len(set(names)) != len(names):
        parser.exit(2, f"{parser.prog}: error: two files for one precision and seed: {sorted(names)}\n")
    for name, summary, path in zip(names, summaries, args.files):
        for n, results in bc_results(path, summary).items():  # each run's own record: splits, trajectories
            atomic_write_bytes(args.out / "runs" / f"{name}_levels{n}" / "results.json", results.read_bytes())
        copy = {k: v for k, v in summary.items() if k != "plot"}
        atomic_write_json(args.out / "runs" / f"{name}.json", copy)
    text = table(summaries)
    atomic_write_bytes(args.out / "table.md", text.encode())
    print(text, end="")


if __name__ == "__main__":
    main()
