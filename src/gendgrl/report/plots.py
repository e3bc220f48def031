"""The paper's figures from a report, one PNG and one PDF per figure, named after the paper's figure
(its LaTeX label) where the experiment is one of the paper's, else after the block.

- `<iqm>`: aggregate min-max normalized IQM per setting (algorithm or variant) with its interval
  (`--interval`: 95% CI or the paper's 25th-75th percentiles; the title says which), train and test (PPO
  too, when its runs cover the block's games);
- `<gap>`: the normalized generalization gap (train - test) per setting, mean with its interval;
- `<per_game_train>` / `<per_game_test>`: per-game returns, mean ± std over seeds, with the dataset's mean
  return (train) and PPO's return as lines;
- `<per_game_gap>`: per-game generalization gap in raw return;
- scaling curves: train and test IQM over the number of levels, the dataset size or an ablation's x, one
  panel per setting (each variant its own);
- dataset figures: episodes and transitions per level (median in red, quartiles in green) and the return
  distribution, one panel per game.
"""

from __future__ import annotations

import io
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import to_hex, to_rgb
from matplotlib.ticker import MaxNLocator

from gendgrl.report.aggregate import interval_estimates, interval_text
from gendgrl.report.runs import ALGO_ORDER, Run, format_x
from gendgrl.report.tables import block_name
from gendgrl.utils import atomic_write_bytes

# The paper's figure labels for its experiments (figure kind -> name).
PAPER_FIGURES: dict[str, dict[str, str]] = {
    "expert_1m": {
        "iqm": "procgen_1m_expert_iqm",
        "gap": "procgen_mean_gen_gaps_expert",
        "per_game_train": "procgen_expert_16envs",
        "per_game_test": "procgen_expert_16envs_test",
        "per_game_gap": "procgen_gen_gaps_expert",
        "episodes_per_level": "num_eps_procgen",
        "transitions_per_level": "num_trans_procgen",
        "returns": "dataset_returns_procgen",
    },
    "mixed_1m": {
        "iqm": "procgen_1m_subop_iqm",
        "gap": "procgen_mean_gen_gaps_subop",
        "per_game_train": "procgen_subop_16envs",
        "per_game_test": "procgen_subop_16envs_test",
        "per_game_gap": "procgen_gen_gaps_subop",
        "episodes_per_level": "num_eps_procgen_suboptimal",
        "transitions_per_level": "num_trans_procgen_suboptimal",
        "returns": "dataset_returns_procgen_suboptimal",
    },
    **{
        f"single_level_{lv}_{q}": {
            "iqm": f"procgen_{'expert' if q == 'expert' else 'subop'}_level{lv}_iqm",
            "per_game_train": f"procgen_{'expert' if q == 'expert' else 'subop'}_level{lv}_all_games",
        }
        for lv in (1, 40)
        for q in ("expert", "mixed")
    },
}
CURVE_FIGURES = {  # curve -> (figure name, title, x label)
    "levels_fixed_transitions": (
        "procgen_scale_levels",
        "The effect of data diversity: a fixed number of expert transitions from more training levels",
        "training levels",
    ),
    "levels_proportional_validation": (
        "procgen_validation_seeds_scale",
        "Data diversity with validation levels [n, 1.1 n)",
        "training levels",
    ),
    "levels_fixed_episodes": (
        "scale_fix_eps_10trajs",
        "Training levels with a fixed number of episodes per level",
        "training levels",
    ),
    "data_size_expert": ("procgen_expert_data_scale", "The effect of data size (expert)", "transitions"),
    "data_size_suboptimal": (
        "procgen_subop_data_scale",
        "The effect of data size (suboptimal, sampled from the 25M log)",
        "transitions",
    ),
}
MAX_SETTINGS = 12  # a block with more (a hyperparameter sweep) gets tables, not bar charts
PALETTE = {
    "bc": "#1f77b4",
    "bct": "#ff7f0e",
    "dt": "#2ca02c",
    "bcq": "#9467bd",
    "cql": "#17becf",
    "iql": "#e377c2",
    "ppo": "#444444",
}
DATASET_LINE = {"color": "#7f7f7f", "linestyle": "--", "linewidth": 1.3}
PPO_LINE = {
    "train": {"color": "#8c564b", "linestyle": "-.", "linewidth": 1.5},
    "test": {"color": "#d62728", "linestyle": "-.", "linewidth": 1.5},
}
SPLIT_NAMES = {"train": "Train", "val": "Validation", "test": "Test"}


