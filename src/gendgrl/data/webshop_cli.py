"""`gendgrl-dataset` for WebShop JSONL files (gendgrl.data.cli dispatches here).

gendgrl-dataset convert --format webshop SRC.jsonl STORE_DIR [--catalogue DIR | --num-products N]
    [--goals human_goals.json] [--tagger spacy] [--keep-repeats] [--skip-bad] [--overwrite]
gendgrl-dataset info STORE_DIR [--json]        (a WebShop store is recognized by its meta.json)

The catalogue (real WebShop files, or the generated one) gives the goals the episodes are mapped to and the
environment that replays every episode (its states, actions and rewards must be the environment's; rewards
missing from a line are collected so); `--goals` maps by a human_goals.json list instead (the
store records which list, and training refuses an env whose goals are another list). `info` counts the
episodes and transitions (choice steps) per goal split of the store's own list: results.json's
`dataset.episodes_per_split` / `transitions_per_split` count the trained-on episodes the same way.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from rich.console import Console
from rich.table import Table

from gendgrl.data.webshop import (
    WebShopStore,
    WebShopStoreError,
    convert_webshop,
    is_webshop_store,
    store_splits,
)


def add_convert_options(parser: argparse.ArgumentParser) -> None:
    group = parser.add_argument_group("WebShop (--format webshop)")
    group.add_argument("--catalogue", default=None, help="folder of WebShop's files (default: generated)")
    group.add_argument("--num-products", type=int, default=5000, help="generated catalogue size")
    group.add_argument("--catalogue-seed", type=int, default=0)
    group.add_argument("--price-seed", type=int, default=0)
    group.add_argument("--tagger", default="spacy", choices=("spacy", "textblob", "heuristic", "auto"),
                       help="reward POS tagger")  # fmt: skip
    group.add_argument("--goals", default=None, help="human_goals.json: map episodes to goals by this list")
    group.add_argument(
        "--keep-repeats",
        action="store_true",
        help="keep lines identical to an earlier one (a recipe's rollouts repeat episodes); without it a "
        "repeated line is refused (or left out with --skip-bad)",
    )


def env_config(args: argparse.Namespace) -> dict:
    return {"catalogue": args.catalogue,
            "num_products": args.num_products if args.catalogue is None else None,
            "catalogue_seed": args.catalogue_seed, "price_seed": args.price_seed,
            "tagger": args.tagger}  # fmt: skip


def _load_goals(path: str) -> list[str]:
    try:
        goals = json.loads(Path(path).read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as exc:
        raise WebShopStoreError(f"--goals {path} is not valid JSON ({exc}); give human_goals.json") from None
    if not isinstance(goals, list) or not all(isinstance(g, str) for g in goals):
        raise WebShopStoreError(
            f"--goals {path}: expected a JSON list of instruction strings (human_goals.json)"
        )
    return goals


def convert(args: argparse.Namespace, console: Console) -> int:
    from gendgrl.envs.webshop.factory import WebShopConfigError, make_shop

    src = Path(args.src_dir)
    if not src.is_file():
        raise FileNotFoundError(
            f"{src}: with --format webshop the source is one .jsonl file (one episode a line)"
        )
    # The cheap checks first: loading the shop builds its search index.
    if args.num_products < 1:
        raise WebShopStoreError(f"--num-products must be >= 1 (the generated catalogue's size), got "
                                f"{args.num_products}")  # fmt: skip
    if is_webshop_store(args.store_dir) and not args.overwrite:
        raise WebShopStoreError(
            f"{args.store_dir} already holds a WebShop store; pass --overwrite to replace it"
        )
    instructions = _load_goals(args.goals) if args.goals else None
    try:
        shop = make_shop(env_config(args))
    except WebShopConfigError as exc:
        raise WebShopStoreError(str(exc)) from None
    meta = convert_webshop(src, args.store_dir, shop=shop, instructions=instructions, skip_bad=args.skip_bad,
                           overwrite=args.overwrite, goals_source=args.goals,
                           allow_repeats=args.keep_repeats)  # fmt: skip
    console.print(
        f"[green]wrote[/] {args.store_dir}: {meta['num_episodes']} episodes over "
        f"{len(set(meta['goal_indices']))} "
        f"goals (every episode replayed; {meta['rewards_replayed']} with rewards collected by replay"
        + (f"; {meta['repeats']} repeat an earlier line" if meta["repeats"] else "")
        + ")",
        soft_wrap=True,
    )
    if meta["skipped"]:
        console.print(f"[yellow]skipped {len(meta['skipped'])} lines[/]:")
        for item in meta["skipped"]:
            console.print(
                f"  line {item['line']}: {item['reason']}", markup=False, highlight=False, soft_wrap=True
            )
    return 0


def info(args: argparse.Namespace, console: Console) -> int:
    store = WebShopStore(args.store_dir)
    splits = store_splits(int(store.meta["num_goals"]))
    stats = store.statistics(splits)
    if args.json:
        print(json.dumps(stats, indent=2))
        return 0
    r = stats["returns"]
    table = Table(title=str(store.path), show_header=False)
    rows = {
        "episodes / steps": f"{stats['num_episodes']} / {stats['num_steps']}",
        "choice steps (action index >= 0)": str(stats["num_choice_steps"]),
        "goals": f"{stats['num_goals']} of {store.meta['num_goals']} ({stats['goal_list']['source']}, "
        f"fingerprint {stats['goal_list']['fingerprint']})",
        "episodes / transitions per split": ", ".join(
            f"{name} {n} / {stats['transitions_per_split'][name]} [{splits[name].start}, {splits[name].stop})"
            for name, n in stats["episodes_per_split"].items()
        ),
        "return (x10 reward)": f"mean {r['mean']:.2f} ± {r['std']:.2f}, "
        f"min {r['min']:.2f}, max {r['max']:.2f}",
        "return quantiles": ", ".join(f"q{float(q) * 100:g} {v:.2f}" for q, v in r["quantiles"].items()),
        "success (return 10)": f"{r['success_rate']:.1f}%",
        "rewards by replay": str(stats["rewards_replayed"]),
        "source": str(store.meta.get("source")),
    }
    for key, value in rows.items():
        table.add_row(key, value)
    console.print(table)
    histogram = Table(title="return histogram")
    for column in ("return", "episodes", ""):
        histogram.add_column(column)
    counts, edges = r["histogram"]["counts"], r["histogram"]["edges"]
    for count, lo, hi in zip(counts, edges[:-1], edges[1:]):
        histogram.add_row(f"{lo:.2f} – {hi:.2f}", str(count), "█" * round(30 * count / max(max(counts), 1)))
    console.print(histogram)
    return 0
