"""The second mini-study's findings (experiment=mini2_*, starpilot): cells, random baselines and verdicts on
the paper's four findings, read from the run folders themselves; and, before any result, what its verdict
rules can detect with the seeds it can afford.

    python -m gendgrl.report.mini2 multirun/mini2 --out docs/results/mini2 --copy-runs
    python -m gendgrl.report.mini2 docs/results/mini2/runs --out docs/results/mini2   # from committed runs
    python -m gendgrl.report.mini2 --detectable --episode-sd 5 --seed-sd 1 --out docs/results/mini2

A run is a folder with a `results.json` (gendgrl.train's; finished) or only a `config_resolved.yaml`
(unfinished: listed, never used). Its cell is the results' dataset name and algorithm, its seed the results'
seed. `--copy-runs` copies each finished run's results.json and curve.json into
`<out>/runs/<dataset>/<algo>/seed<k>/`, from which everything is rebuilt.

The rules (fixed before any result; "A above B": A's interval's low end above B's high end):
- a cell's interval on a split: the mean over its seeds of each run's mean episode return, 95%, a two-level
  bootstrap (the seeds, then each picked seed's episodes; aggregate.hierarchical_interval); its gap, each
  run's train - test, resamples the same seeds for both splits, then each split's episodes independently
  (aggregate.hierarchical_difference_interval);
- a cell learned if its train interval lies above the random policy's mean return on its training levels; one
  that did not is named beside every verdict that involves it;
- a comparison is reproduced if the wanted side lies above, not reproduced if the other side does,
  inconclusive if the intervals overlap; degenerate (counted as inconclusive, named in the finding) if a run
  of either side played that split as one trajectory; provisional if a side has fewer than 3 seeds;
- a finding combines its headline comparisons: reproduced if all are, not reproduced if any is not, else
  inconclusive.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gendgrl.config_schema import ACTION_SELECTION
from gendgrl.report.aggregate import hierarchical_difference_interval, hierarchical_interval

# the first study's vocabulary (findings.py is that study's tool, kept as it was)
from gendgrl.report.findings import ALGOS, IMITATION, OFFLINE_RL, PAPER, order
from gendgrl.report.findings import _combine as combine_verdicts
from gendgrl.report.findings import _verdict as relation_verdict
from gendgrl.report.runs import ReportInputError, _read_results, check_splits, copy_run_files
from gendgrl.utils import atomic_write_bytes, atomic_write_json, recorded_path

GAME = "starpilot"
MANY, FEW = "procgen_mini2_levels200", "procgen_mini2_levels10"
FEW_MORE_DATA, SINGLE = "procgen_mini2_levels10_40k", "procgen_mini2_level40_mixed"
CONDITIONS = {  # dataset -> (short name, what it is)
    MANY: ("MANY", "10,000 expert transitions from levels [0, 200)"),
    FEW: ("FEW", "10,000 expert transitions from levels [0, 10)"),
    FEW_MORE_DATA: ("FEW_MORE_DATA", "40,000 expert transitions from levels [0, 10)"),
    SINGLE: ("SINGLE", "10,000 mixed expert/suboptimal transitions on level 40"),
}
PLANNED = {MANY: ALGOS, FEW: ("bc", "cql"), FEW_MORE_DATA: ("bc", "cql"), SINGLE: ("bc", "cql", "iql")}
SEEDS = 3  # planned seeds per cell: a comparison of a cell with fewer is provisional
SPLITS = ("train", "test")
RUN_FILES = ("results.json", "curve.json")
RESAMPLES = 2000  # the intervals' bootstrap resamples (seed 0)
STUDY_PAPER = {
    **{key: PAPER[key] for key in ("F1", "F3", "F4")},
    "F2a": PAPER["F2"] + " (F2, first half: more levels at the same size)",
    "F2b": "more training levels help more than more data from the same levels: 10,000 transitions from 200 "
    "levels raise test return and shrink the gap against 40,000 from 10 (F2, second half)",
}
NOT_RUN = "not yet run"


class Mini2Error(ValueError):
    """Input the findings cannot use; the message names the file and what to do."""


# ------------------------------------------------------------------------------------------------ the runs


def find_runs(roots: list[Path]) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The finished runs (their cell, seed and results) and the unfinished ones under `roots`, checked:
    a run of another game or outside the study's cells, a results.json not gendgrl.train's, or two runs of
    one cell and seed stop it, naming the file."""
    folders: set[Path] = set()
    for root in roots:
        if not root.is_dir():
            raise Mini2Error(f"{root} is not a folder: pass the study's sweep folder or its committed runs")
        for name in ("results.json", "config_resolved.yaml"):  # resolved: two ROOTs may name one run
            folders |= {p.parent.resolve() for p in root.rglob(name)}
    if not folders:
        raise Mini2Error(
            f"no run folder (results.json or config_resolved.yaml) under {', '.join(map(str, roots))}: pass "
            "multirun/mini2 or docs/results/mini2/runs"
        )
    finished, unfinished, seen = [], [], {}
    for folder in sorted(folders):
        path = folder / "results.json"
        if not path.is_file():
            unfinished.append({"folder": recorded_path(folder), **_config_cell(folder)})
            continue
        try:
            results = _read_results(path)
        except ReportInputError as err:
            raise Mini2Error(str(err)) from None
        run = _check_run(path, results)
        cell = (run["dataset"], run["algo"], run["seed"])
        if cell in seen:
            raise Mini2Error(
                f"{recorded_path(path)} and {recorded_path(seen[cell])} are both {run['algo']} on "
                f"{run['dataset']}, seed {run['seed']}: pass a ROOT that holds each run once"
            )
        seen[cell] = path
        finished.append({**run, "folder": folder})
    _check_same_levels(finished)
    return finished, unfinished