def _plt():
    # pyplot (its backends, fonts) is imported only when a figure is drawn: `--no-figures` and `--help` go
    # without it; the Agg backend is chosen before pyplot first loads
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(
        {
            "font.size": 10,
            "axes.titlesize": 10,
            "axes.spines.top": False,
            "axes.spines.right": False,
            "axes.grid": True,
            "grid.alpha": 0.3,
            "axes.axisbelow": True,
        }
    )
    return plt


EXTRA_COLORS = ["#bcbd22", "#7f7f7f", "#aec7e8", "#ffbb78", "#98df8a", "#c5b0d5"]


def _color(algo: str, i: int = 0) -> str:
    return PALETTE.get(algo, EXTRA_COLORS[i % len(EXTRA_COLORS)])


def _order(rows: list[dict]) -> list[tuple[str, str]]:
    """(setting label, algo) pairs in the paper's algorithm order, each algorithm's variants by value."""
    order = {(r["setting"], r["algo"]): tuple(r.get("order") or ()) for r in rows}
    return sorted(order, key=lambda s: (order[s], s[0]))


def _setting_colors(rows: list[dict]) -> dict[str, str]:
    """A color per setting label: the family's color (bc blue, cql cyan, ...); several settings of one
    family (variants) get shades of it, light to dark."""
    families: dict[str, list[str]] = defaultdict(list)
    for label, _ in _order(rows):
        family = next(r.get("family") or r["algo"] for r in rows if r["setting"] == label)
        families[family].append(label)
    colors = {}
    for i, (family, labels) in enumerate(families.items()):
        base = np.array(to_rgb(_color(family, i)))
        if len(labels) == 1:
            colors[labels[0]] = to_hex(base)
            continue
        for k, label in enumerate(labels):  # from 45% white to 35% black
            t = -0.45 + 0.8 * k / (len(labels) - 1)
            shade = base + (1 - base) * -t if t < 0 else base * (1 - t)
            colors[label] = to_hex(np.clip(shade, 0, 1))
    return colors


class Figures:
    def __init__(self, out: Path, formats: tuple[str, ...] = ("png", "pdf")):
        self.out = Path(out)
        self.formats = formats
        self.written: list[Path] = []
        self.skipped: list[str] = []

    def save(self, fig: Any, name: str) -> None:
        plt = _plt()
        for fmt in self.formats:
            buffer = io.BytesIO()
            fig.savefig(buffer, format=fmt, dpi=150, bbox_inches="tight")
            path = self.out / f"{name}.{fmt}"
            atomic_write_bytes(path, buffer.getvalue())
            self.written.append(path)
        plt.close(fig)


def figure_name(experiment: str, dataset: str, kind: str, blocks_per_experiment: int) -> str:
    name = PAPER_FIGURES.get(experiment, {}).get(kind)
    if name is None:
        return f"{block_name(experiment, dataset)}_{kind}"
    return name if blocks_per_experiment == 1 else f"{name}-{dataset}"


# ------------------------------------------------------------------------------------------ aggregates


def _interval_of(rows: list[dict]) -> str:
    return interval_text(next((r.get("interval") for r in rows if r.get("interval")), "ci95"))


