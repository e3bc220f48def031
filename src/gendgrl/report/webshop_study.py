"""The WebShop study at CPU scale (experiment=webshop_cpu): its phase-1 choice, table, curves and verdicts.

    python -m gendgrl.report.webshop_study multirun/webshop_cpu --select      # phase 1: BC's learning rate
    python -m gendgrl.report.webshop_study multirun/webshop_cpu --out docs/results/webshop_cpu --copy-runs
    python -m gendgrl.report.webshop_study docs/results/webshop_cpu/runs --out docs/results/webshop_cpu

A run is a folder with `curve.json` (the WebShop evaluation's, callbacks/webshop_eval.py) and
`config_resolved.yaml` (or the `run.json` that `--copy-runs` writes beside the copied curve and results); its
`results.json` once it finished. Each run is found once (the same algorithm, learning rate and seed twice
would count as two seeds) and all on one shop, else the report stops naming the folders; a damaged file is
named in one line. The table says how many of a row's runs have finished. With phase 1's `selection.json`
in OUT (`--select --out OUT`), a run at the rate not chosen is shown, marked, and draws no verdict.

The rules, fixed before any run (docs/results/webshop_cpu/README.md):

- phase 1 (`--select`, reads BC seed 0's curves only, never a test score): each learning rate's plateau is
  the mean validation score over its last PLATEAU_EVALUATIONS evaluations; the higher plateau wins, a tie
  the paper's 5e-5;
- a score's interval: 95%, a two-level bootstrap (the seeds, then the goals within each seed's evaluation),
  so a run's evaluation noise counts as well as the spread over seeds; a baseline's over its seeds (random:
  3) and goals;
- BC beats the rule baseline when its test interval lies above the rule's; it is below when its interval
  lies under; otherwise the two are not separated;
- BCQ and CQL buy when every seed bought in more than half its test episodes, and beat random clicking when
  their test interval lies above random's.

Baselines (random clicking, seeds 0-2; the rule baseline; the scripted expert without noise, an upper bound)
are played once on the runs' shop and cached in `<out>/baselines.json`, per goal.
"""

from __future__ import annotations

import argparse
import io
import itertools
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gendgrl.report.aggregate import hierarchical_interval
from gendgrl.report.runs import copy_run_files, curve_runs
from gendgrl.utils import atomic_write_bytes, atomic_write_json, recorded_path

RUN_FILES = ("curve.json", "results.json")
PLATEAU_EVALUATIONS = 3  # phase 1: the plateau is the mean of the last 3 validation scores (300 updates)
PAPER_LR = 5e-5
BUYS = 50.0  # % of test episodes ended by a purchase, in every seed
SEEDS = 3  # a verdict from fewer finished seeds is marked provisional
SPLITS = ("test", "train")  # results.json's names: train = the train_eval goals
BASELINE_SEEDS = (0, 1, 2)
KINDS = ("product", "option", "next", "buy")  # held-out accuracies drawn
MISSES = ("chose_next_on_product", "chose_buy_on_option")  # the greedy choice where the label was not


class StudyError(ValueError):
    """Input the study's report cannot use; the message names the file."""


# ------------------------------------------------------------------------------------------------ the runs


def find_runs(root: Path) -> list[dict[str, Any]]:
    webshop = lambda curve: isinstance(curve, dict) and curve.get("game") == "webshop"  # noqa: E731
    runs = curve_runs(root, _run_record, StudyError, keep=webshop)
    for run in runs:
        _check_files(run)
    if not runs:
        raise StudyError(f"no WebShop run with a curve.json under {recorded_path(root)}")
    _check_one_study(runs)
    return runs


def _check_files(run: dict[str, Any]) -> None:
    """Every value the report reads from a run's curve and results, so a damaged file is one line naming it
    before anything is written."""
    reading = run["folder"] / "curve.json"
    try:
        for point in run["points"]:
            float(point["return"]), float(point["purchase_rate"]), dict(point["held_out_accuracy"])
            [float(r) for r in point["returns"]]
        reading = run["folder"] / "results.json"
        if run["results"] is not None:
            for split in SPLITS:
                found = run["results"]["splits"][split]
                [float(r) for r in found["returns"]]
                float(found["purchase_rate"]), float(found["success_rate"]), bool(found["never_buys"])
    except (ValueError, KeyError, TypeError, AttributeError) as err:
        raise StudyError(f"{recorded_path(reading)}: unreadable run ({type(err).__name__}: {err})") from None


