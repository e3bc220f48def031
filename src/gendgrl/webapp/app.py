"""The WebShop web app: shop as a person on the environment's pages, record demonstrations, replay episodes.

    app = create_app(shop, record_path="demos.jsonl", replay_paths=["eval_episodes.jsonl"])
    app.run(host="127.0.0.1", port=3000)

Routes:
    /                         start page: a goal index, or a random goal of a split; the episode files
    /start?goal=N|split=S     a new shopping session on that goal -> /shop/<id>
    /shop/<id>                the session's current page; its controls GET (links, radios) or POST (buttons,
                              search) back to this URL with the action and the page's step number
    /replay                   the episodes of the replay files (and of the recording file)
    /replay/<f>/<e>?step=k    episode e of file f, page k, with the reward breakdown on the last page
    /image/<asin>.svg         a placeholder picture for catalogues whose image URLs lead nowhere
"""

from __future__ import annotations

import html
import random
from pathlib import Path
from urllib.parse import urlencode

from flask import Flask, Response, abort, redirect, request, url_for

from gendgrl.data.webshop_episodes import WebShopEpisodeError, read_episodes
from gendgrl.envs.webshop import pages
from gendgrl.envs.webshop.env import Shop
from gendgrl.webapp.replay import ReplayError, replay
from gendgrl.webapp.shopping import ActionRefused, SessionStore, ShoppingSession, is_index, shopping_env

PLACEHOLDER_HOSTS = ("images.example.com",)  # the generated catalogue's image URLs (a reserved domain)
_REWARD_PARTS = (("r_type", "product type"), ("r_att", "attributes"), ("r_option", "options"),
                 ("r_price", "price"))  # fmt: skip


def _e(value) -> str:
    return html.escape(str(value), quote=True)


