"""How long a sweep's runs took: the run time of each finished run, summed per cell and for the whole sweep.

    python -m benchmarks.study_time multirun/mini
    python -m benchmarks.study_time multirun/mini --parallel 2 --json docs/results/mini/run_time.json

A study that is stopped and resumed (`ckpt_path=last`) has no single wall clock, so this measures each run
from what the run itself wrote: every invocation starts at its first `train.log` line and ends at the last
timestamp it left before the next invocation (log lines, TensorBoard events, `results.json`). An
invocation that only found the run finished costs about nothing. Work an interruption threw away (after the
last checkpoint) is counted up to the last event it wrote, so the total is a slight overestimate of an
uninterrupted study. `--parallel N` divides the total by the number of runs that ran at a time: the wall
clock of an uninterrupted study on the same machine under the same load.
"""

from __future__ import annotations

import argparse
import re
from collections import defaultdict
from datetime import datetime
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from gendgrl.utils import atomic_write_json, recorded_path

LOG_TIME = re.compile(r"^\[(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})\]")
INVOCATION_START = "[gendgrl.train][INFO] - accelerator "


def _log_times(log: Path) -> tuple[list[float], list[float]]:
    """(every timestamp, the timestamps that start an invocation) of a run's train.log."""
    times, starts = [], []
    for line in log.read_text(errors="replace").splitlines():
        m = LOG_TIME.match(line)
        if m is None:
            continue
        t = datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()
        times.append(t)
        if INVOCATION_START in line:
            starts.append(t)
    return times, starts


def _event_times(run: Path) -> list[float]:
    times = []
    for events in run.glob("tensorboard/**/events.out.tfevents.*"):
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        times += [e.wall_time for tag in acc.Tags()["scalars"] for e in acc.Scalars(tag)]
    return times


def run_seconds(run: Path) -> float:
    """Seconds of work in one run folder, summed over its invocations."""
    times, starts = _log_times(run / "train.log")
    if not starts:
        return 0.0
    times += _event_times(run)
    if (run / "results.json").exists():
        times.append((run / "results.json").stat().st_mtime)
    total = 0.0
    for i, start in enumerate(starts):
        stop = starts[i + 1] if i + 1 < len(starts) else float("inf")
        total += max(t for t in times if start <= t < stop) - start
    return total


def measure(sweep: Path) -> dict:
    cells: dict[str, list[float]] = defaultdict(list)
    unfinished = []
    for results_dir in sorted(p.parent for p in sweep.rglob("train.log")):
        rel = results_dir.relative_to(sweep)
        if not (results_dir / "results.json").exists():
            unfinished.append(str(rel))
            continue
        cells[str(rel.parent)].append(run_seconds(results_dir))
    return {
        "sweep": recorded_path(sweep),
        "cells": {cell: {"runs": len(s), "mean_minutes": sum(s) / len(s) / 60} for cell, s in cells.items()},
        "finished_runs": sum(len(s) for s in cells.values()),
        "run_hours": sum(map(sum, cells.values())) / 3600,
        "unfinished": unfinished,
    }


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.study_time", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("sweep", type=Path, help="a multirun folder, e.g. multirun/mini")
    parser.add_argument("--parallel", type=int, default=2, help="runs that ran at a time (default 2)")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args()
    if not args.sweep.is_dir():
        raise SystemExit(f"{args.sweep}: no such folder; give the sweep's folder, e.g. multirun/mini")
    if args.parallel < 1:
        raise SystemExit(f"--parallel {args.parallel}: must be >= 1")
    out = measure(args.sweep)
    if out["finished_runs"] == 0:
        raise SystemExit(f"{args.sweep}: no finished run (no results.json beside a train.log)")
    out["parallel"] = args.parallel
    out["wall_hours"] = out["run_hours"] / args.parallel
    print("| cell | runs | minutes per run |\n|---|---|---|")
    for cell, c in out["cells"].items():
        print(f"| {cell} | {c['runs']} | {c['mean_minutes']:.1f} |")
    print(f"\n{out['finished_runs']} finished runs: {out['run_hours']:.2f} h of run time; "
          f"{args.parallel} at a time: {out['wall_hours']:.2f} h of wall clock")  # fmt: skip
    if out["unfinished"]:
        print(f"not counted, unfinished: {', '.join(out['unfinished'])}")
    if args.json is not None:
        atomic_write_json(args.json, out)


if __name__ == "__main__":
    main()
