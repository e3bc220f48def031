"""Learning curves of a sweep (experiment=budget): validation return against updates for each algorithm, the
mean and a 95% interval over seeds and episodes, beside the random policy, the behaviour policy and the data's
own return; per algorithm, whether it learned, the updates it needs to reach most of its plateau and the time.

    python -m gendgrl.report.curves multirun/budget --out docs/results/budget --copy-runs
    python -m gendgrl.report.curves docs/results/budget/runs --out docs/results/budget   # from committed runs

A run is a folder holding `curve.json` (written by every validation, callbacks/online_eval.py) and
`config_resolved.yaml`; its `results.json`, once it finished. `--copy-runs` copies the curve and the results
into `<out>/runs/<algo>/seed<k>/` with a `run.json` of what the report reads from the config (the algorithm,
the seed, the behaviour policy, relative to the project), so the figure and table can be rebuilt from what
is committed, and no path of the machine the runs ran on is.

The rule, fixed before any curve was seen (docs/results/budget/README.md):
- the curve at each evaluation is the mean over seeds of each seed's mean validation return; its interval is
  a two-level bootstrap (seeds, then each seed's episodes), so evaluation noise within a run counts too;
- the plateau is the curve's mean over the last quarter of its evaluations (at least 2);
- an algorithm learned if the plateau's interval lies above the random policy's mean return;
- updates to plateau: the first evaluation whose curve reaches random + 0.9 x (plateau - random); the
  curve's highest point is given beside it (added after the first runs, no rule rests on it);
- seconds per update: the median over the run's evaluations of (wall time since the previous evaluation
  minus the evaluation's own time) / updates since then, then the median over runs.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from gendgrl.report.aggregate import hierarchical_interval
from gendgrl.report.runs import copy_run_files, curve_runs
from gendgrl.utils import atomic_write_bytes, atomic_write_json, recorded_path

RUN_FILES = ("curve.json", "results.json")  # copied as they are; run.json is written
REACH = 0.9  # the share of the way from random to the plateau that counts as "most of it"


class CurvesError(ValueError):
    """Input the curves report cannot use; the message names the file."""


def find_runs(root: Path) -> list[dict[str, Any]]:
    """Every Procgen run folder under `root` with a curve: its algorithm, seed, curve points and results."""
    runs = curve_runs(root, _run_record, CurvesError, keep=lambda curve: curve.get("game") != "webshop")
    for run in runs:
        run["game"], run["split"] = run["curve"]["game"], run["curve"]["split"]
    if not runs:
        raise CurvesError(
            f"no run with a curve.json under {recorded_path(root)} (experiment=budget writes them)"
        )
    return runs


def _run_record(folder: Path) -> dict[str, Any]:
    """What the report needs of a run's config: `run.json` (committed runs) or `config_resolved.yaml`."""
    if (folder / "run.json").is_file():
        return json.loads((folder / "run.json").read_text())
    config = yaml.safe_load((folder / "config_resolved.yaml").read_text())
    collect = (config.get("dataset") or {}).get("collect") or {}
    return {
        "algo": str(config["algo"]["name"]),
        "seed": int(config["seed"]),
        "precision_requested": str(config["algo"].get("precision")),
        "behaviour_checkpoint": recorded_path(collect["checkpoint"]) if collect.get("checkpoint") else None,
    }


def seconds_per_update(points: list[dict[str, Any]]) -> float | None:
    rates = []
    for before, after in zip(points, points[1:]):
        updates = after["updates"] - before["updates"]
        if updates > 0 and after.get("time") and before.get("time"):
            rates.append((after["time"] - before["time"] - after.get("eval_seconds", 0.0)) / updates)
    return float(np.median(rates)) if rates else None