def _check_one_study(runs: list[dict[str, Any]]) -> None:
    """One run per algorithm, learning rate and seed (a run found twice would count as two seeds), all on
    one shop (the baselines are played on it)."""
    seen: dict[tuple, Path] = {}
    for run in runs:
        key = (run["algo"], float(run["lr"]), int(run["seed"]))
        if key in seen:
            raise StudyError(
                f"{recorded_path(run['folder'])} and {recorded_path(seen[key])} are both {run['algo']} at lr "
                f"{run['lr']:g}, seed {run['seed']}: pass a ROOT that holds each run once"
            )
        seen[key] = run["folder"]
    shops = {json.dumps(_shop_key(run["env"]), sort_keys=True): run["folder"] for run in runs}
    if len(shops) > 1:
        raise StudyError(
            "the runs are on different shops (env settings differ: "
            + ", ".join(recorded_path(f) for f in shops.values())
            + "): pass a ROOT with one study's runs"
        )


def _run_record(folder: Path) -> dict[str, Any]:
    if (folder / "run.json").is_file():
        record = json.loads((folder / "run.json").read_text())
    else:
        config = yaml.safe_load((folder / "config_resolved.yaml").read_text())
        env = dict(config["env"])
        env["cache_dir"] = None  # a machine's search-index cache: rebuilt where the baselines are played
        if env.get("catalogue"):  # a real catalogue: named relative to the project where it is inside it
            env["catalogue"] = recorded_path(env["catalogue"])
        record = {"algo": config["algo"]["name"], "seed": config["seed"],
                  "lr": config["algo"]["webshop_module"]["lr"], "env": env}  # fmt: skip
    if not isinstance(record, dict):
        raise TypeError(f"holds {type(record).__name__}, not a run's record")
    missing = [k for k in ("algo", "seed", "lr", "env") if k not in record]
    if missing:
        raise KeyError(f"lacks {missing}")
    return {"algo": str(record["algo"]), "seed": int(record["seed"]), "lr": float(record["lr"]),
            "env": dict(record["env"])}  # fmt: skip


def copy_runs(runs: list[dict[str, Any]], out: Path) -> None:
    for run in runs:
        target = out / "runs" / run["algo"] / f"lr{run['lr']:g}" / f"seed{run['seed']}"
        copy_run_files(run["folder"], target, {k: run[k] for k in ("algo", "seed", "lr", "env")}, RUN_FILES)


# ------------------------------------------------------------------------------------------------ phase 1


