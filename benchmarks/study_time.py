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

A run whose results.json has `run_time` (written by gendgrl.train since it records each invocation's start
in `invocations.json`) is measured by that record alone, so committed copies of a study's results.json
files, from whatever machines ran them, measure the study: `python -m benchmarks.study_time
docs/results/mini2/runs`. The time is also given per CPU and precision, as each run recorded them.

`train.log` times are local times: read them in the time zone they were written in (`TZ=...`). A log whose
times disagree with its TensorBoard files' is refused rather than measured wrong.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from collections import defaultdict
from datetime import datetime
from pathlib import Path

from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from gendgrl.utils import atomic_write_json, recorded_path

LOG_TIME = re.compile(r"^\[(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3})\]")
INVOCATION_START = "[gendgrl.train][INFO] - accelerator "
# an invocation that finds its run finished stops before it logs its accelerator: its line starts it (and
# ends the invocation before it), or a later rerun's few seconds would extend the last real one to it
FINISHED_RUN_FOUND = "results.json exists: the run is complete"
SEED_FOLDER = re.compile(r"seed-?\d+")
EVENT_FILE_SLACK_S = 600  # a run's first TensorBoard file is made within minutes of its invocation's start
RESULTS_SLACK_S = 1800  # results.json is written after the final evaluation, minutes after the last event


class StudyTimeError(ValueError):
    """A run folder whose times cannot be measured: it is listed, not counted."""


class TimeZoneError(StudyTimeError):
    """The logs were written in another time zone: every run would be measured wrong."""


def _log_times(log: Path) -> tuple[list[float], list[float]]:
    """(every timestamp, the timestamps that start an invocation) of a run's train.log."""
    times, starts = [], []
    try:
        text = log.read_text(errors="replace")
    except OSError as exc:
        raise StudyTimeError(f"cannot read its train.log ({exc.strerror})") from None
    for number, line in enumerate(text.splitlines(), 1):
        m = LOG_TIME.match(line)
        if m is None:
            continue
        try:
            t = datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()
        except ValueError:  # a bracketed line that is not a time
            continue
        if times and t < times[-1] - 1:  # a log is appended in time order: a measured 0.0 min would be a lie
            raise StudyTimeError(
                f"its train.log goes back in time at line {number} ({m.group(1)} after "
                f"{datetime.fromtimestamp(times[-1]):%Y-%m-%d %H:%M:%S}): edited, or its clock was set back"
            )
        times.append(t)
        if INVOCATION_START in line or FINISHED_RUN_FOUND in line:
            starts.append(t)
    return times, sorted(starts)


def _event_files(run: Path) -> list[Path]:
    return [p for p in run.glob("tensorboard/**/events.out.tfevents.*") if p.is_file()]


def _event_times(events: Path) -> list[float]:
    try:
        acc = EventAccumulator(str(events), size_guidance={"scalars": 0})
        acc.Reload()
        return [e.wall_time for tag in acc.Tags()["scalars"] for e in acc.Scalars(tag)]
    except Exception:  # a truncated file (a killed run) holds no usable times; its invocation ends earlier
        return []


def _check_time_zone(run: Path, starts: list[float], events: list[Path]) -> None:
    """A TensorBoard file is named by its creation time (whole epoch seconds): the run's first one is made
    minutes after an invocation's start, whatever the time zone, so a log read in another zone shows."""
    created = []
    for path in events:
        try:
            created.append(float(path.name.split(".")[3]))
        except (IndexError, ValueError):
            continue
    if not created:
        return
    first = min(created)
    if not any(-1 <= first - s <= EVENT_FILE_SLACK_S for s in starts):
        nearest = min(starts, key=lambda s: abs(first - s))
        raise TimeZoneError(
            f"{recorded_path(run)}: its train.log times and its TensorBoard files disagree by "
            f"{(nearest - first) / 3600:+.1f} h; read the log in the time zone it was written in "
            "(TZ=<zone> python -m benchmarks.study_time ...)"
        )


def run_seconds(run: Path) -> float:
    """Seconds of work in one run folder, summed over its invocations."""
    times, starts = _log_times(run / "train.log")
    if not starts:
        raise StudyTimeError(f"no line of its train.log starts an invocation ({INVOCATION_START.strip()!r})")
    events = _event_files(run)
    _check_time_zone(run, starts, events)
    for path in events:
        times += _event_times(path)
    finished = (run / "results.json").stat().st_mtime
    if finished - max(times) <= RESULTS_SLACK_S:  # a copy that did not keep file times would stretch the run
        times.append(finished)
    total = 0.0
    for i, start in enumerate(starts):
        stop = starts[i + 1] if i + 1 < len(starts) else float("inf")
        total += max((t for t in times if start <= t < stop), default=start) - start
    return total


def _results(run: Path) -> dict:
    try:
        results = json.loads((run / "results.json").read_text())
    except (OSError, ValueError):
        return {}
    return results if isinstance(results, dict) else {}


def _duration(seconds: object) -> bool:
    return (
        isinstance(seconds, int | float)
        and not isinstance(seconds, bool)
        and math.isfinite(seconds)
        and seconds >= 0
    )