def summarize(runs: list[dict[str, Any]], random_return: float) -> dict[str, Any]:
    by_algo: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for run in runs:
        by_algo[run["algo"]].append(run)
    algos = {}
    for algo, group in sorted(by_algo.items()):
        # the evaluations every seed has reached (a run still going contributes its part)
        shared = sorted(set.intersection(*({p["updates"] for p in r["points"]} for r in group)))
        curve = []
        for updates in shared:
            episodes = [
                np.asarray(next(p for p in r["points"] if p["updates"] == updates)["returns"]) for r in group
            ]
            mean, low, high = hierarchical_interval(episodes)
            distinct = [
                next(p for p in r["points"] if p["updates"] == updates)["distinct_trajectories"]
                for r in group
            ]
            curve.append(
                {"updates": updates, "mean": mean, "low": low, "high": high, "distinct_min": min(distinct)}
            )
        tail = curve[-max(2, len(curve) // 4) :] if len(curve) >= 2 else curve
        tail_updates = {c["updates"] for c in tail}
        pooled = [
            np.concatenate([np.asarray(p["returns"]) for p in r["points"] if p["updates"] in tail_updates])
            for r in group
        ]
        plateau, plateau_low, plateau_high = hierarchical_interval(pooled) if curve else (np.nan,) * 3
        learned = bool(curve) and plateau_low > random_return
        target = random_return + REACH * (plateau - random_return)
        reached = next((c["updates"] for c in curve if c["mean"] >= target), None) if learned else None
        rates = [r for r in (seconds_per_update(run["points"]) for run in group) if r is not None]
        rate = float(np.median(rates)) if rates else None
        results = [r["results"] for r in group if r["results"]]
        precision = sorted({r["precision"]["resolved"] for r in results}) or sorted(
            {f"{r['precision_requested']} (requested)" for r in group}
        )
        peak = max(curve, key=lambda c: c["mean"]) if curve else None
        algos[algo] = {
            "seeds": sorted(r["seed"] for r in group),
            # beside the plateau: a curve that rises and falls has its best well before its last quarter
            "peak": None if peak is None else {k: peak[k] for k in ("updates", "mean", "low", "high")},
            "finished": len(results),
            "curve": curve,
            "plateau": {"mean": plateau, "low": plateau_low, "high": plateau_high, "evaluations": len(tail)},
            "learned": learned,
            "updates_to_plateau": reached,
            "seconds_per_update": rate,
            "minutes_to_plateau": None if reached is None or rate is None else reached * rate / 60,
            "precision": precision,
            "cpu": sorted({r.get("cpu", "not recorded") for r in results}),
            "data_return": float(np.mean([r["dataset"]["returns"]["mean"] for r in results]))
            if results
            else None,
        }
    return algos


def baselines(runs: list[dict[str, Any]], out: Path, episodes: int) -> dict[str, Any]:
    """The random policy's and the behaviour policy's return on the runs' validation levels (cached)."""
    path = out / "baselines.json"
    game, split = runs[0]["game"], runs[0]["split"]
    checkpoint = runs[0]["behaviour_checkpoint"]
    key = {"game": game, "split": split, "episodes": episodes, "checkpoint": checkpoint}
    if path.is_file():
        cached = json.loads(path.read_text())
        if cached.get("key") == key:
            return cached
    # the baselines' evaluation needs torch and procgen's stack (seconds to import): a figure rebuilt from
    # committed runs reads the cached baselines.json and goes without them
    from gendgrl.envs import procgen
    from gendgrl.online.ppo import load_policy

    levels = procgen.LevelSplit(split["name"], split["start"], split["stop"])
    random = procgen.evaluate(procgen.RandomPolicy(0), game, levels, episodes, num_envs=32, seed=0)
    behaviour = None  # runs on data without a recorded behaviour policy (e.g. dataset=synthetic)
    if checkpoint is not None:
        policy = load_policy(checkpoint, game, seed=0)
        behaviour = float(procgen.evaluate(policy, game, levels, episodes, num_envs=32, seed=0).mean)
    record = {"key": key, "random": float(random.mean), "behaviour": behaviour}
    atomic_write_json(path, record)
    return record


def plot(path: Path, algos: dict[str, Any], lines: dict[str, float | None], title: str) -> None:
    # pyplot only when a figure is drawn; the Agg backend is chosen before it first loads
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(algos)
    fig, axes = plt.subplots(1, len(names), figsize=(3.0 * len(names), 3.0), sharey=True, squeeze=False)
    for ax, name in zip(axes[0], names):
        curve = algos[name]["curve"]
        x = [c["updates"] for c in curve]
        ax.plot(x, [c["mean"] for c in curve], color="C0")
        ax.fill_between(x, [c["low"] for c in curve], [c["high"] for c in curve], color="C0", alpha=0.25)
        for (label, value), color in zip(lines.items(), ("C3", "C2", "C7")):
            if value is not None:
                ax.axhline(value, color=color, linestyle="--", linewidth=1, label=label)
        if algos[name]["updates_to_plateau"] is not None:
            ax.axvline(algos[name]["updates_to_plateau"], color="k", linestyle=":", linewidth=1)
        ax.set_title(f"{name} ({len(algos[name]['seeds'])} seeds)")
        ax.set_xlabel("updates")
    axes[0][0].set_ylabel("validation return (95% CI)")
    axes[0][-1].legend(fontsize=7, loc="lower right")
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")  # a one-panel figure is narrower than its title
    plt.close(fig)


def table(algos: dict[str, Any]) -> str:
    rows = [
        "| algorithm | seeds (finished) | plateau [95% CI] | learned (plateau above random) "
        "| updates to plateau | curve's highest point [95% CI] (updates) | s per update | minutes to plateau "
        "| precision | CPU |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, a in algos.items():
        p, top = a["plateau"], a.get("peak")
        peak = (
            "—"
            if top is None
            else f"{top['mean']:.2f} [{top['low']:.2f}, {top['high']:.2f}] ({top['updates']})"
        )
        rows.append(
            f"| {name} | {len(a['seeds'])} ({a['finished']}) "
            f"| {p['mean']:.2f} [{p['low']:.2f}, {p['high']:.2f}] | {'yes' if a['learned'] else '**no**'} "
            f"| {a['updates_to_plateau'] or '—'} | {peak} | {_num(a['seconds_per_update'])} "
            f"| {_num(a['minutes_to_plateau'])} | {', '.join(a['precision'])} | {', '.join(a['cpu'])} |"
        )
    return "\n".join(rows) + "\n"


def _num(x: float | None) -> str:
    return "—" if x is None else f"{x:.2f}"


def copy_runs(runs: list[dict[str, Any]], out: Path) -> None:
    for run in runs:
        record = {k: run[k] for k in ("algo", "seed", "precision_requested", "behaviour_checkpoint")}
        copy_run_files(run["folder"], out / "runs" / run["algo"] / f"seed{run['seed']}", record, RUN_FILES)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m gendgrl.report.curves", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("root", type=Path, help="a sweep folder (multirun/budget) or committed runs")
    parser.add_argument("--out", type=Path, required=True, help="folder for curves.json/.png/.md")
    parser.add_argument("--copy-runs", action="store_true", help="copy each run's small files into OUT/runs")
    parser.add_argument(
        "--baseline-episodes", type=int, default=100, help="episodes of the random and PPO lines"
    )
    args = parser.parse_args(argv)
    try:
        if args.baseline_episodes < 1:
            raise CurvesError(f"--baseline-episodes {args.baseline_episodes}: must be >= 1")
        if args.out.exists() and not args.out.is_dir():
            raise CurvesError(f"--out {args.out}: is a file, not a folder")
        runs = find_runs(args.root)
    except CurvesError as err:
        parser.exit(2, f"{parser.prog}: error: {err}\n")
    args.out.mkdir(parents=True, exist_ok=True)
    if args.copy_runs:
        copy_runs(runs, args.out)
    lines = baselines(runs, args.out, args.baseline_episodes)
    algos = summarize(runs, lines["random"])
    data = [a["data_return"] for a in algos.values() if a["data_return"] is not None]
    drawn = {"random policy": lines["random"], "behaviour (PPO)": lines["behaviour"],
             "data's return": float(np.mean(data)) if data else None}  # fmt: skip
    split = runs[0]["split"]
    title = (
        f"{runs[0]['game']}: validation return on levels [{split['start']}, {split['stop']}) against updates"
    )
    plot(args.out / "curves.png", algos, drawn, title)
    atomic_write_json(args.out / "curves.json", {"lines": drawn, "reach": REACH, "algorithms": algos})
    atomic_write_bytes(args.out / "curves.md", table(algos).encode())
    print(table(algos), end="")


if __name__ == "__main__":
    main()
