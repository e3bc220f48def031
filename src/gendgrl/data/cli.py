"""`gendgrl-dataset`: convert a folder of episode files into an EpisodeStore, and describe a store.

gendgrl-dataset convert SRC_DIR STORE_DIR [--skip-bad] [--overwrite]
gendgrl-dataset convert --format webshop SRC.jsonl STORE_DIR [...]   (gendgrl.data.webshop_cli)
gendgrl-dataset info STORE_DIR [--levels] [--json] [--verify]
gendgrl-dataset verify STORE_DIR      (exit 0: the files match the checksums recorded at conversion;
                                       2: damaged, named with the rebuild command, or a checksums block
                                       that does not list every file; 1: no checksums recorded)
"""

from __future__ import annotations

import argparse
import json
import sys

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
from rich.table import Table

from gendgrl.data import webshop_cli
from gendgrl.data.convert import convert_episodes
from gendgrl.data.episodes import EpisodeError
from gendgrl.data.store import EpisodeStore, StoreError
from gendgrl.data.webshop import WebShopStoreError, is_webshop_store
from gendgrl.data.webshop_episodes import WebShopEpisodeError


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gendgrl-dataset", description=__doc__.split("\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    convert = commands.add_parser("convert", help="convert episode files (*.npz / *.npy) into a store")
    convert.add_argument("src_dir", help="folder of episode files of one game, e.g. data/1M/expert/coinrun")
    convert.add_argument("store_dir", help="store folder to create")
    convert.add_argument("--skip-bad", action="store_true", help="skip unreadable or inconsistent files")
    convert.add_argument("--overwrite", action="store_true", help="replace an existing store")
    convert.add_argument("--format", choices=("procgen", "webshop"), default="procgen",
                         help="procgen: a folder of episode files; webshop: one JSONL file")  # fmt: skip
    webshop_cli.add_convert_options(convert)
    info = commands.add_parser("info", help="print a store's statistics")
    info.add_argument("store_dir")
    info.add_argument("--levels", action="store_true", help="also print one row per level")
    info.add_argument("--json", action="store_true", help="print the statistics as JSON")
    info.add_argument("--verify", action="store_true", help="also check the contents (as `verify`)")
    verify = commands.add_parser(
        "verify", help="check every file of a store against the checksums recorded at conversion"
    )
    verify.add_argument("store_dir")
    return parser


NOT_VERIFIABLE = 1  # exit code of verify for a store without checksums (damage is 2, like any error)


def _verify(store_dir: str, console: Console) -> int:
    """Read the whole store again; damage raises StoreError (exit 2), an old store is exit 1."""
    from gendgrl.data.store import StoreNotVerifiable, verify_store

    if is_webshop_store(store_dir):
        raise StoreError(f"{store_dir} is a WebShop store: verify checks Procgen episode stores")
    try:
        report = verify_store(store_dir)
    except StoreNotVerifiable as exc:
        Console(stderr=True).print(f"not verified: {exc}", markup=False, highlight=False, soft_wrap=True)
        return NOT_VERIFIABLE
    console.print(
        f"[green]verified[/] {store_dir}: {report['files']} files match the checksums recorded at conversion "
        f"({report['algorithm']}, {report['bytes'] / 1e9:.2f} GB read in {report['seconds']:.1f} s)",
        soft_wrap=True,
    )
    if not report["whole"]:
        Console(stderr=True).print(
            "note: this store was built before checksums covered the .npy headers and meta.json: those were "
            "checked for consistency only, and training refuses it; rebuild it with convert --overwrite",
            markup=False, highlight=False, soft_wrap=True,
        )  # fmt: skip
    return 0


def _checksums_line(meta: dict) -> str:
    recorded = meta.get("checksums")
    if not recorded:
        return "none (built before stores recorded them: rebuild with convert --overwrite to add them)"
    algorithm = recorded.get("algorithm") if isinstance(recorded, dict) else None
    return f"{algorithm}, recorded at conversion (check: --verify)"


