"""Tables as Markdown, CSV and LaTeX; the per-game ones in the layout of the paper's appendix tables
(a row per game, a column per algorithm, mean ± std over seeds, the best of each row in bold)."""

from __future__ import annotations

import csv
import io
import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Any

from gendgrl.report.aggregate import interval_short, interval_text

# a cell some of whose runs replayed one trajectory in every episode: its spread is not a sample's
ONE_TRAJECTORY_MARK = "†"
ONE_TRAJECTORY_CAPTION = (
    f"{ONE_TRAJECTORY_MARK}k: in k of the cell's runs every episode of the split was the same trajectory "
    "(one level, a deterministic policy): a replay, not a sample, so its spread says nothing about noise."
)

SPLIT_TITLES = {
    "train": "train",
    "val": "validation",
    "test": "test",
    "gap": "generalization gap (train - test)",
}


@dataclass
class Table:
    name: str  # file stem
    title: str
    header: list[str]
    rows: list[list[str]]
    bold: set[tuple[int, int]] = field(default_factory=set)  # (row, column) cells to emphasize
    caption: str = ""

    def markdown(self) -> str:
        def cell(i: int, j: int, text: str) -> str:
            return f"**{text}**" if (i, j) in self.bold and text else text

        lines = [f"### {self.title}", ""]
        if self.caption:
            lines += [self.caption, ""]
        lines += ["| " + " | ".join(self.header) + " |", "|" + "---|" * len(self.header)]
        lines += [
            "| " + " | ".join(cell(i, j, t) for j, t in enumerate(r)) + " |" for i, r in enumerate(self.rows)
        ]
        return "\n".join(lines) + "\n"

    def csv(self) -> str:
        buffer = io.StringIO()
        writer = csv.writer(buffer, lineterminator="\n")
        writer.writerow(self.header)
        writer.writerows(self.rows)
        return buffer.getvalue()

    def latex(self) -> str:
        def cell(i: int, j: int, text: str) -> str:
            text = _latex_escape(text)
            if "±" in text:
                text = "$" + text.replace("±", r"\pm").replace(" ", "") + "$"
                return text.replace("$", "$\\mathbf{", 1)[:-1] + "}$" if (i, j) in self.bold else text
            return f"\\textbf{{{text}}}" if (i, j) in self.bold and text else text

        columns = "l|" + "c" * (len(self.header) - 1)
        lines = [
            "\\begin{table}",
            "\\centering",
            "\\resizebox{0.9\\textwidth}{!}{%",
            f"\\begin{{tabular}}{{{columns}}}",
            "\\toprule",
            " & ".join(_latex_escape(h) for h in self.header) + " \\\\",
            "\\midrule",
        ]
        lines += [
            " & ".join(cell(i, j, t) for j, t in enumerate(r)) + " \\\\" for i, r in enumerate(self.rows)
        ]
        lines += ["\\bottomrule", "\\end{tabular}%", "}", f"\\caption{{{_latex_escape(self.title)}}}"]
        lines += [f"\\label{{table:{self.name}}}", "\\end{table}"]
        return "\n".join(lines) + "\n"


def _latex_escape(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("_", r"\_"), ("%", r"\%"), ("&", r"\&"), ("#", r"\#")):
        text = text.replace(a, b)
    return text


def _fmt(x: float | None, digits: int = 2) -> str:
    return "" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _settings_in_order(rows: list[dict[str, Any]]) -> list[str]:
    """Setting labels in the paper's algorithm order, each algorithm's variants by value."""
    order = {r["setting"]: tuple(r.get("order") or ()) for r in rows}
    return sorted(order, key=lambda s: (order[s], s))


def block_name(experiment: str, dataset: str) -> str:
    return experiment if experiment == dataset else f"{experiment}-{dataset}"