def _fail(path: Path, what: str, fix: str = "") -> Mini2Error:
    fix = (
        fix
        or "it is not a results.json of gendgrl.train: delete it (the run counts as unfinished) or rerun it"
    )
    return Mini2Error(f"{recorded_path(path)}: {what}; {fix}")


def _check_run(path: Path, results: dict[str, Any]) -> dict[str, Any]:
    """The run's cell from its results, and every value the findings read, so a damaged file is one line."""
    other = "pass a ROOT holding only the second mini-study's runs"
    game = (results.get("env") or {}).get("game")
    if game != GAME:
        raise _fail(path, f"a run of {game!r}, not {GAME}", other)
    dataset, algo = (results.get("dataset") or {}).get("name"), results.get("algo")
    if dataset not in PLANNED:
        raise _fail(path, f"dataset {dataset!r} is not one of the study's ({', '.join(PLANNED)})", other)
    if algo not in PLANNED[dataset]:
        raise _fail(path, f"{algo!r} on {dataset} is not a cell of the study", other)
    if not isinstance(results.get("seed"), int):
        raise _fail(path, "no seed")
    _check_study_splits(path, results["splits"], "")
    second = one_rule_splits(results)
    if second is not None:
        rule, splits = second
        if rule not in ACTION_SELECTION:
            raise _fail(
                path, f"also_evaluated.action_selection is {rule!r}, not one of {', '.join(ACTION_SELECTION)}"
            )
        if not isinstance(splits, dict) or not all(isinstance(v, dict) for v in splits.values()):
            raise _fail(path, f"also_evaluated ({rule}) has no splits")
        try:  # the second evaluation's splits are read as the first's: finite returns, means that match
            check_splits(path, splits, results, "also_evaluated.splits")
        except ReportInputError as err:
            raise Mini2Error(str(err)) from None
        _check_study_splits(path, splits, f"also_evaluated ({rule}) ")
    return {"dataset": dataset, "algo": algo, "seed": results["seed"], "results": results}


def _check_study_splits(path: Path, splits: dict[str, Any], where: str) -> None:
    """What the findings read of each of the study's splits: its returns, level range and trajectory marks."""
    for name in SPLITS:
        split = splits.get(name)
        if split is None:
            raise _fail(path, f"{where}no {name} split (the study evaluates {' and '.join(SPLITS)})")
        levels = split.get("split")
        if not isinstance(split.get("returns"), list) or not split["returns"]:
            raise _fail(path, f"{where}splits.{name} has no returns")
        if not isinstance(levels, dict) or not {"start", "stop", "any_level"} <= set(levels):
            raise _fail(path, f"{where}splits.{name}.split is {levels!r}, not its level range")
        if not isinstance(split.get("distinct_trajectories"), int) or not isinstance(
            split.get("one_trajectory"), bool
        ):
            raise _fail(path, f"{where}splits.{name} lacks distinct_trajectories or one_trajectory")


def _config_cell(folder: Path) -> dict[str, Any]:
    """What an unfinished run's config says of its cell (nothing when it cannot be read)."""
    try:
        config = yaml.safe_load((folder / "config_resolved.yaml").read_text())
        return {"dataset": config["dataset"]["name"], "algo": config["algo"]["name"], "seed": config["seed"]}
    except (OSError, yaml.YAMLError, KeyError, TypeError):
        return {"dataset": None, "algo": None, "seed": None}


