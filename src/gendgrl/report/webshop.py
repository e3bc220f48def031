"""WebShop in the report: **score** and **success rate** per algorithm and split, mean ± std over seeds, in
the layout of the paper's WebShop figures, and those figures.

The paper reports, for train goals [1500, 2000) and test goals [0, 500), the score (mean reward x 100: its
IL checkpoint's "score of 59.9" is a mean x10 reward of 5.99) and the success rate (% of episodes with reward
1). results.json stores both per split (gendgrl.envs.webshop.factory.evaluate_splits): `score` (also `mean`,
on that 0-100 scale), `success_rate` (%), `normalized_mean` (the mean reward in [0, 1]) and the per-episode
x10 `returns`. Older files without `score` / `success_rate` get them from `normalized_mean` / `returns`.
A cell whose runs bought in no episode (`purchase_rate` 0) is marked "(never buys)".

- `webshop_human` (and any WebShop block off a curve): a table and the figure `webshop_human_accuracy`
  (the paper's label; other experiments are named after their block), score and success, train and test;
- a dataset-size curve (`report.curve: webshop_dataset_size`, conf/experiment/webshop_il_scaling.yaml):
  the table and figure `webshop_scaling`, score and success against the number of episodes.
"""

from __future__ import annotations

from collections import defaultdict
from typing import Any

import numpy as np

from gendgrl.report.plots import _plt
from gendgrl.report.runs import Run, setting_label, setting_order
from gendgrl.report.tables import Table, block_name

SPLITS = ("train", "test")  # the tables' and figures' (the paper's)
ROW_SPLITS = ("train", "val", "test")  # val: a sweep's selection (--select), when its runs evaluated it
METRICS = (("score", "score"), ("success", "success rate (%)"))
SPLIT_TITLES = {"train": "Train", "test": "Test"}
SPLIT_COLORS = {"train": "#1f77b4", "test": "#d62728"}
PAPER_NAMES = {"webshop_human": "webshop_human_accuracy"}  # experiment -> the paper's figure label
CURVE_NAMES = {"webshop_dataset_size": "webshop_scaling"}
SUCCESS_RETURN = 10.0  # results.json returns are the baselines' x10 rewards: success = reward 1


def is_webshop(run: Run) -> bool:
    return ((run.results or {}).get("env") or {}).get("name") == "webshop"


def split_metrics(split: dict[str, Any]) -> tuple[float, float]:
    """(score on 0-100, success rate in %) of one results.json split."""
    score = split.get("score")
    if score is None:
        score = 100.0 * split["normalized_mean"]
    success = split.get("success_rate")
    if success is None:
        success = 100.0 * float(np.mean([r >= SUCCESS_RETURN for r in split["returns"]]))
    return float(score), float(success)


def rows(runs: list[Run]) -> list[dict[str, Any]]:
    """One row per (experiment, dataset or curve, setting, x, split): score and success, mean ± std over the
    finished seeds. A curve's points (one dataset each) are grouped by the curve, with x = its episodes."""
    cells: dict[tuple, list[Run]] = defaultdict(list)
    for run in runs:
        group = run.curve or run.dataset
        x = run.x if run.curve else None
        cells[(run.experiment, group, run.algo, run.variant, x)].append(run)
    out = []
    for (experiment, group, algo, variant, x), cell in sorted(cells.items(), key=lambda kv: _key(kv[1])):
        cell = sorted(cell, key=lambda r: r.seed)
        curve = cell[0].curve
        for split in ROW_SPLITS:
            values = [r.split(split) for r in cell]
            if any(v is None for v in values):
                continue
            scores, successes = zip(*(split_metrics(v) for v in values))
            out.append(
                {
                    "experiment": experiment,
                    "dataset": None if curve else group,
                    "datasets": sorted({r.dataset for r in cell}),
                    "curve": curve,
                    "algo": algo,
                    "family": cell[0].family,
                    "variant": variant,
                    "variant_items": cell[0].variant_items,
                    "protocol": cell[0].protocol,
                    "order": setting_order(algo, cell[0].variant_order, None),
                    "setting": setting_label((algo, variant, None)),
                    "x": x,
                    "split": split,
                    "seeds": [r.seed for r in cell],
                    "episodes": [len(v.get("returns", [])) for v in values],
                    "score_mean": float(np.mean(scores)),
                    "score_std": float(np.std(scores)),
                    "success_mean": float(np.mean(successes)),
                    "success_std": float(np.std(successes)),
                    # a policy that never buys scores 0 for that reason alone: the table says so
                    "never_buys": all(v.get("purchase_rate", 100.0) == 0.0 for v in values),
                }
            )
    return out


