"""`gendgrl-report DIR...`: the paper's tables and figures from run folders (a Hydra multirun, or several).

    gendgrl-report multirun/train/2026-12-13_10-00-00                    # everything below it
    gendgrl-report multirun/train/A multirun/train/B outputs/ppo --compare paper --reps 50000
    gendgrl-report multirun/train/hparams --select                       # the paper's hyperparameter rule
    gendgrl-report multirun/train/A --interval iqr                       # the paper's 25th-75th percentiles

Writes into OUT (default: the first DIR): report.md (every table), report.json, completeness.json,
tables/*.{md,csv,tex} (per game in the layout of the paper's appendix tables, aggregates, comparison,
selection) and figures/*.{png,pdf} (named after the paper's figures).

Runs are told apart by everything their configurations differ in (gendgrl.report.runs): each setting (an
algorithm, a variant file, a swept or hand-given value) is its own row, bar or curve, labelled by what
differs (`cql α=4`). An incomplete sweep (a run missing, failed or unfinished, per setting, game and seed)
stops the report with the list (exit 2), unless --allow-incomplete, which reports what is there and states
every run and game it leaves out of an aggregate. Duplicates (finished runs that differ in nothing but their
folder) are listed with the one used: the report is written, and exits 3 unless --duplicates says which to
use. PPO runs (gendgrl-ppo, also DIRs) are drawn as the online reference. WebShop runs get score and
success-rate tables and the paper's WebShop figures (gendgrl.report.webshop).

The package, in layers: a module imports only modules of the layers below its own, every import at the top
of the module (LAYERS; tests/test_report_layers.py checks both):
1. run loading: `runs` (run folders -> runs, their settings and labels, the paper's algorithm order, the
   sweep's completeness);
2. aggregation: `aggregate` (per-game rows; IQM and mean with their intervals), `paper` (the paper's numbers
   beside ours), `select` (the paper's hyperparameter rule);
3. tables: `tables` (Markdown, CSV, LaTeX);
4. figures: `plots`;
5. WebShop: `webshop` (its runs' rows, tables and figures);
6. the report: `__init__` (build_report, gendgrl-report);
7. commands: `__main__`, and the readers of what the report and the runs wrote: `findings`,
   `quickstart_runs`, `curves`, `webshop_study`;
8. the second mini-study: `mini2`, its findings from its run folders, in the vocabulary of the first
   study's findings.py.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter, defaultdict
from pathlib import Path
from typing import Any

from gendgrl.report import aggregate as agg
from gendgrl.report import plots, tables, webshop
from gendgrl.report.paper import compare, compare_summary
from gendgrl.report.runs import (
    ONLINE,
    IncompleteSweepError,
    ReportInputError,
    check_completeness,
    find_runs,
    require_complete,
    setting_label,
)
from gendgrl.report.select import select
from gendgrl.utils import atomic_write_bytes, atomic_write_json

__all__ = ["DuplicateRunsError", "IncompleteSweepError", "build_report", "main"]
# the package's modules, lowest layer first (the docstring's list)
LAYERS = (
    ("runs",),
    ("aggregate", "paper", "select"),
    ("tables",),
    ("plots",),
    ("webshop",),
    ("__init__",),
    ("__main__", "findings", "quickstart_runs", "curves", "webshop_study"),
    ("mini2",),
)
_HELP = __doc__[: __doc__.index("\n\nThe package, in layers")]  # --help: the command, not the layers
DUPLICATE_RULES = ("first", "newest")


class DuplicateRunsError(RuntimeError):
    """Finished runs that differ only in their folders, and no --duplicates to say which to use: raised after
    the report (with the first of each) is written."""


def build_report(
    roots: list[str | Path],
    out: str | Path,
    reps: int = 10_000,
    seed: int = 0,
    allow_incomplete: bool = False,
    compare_with: str | None = None,
    selection: bool = False,
    figures: bool = True,
    interval: str = "ci95",
    duplicates: str | None = "first",
) -> dict[str, Any]:
    """Everything the command writes; returns the report.json content. Raises IncompleteSweepError (after
    writing completeness.json) when runs are missing and `allow_incomplete` is false. `interval`: ci95 (95%
    stratified-bootstrap CIs) or iqr (the paper's 25th-75th percentiles over seeds). `duplicates`: which of
    two finished runs of one cell to use (first in path order, newest results.json); None uses the first and
    raises DuplicateRunsError once the report is written."""
    if interval not in agg.INTERVALS:
        raise ValueError(f"interval {interval!r}: choose one of {', '.join(agg.INTERVALS)}")
    out = Path(out)
    skipped: list[str] = []  # runs whose files cannot be read: listed, never counted
    runs = find_runs(roots, skipped)
    completeness, used = check_completeness(runs, duplicates or "first")
    completeness.skipped = skipped
    atomic_write_json(out / "completeness.json", completeness.to_dict())
    if not allow_incomplete:
        require_complete(completeness)
    # WebShop runs have their own metrics (score, success rate) and figures; the rest is per game
    shop_rows = webshop.rows([r for r in used if webshop.is_webshop(r)])
    procgen_runs = [r for r in used if not webshop.is_webshop(r)]
    per_game = agg.per_game_rows(procgen_runs)
    offline = [r for r in procgen_runs if r.dataset != ONLINE]
    aggregate, dropped = agg.aggregate_rows(offline, reps, seed, interval)
    # duplicates: their own section
    dropped = (
        [f"skipped (unreadable): {r}" for r in skipped]
        + [c.describe() for c in completeness.problems]
        + dropped
    )

    seeds_per_block = Counter()
    for block in {r.block for r in runs}:
        seeds_per_block[block] = len({r.seed for r in runs if r.block == block})
    all_tables = [tables.aggregate_table(aggregate, interval, reps)] if aggregate or not shop_rows else []
    all_tables += [*tables.per_game_tables(per_game, seeds_per_block), *webshop.tables(shop_rows)]
    report: dict[str, Any] = {
        "roots": [str(r) for r in roots],
        "runs": len(used),
        "settings": _settings_summary(used),
        "grid": completeness.grid(),
        "interval": interval,
        "interval_text": agg.interval_text(interval, reps),
        "normalization": sorted({(r.results or {}).get("normalization", "?") for r in used}),
        "complete": completeness.complete,
        "duplicates": completeness.duplicates,
        "dropped": dropped,
        "aggregate": aggregate,
        "per_game": per_game,
        "webshop": shop_rows,
    }
    if compare_with == "paper":
        report["compare_paper"] = compare(per_game)
        report["compare_paper_summary"] = compare_summary(
            per_game, report["compare_paper"], {"webshop": len(used) - len(procgen_runs)}
        )
        all_tables.append(tables.compare_table(report["compare_paper"], report["compare_paper_summary"]))
    if selection:
        report["select"] = select(per_game, completeness, shop_rows)
        all_tables.append(tables.select_table(report["select"]))
    if not completeness.complete:
        all_tables.append(tables.completeness_table(completeness.to_dict()))
    for table in all_tables:
        for suffix, text in (("md", table.markdown()), ("csv", table.csv()), ("tex", table.latex())):
            atomic_write_bytes(out / "tables" / f"{table.name}.{suffix}", text.encode())
    if figures:
        figs = _figures(out / "figures", procgen_runs, aggregate, per_game, reps, seed, interval)
        webshop.figures(figs, shop_rows)
        report["figures"] = [str(p) for p in figs.written]
        report["figures_skipped"] = figs.skipped
    atomic_write_json(out / "report.json", report)
    atomic_write_bytes(out / "report.md", _markdown(report, all_tables).encode())
    if completeness.duplicate_runs and duplicates is None:
        raise DuplicateRunsError(
            f"{len(completeness.duplicate_runs)} cell(s) have duplicate finished runs (the same settings, "
            "other folders: a sweep run twice, or a copied folder):\n  "
            + "\n  ".join(completeness.duplicates)
            + "\nThe report uses the first of each; pass --duplicates first (or newest) to accept that, or "
            "move the runs you do not want out of the folders read."
        )
    return report


def _settings_summary(runs: list) -> list[str]:
    """Per block: each setting and what tells it apart, e.g. `cql α=4 @ 500 (algo.module.alpha=4.0)`."""
    seen: dict[tuple, str] = {}
    for run in runs:
        items = " ".join(f"{k}={v}" for k, v in run.variant_items.items())
        seen.setdefault((run.block, run.setting), items)
    return [
        f"{'/'.join(block)}: {setting_label(setting)}" + (f" ({items})" if items else "")
        for (block, setting), items in sorted(seen.items(), key=lambda kv: (kv[0][0], str(kv[0][1])))
    ]


def _figures(
    out: Path,
    runs: list,
    aggregate: list[dict],
    per_game: list[dict],
    reps: int,
    seed: int,
    interval: str = "ci95",
) -> plots.Figures:
    figs = plots.Figures(out)
    ppo_runs = [r for r in runs if r.dataset == ONLINE and r.algo == "ppo"]
    blocks = sorted({r.block for r in runs if r.dataset != ONLINE})
    per_experiment = Counter(b[0] for b in blocks)
    for block in blocks:
        block_runs = [r for r in runs if r.block == block]
        games = sorted({r.game for r in block_runs})
        levels = {_train_levels(r) for r in block_runs}
        same_levels = [r for r in ppo_runs if _train_levels(r) in levels]  # PPO trained on the same levels
        ppo = plots.ppo_reference(same_levels, games, reps, seed, interval) if same_levels else {}
        plots.block_figures(
            figs,
            block,
            per_experiment[block[0]],
            [r for r in aggregate if (r["experiment"], r["dataset"]) == block],
            [r for r in per_game if (r["experiment"], r["dataset"]) == block],
            block_runs,
            ppo,
        )
    curves: dict[str, list[dict]] = defaultdict(list)
    curve_of = {r.block: r.curve for r in runs if r.curve}
    x_label_of = {r.curve: r.x_label for r in runs if r.curve and r.x_label}
    title_of = {r.curve: r.title for r in runs if r.curve and r.title}
    for row in aggregate:
        curve = curve_of.get((row["experiment"], row["dataset"]))
        if curve and row["split"] in ("train", "test") and row["x"] is not None:
            panel = setting_label((row["algo"], row["variant"], None))
            curves[curve].append({**row, "panel": panel})
    for curve, rows in sorted(curves.items()):
        plots.plot_curve(figs, curve, rows, x_label_of.get(curve), title_of.get(curve))
    return figs


def _train_levels(run) -> tuple | None:
    split = (run.split("train") or {}).get("split") or {}
    return (split.get("start"), split.get("stop")) if split else None


def _markdown(report: dict[str, Any], all_tables: list[tables.Table]) -> str:
    status = "complete" if report["complete"] else "INCOMPLETE (--allow-incomplete)"
    lines = [
        f"# Report: {report['runs']} runs, {status}; normalization: {', '.join(report['normalization'])}",
        "",
        "Runs from: " + ", ".join(report["roots"]),
        "",
        f"Intervals: {report['interval_text']} (`--interval {report['interval']}`).",
        "",
        "## Settings",
        "",
        *[f"- {g}" for g in report["grid"]],
        *[f"- {s}" for s in report["settings"]],
        "",
    ]
    if report["duplicates"]:
        lines += ["## Duplicate runs", "", *[f"- {d}" for d in report["duplicates"]], ""]
    if report.get("compare_paper_summary") is not None:
        lines += ["## Compared with the paper", "", *[f"- {s}" for s in report["compare_paper_summary"]], ""]
    if report["dropped"]:
        lines += ["## Left out", "", *[f"- {d}" for d in report["dropped"]], ""]
    lines += [t.markdown() for t in all_tables]
    if report.get("figures") is not None:
        lines += ["## Figures", "", *[f"- {p}" for p in report["figures"] if p.endswith(".png")]]
        lines += [f"- not drawn: {s}" for s in report["figures_skipped"]]
    return "\n".join(lines) + "\n"


def _argument_problem(args: argparse.Namespace, out: Path) -> str | None:
    """What is wrong with the command's values (one line), before any run is read."""
    if args.reps < 1:
        return f"--reps {args.reps}: must be an integer >= 1 (bootstrap replications)"
    if not 0 <= args.seed < 2**32:
        return f"--seed {args.seed}: must be an integer in [0, 2**32) (the bootstrap's seed)"
    if out.exists() and not out.is_dir():
        return f"--out {out}: is a file; give a folder (it is made if missing)"
    for parent in out.parents:
        if parent.exists():
            return None if parent.is_dir() else f"--out {out}: {parent} is a file; give a folder"
    return None


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="gendgrl-report", description=_HELP, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "roots", nargs="+", metavar="DIR", help="run or multirun folders (results.json below)"
    )
    parser.add_argument("--out", default=None, help="where to write the report (default: the first DIR)")
    parser.add_argument(
        "--reps", type=int, default=10_000, help="bootstrap replications (rliable's default: 50000)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    parser.add_argument(
        "--interval",
        choices=agg.INTERVALS,
        default="ci95",
        help="ci95: 95%% stratified-bootstrap CIs (default); iqr: the paper's 25th-75th percentiles over "
        "seeds",
    )
    parser.add_argument(
        "--compare",
        choices=["paper"],
        default=None,
        help="put the paper's per-game numbers beside, and list what matched a paper table and what did not",
    )
    parser.add_argument("--select", action="store_true", help="rank hyperparameters by the paper's rule")
    parser.add_argument(
        "--allow-incomplete", action="store_true", help="report an incomplete sweep, stating what it drops"
    )
    parser.add_argument(
        "--duplicates",
        choices=DUPLICATE_RULES,
        default=None,
        help="which of duplicate finished runs (the same settings, other folders) to use: the first in path "
        "order or the newest results.json; without it, duplicates make the report exit 3",
    )
    parser.add_argument("--no-figures", action="store_true", help="tables only")
    args = parser.parse_args(argv)
    out = Path(args.out or args.roots[0])
    problem = _argument_problem(args, out)
    if problem:
        print(f"gendgrl-report: {problem}", file=sys.stderr)
        raise SystemExit(2)
    code = 0
    try:
        report = build_report(
            args.roots,
            out,
            reps=args.reps,
            seed=args.seed,
            allow_incomplete=args.allow_incomplete,
            compare_with=args.compare,
            selection=args.select,
            figures=not args.no_figures,
            interval=args.interval,
            duplicates=args.duplicates,
        )
    except IncompleteSweepError as e:
        print(f"gendgrl-report: {e}\n(the list is in {out / 'completeness.json'})", file=sys.stderr)
        raise SystemExit(2) from None
    except (FileNotFoundError, ReportInputError) as e:  # no run folders, no readable run
        print(f"gendgrl-report: {e}", file=sys.stderr)
        raise SystemExit(2) from None
    except OSError as e:  # the report cannot be written (a full disk, no permission)
        print(
            f"gendgrl-report: --out {out}: cannot write the report ({e.strerror}: {e.filename})",
            file=sys.stderr,
        )
        raise SystemExit(2) from None
    except DuplicateRunsError as e:
        report = json.loads((out / "report.json").read_text())
        code = 3
        duplicate_message = str(e)
    print((out / "report.md").read_text())
    print(
        f"wrote {out / 'report.md'}, {out / 'report.json'}, {out / 'tables'}/"
        + (f", {out / 'figures'}/" if report.get("figures") is not None else "")
    )
    if code:
        print(f"gendgrl-report: {duplicate_message}", file=sys.stderr)
        raise SystemExit(code)


if __name__ == "__main__":
    main()