def plot_aggregate(
    figs: Figures,
    name: str,
    title: str,
    rows: list[dict],
    ppo: dict[str, dict],
    panel_titles: dict | None = None,
) -> None:
    """Horizontal IQM bars with their intervals, one panel per split (train, test)."""
    plt = _plt()
    splits = [s for s in ("train", "test") if any(r["split"] == s for r in rows)]
    if not splits:
        return
    settings = _order(rows)
    colors = _setting_colors(rows)
    labels = [s for s, _ in settings] + (["ppo (online)"] if ppo else [])
    fig, axes = plt.subplots(
        1, len(splits), figsize=(3.6 * len(splits), 0.45 * len(labels) + 1.4), sharey=True, squeeze=False
    )
    for ax, split in zip(axes[0], splits):
        by_label = {r["setting"]: r for r in rows if r["split"] == split}
        for i, (label, _) in enumerate(settings):
            r = by_label.get(label)
            if r is None:
                continue
            _bar_with_ci(ax, i, r["iqm"], r["iqm_ci"], colors[label])
        if ppo.get(split):
            _bar_with_ci(ax, len(settings), ppo[split]["iqm"], ppo[split]["iqm_ci"], PALETTE["ppo"])
        ax.set_yticks(range(len(labels)), labels)
        ax.axvline(0, color="black", lw=0.8)
        ax.set_title((panel_titles or SPLIT_NAMES)[split])
        ax.set_xlabel("min-max normalized return (IQM)")
        ax.grid(axis="y", visible=False)
    axes[0][0].invert_yaxis()  # the first algorithm on top (the axes share y: invert once)
    cis = [r["iqm_ci"] for r in rows] + [p["iqm_ci"] for p in ppo.values()]
    lo, hi = min([0.0] + [c[0] for c in cis]), max([0.0] + [c[1] for c in cis])
    pad = 0.18 * max(hi - lo, 0.05)  # room for the value labels
    for ax in axes[0]:
        ax.set_xlim(lo - (pad if lo < 0 else 0), hi + pad)
    fig.suptitle(f"{title}\nIQM over runs x games ({_runs_text(rows)}); {_interval_of(rows)}", fontsize=10)
    fig.tight_layout()
    figs.save(fig, name)


def _runs_text(rows: list[dict]) -> str:
    games = {len(r["games"]) for r in rows}
    seeds = {len(r["seeds"]) for r in rows}
    g = f"{min(games)}" if len(games) == 1 else f"{min(games)}-{max(games)}"
    s = f"{min(seeds)}" if len(seeds) == 1 else f"{min(seeds)}-{max(seeds)}"
    return f"{g} game{'s' if g != '1' else ''} x {s} seed{'s' if s != '1' else ''}"


def _bar_with_ci(ax: Any, y: float, value: float, ci: list[float], color: str) -> None:
    ax.barh(y, value, height=0.6, color=color, alpha=0.85)
    ax.errorbar(
        value, y, xerr=[[value - ci[0]], [ci[1] - value]], fmt="none", ecolor="black", capsize=3, lw=1
    )
    ax.annotate(
        f"{value:.2f}",
        (ci[1] if value >= 0 else ci[0], y),
        xytext=(4 if value >= 0 else -4, 0),
        textcoords="offset points",
        ha="left" if value >= 0 else "right",
        va="center",
        fontsize=8,
    )


def plot_gap(figs: Figures, name: str, title: str, rows: list[dict]) -> None:
    plt = _plt()
    settings = _order(rows)
    if not settings:
        return
    colors = _setting_colors(rows)
    fig, ax = plt.subplots(figsize=(max(3.5, 0.7 * len(settings) + 1.5), 3.2))
    by_label = {r["setting"]: r for r in rows}
    for i, (label, _) in enumerate(settings):
        r = by_label[label]
        ax.bar(i, r["mean"], width=0.6, color=colors[label], alpha=0.85)
        ax.errorbar(
            i,
            r["mean"],
            yerr=[[r["mean"] - r["mean_ci"][0]], [r["mean_ci"][1] - r["mean"]]],
            fmt="none",
            ecolor="black",
            capsize=3,
            lw=1,
        )
    ax.axhline(0, color="black", lw=0.8)
    tilt = len(settings) > 6 or max(len(s) for s, _ in settings) > 6  # many, or long labels (variants)
    ax.set_xticks(
        range(len(settings)),
        [s for s, _ in settings],
        rotation=30 if tilt else 0,
        ha="right" if tilt else "center",
    )
    ax.set_ylabel("normalized train - test return")
    ax.set_title(
        f"{title}\ngeneralization gap, mean over runs x games ({_runs_text(rows)})\n{_interval_of(rows)}",
        fontsize=9,
    )
    ax.grid(axis="x", visible=False)
    fig.tight_layout()
    figs.save(fig, name)


# ------------------------------------------------------------------------------------------ per game


