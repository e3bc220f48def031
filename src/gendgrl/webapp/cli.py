"""`gendgrl-webshop serve`: the WebShop web app on a catalogue (the generated one by default).

gendgrl-webshop serve                                   # http://127.0.0.1:3000, random test-split goals
gendgrl-webshop serve --goal 12 --record demos.jsonl    # shop goal 12; purchases are appended to demos.jsonl
gendgrl-webshop serve --catalogue path/to/webshop/data --replay eval_episodes.jsonl
"""

from __future__ import annotations

import argparse
import ipaddress
import signal
import sys
from pathlib import Path

from gendgrl.data.webshop_episodes import WebShopEpisodeError, iter_episodes


def _port(text: str) -> int:
    if not (text.isascii() and text.isdigit()) or not 0 <= int(text) <= 65535:  # not "²"
        raise argparse.ArgumentTypeError(f"port must be 0..65535 (0: any free port), got {text!r}")
    return int(text)


def _goal(text: str) -> int:
    if not (text.isascii() and text.isdigit()):
        raise argparse.ArgumentTypeError(f"goal must be a goal index (0, 1, ...), got {text!r}")
    return int(text)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="gendgrl-webshop", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser(
        "serve", help="serve the shop for people: shop, record demonstrations, replay episodes"
    )
    s.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)"
    )
    s.add_argument("--port", type=_port, default=3000, help="port (default 3000; 0: any free port)")
    catalogue = "folder with items_shuffle.json, items_ins_v2.json, items_human_ins.json (default: generated)"
    s.add_argument("--catalogue", type=Path, help=catalogue)
    s.add_argument("--num-products", type=int, help="use the first N products of the catalogue")
    s.add_argument("--price-seed", type=int, default=0, help="seed of the sampled prices and price limits")
    s.add_argument("--goal", type=_goal, help="preset goal index on the start page")
    s.add_argument("--split", help="split the start page draws random goals from (test, validation, train)")
    s.add_argument("--record", type=Path, help="append each purchase to this JSONL episode file")
    s.add_argument(
        "--replay", type=Path, action="append", default=[], help="episode file to replay (repeatable)"
    )
    s.add_argument(
        "--step-limit", type=int, default=100, help="steps before a session ends unbought (0: none)"
    )
    s.add_argument(
        "--show-attrs", action="store_true", help="show the Attributes sub-page, as show_attrs=True"
    )
    s.add_argument("--images", choices=("auto", "remote", "placeholder"), default="auto",
                   help="product pictures: the catalogue's URLs, local placeholders, or placeholders for the "
                   "generated catalogue (auto)")  # fmt: skip
    return p


def _check_episode_file(path: Path, what: str, may_be_missing: bool) -> None:
    """Fail before loading the shop if `path` is not a WebShop episode file."""
    if may_be_missing and not path.exists():
        if not path.parent.exists():
            raise SystemExit(f"error: {what} {path}: folder {path.parent} does not exist; create it first")
        return
    try:
        for _ in iter_episodes(path):
            pass
    except WebShopEpisodeError as err:
        hint = "; record into a new file" if may_be_missing else ""
        raise SystemExit(f"error: {what} {path} is not a WebShop episode file: {err}{hint}") from None


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def serve(args: argparse.Namespace) -> None:
    if args.num_products is not None and args.num_products < 1:
        raise SystemExit(f"error: --num-products must be >= 1, got {args.num_products}")
    if args.step_limit < 0:
        raise SystemExit(f"error: --step-limit must be >= 0 (0: no limit), got {args.step_limit}")
    if args.catalogue is not None and not args.catalogue.is_dir():
        raise SystemExit(
            f"error: --catalogue {args.catalogue} is not a folder (it holds WebShop's JSON files)"
        )
    if args.record is not None:
        _check_episode_file(args.record, "--record", may_be_missing=True)
    for path in args.replay:
        _check_episode_file(path, "--replay", may_be_missing=False)

    from werkzeug.serving import make_server  # after the checks: a bad argument fails fast

    from gendgrl.envs.webshop import Shop
    from gendgrl.webapp import create_app

    print("loading the shop (the first run builds its search index) ...", flush=True)
    kwargs = {"num_products": args.num_products, "price_seed": args.price_seed}
    shop = Shop.from_dir(args.catalogue, **kwargs) if args.catalogue else Shop.default(**kwargs)
    try:
        app = create_app(shop, record_path=args.record, replay_paths=args.replay, goal=args.goal,
                         split=args.split, step_limit=args.step_limit or None, show_attrs=args.show_attrs,
                         images=args.images)  # fmt: skip
    except ValueError as err:
        raise SystemExit(f"error: {err}") from None
    if not _is_loopback(args.host):
        print(f"warning: serving on {args.host}: anyone who can reach it can shop"
              + (f" and append to {args.record}" if args.record else ""), file=sys.stderr)  # fmt: skip
    server = make_server(args.host, args.port, app, threaded=True)
    signal.signal(signal.SIGTERM, _interrupt)  # `kill` stops it as Ctrl-C does
    host = f"[{args.host}]" if ":" in args.host else args.host
    print(f"WebShop: http://{host}:{server.server_port}/  ({len(shop.goals)} goals, {len(shop.catalogue)} "
          f"products; recording {'to ' + str(args.record) if args.record else 'off'}); Ctrl-C stops",
          flush=True)  # fmt: skip
    try:
        server.serve_forever()  # werkzeug's returns on Ctrl-C (KeyboardInterrupt)
    finally:
        server.server_close()
    print("stopped (sessions not finished by a purchase were not recorded)")


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    if args.command == "serve":
        serve(args)


if __name__ == "__main__":
    main()
