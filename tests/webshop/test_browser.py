"""End to end in headless Chromium (Debian's `chromium`, driven by Playwright; never `playwright install`):
a person searches, opens an item, picks its options, looks at its description and buys; the recorded episode
reloads and replays, page by page, to the same reward.

Skipped with the reason when Chromium or Playwright is missing, except where GENDGRL_REQUIRE_BROWSER=1 (CI),
which fails instead. GENDGRL_SCREENSHOTS=DIR saves a screenshot of every page kind into DIR
(docs/screenshots/ holds the committed ones).
"""

import os
import shutil
import threading
from pathlib import Path

import pytest
from test_webapp import find_plan
from werkzeug.serving import make_server

from gendgrl.data.webshop_episodes import read_episodes
from gendgrl.webapp import create_app
from gendgrl.webapp.replay import replay

CHROMIUM = os.environ.get("GENDGRL_CHROMIUM", "/usr/bin/chromium")
# What the probe found Debian's chromium needs as root in a container, with nothing to reach outside.
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-sync",
                 "--disable-background-networking", "--disable-component-update"]  # fmt: skip


def _missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the Python package playwright is not installed (pip install -e '.[dev]')"
    if shutil.which(CHROMIUM) is None:
        return f"no Chromium at {CHROMIUM} (apt-get install -y chromium, or set GENDGRL_CHROMIUM)"
    return None


@pytest.fixture(scope="module")
def browser():
    missing = _missing()
    if missing:
        if os.environ.get("GENDGRL_REQUIRE_BROWSER") == "1":
            pytest.fail(f"GENDGRL_REQUIRE_BROWSER=1 but {missing}")
        pytest.skip(missing)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        chromium = p.chromium.launch(
            executable_path=shutil.which(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        yield chromium
        chromium.close()


@pytest.fixture
def served(shop, tmp_path):
    """The app on a free loopback port, in a thread; yields (base URL, record path)."""
    record = tmp_path / "demos.jsonl"
    server = make_server("127.0.0.1", 0, create_app(shop, record_path=record), threaded=True)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield f"http://127.0.0.1:{server.server_port}", record
    server.shutdown()
    thread.join(timeout=10)


class Screens:
    def __init__(self):
        folder = os.environ.get("GENDGRL_SCREENSHOTS")
        self.folder = Path(folder) if folder else None
        if self.folder:
            self.folder.mkdir(parents=True, exist_ok=True)

    def __call__(self, page, name: str):
        if self.folder:
            page.screenshot(path=str(self.folder / f"{name}.png"), full_page=True)


def test_shop_record_and_replay_in_chromium(browser, served, shop):
    base, record = served
    goal_index, query, clicks = find_plan(shop)
    asin, options = clicks[0], clicks[1:-1]
    shot = Screens()
    page = browser.new_page(viewport={"width": 1200, "height": 860})
    page.set_default_timeout(15_000)

    page.goto(base + "/")
    shot(page, "start")
    page.fill('#start-goal input[name="goal"]', str(goal_index))
    with page.expect_navigation():
        page.click("#start-goal button")
    instruction = shop.goals[goal_index]["instruction_text"]
    assert page.inner_text("#instruction-text h4").endswith(instruction)
    shot(page, "search")

    page.fill("#search_input", query)
    with page.expect_navigation():
        page.click("#form-buscar button")
    assert page.inner_text(".display-4 h3").startswith("Page 1 (Total results:")
    shot(page, "results")
    with page.expect_navigation():
        page.click(f'a.product-link:text-is("{asin.upper()}")')

    for value in options:
        radio = page.locator(f'input[type="radio"][value="{value}"]')
        with page.expect_navigation():
            page.click(
                f'label[for="{radio.get_attribute("id")}"]'
            )  # the radio itself is hidden, as a toolbar
        assert page.locator(f'input[type="radio"][value="{value}"]').is_checked()
    shot(page, "item")

    with page.expect_navigation():
        page.click('button:text-is("Description")')
    assert page.locator("p.product-info").count() == 1
    shot(page, "description")
    with page.expect_navigation():
        page.click('button:text-is("< Prev")')
    with page.expect_navigation():
        page.click("button.purchase")
    assert page.inner_text("#reward pre") == "1.0"
    assert "Saved: episode 1 of" in page.inner_text("#app-notice")
    shot(page, "done")

    page.go_back()  # a person's back button shows the current page (no-store), not one to act on again
    assert page.locator("#reward pre").inner_text() == "1.0"
    page.goto(page.url + f"?click={options[0] if options else 'description'}&step=2")  # an old page's link
    assert "this shopping session is over" in page.inner_text("#error")
    shot(page, "refused")

    [episode] = read_episodes(record)
    title = shop.catalogue.by_asin[asin.upper()]["Title"].lower()
    expected = [f"search[{query}]", f"click[item - {title}]", *[f"click[{o}]" for o in options],
                "click[description]", "click[< prev]", "click[buy now]"]  # fmt: skip
    assert episode.actions == expected and episode.total_reward == 10.0

    page.goto(base + "/replay")
    with page.expect_navigation():
        page.click("a.episode")
    assert page.get_attribute("#search_input", "value") == query
    shot(page, "replay_search")
    kinds = [page.evaluate("document.body.className")]
    while page.locator("#replay-next").count():
        with page.expect_navigation():
            page.click("#replay-next")
        kinds.append(page.evaluate("document.body.className"))
        if kinds[-1] == "page-item" and page.locator(".replay-next").count() and "replay_item" not in kinds:
            shot(page, "replay_item")
            kinds.append("replay_item")
    kinds = [k for k in kinds if k != "replay_item"]
    assert kinds == ["page-search", "page-results", "page-item", *["page-item"] * len(options), "page-sub",
                     "page-item", "page-done"]  # fmt: skip
    assert (
        page.inner_text("#replay-reward") == "1" and page.inner_text("#reward-verdict") == "same as recorded"
    )
    assert replay(shop, episode).reward == 1.0
    shot(page, "replay_done")
    page.close()