def _grid(
    plt: Any, n: int, panel: tuple[float, float] = (2.6, 2.1), sharey: bool = False
) -> tuple[Any, list[Any]]:
    cols = min(4, n)
    rows = math.ceil(n / cols)
    size = (panel[0] * cols, panel[1] * rows + 0.8)
    fig, axes = plt.subplots(rows, cols, figsize=size, squeeze=False, sharey=sharey)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def plot_per_game(
    figs: Figures,
    name: str,
    title: str,
    rows: list[dict],
    dataset_means: dict[str, float] | None,
    ppo_means: dict[str, float] | None,
    split: str,
    ylabel: str = "return",
) -> None:
    """A panel per game: a bar per algorithm (mean ± std over seeds); the dataset's, PPO's means as lines."""
    plt = _plt()
    games = sorted({r["game"] for r in rows})
    settings = _order(rows)
    if not games:
        return
    colors = _setting_colors(rows)
    cell = {(r["game"], r["setting"]): r for r in rows}
    fig, axes = _grid(plt, len(games))
    for ax, game in zip(axes, games):
        for i, (label, _) in enumerate(settings):
            r = cell.get((game, label))
            if r is None:
                continue
            ax.bar(i, r["return_mean"], width=0.7, color=colors[label], alpha=0.85, label=label)
            ax.errorbar(
                i, r["return_mean"], yerr=r["return_std"], fmt="none", ecolor="black", capsize=2, lw=0.9
            )
        if dataset_means and game in dataset_means:
            ax.axhline(dataset_means[game], label="dataset mean return", **DATASET_LINE)
        if ppo_means and game in ppo_means:
            ax.axhline(ppo_means[game], label=f"PPO ({split})", **PPO_LINE.get(split, PPO_LINE["test"]))
        if split == "gap":
            ax.axhline(0, color="black", lw=0.8)
        ax.set_title(game)
        ax.set_xticks([])
        ax.grid(axis="x", visible=False)
    for ax in axes[:: min(4, len(games))]:
        ax.set_ylabel(ylabel)
    handles, labels = _legend_entries(axes)
    fig.legend(
        handles,
        labels,
        loc="lower center",
        ncol=min(len(labels), 8),
        frameon=False,
        bbox_to_anchor=(0.5, 0.0),
    )
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.06 if len(games) > 4 else 0.12, 1, 1))
    figs.save(fig, name)


def _legend_entries(axes: list[Any]) -> tuple[list, list]:
    seen: dict[str, Any] = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(label, handle)
    return list(seen.values()), list(seen)


# ------------------------------------------------------------------------------------------ scaling curves


def plot_curve(
    figs: Figures, curve: str, rows: list[dict], x_label: str | None = None, title: str | None = None
) -> bool:
    """Train and test IQM over x (evenly spaced, like the paper's) with their intervals, one panel per
    setting (an algorithm, or each of its variants) with two or more points; False when there is nothing to
    draw."""
    name, title_, xlabel = CURVE_FIGURES.get(curve, (f"{curve}_curve", curve.replace("_", " "), "x"))
    xlabel, title = x_label or xlabel, title or title_
    points_of = defaultdict(set)
    for r in rows:
        points_of[r["panel"]].add(r["x"])
    order = {r["panel"]: tuple(r["order"][:3]) for r in rows}
    panels = sorted((p for p, xs in points_of.items() if len(xs) > 1), key=lambda p: (order[p], p))
    for panel in sorted(set(points_of) - set(panels), key=lambda p: (order[p], p)):
        figs.skipped.append(f"{title}: {panel} has one point only ({format_x(min(points_of[panel]))})")
    if not panels:
        return False
    xs = sorted({x for p in panels for x in points_of[p]})
    position = {x: i for i, x in enumerate(xs)}
    interval = _interval_of(rows)
    short = "25-75%" if "percentiles" in interval else "95% CI"
    plt = _plt()
    fig, axes = _grid(plt, len(panels), panel=(3.0, 2.5), sharey=True)  # panels compared at a glance
    for ax, panel in zip(axes, panels):
        for split, style in (
            ("train", {"color": "#1f77b4", "marker": "o"}),
            ("test", {"color": "#d62728", "marker": "s"}),
        ):
            points = sorted((r["x"], r) for r in rows if r["panel"] == panel and r["split"] == split)
            if not points:
                continue
            x = np.array([position[p[0]] for p in points])
            ax.plot(x, [p[1]["iqm"] for p in points], label=SPLIT_NAMES[split], **style)
            lo, hi = [p[1]["iqm_ci"][0] for p in points], [p[1]["iqm_ci"][1] for p in points]
            ax.fill_between(
                x, lo, hi, color=style["color"], alpha=0.15, label=f"{SPLIT_NAMES[split]} {short}"
            )
        ax.set_xticks(range(len(xs)), [format_x(x) for x in xs])
        ax.set_xlim(-0.3, len(xs) - 0.7)
        ax.set_title(panel.upper() if panel.isalnum() else panel)  # BC, CQL; variants as labelled
        ax.set_xlabel(xlabel)
        ax.set_ylabel("normalized IQM")
    handles, labels = _legend_entries(axes)
    fig.legend(handles, labels, loc="lower center", ncol=4, frameon=False)
    fig.suptitle(f"{title}\nmin-max normalized IQM over runs x games ({_runs_text(rows)}); {interval}")
    fig.tight_layout(rect=(0, 0.06 if len(panels) > 4 else 0.1, 1, 1))
    figs.save(fig, name)
    return True