def _levels_key(run: dict[str, Any], split: str) -> dict[str, Any]:
    """What a split's random baseline depends on: the game, its level range and the distribution mode."""
    levels = run["results"]["splits"][split]["split"]
    return {
        "game": GAME,
        "distribution_mode": (run["results"].get("env") or {}).get("distribution_mode", "easy"),
        "start": levels["start"],
        "stop": levels["stop"],
        "any_level": bool(levels["any_level"]),
    }


def _check_same_levels(runs: list[dict[str, Any]]) -> None:
    """One condition's runs were evaluated on the same level ranges (its random baseline is played there)."""
    first: dict[tuple[str, str], dict[str, Any]] = {}
    for run in runs:
        for split in SPLITS:
            key, known = _levels_key(run, split), first.setdefault((run["dataset"], split), run)
            if key != _levels_key(known, split):
                raise Mini2Error(
                    f"{recorded_path(run['folder'] / 'results.json')} evaluated {split} on {key}, "
                    f"{recorded_path(known['folder'] / 'results.json')} on {_levels_key(known, split)}: "
                    "runs of one condition share their levels; rerun the odd one"
                )


def _copy_target(run: dict[str, Any], out: Path) -> Path:
    return out / "runs" / run["dataset"] / run["algo"] / f"seed{run['seed']}"


def check_copy_targets(runs: list[dict[str, Any]], roots: list[Path], out: Path) -> None:
    """`--copy-runs` copies no run into a ROOT beside itself (OUT inside ROOT, or ROOT = OUT/runs laid out
    otherwise): the next report would find each such run twice. A run already at its copy's place (a
    rebuild from OUT/runs) is left as it is."""
    for run in runs:
        target = _copy_target(run, out).resolve()
        if target == run["folder"].resolve():
            continue
        root = next((r for r in roots if target.is_relative_to(r.resolve())), None)
        if root is not None:
            raise Mini2Error(
                f"--copy-runs would copy {recorded_path(run['folder'])} to {recorded_path(target)}, inside "
                f"ROOT {root}, where the next report finds it twice: pass an --out outside the ROOTs"
            )


def copy_runs(runs: list[dict[str, Any]], out: Path) -> None:
    for run in runs:
        copy_run_files(run["folder"], _copy_target(run, out), None, RUN_FILES)


# ------------------------------------------------------------------------------------------ the baselines


def cached_baselines(out: Path) -> dict[str, dict[str, Any]]:
    """`<out>/baselines.json`'s random-policy entries by their key (none when there is no file)."""
    path = out / "baselines.json"
    if not path.is_file():
        return {}
    try:
        entries = json.loads(path.read_text())["random"]
        found = {json.dumps(e["key"], sort_keys=True): {**e, "mean": float(e["mean"])} for e in entries}
        for entry in found.values():  # a NaN mean would make every cell "did not learn"
            if not isinstance(entry["key"], dict) or not math.isfinite(entry["mean"]):
                raise ValueError(f"an entry {entry['key']!r} with mean {entry['mean']!r}")
        return found
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise Mini2Error(
            f"{recorded_path(path)} is not this tool's baselines ({type(err).__name__}: {err}): delete it, "
            "and the random baseline is played again"
        ) from None


def random_baselines(
    runs: list[dict[str, Any]], out: Path, episodes: int, entries: dict[str, dict[str, Any]]
) -> dict[str, Any]:
    """Per (dataset, split) the random policy's mean return on those levels, played once per level range and
    cached in `<out>/baselines.json` (`entries`, read before) by what it depends on (game, levels,
    distribution mode, episodes)."""
    keys = {}
    for run in runs:
        for split in SPLITS:
            keys[(run["dataset"], split)] = {**_levels_key(run, split), "episodes": episodes}
    path = out / "baselines.json"
    entries = dict(entries)
    missing = {json.dumps(k, sort_keys=True): k for k in keys.values()}.keys() - entries.keys()
    if missing:
        # the environment (procgen's stack) only when a level range is not cached: a rebuild from committed
        # runs and their baselines.json goes without it
        from gendgrl.envs import procgen

        for text in sorted(missing):
            key = json.loads(text)
            levels = procgen.LevelSplit("random", key["start"], key["stop"], key["any_level"])
            result = procgen.evaluate(
                procgen.RandomPolicy(0), key["game"], levels, key["episodes"], num_envs=32, seed=0,
                distribution_mode=key["distribution_mode"],
            )  # fmt: skip
            entries[text] = {"key": key, "mean": result.mean, "returns": result.returns.tolist()}
        record = {
            "policy": "uniform random actions (procgen.RandomPolicy(0)), 32 envs, level seed 0",
            "random": [entries[k] for k in sorted(entries)],
        }
        atomic_write_json(path, record)
    found = {cell: entries[json.dumps(key, sort_keys=True)] for cell, key in keys.items()}
    return {f"{dataset}/{split}": {**e["key"], "mean": e["mean"]} for (dataset, split), e in found.items()}