def select_lr(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Phase 1's rule on BC seed 0's validation curves (never a test score)."""
    candidates = {}
    for run in runs:
        if run["algo"] != "bc" or run["seed"] != 0:
            continue
        scores = [p["return"] for p in run["points"]]
        tail = run["points"][-PLATEAU_EVALUATIONS:]
        candidates[run["lr"]] = {
            "evaluations": len(scores),
            "updates": [p["updates"] for p in run["points"]],
            "validation_scores": scores,
            "plateau": float(np.mean([p["return"] for p in tail])) if scores else None,
            "finished": run["results"] is not None,
        }
    if len(candidates) < 2:
        raise StudyError(f"phase 1 needs BC seed 0 at two learning rates; found {sorted(candidates)}")
    counts = {c["evaluations"] for c in candidates.values()}
    if len(counts) > 1 or not all(c["finished"] for c in candidates.values()):
        raise StudyError(
            "phase 1 is not finished: "
            + ", ".join(f"lr {lr:g}: {c['evaluations']} evaluations" for lr, c in sorted(candidates.items()))
        )
    best = max(c["plateau"] for c in candidates.values())
    tied = [lr for lr, c in candidates.items() if c["plateau"] == best]
    chosen = PAPER_LR if PAPER_LR in tied else min(tied)
    rule = (
        f"highest mean validation score over the last {PLATEAU_EVALUATIONS} evaluations; a tie: {PAPER_LR:g}"
    )
    shown = {f"{lr:g}": c for lr, c in sorted(candidates.items())}
    return {"rule": rule, "candidates": shown, "chosen_lr": chosen}


# ------------------------------------------------------------------------------------------------ baselines

# the env settings the baselines depend on; `tag` names the generator's version (conf/env/webshop.yaml)
SHOP_KEYS = ("catalogue", "num_products", "catalogue_seed", "human_goals", "price_seed", "tag", "tagger",
             "search", "query", "split_stops", "splits", "step_limit", "reduce_actions", "val_goals",
             "eval_goals")  # fmt: skip


def _shop_key(env: dict[str, Any]) -> dict[str, Any]:
    """The env settings the baselines are played with (baselines.json's key)."""
    return {k: env.get(k) for k in SHOP_KEYS}


def baselines(runs: list[dict[str, Any]], out: Path) -> dict[str, Any]:
    """Random clicking (3 seeds), the rule baseline and the noise-free expert, per goal, on the runs' test,
    train_eval and the validation goals of their curves; cached in `<out>/baselines.json`."""
    env = runs[0]["env"]
    key = _shop_key(env)
    path = out / "baselines.json"
    try:  # a cache: an unreadable or incomplete one is played again, as one of another shop
        cached = json.loads(path.read_text())
        complete = all(cached["baselines"][split] for split in (*SPLITS, "val")) and cached["goals"]
        if cached.get("key") == key and complete:
            return cached
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass
    # the shop and its rollouts (seconds to build): a report rebuilt from committed runs reads the cache
    from gendgrl.envs.webshop.expert import ExpertNoise, ScriptedExpert
    from gendgrl.envs.webshop.factory import eval_env, goal_splits, make_shop, query_fn
    from gendgrl.envs.webshop.rollout import RandomClickPolicy, choice_decider, rule_decider, run_episode

    shop = make_shop(env)
    splits = goal_splits(shop, env)
    queries = query_fn(env, shop)
    limit = env.get("eval_goals")
    goals = {name: list(splits[name].indices()) for name in ("train", "test")}
    goals = {name: g[: int(limit)] if limit else g for name, g in goals.items()}
    goals["val"] = (
        list(splits["val"].indices())[: int(env["val_goals"])]
        if env.get("val_goals")
        else list(splits["val"].indices())
    )

    def play(decide, goal_list, seed) -> dict[str, list]:
        environment = eval_env(shop, env, seed)
        results = [run_episode(environment, g, decide) for g in goal_list]
        return {
            "scores": [float(r.reward) * 100 for r in results],
            "bought": [bool(r.purchased) for r in results],
        }

    record: dict[str, Any] = {"key": key, "goals": goals, "baselines": {}}
    for name, goal_list in goals.items():
        random = [play(choice_decider(RandomClickPolicy(s), queries), goal_list, s) for s in BASELINE_SEEDS]
        rule = play(rule_decider, goal_list, 0)
        expert = play(ScriptedExpert(ExpertNoise(), seed=0).decide, goal_list, 0)
        record["baselines"][name] = {"random": random, "rule": [rule], "expert": [expert]}
    out.mkdir(parents=True, exist_ok=True)
    atomic_write_json(path, record)
    return record


# ------------------------------------------------------------------------------------------------ the table


def _interval(per_seed: list[list[float]]) -> dict[str, float]:
    mean, low, high = hierarchical_interval([np.asarray(x, dtype=float) for x in per_seed])
    return {"mean": mean, "low": low, "high": high}


def summarize(
    runs: list[dict[str, Any]], lines: dict[str, Any], chosen_lr: float | None = None
) -> dict[str, Any]:
    """The table's rows; with phase 1's `chosen_lr`, a run at another rate (phase 1's other BC run) is marked
    `not_chosen`: shown, but no verdict is drawn from it."""
    groups: dict[tuple[str, float], list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        groups[(run["algo"], run["lr"])].append(run)
    rows = {}
    for name in ("random", "rule", "expert"):
        rows[name] = {"seeds": None}
        for split in SPLITS:
            played = lines["baselines"][split][name]  # one entry per seed
            rows[name][split] = {
                **_interval([p["scores"] for p in played]),
                "bought": [100 * float(np.mean(p["bought"])) for p in played],
                "success": float(np.mean([100 * np.mean(np.asarray(p["scores"]) >= 100) for p in played])),
                "never_buys": [not any(p["bought"]) for p in played],
            }
    for (algo, lr), group in sorted(groups.items()):
        finished = [r for r in group if r["results"] is not None]
        label = f"{algo} (lr {lr:g})"
        row: dict[str, Any] = {"seeds": sorted(r["seed"] for r in finished), "runs": len(group)}
        if chosen_lr is not None and lr != chosen_lr:
            row["not_chosen"] = True
        for split in SPLITS:
            if not finished:
                row[split] = None
                continue
            per_seed = [[x * 10 for x in r["results"]["splits"][split]["returns"]] for r in finished]
            bought = [float(r["results"]["splits"][split]["purchase_rate"]) for r in finished]
            success = [float(r["results"]["splits"][split]["success_rate"]) for r in finished]
            never = [bool(r["results"]["splits"][split]["never_buys"]) for r in finished]
            row[split] = {**_interval(per_seed), "bought": bought, "success": float(np.mean(success)),
                          "never_buys": never}  # fmt: skip
        # the update each seed's evaluated checkpoint was saved at (the best by validation): a run that scored
        # the same at every validation keeps its first
        row["checkpoint_updates"] = [
            (r["results"].get("checkpoint") or {}).get("global_step") for r in finished
        ]
        row["curve"] = _curve(group)
        rows[label] = row
    return rows


def _curve(group: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Validation score (mean over seeds, 95% two-level interval) and held-out accuracy at every evaluation
    all seeds have reached."""
    shared = sorted(set.intersection(*({p["updates"] for p in r["points"]} for r in group)))
    curve = []
    for updates in shared:
        points = [next(p for p in r["points"] if p["updates"] == updates) for r in group]
        accuracy = {}
        for kind in (*KINDS, *MISSES):  # accuracies, then what the greedy choice was where it missed
            key = kind if kind.startswith("chose_") else f"accuracy_{kind}"
            values = [p["held_out_accuracy"].get(key) for p in points]
            values = [v for v in values if v is not None]
            if values:
                accuracy[kind] = float(np.mean(values))
        curve.append({"updates": updates, **_interval([p["returns"] for p in points]),
                      "purchase_rate": float(np.mean([p["purchase_rate"] for p in points])),
                      "held_out_accuracy": accuracy})  # fmt: skip
    return curve


def _chosen_lr(path: Path) -> float | None:
    """Phase 1's choice (`--select --out OUT` writes it), None before phase 1 was run with --out."""
    if not path.is_file():
        return None
    try:
        return float(json.loads(path.read_text())["chosen_lr"])
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise StudyError(
            f"{recorded_path(path)}: unreadable ({type(err).__name__}: {err}); rewrite it with --select --out"
        ) from None


def verdicts(rows: dict[str, Any]) -> dict[str, str]:
    """The stated rules' verdicts; one drawn from fewer than SEEDS finished seeds says it is provisional."""
    rule, random = rows["rule"]["test"], rows["random"]["test"]
    found = {}
    for label, row in rows.items():
        test = row.get("test")
        if test is None or row.get("seeds") is None or row.get("not_chosen"):  # a baseline, unfinished, or
            continue  # phase 1's rate that was not chosen
        algo = label.split(" ")[0]
        if algo == "bc":
            if test["low"] > rule["high"]:
                found[label] = "above the rule baseline (intervals apart)"
            elif test["high"] < rule["low"]:
                found[label] = "below the rule baseline (intervals apart)"
            else:
                found[label] = "not separated from the rule baseline"
            if any(test["never_buys"]):
                found[label] += " (never buys in a seed)"
        else:
            buys = all(b > BUYS for b in test["bought"])
            above = test["low"] > random["high"]
            found[label] = (
                f"{'buys' if buys else 'does not buy'} (bought % per seed: "
                f"{', '.join(f'{b:.0f}' for b in test['bought'])}); "
                f"{'above' if above else 'not above'} random clicking"
                + (" (never buys in a seed)" if any(test["never_buys"]) else "")
            )
        if len(row["seeds"]) < SEEDS:
            found[label] = f"provisional, {len(row['seeds'])} of {SEEDS} seeds: {found[label]}"
    return found


def paired_with_rule(runs: list[dict[str, Any]], lines: dict[str, Any]) -> dict[str, Any]:
    """A secondary number, no verdict: per (algorithm, rate), the mean over test goals of the run's score
    minus the rule's on the same goal, with its two-level 95% interval (seeds, then goals)."""
    rule = dict(zip(lines["goals"]["test"], lines["baselines"]["test"]["rule"][0]["scores"], strict=True))
    groups: dict[str, list[list[float]]] = defaultdict(list)
    for run in runs:
        if run["results"] is None:
            continue
        split = run["results"]["splits"]["test"]
        goals = split.get("goal_indices") or lines["goals"]["test"]
        differences = [x * 10 - rule[g] for x, g in zip(split["returns"], goals, strict=True) if g in rule]
        groups[f"{run['algo']} (lr {run['lr']:g})"].append(differences)
    return {label: _interval(per_seed) for label, per_seed in sorted(groups.items())}


def table(rows: dict[str, Any]) -> str:
    lines = [
        "| policy | seeds | test score [95% CI] | test success % | test bought % "
        "| train_eval score [95% CI] | checkpoint (updates) |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, row in rows.items():
        test, train = row.get("test"), row.get("train")
        if test is None:
            lines.append(f"| {label} | 0 of {row['runs']} finished | — | — | — | — | — |")
            continue
        if row.get("seeds") is None:  # a baseline: its runs
            seeds = str(len(test["bought"]))
        elif len(row["seeds"]) < row["runs"]:  # some seeds still running: not silently fewer
            seeds = f"{len(row['seeds'])} of {row['runs']} finished"
        else:
            seeds = str(len(row["seeds"]))
        success = f"{test['success']:.1f}"
        bought = ", ".join(f"{b:.0f}" for b in test["bought"])
        shown = f"{label}, not chosen in phase 1" if row.get("not_chosen") else label
        chosen = ", ".join(str(u) for u in row.get("checkpoint_updates") or [] if u is not None) or "—"
        lines.append(f"| {shown} | {seeds} | {_ci(test)} | {success} | {bought} | {_ci(train)} | {chosen} |")
    return "\n".join(lines) + "\n"


def _ci(x: dict[str, float]) -> str:
    return f"{x['mean']:.1f} [{x['low']:.1f}, {x['high']:.1f}]"


def plot(path: Path, rows: dict[str, Any], lines: dict[str, Any]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    learned = {label: row for label, row in rows.items() if row.get("curve")}
    fig, (score_ax, accuracy_ax, miss_ax) = plt.subplots(1, 3, figsize=(13.0, 3.4))
    for i, (label, row) in enumerate(learned.items()):
        x = [c["updates"] for c in row["curve"]]
        score_ax.plot(x, [c["mean"] for c in row["curve"]], color=f"C{i}", label=label)
        score_ax.fill_between(x, [c["low"] for c in row["curve"]], [c["high"] for c in row["curve"]],
                              color=f"C{i}", alpha=0.2)  # fmt: skip
    for name, color in (("random", "C7"), ("rule", "C3")):
        value = float(np.mean([np.mean(p["scores"]) for p in lines["baselines"]["val"][name]]))
        score_ax.axhline(value, color=color, linestyle="--", linewidth=1, label=f"{name} (same goals)")
    score_ax.set_xlabel("updates")
    score_ax.set_ylabel(f"validation score, {len(lines['goals']['val'])} goals (95% CI)")
    score_ax.legend(fontsize=7)
    bc = [row for label, row in learned.items() if label.startswith("bc ")]
    for row, style in zip(bc, itertools.cycle(("-", ":", "--", "-."))):  # every BC rate drawn
        for j, kind in enumerate(KINDS):
            x = [c["updates"] for c in row["curve"] if kind in c["held_out_accuracy"]]
            y = [c["held_out_accuracy"][kind] for c in row["curve"] if kind in c["held_out_accuracy"]]
            accuracy_ax.plot(x, y, color=f"C{j}", linestyle=style, label=kind if row is bc[0] else None)
    bc_labels = [label for label in learned if label.startswith("bc ")]
    styles = zip(bc_labels, itertools.cycle(("solid", "dotted", "dashed", "dash-dot")))
    accuracy_ax.set_title("; ".join(f"{style}: {label}" for label, style in styles), fontsize=7)
    accuracy_ax.set_xlabel("updates")
    accuracy_ax.set_ylabel("BC's held-out choice accuracy")
    accuracy_ax.set_ylim(0, 1)
    accuracy_ax.legend(fontsize=7, title="step kind", title_fontsize=7)
    for i, (label, row) in enumerate(learned.items()):  # every algorithm: where its greedy choice went
        for miss, style in zip(MISSES, ("-", ":")):
            x = [c["updates"] for c in row["curve"] if miss in c["held_out_accuracy"]]
            y = [c["held_out_accuracy"][miss] for c in row["curve"] if miss in c["held_out_accuracy"]]
            miss_ax.plot(x, y, color=f"C{i}", linestyle=style, label=f"{label}: {miss.replace('_', ' ')}")
    miss_ax.set_xlabel("updates")
    miss_ax.set_ylabel("share of held-out steps")
    miss_ax.set_ylim(0, 1)
    miss_ax.legend(fontsize=6)
    fig.tight_layout()
    image = io.BytesIO()  # written whole (atomically), as the report's other files
    fig.savefig(image, format="png", dpi=120)
    atomic_write_bytes(path, image.getvalue())
    plt.close(fig)


# ------------------------------------------------------------------------------------------------ command


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m gendgrl.report.webshop_study",
                                     description=__doc__.split("\n\n")[0])  # fmt: skip
    parser.add_argument(
        "root", type=Path, help="the study's sweep folder (multirun/webshop_cpu) or committed runs"
    )
    parser.add_argument("--out", type=Path, help="folder for study.json/.md/.png (not with --select)")
    parser.add_argument("--select", action="store_true", help="phase 1: the learning rate the rule chooses")
    parser.add_argument("--copy-runs", action="store_true", help="copy each run's small files into OUT/runs")
    args = parser.parse_args(argv)
    try:
        if not args.select and args.out is None:
            raise StudyError("pass --out OUT (the report's folder), or --select for phase 1's choice")
        if args.out is not None and args.out.exists() and not args.out.is_dir():
            raise StudyError(f"--out {args.out}: is a file, not a folder")
        runs = find_runs(args.root)
        chosen_lr = None if args.select else _chosen_lr(args.out / "selection.json")
        rates = sorted({run["lr"] for run in runs})
        if not args.select and chosen_lr is None and len(rates) > 1:
            raise StudyError(
                f"the runs are at {len(rates)} learning rates ({', '.join(f'{r:g}' for r in rates)}) and "
                f"{recorded_path(args.out / 'selection.json')} does not exist: record phase 1's choice "
                f"first (python -m gendgrl.report.webshop_study {args.root} --select --out {args.out})"
            )
        if args.select:
            choice = select_lr(runs)
            print(json.dumps(choice, indent=1))
            if args.out is not None:
                args.out.mkdir(parents=True, exist_ok=True)
                atomic_write_json(args.out / "selection.json", choice)
            return
    except StudyError as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.copy_runs:
        copy_runs(runs, args.out)
    lines = baselines(runs, args.out)
    rows = summarize(runs, lines, chosen_lr)
    found = verdicts(rows)
    paired = paired_with_rule(runs, lines)
    text = table(rows) + "\n" + "".join(f"- {label}: {v}\n" for label, v in found.items())
    text += "\nTest score minus the rule baseline's on the same goal (a secondary number, no verdict):\n"
    text += "".join(f"- {label}: {_ci(d)}\n" for label, d in paired.items())
    plot(args.out / "study.png", rows, lines)
    atomic_write_json(args.out / "study.json", {"rows": rows, "verdicts": found, "paired_with_rule": paired})
    atomic_write_bytes(args.out / "study.md", text.encode())
    print(text, end="")


if __name__ == "__main__":
    main()