def _algo_rank(algo: str) -> tuple:
    return (ALGO_ORDER.index(algo) if algo in ALGO_ORDER else 99, algo)


# ------------------------------------------------------------------------------------------ datasets


def dataset_statistics(runs: list[Run]) -> dict[str, dict[str, Any]]:
    """One finished run's dataset statistics per game (every run of a block reads the same data)."""
    stats: dict[str, dict[str, Any]] = {}
    for run in sorted(runs, key=lambda r: r.seed):
        data = (run.results or {}).get("dataset") or {}
        if "per_level" in data and run.game not in stats:
            stats[run.game] = data
    return stats


def plot_dataset(figs: Figures, names: dict[str, str], title: str, stats: dict[str, dict[str, Any]]) -> None:
    plt = _plt()
    games = sorted(stats)
    for kind, key, ylabel in (
        ("episodes_per_level", "episodes", "episodes"),
        ("transitions_per_level", "transitions", "transitions"),
    ):
        fig, axes = _grid(plt, len(games))
        for ax, game in zip(axes, games):
            per_level = stats[game]["per_level"]
            levels = sorted(per_level, key=int)
            values = np.array([per_level[lv][key] for lv in levels], dtype=float)
            ax.bar(range(len(levels)), values, width=1.0, color="#1f77b4", alpha=0.8)
            q25, q50, q75 = np.percentile(values, [25, 50, 75])
            ax.axhline(q50, color="#d62728", lw=1.2, label="median", zorder=3)  # on top when they coincide
            ax.axhline(q25, color="#2ca02c", lw=1.0, label="25th / 75th percentile")
            ax.axhline(q75, color="#2ca02c", lw=1.0)
            ax.set_title(f"{game} ({len(levels)} levels)")
            ax.grid(axis="x", visible=False)
        for ax in axes[:: min(4, len(games))]:
            ax.set_ylabel(ylabel)
        for ax in axes[-min(4, len(games)) :]:
            ax.set_xlabel("training level (sorted)")
        handles, labels = _legend_entries(axes)
        fig.legend(handles, labels, loc="lower center", ncol=2, frameon=False)
        fig.suptitle(f"{title}: {ylabel} per level")
        fig.tight_layout(rect=(0, 0.07 if len(games) > 4 else 0.12, 1, 1))
        figs.save(fig, names[kind])
    fig, axes = _grid(plt, len(games))
    for ax, game in zip(axes, games):
        histogram = stats[game]["returns"]["histogram"]
        edges = np.array(histogram["edges"])
        ax.bar(
            edges[:-1],
            histogram["counts"],
            width=np.diff(edges),
            align="edge",
            color="#1f77b4",
            alpha=0.8,
            edgecolor="white",
        )
        ax.axvline(stats[game]["returns"]["mean"], label="mean", **DATASET_LINE)
        ax.set_title(game)
        ax.xaxis.set_major_locator(MaxNLocator(4))
        ax.yaxis.set_major_locator(MaxNLocator(4, integer=True))
    for ax in axes[:: min(4, len(games))]:
        ax.set_ylabel("episodes")
    for ax in axes[-min(4, len(games)) :]:
        ax.set_xlabel("episode return")
    handles, labels = _legend_entries(axes)
    fig.legend(handles, labels, loc="lower center", ncol=1, frameon=False)
    fig.suptitle(f"{title}: return distribution")
    fig.tight_layout(rect=(0, 0.07 if len(games) > 4 else 0.12, 1, 1))
    figs.save(fig, names["returns"])