def per_game_tables(per_game: list[dict[str, Any]], expected_seeds: dict[tuple, int]) -> list[Table]:
    """One table per (block, split): games x settings, raw return mean ± std over seeds (n/N when seeds are
    missing)."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for row in per_game:
        groups[(row["experiment"], row["dataset"], row["split"])].append(row)
    tables = []
    split_rank = {s: i for i, s in enumerate(SPLIT_TITLES)}
    for (experiment, dataset, split), rows in sorted(
        groups.items(), key=lambda kv: (kv[0][:2], split_rank[kv[0][2]])
    ):
        settings = _settings_in_order(rows)
        games = sorted({r["game"] for r in rows})
        cell = {(r["game"], r["setting"]): r for r in rows}
        n_expected = expected_seeds.get((experiment, dataset), 0)
        body, bold = [], set()
        for i, game in enumerate(games):
            line, means = [game], []
            for label in settings:
                r = cell.get((game, label))
                if r is None:
                    line.append("")
                    means.append(None)
                    continue
                text = f"{r['return_mean']:.2f} ± {r['return_std']:.2f}"
                if len(r["seeds"]) < n_expected:
                    text += f" (n={len(r['seeds'])}/{n_expected})"
                if r.get("one_trajectory_runs"):
                    text += f" {ONE_TRAJECTORY_MARK}{r['one_trajectory_runs']}"
                line.append(text)
                means.append(r["return_mean"])
            if split != "gap" and any(m is not None for m in means):
                best = max(m for m in means if m is not None)
                bold |= {(i, j + 1) for j, m in enumerate(means) if m == best}
            body.append(line)
        name = f"{block_name(experiment, dataset)}_{split}"
        title = f"{experiment} ({dataset}): per-game {SPLIT_TITLES[split]} returns, mean ± std over seeds"
        caption = ONE_TRAJECTORY_CAPTION if any(r.get("one_trajectory_runs") for r in rows) else ""
        tables.append(Table(name, title, ["Environment", *settings], body, bold, caption))
    return tables


def aggregate_table(rows: list[dict[str, Any]], interval: str = "ci95", reps: int | None = None) -> Table:
    short = interval_short(interval)
    header = [
        "experiment",
        "dataset",
        "setting",
        "split",
        "runs",
        "games",
        "seeds",
        f"IQM [{short}]",
        f"mean [{short}]",
        "one-trajectory runs",
    ]
    body = []
    for r in rows:
        body.append(
            [
                r["experiment"],
                r["dataset"],
                r["setting"],
                r["split"],
                str(r["runs"]),
                str(len(r["games"])),
                str(len(r["seeds"])),
                f"{r['iqm']:.3f} [{r['iqm_ci'][0]:.3f}, {r['iqm_ci'][1]:.3f}]",
                f"{r['mean']:.3f} [{r['mean_ci'][0]:.3f}, {r['mean_ci'][1]:.3f}]",
                str(r.get("one_trajectory_runs", 0)),
            ]
        )
    return Table(
        "aggregate",
        f"Aggregate min-max normalized returns (IQM and mean over runs x games; {interval_short(interval)})",
        header,
        body,
        caption=f"Intervals: {interval_text(interval, reps)}"
        + (", of each seed's IQM (mean) over games" if interval == "iqr" else "")
        + ". `gap` is the per-run normalized train - test return, aggregated the same way. A setting is an "
        "algorithm and the values its runs differ in. One-trajectory runs: runs whose episodes of the split "
        "were all one trajectory (a replay, not a sample); an interval over them is not a sampling interval.",
    )


def compare_table(rows: list[dict[str, Any]], summary: list[str] | None = None) -> Table:
    header = [
        "dataset",
        "game",
        "setting",
        "split",
        "ours (mean ± std, n)",
        "paper (mean ± std, n)",
        "(ours-paper)/std",
        "from",
    ]
    body = []
    for r in rows:
        ours = f"{r['ours_mean']:.2f}" + (
            f" ± {r['ours_std']:.2f}, n={r['ours_seeds']}" if r["ours_std"] is not None else ""
        )
        paper = f"{r['paper_mean']:.2f}" + (
            f" ± {r['paper_std']:.2f}, n={r['paper_seeds']}" if r["paper_std"] is not None else ""
        )
        setting = r.get("setting") or r["algo"]
        body.append([r["dataset"], r["game"], setting, r["split"], ours, paper, _fmt(r["z"], 1), r["table"]])
    caption = "`data` rows: the mean episode return of the dataset beside table expert_1m_avg_return."
    if summary:
        caption = "\n".join(f"- {line}" for line in summary) + "\n\n" + caption
    return Table(
        "compare_paper", "Per-game returns beside the paper's appendix tables", header, body, caption=caption
    )


def select_table(rows: list[dict[str, Any]]) -> Table:
    header = ["experiment", "dataset", "algo", "rank", "score (train+val)/2", "games", "setting", "overrides"]
    body, bold = [], set()
    for i, r in enumerate(rows):
        rank = str(r["rank"]) if r["rank"] else "incomplete"
        body.append(
            [
                r["experiment"],
                r["dataset"],
                r["algo"],
                rank,
                _fmt(r["score"], 3),
                str(r["games"]),
                r["variant"],
                r.get("overrides", ""),
            ]
        )
        if r["best"]:
            bold |= {(i, j) for j in range(len(header))}
    return Table(
        "select",
        "Hyperparameter selection: normalized (train + validation) / 2, mean over games (the paper's rule)",
        header,
        body,
        bold,
        caption="`overrides`: the values of the setting as command-line overrides.",
    )


def completeness_table(completeness: dict[str, Any]) -> Table:
    header = ["experiment", "dataset", "setting", "game", "seed", "status", "folder"]
    body = [
        [p["experiment"], p["dataset"], p["setting"], p["game"], str(p["seed"]), p["status"], p["path"] or ""]
        for p in completeness["problems"]
    ]
    return Table("completeness", "Runs missing or unfinished", header, body)