# -------------------------------------------------------------------------------------------------- cells


def _interval(mean: float, low: float, high: float) -> dict[str, float]:
    return {"mean": mean, "low": low, "high": high}


def summarize_cell(
    dataset: str, algo: str, group: list[dict[str, Any]], random: dict[str, Any]
) -> dict[str, Any]:
    """A cell's seeds, per split its interval and evaluation's telling marks, its gap and whether it
    learned."""
    group = sorted(group, key=lambda r: r["seed"])
    cell: dict[str, Any] = {"dataset": dataset, "condition": CONDITIONS[dataset][0], "algo": algo,
                            "seeds": [r["seed"] for r in group], "finished": len(group)}  # fmt: skip
    if not group:
        return {**cell, **dict.fromkeys(SPLITS), "gap": None, "learned": None, "precision": [], "cpu": [],
                "checkpoint_updates": {}}  # fmt: skip
    episodes = {split: [np.asarray(r["splits"][split]["returns"], float) for r in group] for split in SPLITS}
    for split in SPLITS:
        found = [r["splits"][split] for r in group]
        base = random.get(f"{dataset}/{split}")
        normalized = [s["normalized_mean"] for s in found] if group[0]["results"].get("normalization") else []
        cell[split] = {
            **_interval(*hierarchical_interval(episodes[split], RESAMPLES)),
            "normalized_mean": float(np.mean(normalized)) if normalized else None,
            "episodes": [len(e) for e in episodes[split]],
            "distinct_trajectories_min": min(s["distinct_trajectories"] for s in found),
            "one_trajectory_seeds": [r["seed"] for r, s in zip(group, found) if s["one_trajectory"]],
            "levels_from": sorted({s.get("levels_from", "split") for s in found}),
            "random": None if base is None else base["mean"],
        }
    cell["gap"] = _interval(*hierarchical_difference_interval(episodes["train"], episodes["test"], RESAMPLES))
    cell["gap"]["one_trajectory_seeds"] = sorted(
        set(cell["train"]["one_trajectory_seeds"]) | set(cell["test"]["one_trajectory_seeds"])
    )
    cell["learned"] = cell["train"]["random"] is not None and cell["train"]["low"] > cell["train"]["random"]
    results = [r["results"] for r in group]
    cell["precision"] = sorted(
        {str((r.get("precision") or {}).get("resolved", "not recorded")) for r in results}
    )
    cell["cpu"] = sorted({str(r.get("cpu", "not recorded")) for r in results})
    cell["checkpoint_updates"] = {
        str(r["seed"]): (r.get("checkpoint") or {}).get("global_step") for r in results
    }  # the update of the checkpoint evaluated (chosen by validation return), per seed
    return cell


def one_rule_splits(results: dict[str, Any]) -> tuple[str, dict[str, Any]] | None:
    """The run's final splits under the one rule of `final_eval.also_action_selection` (its first splits
    when that rule was the run's own), with the rule's name; None for a run evaluated once."""
    also = results.get("also_evaluated")
    if not isinstance(also, dict) or "action_selection" not in also:
        return None
    return also["action_selection"], results["splits"] if also.get("same_as_first") else also.get("splits")


def summarize(
    runs: list[dict[str, Any]], random: dict[str, Any], one_rule: bool = False
) -> dict[tuple[str, str], dict[str, Any]]:
    """Every planned cell, finished seeds or none: by each run's own action rule (its first evaluation), or,
    `one_rule`, by the rule every method also played (a run evaluated once does not count there)."""
    by_cell: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        splits = run["results"]["splits"]
        if one_rule:
            second = one_rule_splits(run["results"])
            if second is None:
                continue
            splits = second[1]
        by_cell[(run["dataset"], run["algo"])].append({**run, "splits": splits})
    return {
        (dataset, algo): summarize_cell(dataset, algo, by_cell[(dataset, algo)], random)
        for dataset, algos in PLANNED.items()
        for algo in algos
    }


# ----------------------------------------------------------------------------------------------- verdicts


def _name(cell: dict[str, Any], with_condition: bool) -> str:
    name = cell["algo"].upper() + (f" on {cell['condition']}" if with_condition else "")
    return name + (" (did not learn)" if cell["learned"] is False else "")