def _convert(args: argparse.Namespace, console: Console) -> int:
    columns = (TextColumn("converting"), BarColumn(), MofNCompleteColumn(), TextColumn("files"))
    with Progress(*columns, TimeRemainingColumn(), console=console, transient=True) as bar:
        task = bar.add_task("convert", total=None)
        store = convert_episodes(
            args.src_dir,
            args.store_dir,
            skip_bad=args.skip_bad,
            overwrite=args.overwrite,
            progress=lambda done, total: bar.update(task, completed=done, total=total),
        )
    console.print(
        f"[green]wrote[/] {store.path}: {store.num_episodes} episodes, {store.num_transitions} transitions"
        + (f", game {store.game}" if store.game else ""),
        soft_wrap=True,  # keep paths on one line
    )
    skipped = store.meta.get("skipped", [])
    if skipped:
        console.print(f"[yellow]skipped {len(skipped)} files[/]:")
        for item in skipped:
            console.print(
                f"  {item['file']}: {item['reason']}", markup=False, highlight=False, soft_wrap=True
            )
    return 0


def _info(args: argparse.Namespace, console: Console) -> int:
    store = EpisodeStore.open(args.store_dir)
    stats = store.statistics()
    if args.json:
        print(json.dumps(stats, indent=2))
        return _verify(args.store_dir, Console(stderr=True)) if args.verify else 0  # stdout stays JSON
    summary = Table(title=str(store.path), show_header=False)
    per_level = [v["episodes"] for v in stats["per_level"].values()]
    returns, lengths = stats["returns"], stats["episode_length"]
    rows = {
        "game": stats["game"] or "unknown",
        "episodes / transitions": f"{stats['num_episodes']} / {stats['num_transitions']}",
        "frames": f"{tuple(stats['frame_shape'])} uint8, {store.frames.nbytes / 1e9:.2f} GB",
        "levels": f"{stats['num_levels']} (episodes per level {min(per_level)}..{max(per_level)})",
        "episode length": f"mean {lengths['mean']:.1f}, min {lengths['min']}, max {lengths['max']}",
        "return": f"mean {returns['mean']:.2f} ± {returns['std']:.2f}, min {returns['min']:.2f}, "
        f"max {returns['max']:.2f}",
        "return quantiles": ", ".join(
            f"q{float(q) * 100:g} {v:.2f}" for q, v in returns["quantiles"].items()
        ),
        "skipped files at conversion": str(stats["num_skipped"]),
        "source": str(store.meta.get("source_dir")),
        "checksums": _checksums_line(store.meta),
    }
    for key, value in rows.items():
        summary.add_row(key, value)
    console.print(summary)

    histogram = Table(title="return histogram")
    histogram.add_column("return")
    histogram.add_column("episodes", justify="right")
    histogram.add_column("")
    counts, edges = returns["histogram"]["counts"], returns["histogram"]["edges"]
    for count, lo, hi in zip(counts, edges[:-1], edges[1:]):
        histogram.add_row(f"{lo:.2f} – {hi:.2f}", str(count), "█" * round(30 * count / max(max(counts), 1)))
    console.print(histogram)

    if args.levels:
        levels = Table(title="per level")
        for column in ("level", "episodes", "transitions"):
            levels.add_column(column, justify="right")
        for level, value in stats["per_level"].items():
            levels.add_row(level, str(value["episodes"]), str(value["transitions"]))
        console.print(levels)
    return _verify(args.store_dir, console) if args.verify else 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    console = Console()
    try:
        if args.command == "convert":
            return webshop_cli.convert(args, console) if args.format == "webshop" else _convert(args, console)
        if args.command == "verify" or (args.verify and is_webshop_store(args.store_dir)):
            return _verify(args.store_dir, console)  # (a WebShop store: says verify does not check it)
        return webshop_cli.info(args, console) if is_webshop_store(args.store_dir) else _info(args, console)
    # OSError: permissions, a full disk
    except (EpisodeError, StoreError, WebShopStoreError, WebShopEpisodeError, OSError) as exc:
        errors = Console(stderr=True)
        errors.print("error:", style="red", end=" ")
        errors.print(str(exc), markup=False, highlight=False, soft_wrap=True)
        return 2


if __name__ == "__main__":
    sys.exit(main())
