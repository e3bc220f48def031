"""The WebShop web app: a person shops on the environment's pages (recorded as episodes), and any recorded
episode, a person's or an agent's, replays page by page.

    gendgrl-webshop serve --record demos.jsonl            # http://127.0.0.1:3000
    gendgrl-webshop serve --replay runs/eval_episodes.jsonl

    from gendgrl.webapp import create_app
"""

from gendgrl.webapp.app import create_app

__all__ = ["create_app"]