def _side(cell: dict[str, Any], split: str) -> dict[str, Any]:
    values = cell[split] or {}
    return {"dataset": cell["dataset"], "condition": cell["condition"], "algo": cell["algo"],
            "split": split, "seeds": cell["finished"], "learned": cell["learned"],
            **{k: values.get(k) for k in ("mean", "low", "high")}}  # fmt: skip


def _seeds_text(verdict: str, provisional: bool, seeds: int) -> str:
    return f"{verdict}, provisional ({seeds} of {SEEDS} seeds)" if provisional else verdict


def compare(a: dict[str, Any], b: dict[str, Any] | None, split: str, wanted: str, with_condition: bool):
    """One comparison of `a`'s interval on `split` ("test" or "gap") against `b`'s (against 0 when `b` is
    None), wanting `a` `above` or `below` it."""
    sides = [a] if b is None else [a, b]
    label = " vs ".join(_name(c, with_condition) for c in sides) + ("" if b else " vs 0")
    label += f", {split}" if with_condition else ""  # F2 compares a test return and a gap per pair
    record: dict[str, Any] = {
        "compare": label, "split": split, "want": wanted,
        "a": _side(a, split), "b": None if b is None else _side(b, split),
        "did_not_learn": [_name(c, with_condition) for c in sides if c["learned"] is False],
    }  # fmt: skip
    seeds = min(c["finished"] for c in sides)
    if seeds == 0:
        return {**record, "verdict": NOT_RUN, "degenerate": False, "provisional": False, "seeds": 0,
                "text": NOT_RUN}  # fmt: skip
    replayed = [c for c in sides if (c[split] or {}).get("one_trajectory_seeds")]
    other = [0.0, 0.0] if b is None else [b[split]["low"], b[split]["high"]]
    verdict = (
        "degenerate"
        if replayed
        else relation_verdict(order([a[split]["low"], a[split]["high"]], other), wanted)
    )
    provisional = seeds < SEEDS
    text = _seeds_text(verdict, provisional, seeds)
    if replayed:
        text += (
            " (one trajectory: "
            + "; ".join(
                f"{_name(c, with_condition)} seed(s) {c[split]['one_trajectory_seeds']}" for c in replayed
            )
            + ")"
        )
    return {**record, "verdict": verdict, "degenerate": bool(replayed), "provisional": provisional,
            "seeds": seeds, "text": text}  # fmt: skip


def finding(key: str, what: str, comparisons: list[dict[str, Any]], headline: list[dict[str, Any]]):
    """The finding's verdict from its `headline` comparisons; a degenerate one counts as inconclusive and is
    named; all of them not yet run: not yet run."""
    ran = [c for c in headline if c["verdict"] != NOT_RUN]
    verdict = combine_verdicts([c["verdict"] for c in headline]) if ran else NOT_RUN
    provisional = any(c["provisional"] for c in ran)
    seeds = min((c["seeds"] for c in ran), default=0)
    text = _seeds_text(verdict, provisional, seeds)
    degenerate = [c["compare"] for c in headline if c["degenerate"]]
    waiting = [c["compare"] for c in headline if c["verdict"] == NOT_RUN]
    if degenerate:
        text += f"; degenerate, counted as inconclusive: {', '.join(degenerate)}"
    if ran and waiting:
        text += f"; not yet run: {', '.join(waiting)}"
    return {"paper": STUDY_PAPER[key], "what": what, "verdict": verdict, "provisional": provisional,
            "text": text, "headline": [c["compare"] for c in headline], "degenerate": degenerate,
            "comparisons": comparisons}  # fmt: skip


def findings(cells: dict[tuple[str, str], dict[str, Any]]) -> dict[str, Any]:
    def f2_half(key: str, other: str, what: str) -> dict[str, Any]:
        comparisons = [
            compare(cells[(MANY, algo)], cells[(other, algo)], split, wanted, True)
            for algo in ("bc", "cql")
            for split, wanted in (("test", "above"), ("gap", "below"))
        ]
        return finding(key, what, comparisons, comparisons[:2])

    f1 = [
        compare(cells[(MANY, a)], cells[(MANY, b)], "test", "above", False)
        for a in IMITATION
        for b in OFFLINE_RL
    ]
    f3 = [compare(cells[(SINGLE, a)], cells[(SINGLE, "bc")], "test", "above", False) for a in ("cql", "iql")]
    f4 = [compare(cells[(MANY, a)], None, "gap", "above", False) for a in ALGOS]
    out = {
        "F1": finding(
            "F1", "test return on MANY, imitation above offline RL (BC's pairs decide)", f1, f1[:3]
        ),
        "F2a": f2_half(
            "F2a", FEW, "MANY against FEW (same size, 200 vs 10 levels), BC's test return and gap"
        ),
        "F2b": f2_half(
            "F2b",
            FEW_MORE_DATA,
            "MANY against FEW_MORE_DATA (10,000 from 200 levels vs 40,000 from 10), BC's test return and gap",
        ),
        "F3": finding("F3", "test return on SINGLE (level 40), offline RL above BC", f3, f3),
        "F4": finding("F4", "gap (train - test) on MANY above 0, every algorithm", f4, f4),
    }
    out["F2b"]["context"] = [
        {
            "compare": f"{algo.upper()}: FEW_MORE_DATA vs FEW test return (4x data on the same levels)",
            "a": _side(cells[(FEW_MORE_DATA, algo)], "test"),
            "b": _side(cells[(FEW, algo)], "test"),
            "relation": _relation(cells[(FEW_MORE_DATA, algo)], cells[(FEW, algo)]),
        }
        for algo in ("bc", "cql")
    ]
    return out