def _key(cell: list[Run]) -> tuple:
    run = cell[0]
    group = run.curve or run.dataset
    x = run.x if run.curve else None
    return (run.experiment, group, setting_order(run.algo, run.variant_order, None), x or 0)


def _groups(all_rows: list[dict]) -> dict[tuple[str, str, bool], list[dict]]:
    """(experiment, dataset or curve, is a curve) -> its rows."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in all_rows:
        groups[(r["experiment"], r["curve"] or r["dataset"], r["curve"] is not None)].append(r)
    return dict(sorted(groups.items()))


def episodes_label(x: float) -> str:
    """100, 1k, 1.5k, 10k: the paper's names of its IL datasets."""
    return f"{x / 1000:g}k" if x >= 1000 else f"{x:g}"


def name_of(experiment: str, group: str, curve: bool) -> str:
    if curve:
        return CURVE_NAMES.get(group, f"{experiment}_{group}")
    return PAPER_NAMES.get(experiment, f"{block_name(experiment, group)}_webshop")


def _cell(r: dict | None, metric: str) -> str:
    if r is None:
        return ""
    return f"{r[f'{metric}_mean']:.1f} ± {r[f'{metric}_std']:.1f}" + (
        " (never buys)" if r["never_buys"] else ""
    )


def tables(all_rows: list[dict]) -> list[Table]:
    """Per block: a row per algorithm (per dataset size on a curve), columns train / test score and success,
    mean ± std over seeds, the best of each column in bold."""
    out = []
    columns = [(split, metric) for metric, _ in METRICS for split in SPLITS]
    labels = dict(METRICS)
    header = [f"{SPLIT_TITLES[split]} {labels[metric]}" for split, metric in columns]
    for (experiment, group, curve), group_rows in _groups(all_rows).items():
        cell = {(r["setting"], r["x"], r["split"]): r for r in group_rows}
        order = {(r["setting"], r["algo"], r["x"]): (tuple(r["order"]), r["x"] or 0) for r in group_rows}
        lines = sorted(order, key=order.get)
        body = []
        for setting, _, x in lines:
            line = [setting] + ([episodes_label(x)] if curve else [])
            line += [_cell(cell.get((setting, x, split)), metric) for split, metric in columns]
            body.append(line)
        first = 2 if curve else 1
        bold = set()
        for j, (split, metric) in enumerate(columns):
            values = [cell.get((s, x, split)) for s, _, x in lines]
            means = [v[f"{metric}_mean"] if v else None for v in values]
            if len({m for m in means if m is not None}) > 1:  # a column of equal values has no best
                best = max(m for m in means if m is not None)
                bold |= {(i, first + j) for i, m in enumerate(means) if m == best}
        seeds = sorted({len(r["seeds"]) for r in group_rows})
        n = "/".join(map(str, seeds))
        what = "dataset size (episodes)" if curve else f"dataset {group}"
        title = f"{experiment} (WebShop, {what}): score and success rate, mean ± std over {n} seeds"
        caption = (
            "Score = mean reward x 100; success = % of episodes with reward 1; train goals [1500, 2000), "
            "test [0, 500) on the real catalogue (scaled on a generated one)."
        )
        if any(r["never_buys"] for r in group_rows):
            caption += (
                " (never buys): no episode of any seed ended in a purchase (results.json purchase_rate 0)."
            )
        head = ["Algorithm"] + (["episodes"] if curve else []) + header
        out.append(Table(name_of(experiment, group, curve), title, head, body, bold, caption))
    return out


# ------------------------------------------------------------------------------------------ figures


def figures(figs: Any, all_rows: list[dict]) -> None:
    for (experiment, group, curve), group_rows in _groups(all_rows).items():
        name = name_of(experiment, group, curve)
        if curve:
            plot_scaling(figs, name, experiment, group_rows)
        else:
            plot_performance(figs, name, experiment if experiment == group else f"{experiment} ({group})",
                             group_rows)  # fmt: skip


