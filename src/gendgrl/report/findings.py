"""Verdicts on the paper's four findings from a mini-study report (docs/results/mini/README.md), by the rules
fixed there before any result: two settings' intervals apart decide, overlapping ones are inconclusive.

    gendgrl-report multirun/mini --out docs/results/mini
    python -m gendgrl.report.findings docs/results/mini      # writes findings.md and findings.json there

It reads the report's aggregate rows (min-max normalized IQM with its interval, per dataset, algorithm and
split, `gap` = train - test) and nothing else. A comparison one of whose rows counts a run whose episodes of
the split were all one trajectory (`one_trajectory_runs`) is `degenerate`: a replay is not a sample, so it
never decides a finding.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from gendgrl.utils import atomic_write_bytes, atomic_write_json

EXPERIMENT = "mini"  # report.experiment of conf/experiment/mini_all.yaml
MANY, FEW, SINGLE = "procgen_mini_levels200", "procgen_mini_levels10", "procgen_mini_level40_mixed"
IMITATION, OFFLINE_RL = ("bc", "bct", "dt"), ("bcq", "cql", "iql")
ALGOS = IMITATION + OFFLINE_RL
PAPER = {
    "F1": "BC and the sequence models generalize better to test levels than BCQ, CQL and IQL (1M expert)",
    "F2": "at a fixed number of transitions, more training levels raise test return and shrink the gap",
    "F3": "on a single level with mixed data, offline RL (CQL, IQL) matches or beats BC",
    "F4": "with expert data from 200 levels, train return is above test return for every method",
}


RUN_THE_STUDY = (
    "run the whole study (python train.py -m experiment=mini_all hydra/launcher=local) and report it again"
)


REPORT_AGAIN = "report it again with gendgrl-report"


class FindingsError(ValueError):
    """The report lacks what a verdict needs."""


def order(first: list[float], second: list[float]) -> str:
    """`above` if interval `first` lies entirely above `second`, `below` if entirely below, else `overlap`."""
    if first[0] > second[1]:
        return "above"
    if first[1] < second[0]:
        return "below"
    return "overlap"


def _verdict(relation: str, wanted: str) -> str:
    if relation == "overlap":
        return "inconclusive"
    return "reproduced" if relation == wanted else "not reproduced"


def _combine(verdicts: list[str]) -> str:
    """All reproduced: reproduced; any not reproduced: not reproduced; else (overlaps and degenerate
    comparisons) inconclusive."""
    if "not reproduced" in verdicts:
        return "not reproduced"
    return "reproduced" if verdicts and all(v == "reproduced" for v in verdicts) else "inconclusive"


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _check_row(row: dict[str, Any], where: str = "an aggregate row") -> None:
    """A row the rules can read: its keys, and a finite IQM inside its own finite interval. `where` names
    the row in the message (aggregate[3])."""
    missing = [k for k in ("dataset", "algo", "split", "iqm", "iqm_ci") if k not in row]
    if missing:
        raise FindingsError(f"{where} lacks {', '.join(missing)}: {row!r}")
    interval = row["iqm_ci"]
    named = f"{where} ({row['split']} row of {row['algo']} on {row['dataset']})"
    if not _number(row["iqm"]):
        raise FindingsError(f"{where}.iqm is {row['iqm']!r}: {named} needs a finite number; {REPORT_AGAIN}")
    if not (isinstance(interval, list) and len(interval) == 2 and all(_number(x) for x in interval)):
        raise FindingsError(
            f"{where}.iqm_ci is {interval!r}: {named} needs [low, high], two finite numbers; {REPORT_AGAIN}"
        )
    if not interval[0] <= interval[1]:
        raise FindingsError(
            f"{where}.iqm_ci is {interval!r}: {named} has a low end above its high end; {REPORT_AGAIN}"
        )
    if not interval[0] <= row["iqm"] <= interval[1]:
        raise FindingsError(
            f"{where}.iqm is {row['iqm']!r}, outside its own interval {interval!r}: {named} is not what "
            f"gendgrl-report writes; {REPORT_AGAIN}"
        )


def _cell(rows: dict, dataset: str, algo: str, split: str) -> dict[str, Any]:
    try:
        return rows[(dataset, algo, split)]
    except KeyError:
        raise FindingsError(
            f"the report has no {split} row for {algo} on {dataset}: {RUN_THE_STUDY}"
        ) from None


def _text(row: dict[str, Any]) -> str:
    low, high = row["iqm_ci"]
    return f"{row['iqm']:.3f} [{low:.3f}, {high:.3f}]"


def _replayed(row: dict[str, Any]) -> str:
    """How many of the row's runs replayed one trajectory in every episode (the report's count), as text."""
    n = row.get("one_trajectory_runs") or 0
    return f"{n} of {row.get('runs', '?')} runs one trajectory" if n else ""


def _compare(label: str, a: dict, b: dict | None, wanted: str) -> dict[str, str]:
    """One comparison: `a`'s interval against `b`'s (against 0 when `b` is None). A side with a run whose
    episodes were all one trajectory is a replay, not a sample: the comparison is `degenerate`, and it never
    decides a finding (it counts as inconclusive)."""
    other = b["iqm_ci"] if b else [0.0, 0.0]
    measured = f"{_text(a)} vs {_text(b)}" if b else _text(a)
    replayed = [
        f"{side}: {_replayed(row)}" for side, row in (("first", a), ("second", b)) if row and _replayed(row)
    ]
    if replayed:
        return {"compare": label, "measured": f"{measured} ({'; '.join(replayed)})", "verdict": "degenerate"}
    return {"compare": label, "measured": measured, "verdict": _verdict(order(a["iqm_ci"], other), wanted)}


def findings(report: dict[str, Any]) -> dict[str, Any]:
    """The four findings' comparisons and verdicts from a report's `aggregate` rows."""
    if not isinstance(report, dict) or not isinstance(report.get("aggregate", []), list):
        raise FindingsError("the report is not a gendgrl-report report.json (no list of aggregate rows)")
    if report.get("complete") is False:
        raise FindingsError(
            "the report is of an incomplete study (--allow-incomplete): finish it (run the same command "
            "again, it resumes) and report it again"
        )
    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    for i, row in enumerate(report.get("aggregate", [])):
        if not isinstance(row, dict):
            raise FindingsError(f"aggregate[{i}] is not an object: {row!r}")
        if row.get("experiment", EXPERIMENT) != EXPERIMENT or row.get("variant"):
            continue
        _check_row(row, f"aggregate[{i}]")
        if row.get("interval", "ci95") != "ci95":
            raise FindingsError(
                f"the report's intervals are {row['interval']!r}; the rules use 95% CIs: report it again "
                "without --interval"
            )
        key = (row["dataset"], row["algo"], row["split"])
        if key in rows:
            raise FindingsError(f"the report has two {key[2]} rows for {key[1]} on {key[0]}")
        rows[key] = row

    measured = {dataset for dataset, _, _ in rows}

    def cell(dataset: str, algo: str, split: str) -> dict[str, Any]:
        return _cell(rows, dataset, algo, split)

    def f1() -> list[dict]:
        return [
            _compare(f"{a} vs {b}", cell(MANY, a, "test"), cell(MANY, b, "test"), "above")
            for a in IMITATION
            for b in OFFLINE_RL
        ]

    def f2() -> list[dict]:
        return [
            _compare(
                f"{algo} {what}: 200 vs 10 levels", cell(MANY, algo, split), cell(FEW, algo, split), wanted
            )
            for algo in ALGOS
            for split, wanted, what in (("test", "above", "test IQM"), ("gap", "below", "gap"))
        ]

    def f3() -> list[dict]:
        return [
            _compare(f"{a} vs bc", cell(SINGLE, a, "test"), cell(SINGLE, "bc", "test"), "above")
            for a in ("cql", "iql")
        ]

    def f4() -> list[dict]:
        return [_compare(f"{algo} gap", cell(MANY, algo, "gap"), None, "above") for algo in ALGOS]

    def finding(what: str, needs: tuple[str, ...], compare: Callable[[], list[dict]], headline: str = ""):
        """`headline`: the prefix of the comparisons the verdict rests on (all of them when empty). A
        condition with no run in the report leaves its findings unmeasured; a partly run one is an error."""
        missing = [dataset for dataset in needs if dataset not in measured]
        if missing:
            return {"what": what, "comparisons": [], "headline": [], "verdict": "not measured yet",
                    "missing": f"no run of {', '.join(missing)} in the report: {RUN_THE_STUDY}"}  # fmt: skip
        comparisons = compare()
        counted = [c for c in comparisons if c["compare"].startswith(headline)]
        return {"what": what, "comparisons": comparisons, "headline": [c["compare"] for c in counted],
                "verdict": _combine([c["verdict"] for c in counted])}  # fmt: skip

    out = {
        "F1": finding("test IQM on levels200", (MANY,), f1, "bc vs"),
        "F2": finding("levels200 against levels10, BC's test IQM and gap", (MANY, FEW), f2, "bc "),
        "F3": finding("test IQM on level 40", (SINGLE,), f3),
        "F4": finding("normalized gap (train - test) on levels200", (MANY,), f4),
    }
    if all(f["verdict"] == "not measured yet" for f in out.values()):
        raise FindingsError(
            f"the report has no condition of the mini-study that a finding needs: {RUN_THE_STUDY}"
        )
    for key, f in out.items():
        f["paper"] = PAPER[key]
    return out


def markdown(result: dict[str, Any]) -> str:
    lines = [
        "# Findings (generated by `python -m gendgrl.report.findings`)",
        "",
        "Min-max normalized IQM over seeds with its 95% interval; the rules are in README.md. The table",
        "gives the comparisons each verdict rests on; the sections below give every comparison.",
        "",
        "| finding | the paper | measured | verdict |",
        "|---|---|---|---|",
    ]
    for key, f in result.items():
        counted = [c for c in f["comparisons"] if c["compare"] in f["headline"]]
        measured = "; ".join(f"{c['compare']}: {c['measured']}" for c in counted) or f["missing"]
        lines.append(f"| {key} | {f['paper']} | {f['what']}: {measured} | **{f['verdict']}** |")
    for key, f in result.items():
        lines += ["", f"## {key}: {f['verdict']}", ""]
        if not f["comparisons"]:
            lines.append(f["missing"])
            continue
        lines += ["| comparison | measured | verdict |", "|---|---|---|"]
        lines += [f"| {c['compare']} | {c['measured']} | {c['verdict']} |" for c in f["comparisons"]]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m gendgrl.report.findings", description=__doc__)
    parser.add_argument("folder", help="a gendgrl-report output folder (its report.json)")
    args = parser.parse_args(argv)
    path = Path(args.folder) / "report.json"

    def fail(message: str) -> None:  # one line naming the file, exit 2 (a user error)
        print(f"findings: {message}", file=sys.stderr)
        raise SystemExit(2)

    if not path.is_file():
        fail(f"{path} does not exist: run `gendgrl-report <sweep folder> --out {args.folder}` first")
    try:
        report = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        fail(f"{path} is not JSON ({exc}): run `gendgrl-report <sweep folder> --out {args.folder}`")
    try:
        result = findings(report)
    except FindingsError as exc:
        fail(f"{path}: {exc}")
    atomic_write_json(Path(args.folder) / "findings.json", result)
    atomic_write_bytes(Path(args.folder) / "findings.md", markdown(result).encode())
    print(markdown(result))


if __name__ == "__main__":
    main()