def _relation(a: dict[str, Any], b: dict[str, Any]) -> str:
    if not (a["finished"] and b["finished"]):
        return NOT_RUN
    return order([a["test"]["low"], a["test"]["high"]], [b["test"]["low"], b["test"]["high"]])


# ----------------------------------------------------------------------------------------------- the pages


def _ci(x: dict[str, Any] | None) -> str:
    if not x or x.get("mean") is None:
        return "—"
    return f"{x['mean']:.2f} [{x['low']:.2f}, {x['high']:.2f}]"


def _num(x: float | None) -> str:
    return "—" if x is None else f"{x:.2f}"


def findings_markdown(result: dict[str, Any]) -> str:
    lines = [
        "# The second mini-study's findings",
        "",
        "Written by `python -m gendgrl.report.mini2` from the runs' results.json. Intervals: 95%,",
        'two-level bootstrap (seeds, then episodes) of the mean episode return; "A above B": A\'s low end',
        "above B's high end. A degenerate comparison (a run's split was one trajectory) never decides a",
        "finding. The verdicts are by each method's own action rule (the paper's protocol); where the runs",
        "also played one rule for every method, the same verdicts under that rule follow.",
        "",
    ]
    one_rule = result.get("one_rule")
    header = "| finding | the paper | verdict (each method's own rule) |"
    if one_rule:
        header += f" verdict (every method: {one_rule['action_selection']}) |"
    lines += [header, "|---|---|---|" + ("---|" if one_rule else "")]
    for key, f in result["findings"].items():
        row = f"| {key} | {f['paper']} | **{f['text']}** |"
        if one_rule:
            row += f" {one_rule['findings'][key]['text']} |"
        lines.append(row)
    lines += _findings_sections(result["findings"], "")
    if one_rule:
        rule = one_rule["action_selection"]
        lines += ["", f"# Under one rule: every method acts by `{rule}`", "",
                  "The same checkpoints, splits and levels, evaluated a second time "
                  f"(`final_eval.also_action_selection={rule}`).", ""]  # fmt: skip
        lines += _findings_sections(one_rule["findings"], f" (every method: {rule})")
    if result["unfinished"]:
        lines += [
            "",
            "Unfinished runs (not used): " + ", ".join(_unfinished_text(u) for u in result["unfinished"]),
        ]
    return "\n".join(lines) + "\n"


def _findings_sections(found: dict[str, Any], suffix: str) -> list[str]:
    lines: list[str] = []
    for key, f in found.items():
        lines += ["", f"## {key}{suffix}: {f['text']}", "", f"The paper: {f['paper']}.", "",
                  f"Measured: {f['what']}.", "",
                  "| comparison | split | want first | first | second | verdict | counts |",
                  "|---|---|---|---|---|---|---|"]  # fmt: skip
        for c in f["comparisons"]:
            second = _ci(c["b"]) if c["b"] else "0"
            counts = "yes" if c["compare"] in f["headline"] else "listed"
            lines.append(
                f"| {c['compare']} | {c['split']} | {c['want']} | {_ci(c['a'])} | {second} | {c['text']} "
                f"| {counts} |"
            )
        if f.get("context"):
            lines += ["", "Context, no verdict:", "", "| comparison | first | second | first's interval |",
                      "|---|---|---|---|"]  # fmt: skip
            lines += [
                f"| {c['compare']} | {_ci(c['a'])} | {_ci(c['b'])} | {c['relation']} |" for c in f["context"]
            ]
    return lines


