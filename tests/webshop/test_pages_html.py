"""The html mode read the way the original reads its own pages (BeautifulSoup with html.parser): on every page
of a walk through the generated shop, the original's convert_html_to_text gives the text modes' strings, its
get_available_actions gives the clickables, and get_instruction_text (`.find(id=...).h4`) the instruction."""

import random
from urllib.parse import parse_qs, urlparse

from bs4 import BeautifulSoup, Comment

from gendgrl.envs.webshop import WebShopEnv
from gendgrl.envs.webshop import pages as P


def _visible(element) -> bool:  # the original's tag_visible
    ignore = {"style", "script", "head", "title", "meta", "[document]"}
    return element.parent.name not in ignore and not isinstance(element, Comment)


def original_text(html: str, url: str, visited: set[str], simple: bool) -> str:
    """The original's convert_html_to_text, on its own parse of the page."""
    texts = [t for t in BeautifulSoup(html, "html.parser").find_all(string=True) if _visible(t)]
    if simple:
        return " [SEP] ".join(t.strip() for t in texts if t != "\n")
    observation = ""
    for t in texts:
        if t == "\n":
            continue
        if t.parent.name == "button":
            processed = f"[button] {t} [button_]"
        elif t.parent.name == "label":
            if f'"{t}"' in url:
                processed = f"  [clicked button] {t} [clicked button_]"
                observation = f"You have clicked {t}.\n" + observation
            else:
                processed = f"  [button] {t} [button_]"
        elif t.parent.get("class") == ["product-link"]:
            state = "clicked button" if str(t) in visited else "button"
            processed = f"\n[{state}] {t} [{state}_]"
        else:
            processed = str(t)
        observation += processed + "\n"
    return observation


def original_available_actions(html: str) -> dict:
    soup = BeautifulSoup(html, "html.parser")
    clickables = {
        b.get_text().lower(): b for b in soup.find_all(class_="btn") + soup.find_all(class_="product-link")
    }
    for radio in soup.select('input[type="radio"]'):
        clickables[radio.get("value")] = radio
    return {"has_search_bar": soup.find(id="search_input") is not None, "clickables": list(clickables)}


def _walk(env: WebShopEnv, rng: random.Random, goal: int, steps: int = 14):
    """Yield the env on each page of a random walk that visits every page kind, ending with a purchase."""
    env.reset(goal)
    yield
    env.step(f"search[{env.goal['query']}]")
    yield
    for _ in range(steps):
        clickables = [
            c for c in env.available_actions()["clickables"] if c not in ("buy now", "back to search")
        ]
        env.step(f"click[{rng.choice(clickables)}]")
        yield
    if env.page_kind == "sub":
        env.step("click[< prev]")
        yield
    if env.page_kind != "item":
        products = [c for c, k in env.page.clickables.items() if k.kind == "link"]
        if not products:
            return
        env.step(f"click[{products[0]}]")
        yield
    env.step("click[buy now]")
    yield


def test_original_parsers_read_every_page(shop):
    env = WebShopEnv(shop, observation_mode="html", show_attrs=True)
    rng = random.Random(0)
    kinds = set()
    for goal in range(6):
        for _ in _walk(env, rng, goal):
            html = env.observation
            page = env.page
            kinds.add(page.kind)
            visited = env._session.asins
            assert original_text(html, page.url, visited, simple=False) == env.state_text
            assert original_text(html, page.url, visited, simple=True) == P.to_text(page)
            assert original_available_actions(html) == env.available_actions()
            soup = BeautifulSoup(html, "html.parser")
            if page.kind != "done":
                h4 = soup.find(id="instruction-text").h4  # what original-style parsers read
                assert h4.get_text().endswith(env.goal["instruction_text"])
    assert kinds == {"search", "results", "item", "sub", "done"}


def test_controls_name_the_environment_action(shop):
    env = WebShopEnv(shop)
    env.reset(1)
    env.step(f"search[{env.goal['query']}]")
    soup = BeautifulSoup(P.to_html(env.page, action_url="/shop/x", step=7), "html.parser")
    for button in soup.find_all("button"):
        assert button["value"] == button.get_text().lower()
        assert button.find_parent("form")["action"] == "/shop/x"
        assert button.find_parent("form").find("input", type="hidden")["value"] == "7"
    links = soup.find_all("a", class_="product-link")
    assert links
    for a in links:
        query = parse_qs(urlparse(a["href"]).query)
        assert query == {"click": [a.get_text().lower()], "step": ["7"]}
    product = next(p for a in links if (p := env.shop.catalogue.by_asin[a.get_text()])["options"])
    env.step(f"click[{product['asin'].lower()}]")
    name, values = next(iter(product["options"].items()))
    env.step(f"click[{values[-1]}]")
    soup = BeautifulSoup(P.to_html(env.page, action_url="/shop/x", step=9), "html.parser")
    radios = soup.select(f'input[type="radio"][name="{name}"]')
    assert [r["value"] for r in radios] == values
    assert [r.has_attr("checked") for r in radios] == [v == values[-1] for v in values]
    assert parse_qs(urlparse(radios[0]["data-url"]).query) == {"click": [values[0]], "step": ["9"]}
    assert soup.find(id="product-image")["src"] == product["MainImage"]


def test_replay_rendering_is_inert_and_marks_the_next_action(shop):
    env = WebShopEnv(shop)
    env.reset(2)
    html = P.to_html(env.page, interactive=False, query="red shoes")
    soup = BeautifulSoup(html, "html.parser")
    box = soup.find(id="search_input")
    assert box.has_attr("disabled") and box["value"] == "red shoes" and "replay-next" in box["class"]
    env.step(f"search[{env.goal['query']}]")
    target = next(c for c, k in env.page.clickables.items() if k.kind == "link")
    soup = BeautifulSoup(P.to_html(env.page, interactive=False, highlight=target), "html.parser")
    assert all(b.has_attr("disabled") for b in soup.find_all("button"))
    marked = soup.select(".replay-next")
    assert [m.get_text().lower() for m in marked] == [target] and marked[0]["href"] == "#"


def test_text_is_escaped_not_interpreted(shop):
    env = WebShopEnv(shop, observation_mode="html")
    env.reset(0)
    page = P.search_page("0", "find <b>bold</b> & 'quoted' \"things\"")
    html = P.to_html(page)
    assert "<b>" not in html
    assert original_text(html, page.url, set(), simple=False) == P.to_text_rich(page, set())