def plot_performance(figs: Any, name: str, title: str, group_rows: list[dict]) -> None:
    """The paper's "Performance on WebShop": score and success rate per algorithm, train and test bars,
    mean ± std over seeds."""
    plt = _plt()
    order = {(r["setting"], r["algo"]): tuple(r["order"]) for r in group_rows}
    settings = sorted(order, key=order.get)
    cell = {(r["setting"], r["split"]): r for r in group_rows}
    fig, axes = plt.subplots(1, 2, figsize=(max(6.5, 1.6 * len(settings) + 3), 3.4))
    width = 0.38
    for ax, (metric, label) in zip(axes, METRICS):
        for k, split in enumerate(SPLITS):
            for i, (setting, _) in enumerate(settings):
                r = cell.get((setting, split))
                if r is None:
                    continue
                x = i + (k - 0.5) * width
                mean, std = r[f"{metric}_mean"], r[f"{metric}_std"]
                ax.bar(x, mean, width=width, color=SPLIT_COLORS[split], alpha=0.85,
                       label=SPLIT_TITLES[split] if i == 0 else None)  # fmt: skip
                ax.errorbar(x, mean, yerr=std, fmt="none", ecolor="black", capsize=3, lw=1)
                ax.annotate(f"{mean:.1f}", (x, mean + std), xytext=(0, 2), textcoords="offset points",
                            ha="center", va="bottom", fontsize=7)  # fmt: skip
        ax.set_xticks(range(len(settings)), [s.upper() if s == a else s for s, a in settings])
        ax.set_ylim(0, 105 if metric == "success" else max(105, _top(group_rows, metric)))
        ax.set_ylabel(label)
        ax.set_title(label.capitalize())
        ax.grid(axis="x", visible=False)
    axes[0].legend(frameon=False, loc="upper right")
    seeds = sorted({len(r["seeds"]) for r in group_rows})
    fig.suptitle(f"{title}: mean ± std over {'/'.join(map(str, seeds))} seeds")
    fig.tight_layout()
    figs.save(fig, name)


def _top(group_rows: list[dict], metric: str) -> float:
    return max(r[f"{metric}_mean"] + r[f"{metric}_std"] for r in group_rows) * 1.1


def plot_scaling(figs: Any, name: str, title: str, group_rows: list[dict]) -> None:
    """The paper's "webshop_scaling": score (top) and success rate (bottom) against the number of episodes
    (evenly spaced, as the paper's), a column per setting (an algorithm, or each of its variants), train and
    test lines with ± std bands."""
    order = {r["setting"]: tuple(r["order"]) for r in group_rows}
    algos = sorted(order, key=order.get)  # setting labels: bc, cql, bcq threshold=0.1, ...
    xs = sorted({r["x"] for r in group_rows if r["x"] is not None})
    if not xs:
        figs.skipped.append(f"{title}: no dataset sizes (report.x) on its runs")
        return
    position = {x: i for i, x in enumerate(xs)}
    plt = _plt()
    fig, axes = plt.subplots(2, len(algos), figsize=(3.1 * len(algos), 5.2), squeeze=False, sharex=True)
    for j, algo in enumerate(algos):
        for i, (metric, label) in enumerate(METRICS):
            ax = axes[i][j]
            for split in SPLITS:
                mine = [r for r in group_rows if r["setting"] == algo and r["split"] == split]
                points = sorted((r["x"], r) for r in mine)
                if not points:
                    continue
                x = np.array([position[p[0]] for p in points])
                mean = np.array([p[1][f"{metric}_mean"] for p in points])
                std = np.array([p[1][f"{metric}_std"] for p in points])
                color = SPLIT_COLORS[split]
                ax.plot(
                    x, mean, marker="o" if split == "train" else "s", color=color, label=SPLIT_TITLES[split]
                )
                ax.fill_between(x, mean - std, mean + std, color=color, alpha=0.15)
            ax.set_xticks(range(len(xs)), [episodes_label(x) for x in xs])
            ax.set_xlim(-0.3, len(xs) - 0.7)
            if i == 0:
                ax.set_title(algo.upper() if algo.isalnum() else algo)
            if j == 0:
                ax.set_ylabel(label)
            if i == len(METRICS) - 1:
                ax.set_xlabel("episodes in the dataset")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=2, frameon=False)
    seeds = sorted({len(r["seeds"]) for r in group_rows})
    fig.suptitle(f"{title}: score and success rate vs dataset size (mean ± std over "
                 f"{'/'.join(map(str, seeds))} seeds)")  # fmt: skip
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    figs.save(fig, name)