def _unfinished_text(run: dict[str, Any]) -> str:
    return f"{run['algo']} on {run['dataset']} seed {run['seed']}" if run["algo"] else run["folder"]


def cells_markdown(result: dict[str, Any]) -> str:
    text = _cells_table(result["cells"])
    if result.get("one_rule"):
        rule = result["one_rule"]["action_selection"]
        text += f"\nThe same checkpoints with every method acting by `{rule}`:\n\n"
        text += _cells_table(result["one_rule"]["cells"])
    return text


def _cells_table(cells: list[dict[str, Any]]) -> str:
    lines = [
        "| dataset | algo | seeds finished | train [95%] | test [95%] | gap [95%] | random train "
        "| random test | learned | min distinct trajectories (train, test) | precision | CPU |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        train, test = c["train"] or {}, c["test"] or {}
        distinct = (
            f"{train['distinct_trajectories_min']}, {test['distinct_trajectories_min']}" if train else "—"
        )
        learned = {True: "yes", False: "**no**", None: "—"}[c["learned"]]
        lines.append(
            f"| {c['dataset']} | {c['algo']} | {c['finished']} of {SEEDS} | {_ci(train)} | {_ci(test)} "
            f"| {_ci(c['gap'])} | {_num(train.get('random'))} | {_num(test.get('random'))} | {learned} "
            f"| {distinct} | {', '.join(c['precision']) or '—'} | {', '.join(c['cpu']) or '—'} |"
        )
    return "\n".join(lines) + "\n"


def report(roots: list[Path], out: Path, copy: bool, episodes: int) -> dict[str, Any]:
    runs, unfinished = find_runs(roots)
    rules = sorted({second[0] for run in runs if (second := one_rule_splits(run["results"])) is not None})
    if len(rules) > 1:
        raise Mini2Error(
            f"the runs' also_evaluated rules differ ({', '.join(rules)}): one study plays one second rule; "
            "pass runs of one study"
        )
    if copy:
        check_copy_targets(runs, roots, out)
    cached = cached_baselines(out)  # before anything is written: a damaged cache stops it too
    out.mkdir(parents=True, exist_ok=True)
    if copy:
        copy_runs(runs, out)
    random = random_baselines(runs, out, episodes, cached)
    cells = summarize(runs, random)
    one_rule_cells = summarize(runs, random, one_rule=True) if rules else None
    result = {
        "study": "mini2",
        "game": GAME,
        "seeds_planned": SEEDS,
        "interval": f"95%, two-level bootstrap (seeds, then episodes), {RESAMPLES} resamples, seed 0",
        "conditions": {d: {"name": n, "what": w} for d, (n, w) in CONDITIONS.items()},
        "random": random,
        "cells": list(cells.values()),
        "unfinished": unfinished,
        "findings": findings(cells),
        # the same verdict rules with every method acting by one rule (final_eval.also_action_selection)
        "one_rule": None
        if one_rule_cells is None
        else {
            "action_selection": rules[0],
            "cells": list(one_rule_cells.values()),
            "findings": findings(one_rule_cells),
        },
    }
    atomic_write_json(out / "findings.json", result)
    atomic_write_bytes(out / "findings.md", findings_markdown(result).encode())
    atomic_write_bytes(out / "cells.md", cells_markdown(result).encode())
    return result


# ---------------------------------------------------------------------------------------- detectability


def _bootstrap_means(rng: np.random.Generator, runs: np.ndarray, picked: np.ndarray) -> np.ndarray:
    """Per study and resample, the two-level bootstrap's mean: `runs` (studies, seeds, episodes) of returns,
    `picked` (studies, resamples, seeds) the resampled seeds; each picked seed's episodes resampled anew."""
    studies, _, episodes = runs.shape
    drawn = rng.integers(episodes, size=(*picked.shape, episodes))
    values = runs[np.arange(studies)[:, None, None, None], picked[..., None], drawn]
    return values.mean(axis=(2, 3))


def detectable(
    episode_sd: float, seed_sd: float, seeds: int = SEEDS, episodes: int = 100, studies: int = 400,
    resamples: int = 1000, seed: int = 0,
) -> dict[str, Any]:  # fmt: skip
    """By simulation, the smallest difference between two cells' means whose 95% two-level intervals lie
    apart, and the smallest gap whose interval excludes 0, in 80% (and 50%) of studies.

    Each interval is the study's own (95%, `resamples` two-level bootstrap resamples: seeds, then each
    picked seed's episodes). A simulated run's episodes are normal around its mean (sd `episode_sd`), its
    mean normal around the cell's (sd `seed_sd`); a gap's run has independent train and test seed effects
    and episodes. Shifting a cell's returns by d shifts its bootstrap interval by exactly d, so with the
    same draws for every d a study's two intervals separate at difference d when d > high(A) - low(B), and
    a gap g's interval lies above 0 when g > -low: the smallest d at power p is the p-quantile of high(A)
    - low(B) over studies."""
    rng = np.random.default_rng(seed)

    def runs(n: int) -> np.ndarray:
        effects = rng.normal(0.0, seed_sd, size=(n, seeds, 1))
        return effects + rng.normal(0.0, episode_sd, size=(n, seeds, episodes))

    chunk = max(1, 2_000_000 // (resamples * seeds * episodes))
    separation, gap_low = [], []
    for start in range(0, studies, chunk):
        n = min(chunk, studies - start)
        bounds = []
        for _ in range(2):  # cells A and B
            means = _bootstrap_means(rng, runs(n), rng.integers(seeds, size=(n, resamples, seeds)))
            bounds.append(np.quantile(means, [0.025, 0.975], axis=1))
        separation.append(bounds[0][1] - bounds[1][0])
        picked = rng.integers(seeds, size=(n, resamples, seeds))
        gaps = _bootstrap_means(rng, runs(n), picked) - _bootstrap_means(rng, runs(n), picked)
        gap_low.append(-np.quantile(gaps, 0.025, axis=1))
    separation, gap_low = np.concatenate(separation), np.concatenate(gap_low)
    powers = (0.8, 0.5)
    return {
        "inputs": {
            "episode_sd": episode_sd,
            "seed_sd": seed_sd,
            "seeds": seeds,
            "episodes": episodes,
            "studies": studies,
            "resamples": resamples,
            "seed": seed,
        },  # fmt: skip
        "method": " ".join(detectable.__doc__.split("\n\n")[1].split()),
        "difference": {f"{p:.0%}": float(np.quantile(separation, p)) for p in powers},
        "gap": {f"{p:.0%}": float(np.quantile(gap_low, p)) for p in powers},
    }


# ----------------------------------------------------------------------------------------------------- CLI


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m gendgrl.report.mini2", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument(
        "roots", nargs="*", type=Path, help="sweep folders (multirun/mini2) or committed runs"
    )
    parser.add_argument("--out", type=Path, required=True, help="folder for findings.json/.md and cells.md")
    parser.add_argument(
        "--copy-runs", action="store_true", help="copy each run's results and curve into OUT/runs"
    )
    parser.add_argument("--random-episodes", type=int, default=100, help="episodes of the random baseline")
    parser.add_argument(
        "--detectable", action="store_true", help="simulate the smallest detectable differences"
    )
    parser.add_argument("--episode-sd", type=float, help="--detectable: SD of one episode's return in a run")
    parser.add_argument("--seed-sd", type=float, help="--detectable: SD of a run's true mean across seeds")
    parser.add_argument("--seeds", type=int, default=SEEDS, help="--detectable: seeds per cell")
    parser.add_argument("--episodes", type=int, default=100, help="--detectable: episodes per run and split")
    parser.add_argument("--studies", type=int, default=400, help="--detectable: simulated studies")
    parser.add_argument("--resamples", type=int, default=1000, help="--detectable: bootstrap resamples")
    args = parser.parse_args(argv)

    def fail(message: str) -> None:
        parser.exit(2, f"{parser.prog}: error: {message}\n")

    if args.out.exists() and not args.out.is_dir():
        fail(f"--out {args.out}: is a file, not a folder")
    if args.detectable:
        given = [args.episode_sd, args.seed_sd]
        if any(x is None or not math.isfinite(x) or x < 0 for x in given):
            fail("--detectable needs --episode-sd and --seed-sd, finite numbers >= 0")
        if min(args.seeds, args.episodes, args.studies, args.resamples) < 1 or args.seeds < 2:
            fail("--seeds must be >= 2 and --episodes, --studies, --resamples >= 1")
        result = detectable(
            args.episode_sd, args.seed_sd, args.seeds, args.episodes, args.studies, args.resamples
        )
        atomic_write_json(args.out / "detectable.json", result)
        print(json.dumps({k: result[k] for k in ("inputs", "difference", "gap")}, indent=2))
        return
    if not args.roots:
        fail("pass ROOT (a sweep folder or committed runs), or --detectable")
    if args.random_episodes < 1:
        fail(f"--random-episodes {args.random_episodes}: must be >= 1")
    try:
        result = report(args.roots, args.out, args.copy_runs, args.random_episodes)
    except Mini2Error as err:
        fail(str(err))
    sys.stdout.write(findings_markdown(result))


if __name__ == "__main__":
    main()