def _precision(results: dict) -> str:
    precision = results.get("precision")
    if isinstance(precision, dict):
        return str(precision.get("resolved", "precision not recorded"))
    return "precision not recorded"


def _cell(rel: Path) -> str:
    """A run's cell: its path above the seed folder (`.../seed0` or `.../seed0/job3`)."""
    parts = rel.parts
    seeds = [i for i, part in enumerate(parts) if SEED_FOLDER.fullmatch(part)]
    return str(Path(*parts[: seeds[-1]])) if seeds and seeds[-1] > 0 else str(rel.parent)


def measure(sweep: Path) -> dict:
    cells: dict[str, list[float]] = defaultdict(list)
    machines: dict[str, dict[str, float]] = defaultdict(lambda: {"runs": 0, "run_hours": 0.0})
    unfinished, not_counted = [], []
    runs = {p.parent for p in sweep.rglob("train.log")} | {p.parent for p in sweep.rglob("results.json")}
    for run in sorted(runs):
        rel = run.relative_to(sweep)
        if not (run / "results.json").is_file():
            unfinished.append(str(rel))
            continue
        results = _results(run)
        record = results.get("run_time")
        recorded = record.get("seconds") if isinstance(record, dict) else None
        if _duration(recorded):  # what the run measured itself (gendgrl.runs.run_time)
            seconds = float(recorded)
        elif "run_time" in results:  # edited or damaged: no time is better than a wrong one
            shown = (
                f"run_time.seconds is {recorded!r}" if isinstance(record, dict) else f"run_time is {record!r}"
            )
            not_counted.append(f"{rel} ({shown}, not a duration in seconds)")
            continue
        elif not (run / "train.log").is_file():
            not_counted.append(f"{rel} (no train.log, and its results.json has no run_time)")
            continue
        else:
            try:
                seconds = run_seconds(run)
            except TimeZoneError:
                raise
            except StudyTimeError as exc:
                not_counted.append(f"{rel} ({exc})")
                continue
        cells[_cell(rel)].append(seconds)  # only now: a cell of runs that were not counted is not a cell
        machine = f"{results.get('cpu', 'CPU not recorded')}; {_precision(results)}"
        machines[machine]["runs"] += 1
        machines[machine]["run_hours"] += seconds / 3600
    return {
        "sweep": recorded_path(sweep),
        "cells": {cell: {"runs": len(s), "mean_minutes": sum(s) / len(s) / 60} for cell, s in cells.items()},
        "finished_runs": sum(len(s) for s in cells.values()),
        "run_hours": sum(map(sum, cells.values())) / 3600,
        "machines": dict(machines),  # the CPU and precision each run recorded: its share of the time
        "unfinished": unfinished,
        "not_counted": not_counted,
    }


def _writable(path: Path) -> str | None:
    if path.is_dir():
        return "is a folder"
    for parent in path.parents:
        if parent.exists():
            return None if parent.is_dir() else f"{recorded_path(parent)} is a file"
    return None


def _fail(message: str) -> None:
    """One line on stderr, exit 2: the command's input is wrong, not the tool."""
    print(f"study_time: {message}", file=sys.stderr)
    raise SystemExit(2)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.study_time", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    parser.add_argument("sweep", type=Path, help="a multirun folder, e.g. multirun/mini")
    parser.add_argument("--parallel", type=int, default=2, help="runs that ran at a time (default 2)")
    parser.add_argument("--json", type=Path, default=None, help="also write the numbers here")
    args = parser.parse_args(argv)
    if not args.sweep.is_dir():
        _fail(f"{args.sweep}: no such folder; give the sweep's folder, e.g. multirun/mini")
    if args.parallel < 1:
        _fail(f"--parallel {args.parallel}: must be >= 1")
    if args.json is not None and (problem := _writable(args.json)):
        _fail(f"--json {args.json}: {problem}; give a file's path, e.g. docs/results/mini/run_time.json")
    try:
        out = measure(args.sweep)
    except StudyTimeError as exc:
        _fail(str(exc))
    if out["finished_runs"] == 0:
        listed = f"; not counted: {', '.join(out['not_counted'])}" if out["not_counted"] else ""
        _fail(f"{args.sweep}: no finished run to measure (a results.json beside a train.log){listed}")
    out["parallel"] = args.parallel
    out["wall_hours"] = out["run_hours"] / args.parallel
    print("| cell | runs | minutes per run |\n|---|---|---|")
    for cell, c in out["cells"].items():
        print(f"| {cell} | {c['runs']} | {c['mean_minutes']:.1f} |")
    print(f"\n{out['finished_runs']} finished runs: {out['run_hours']:.2f} h of run time; "
          f"{args.parallel} at a time: {out['wall_hours']:.2f} h of wall clock")  # fmt: skip
    for machine, m in out["machines"].items():
        print(f"on {machine}: {m['runs']} runs, {m['run_hours']:.2f} h")
    if out["unfinished"]:
        print(f"not counted, unfinished: {', '.join(out['unfinished'])}")
    if out["not_counted"]:
        print(f"not counted, finished: {', '.join(out['not_counted'])}")
    if args.json is not None:
        try:
            atomic_write_json(args.json, out)
        except OSError as exc:
            _fail(f"--json {args.json}: cannot write it ({exc.strerror})")


if __name__ == "__main__":
    main()