def create_app(
    shop: Shop,
    *,
    record_path: str | Path | None = None,
    replay_paths: list[str | Path] = (),
    goal: int | None = None,
    split: str | None = None,
    step_limit: int | None = 100,
    show_attrs: bool = False,
    images: str = "auto",
    max_sessions: int = 256,
    seed: int | None = None,
) -> Flask:
    """A Flask app over `shop`. `goal`/`split` preset what the start page offers; `images` is 'remote' (the
    catalogue's URLs), 'placeholder' (drawn locally) or 'auto' (placeholders for the generated catalogue)."""
    splits = shop.goals.splits()
    if goal is not None and not (isinstance(goal, int) and 0 <= goal < len(shop.goals)):
        raise ValueError(f"goal {goal!r} is not a goal of this shop: use 0..{len(shop.goals) - 1}")
    if split is not None and split not in splits:
        raise ValueError(f"unknown split {split!r}: use one of {', '.join(splits)}")
    if images not in ("auto", "remote", "placeholder"):
        raise ValueError(f"images must be 'auto', 'remote' or 'placeholder', got {images!r}")
    record_path = None if record_path is None else Path(record_path)
    replay_files = [Path(p) for p in replay_paths]
    if record_path is not None and record_path not in replay_files:
        replay_files.append(record_path)  # what is recorded can be replayed from the same server
    sessions = SessionStore(max_sessions)
    rng = random.Random(seed)

    app = Flask(__name__, static_folder="static", static_url_path="/static")
    app.config["MAX_CONTENT_LENGTH"] = 64 * 1024  # a form holds one action

    def image_url(product: dict) -> str:
        url = product.get("MainImage") or ""
        placeholder = images == "placeholder" or (
            images == "auto" and (not url or any(f"//{host}/" in url for host in PLACEHOLDER_HOSTS))
        )
        return url_for("image", asin=product["asin"]) if placeholder else url

    def page_response(body: str, status: int = 200, title: str = "WebShop") -> Response:
        document = (
            f'<!DOCTYPE html>\n<html>\n<head>\n<meta charset="utf-8">\n<link rel="stylesheet" '
            f'href="{url_for("static", filename="style.css")}">\n<title>{_e(title)}</title>\n</head>\n'
            f'<body class="app">\n{_bar()}\n<div class="container app-body">\n{body}\n</div>\n</body>\n'
            "</html>"
        )
        return Response(document, status=status, mimetype="text/html")

    def _bar() -> str:
        return (f'<div id="app-bar"><a href="{url_for("index")}">WebShop</a> · '
                f'<a href="{url_for("replay_list")}">replay</a></div>')  # fmt: skip

    def refuse(message: str, status: int, back: str | None = None) -> Response:
        link = f'<p><a id="continue" href="{_e(back)}">Continue from the current page</a></p>' if back else ""
        body = (
            f'<h2>Not done</h2>\n<p id="error" class="error">{html.escape(message, quote=False)}</p>\n{link}'
        )
        return page_response(body, status, "WebShop: not done")

    # ------------------------------------------------------------------------------------------------------
    # Shopping.

    @app.get("/")
    def index():
        options = "".join(
            f'<option value="{_e(name)}"{" selected" if name == (split or "test") else ""}>{_e(name)} '
            f"[{s.start}, {s.stop})</option>"
            for name, s in splits.items()
            if len(s)
        )
        recording = (
            f"Each purchase is appended to <code>{_e(record_path)}</code> as a WebShop episode."
            if record_path
            else "Recording is off (start the server with --record FILE to keep demonstrations)."
        )
        body = f"""<h1>WebShop</h1>
<p>Shop for what the instruction asks: search, open products, pick options, and buy. {recording}</p>
<form id="start-goal" method="get" action="{url_for("start")}">
  <label>Goal index (0..{len(shop.goals) - 1}) <input type="number" name="goal" min="0"
    max="{len(shop.goals) - 1}" value="{"" if goal is None else goal}" required></label>
  <button type="submit" class="btn btn-success">Start with this goal</button>
</form>
<form id="start-split" method="get" action="{url_for("start")}">
  <label>or a random goal of <select name="split">{options}</select></label>
  <button type="submit" class="btn btn-primary">Start with a random goal</button>
</form>
<p><a href="{url_for("replay_list")}">Replay recorded episodes</a> ({len(replay_files)} file(s))</p>"""
        return page_response(body)

    @app.route("/start", methods=["GET", "POST"])
    def start():
        args = request.values
        if args.get("goal", "") != "":
            text = args["goal"].strip()
            if not is_index(text) or int(text) >= len(shop.goals):
                return refuse(f"unknown goal index {text!r}: this shop's goals are 0..{len(shop.goals) - 1}",
                              400)  # fmt: skip
            goal_index = int(text)
        else:
            name = args.get("split") or split or "test"
            if name not in splits or not len(splits[name]):
                return refuse(f"unknown or empty split {name!r}: use one of {', '.join(splits)}", 400)
            goal_index = rng.randrange(splits[name].start, splits[name].stop)
        env = shopping_env(shop, step_limit=step_limit, show_attrs=show_attrs)
        session = ShoppingSession.start(env, goal_index, record_path)
        sessions.add(session)
        return redirect(url_for("shop_page", session_id=session.id), code=303)

    def session_or_404(session_id: str) -> ShoppingSession:
        session = sessions.get(session_id)
        if session is None:
            abort(refuse("unknown shopping session: it expired or the server restarted (nothing was saved "
                         "for it); start a new one", 404, url_for("index")))  # fmt: skip
        return session

    @app.route("/shop/<session_id>", methods=["GET", "POST"])
    def shop_page(session_id: str):
        session = session_or_404(session_id)
        form = request.form if request.method == "POST" else request.args
        fields = {k: form[k] for k in ("step", "click", "search_query") if k in form}
        here = url_for("shop_page", session_id=session_id)
        if request.method == "POST" or "click" in fields:
            try:
                session.act(fields)
            except ActionRefused as refused:
                return refuse(str(refused), refused.status, here)
            return redirect(here, code=303)  # reloading the page does not repeat the action
        response = Response(render_session(session, here), mimetype="text/html")
        # The back button then shows the current page, not an old one to act on.
        response.headers["Cache-Control"] = "no-store"
        return response

    def render_session(session: ShoppingSession, here: str) -> str:
        env = session.env
        parts = [f"goal {session.goal_index}", f"step {session.step}"]
        if env.step_limit:
            parts[-1] += f" of at most {env.step_limit}"
        banner = f'<div id="app-bar"><a href="{url_for("index")}">WebShop</a> · {" · ".join(parts)}</div>'
        if session.finished:
            banner += finished_notice(session)
        return pages.to_html(env.page, action_url=here, step=session.step, banner=banner,
                             static_url=url_for("static", filename=""), image_url=image_url)  # fmt: skip

    def finished_notice(session: ShoppingSession) -> str:
        result, again = session.result, f'<a href="{url_for("index")}">Shop again</a>'
        if result["truncated"]:
            text = (
                f"The step limit ({session.env.step_limit}) was reached before buying: nothing was recorded."
            )
        elif result["saved"].error is not None:
            text = (f"Reward {result['reward']:.3f}. <b class=\"error\">Not saved</b>: appending to the "
                    f"record file failed ({_e(result['saved'].error)}).")  # fmt: skip
        elif result["saved"].path is None:
            text = f"Reward {result['reward']:.3f}. Recording is off: this episode was not saved."
        else:
            text = (f"Reward {result['reward']:.3f}. Saved: episode {result['saved'].episodes} of "
                    f"<code>{_e(result['saved'].path)}</code>.")  # fmt: skip
        return f'<div id="app-notice" class="notice">{text} {again}</div>'

    @app.get("/image/<asin>.svg")
    def image(asin: str):
        product = shop.catalogue.by_asin.get(asin)
        if product is None:
            abort(404)
        words = product["Title"].split()
        lines = [" ".join(words[i : i + 3]) for i in range(0, min(len(words), 9), 3)]
        text = "".join(f'<text x="50%" y="{40 + 14 * i}%" text-anchor="middle">{_e(t)}</text>'
                       for i, t in enumerate(lines))  # fmt: skip
        hue = sum(map(ord, product["category"])) % 360
        svg = (f'<svg xmlns="http://www.w3.org/2000/svg" width="240" height="240" viewBox="0 0 240 240" '
               f'font-family="sans-serif" font-size="16" fill="#333"><rect width="240" height="240" '
               f'fill="hsl({hue},45%,88%)"/>{text}</svg>')  # fmt: skip
        return Response(svg, mimetype="image/svg+xml")

    # ------------------------------------------------------------------------------------------------------
    # Replay.

    def load(file_index: int):
        if not 0 <= file_index < len(replay_files):
            abort(
                refuse(
                    f"no replay file {file_index}: there are {len(replay_files)}", 404, url_for("replay_list")
                )
            )
        try:
            return episodes_of(file_index)
        except WebShopEpisodeError as err:
            abort(refuse(str(err), 422, url_for("replay_list")))

    def episodes_of(file_index: int):
        path = replay_files[file_index]
        if not path.exists() and path == record_path:
            return path, []
        return path, read_episodes(path)

    @app.get("/replay")
    def replay_list():
        blocks = []
        for f in range(len(replay_files)):
            try:
                path, episodes = episodes_of(f)
            except WebShopEpisodeError as err:  # one bad file: say so in its block, list the others
                blocks.append(f'<h3><code>{_e(replay_files[f])}</code></h3><p class="error">{_e(err)}</p>')
                continue
            rows = "".join(
                f'<li><a class="episode" href="{url_for("replay_page", file_index=f, episode_index=e)}">'
                f"episode {e}</a>: {len(ep)} steps, reward "
                f"{'?' if ep.total_reward is None else f'{ep.total_reward:g}'}"
                f" — {_e(ep.instruction[:90])}</li>"
                for e, ep in enumerate(episodes)
            )
            blocks.append(
                f"<h3><code>{_e(path)}</code> ({len(episodes)} episodes)</h3><ol start=0>{rows}</ol>"
            )
        body = "<h1>Replay</h1>\n" + ("\n".join(blocks) or "<p>No episode files: start the server with "
                                       "--replay FILE or --record FILE.</p>")  # fmt: skip
        return page_response(body, title="WebShop replay")

    @app.get("/replay/<int:file_index>/<int:episode_index>")
    def replay_page(file_index: int, episode_index: int):
        path, episodes = load(file_index)
        if not 0 <= episode_index < len(episodes):
            return refuse(f"{path} has episodes 0..{len(episodes) - 1}, not {episode_index}", 404,
                          url_for("replay_list"))  # fmt: skip
        try:
            run = replay(shop, episodes[episode_index], show_attrs=show_attrs)
        except ReplayError as err:
            return refuse(f"{path}, episode {episode_index}: {err}", 422, url_for("replay_list"))
        last = len(run.frames) - 1
        text = request.args.get("step", "0")
        if not is_index(text) or int(text) > last:
            return refuse(f"step {text!r} is not a step of this episode (0..{last})", 400,
                          url_for("replay_page", file_index=file_index,
                                  episode_index=episode_index))  # fmt: skip
        k = int(text)
        frame = run.frames[k]

        def to(step: int, label: str, rel: str) -> str:
            if not 0 <= step <= last or step == k:
                return f'<span class="nav-off">{label}</span>'
            href = (
                url_for("replay_page", file_index=file_index, episode_index=episode_index)
                + "?"
                + urlencode({"step": step})
            )
            return f'<a id="replay-{rel}" href="{href}">{label}</a>'

        taken = (f'action: <code id="replay-action">{_e(frame.action)}</code>'
                 + ("" if frame.on_page else ' <b class="error">(not on this page: ignored)</b>')
                 if frame.action is not None else "the page after the last action")  # fmt: skip
        nav = " ".join([to(0, "« first", "first"), to(k - 1, "‹ prev", "prev"), to(k + 1, "next ›", "next"),
                        to(last, "last »", "last")])  # fmt: skip
        warn = ""
        if not frame.matches:
            warn = (
                '<div class="notice error" id="replay-diverged">This page differs from the recorded one: the '
                "episode was recorded on another shop (catalogue, price seed, search index or tagger).</div>"
            )
        banner = (f'<div id="app-bar"><a href="{url_for("replay_list")}">Replay</a> · '
                  f"<code>{_e(path.name)}</code> episode {episode_index} · goal {run.goal_index} · step {k} "
                  f"of {last} · {taken} · {nav}</div>"
                  f"{warn}")  # fmt: skip
        if k == last:
            banner += reward_breakdown(run)
        return Response(pages.to_html(frame.page, interactive=False, highlight=frame.mark, query=frame.query,
                                      banner=banner, static_url=url_for("static", filename=""),
                                      image_url=image_url), mimetype="text/html")  # fmt: skip

    def reward_breakdown(run) -> str:
        if not run.purchased:
            return '<div id="reward-breakdown" class="notice">No purchase in this episode: reward 0.</div>'
        info = run.reward_info
        rows = "".join(
            f"<tr><td>{label}</td><td>{_e(_fmt(info.get(key)))}</td>"
            f"<td>{_e(_fmt(info.get(key.replace('r_', 'w_'))))}</td></tr>"
            for key, label in _REWARD_PARTS
        )
        recorded = "not in the file" if run.recorded_total is None else f"{run.recorded_total:g}"
        verdict = {True: "same as recorded", False: "DIFFERS from the recorded reward", None: ""}[
            run.reward_matches
        ]
        return f"""<div id="reward-breakdown" class="notice">
<h4>Reward <span id="replay-reward">{run.reward:g}</span>
(x{run.reward_scale:g} = {run.reward * run.reward_scale:g};
recorded: <span id="recorded-reward">{recorded}</span>) <span id="reward-verdict">{verdict}</span></h4>
<table><tr><th>part</th><th>score</th><th>weight</th></tr>{rows}</table>
<p id="bought">bought {_e(run.bought["asin"])} with {_e(run.bought["options"] or "no options")}; the goal:
{_e(run.goal["asin"])} with {_e(run.goal["goal_options"] or "no options")},
attributes {_e(run.goal["attributes"])}</p>
<p>reward = (attribute matches + option matches + price ok) / (attributes + options + 1) x type score</p>
</div>"""

    app.sessions = sessions  # for tests and the CLI
    return app


def _fmt(value) -> str:
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return f"{value:.3g}"
    return "" if value is None else str(value)