def block_figures(
    figs: Figures,
    block: tuple[str, str],
    blocks_per_experiment: int,
    aggregate: list[dict],
    per_game: list[dict],
    runs: list[Run],
    ppo: dict[str, Any],
) -> None:
    """Every figure of one (experiment, dataset) block that its runs support."""
    experiment, dataset = block

    def name(kind: str) -> str:
        return figure_name(experiment, dataset, kind, blocks_per_experiment)

    title = f"{experiment} ({dataset})" if experiment != dataset else experiment
    settings = {r["setting"] for r in per_game}
    if len(settings) > MAX_SETTINGS:
        figs.skipped.append(f"{title}: {len(settings)} settings (a sweep): see the tables and --select")
        return
    # a point of one of the paper's curves is drawn on the curve only; an ablation whose block holds its
    # whole curve (several x) also gets its bars, a setting per (variant, x)
    whole_curve = len({r.x for r in runs}) > 1 and all(r.curve not in CURVE_FIGURES for r in runs)
    if any(r.curve for r in runs) and experiment not in PAPER_FIGURES and not whole_curve:
        figs.skipped.append(f"{title}: a point of a scaling curve: see the curve and the tables")
        return
    single_level = _single_level(runs)
    agg = [r for r in aggregate if r["split"] in ("train", "test")]
    if single_level:  # train = val = test level: one number per run
        agg = [r for r in agg if r["split"] == "train"]
    if single_level:
        plot_aggregate(figs, name("iqm"), title, agg, {}, {"train": f"level {single_level} (train = test)"})
    else:
        plot_aggregate(figs, name("iqm"), title, agg, ppo.get("aggregate", {}))
    gap = [r for r in aggregate if r["split"] == "gap"]
    if gap and not single_level:
        plot_gap(figs, name("gap"), title, gap)
    stats = dataset_statistics(runs)
    dataset_means = {g: s["returns"]["mean"] for g, s in stats.items() if "returns" in s}
    for split in ("train",) if single_level else ("train", "test"):
        rows = [r for r in per_game if r["split"] == split]
        where = f"level {single_level}" if single_level else split
        split_title = f"{title}: per-game {where} returns, mean ± std over seeds"
        plot_per_game(
            figs,
            name(f"per_game_{split}"),
            split_title,
            rows,
            dataset_means if split == "train" else None,
            None if single_level else ppo.get("per_game", {}).get(split),
            split,
        )
    if not single_level:
        rows = [r for r in per_game if r["split"] == "gap"]
        plot_per_game(
            figs,
            name("per_game_gap"),
            f"{title}: per-game generalization gap (train - test return)",
            rows,
            None,
            None,
            "gap",
            "train - test return",
        )
    if stats:
        plot_dataset(
            figs,
            {k: name(k) for k in ("episodes_per_level", "transitions_per_level", "returns")},
            f"{title} dataset",
            stats,
        )


def _single_level(runs: list[Run]) -> str | None:
    """The level, when the block trains and tests on one and the same level."""
    for run in runs:
        splits = (run.results or {}).get("splits", {})
        ranges = {(s.get("split") or {}).get("start") for s in splits.values()} | {None}
        stops = {(s.get("split") or {}).get("stop") for s in splits.values()}
        ranges.discard(None)
        if len(ranges) == 1 and len(stops) == 1:
            start, stop = next(iter(ranges)), next(iter(stops))
            if stop is not None and stop - start == 1:
                return str(start)
        return None
    return None


def ppo_reference(
    ppo_runs: list[Run], games: list[str], reps: int, seed: int, interval: str = "ci95"
) -> dict[str, Any]:
    """PPO's per-game mean returns, and its IQM over `games` when it has the same seeds on every one."""
    per_game: dict[str, dict[str, float]] = defaultdict(dict)
    aggregate = {}
    for split in ("train", "test"):
        by_game: dict[str, list[Run]] = defaultdict(list)
        for run in ppo_runs:
            if run.split(split) is not None:
                by_game[run.game].append(run)
        for game, group in by_game.items():
            per_game[split][game] = float(np.mean([r.split(split)["mean"] for r in group]))
        if games and all(g in by_game for g in games):
            seeds = sorted(set.intersection(*({r.seed for r in by_game[g]} for g in games)))
            if seeds:
                value = {
                    (r.game, r.seed): r.split(split)["normalized_mean"] for g in games for r in by_game[g]
                }
                matrix = np.array([[value[(g, s)] for g in games] for s in seeds])
                aggregate[split] = interval_estimates(matrix, reps, seed, interval)
    return {"per_game": dict(per_game), "aggregate": aggregate}
