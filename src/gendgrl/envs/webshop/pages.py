"""Pages as the original renders them, and their observation strings.

The original renders Jinja templates to HTML and reads observations back with BeautifulSoup. Here each page is
built as the sequence of visible text nodes that parse yields, each tagged with what the original's
`convert_html_to_text` looks at (a button, an option label, a product link, or plain text), so that:

* ``text_rich`` = per node ``[button] t [button_]`` / ``  [button] t [button_]`` (option) /
  ``\\n[button] ASIN [button_]`` (product), ``[clicked button] ...`` when selected or visited, plain text as
  is, each followed by a newline; every selected option also prepends ``You have clicked t.\\n``;
* ``text`` = the stripped node texts joined by ``' [SEP] '``;
* ``html`` = the page rendered from templates/ with the original templates' structure: the search form
  (``#form-buscar``, ``#search_input``), ``#instruction-text`` divs holding the ``<h4>``, ``.product-link``
  anchors, option radios with ``data-url``, ``.btn`` buttons in forms, the done page's ``#reward``. Its
  visible text nodes are exactly these nodes (tests/webshop/test_pages.py parses it back); no CSS from a CDN.

Every control of the html mode names the environment action it stands for: a button submits
``click=<its lower-cased text>``, a product link or an option radio goes to ``?click=<asin or value>``, the
search form submits ``search_query``; the web app (gendgrl.webapp) turns these into ``click[...]`` and
``search[...]``.

Node texts follow BeautifulSoup's rule for whitespace-only strings: they collapse to '\\n' (dropped) if they
contain a newline, else to ' ' (kept), outside <pre>.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cache
from urllib.parse import urlencode

import jinja2
import markupsafe

BASE_URL = "http://127.0.0.1:3000"
BUTTON, LABEL, LINK, TEXT, PRE = "button", "label", "link", "text", "pre"
SUB_PAGES = ("Description", "Features", "Reviews", "Attributes")
_SUB_PAGE_DIV = {"Description": "description", "Features": "bulletpoints", "Reviews": "reviews",
                 "Attributes": "attributes"}  # fmt: skip  # the original's name= of each button's column
_ASCII_SPACES = " \n\t\x0c\r"


@dataclass(frozen=True)
class Node:
    kind: str  # BUTTON, LABEL (option value), LINK (product asin), TEXT, PRE (text inside <pre>)
    text: str
    option: str | None = None  # the option name of a LABEL


@dataclass(frozen=True)
class Clickable:
    kind: str  # "button", "link" or "radio"
    option: str | None = None  # the option name of a radio


@dataclass
class Page:
    kind: str  # "search", "results", "item", "sub", "done"
    url: str
    nodes: list[Node]
    clickables: dict[str, Clickable]  # lower-cased text -> what it is (the original's text_to_clickable)
    has_search_bar: bool = False
    template: str = ""  # templates/<kind>_page.html
    context: dict = field(default_factory=dict)  # what the template shows (the same values as the nodes)


def _node(kind: str, text, option: str | None = None) -> Node | None:
    text = "" if text is None else str(text)
    if text == "":
        return None
    if kind != PRE and text.strip(_ASCII_SPACES) == "":
        text = "\n" if "\n" in text else " "
    return Node(kind, text, option)


def _shown(value) -> str:
    """A value as a node shows it (None shows nothing), for the templates."""
    return "" if value is None else str(value)


class _Builder:
    """Collects nodes and the clickables in the original's order."""

    def __init__(self):
        self.nodes: list[Node] = []
        self.buttons: dict[str, Clickable] = {}
        self.radios: dict[str, Clickable] = {}

    def add(self, kind: str, text, option: str | None = None):
        node = _node(kind, text, option)
        if node is not None:
            self.nodes.append(node)
        if kind == BUTTON:
            self.buttons[str(text).lower()] = Clickable("button")
        elif kind == LINK:
            self.buttons[str(text).lower()] = Clickable("link")
        elif kind == LABEL:
            self.radios[str(text)] = Clickable("radio", option)

    def instruction(self, text: str, label: str = "Instruction:"):
        self.add(TEXT, label)
        self.add(TEXT, text)

    def page(self, kind: str, url: str, context: dict, has_search_bar: bool = False) -> Page:
        clickables = {**self.buttons, **self.radios}  # radio values come last, as in the original
        template = f"{'sub' if kind == 'sub' else kind}_page.html"
        return Page(kind, url, self.nodes, clickables, has_search_bar, template, context)


def options_json(options: dict) -> str:
    return json.dumps(options)


def search_page(session_id: str, instruction_text: str) -> Page:
    b = _Builder()
    b.add(TEXT, "WebShop")
    b.instruction(instruction_text, "Instruction: ")
    b.add(BUTTON, "Search")
    context = {"instruction_text": _shown(instruction_text)}
    return b.page("search", f"{BASE_URL}/{session_id}", context, has_search_bar=True)


def results_page(session_id, instruction_text, keywords, page, products, total) -> Page:
    b = _Builder()
    b.instruction(instruction_text)
    b.add(BUTTON, "Back to Search")
    b.add(TEXT, f"Page {page} (Total results: {total})")
    if page > 1:
        b.add(BUTTON, "< Prev")
    b.add(BUTTON, "Next >")  # always shown, even past the last page
    for p in products:
        b.add(LINK, p["asin"])
        b.add(TEXT, p["Title"])
        b.add(TEXT, p["Price"])
    url = f"{BASE_URL}/search_results/{session_id}/{'+'.join(keywords)}/{page}"
    shown = [{"asin": p["asin"], "Title": _shown(p["Title"]), "Price": _shown(p["Price"]), "product": p}
             for p in products]  # fmt: skip
    context = {"instruction_text": _shown(instruction_text), "page": page, "total": total, "products": shown}
    return b.page("results", url, context)


def item_page(session_id, instruction_text, keywords, page, product, options, show_attrs) -> Page:
    b = _Builder()
    b.instruction(instruction_text)
    b.add(BUTTON, "Back to Search")
    b.add(BUTTON, "< Prev")
    for option_name, values in product["options"].items():
        b.add(TEXT, option_name)
        for value in values:
            b.add(LABEL, value, option=option_name)
    b.add(TEXT, product["Title"])
    b.add(TEXT, f"Price: {product['Price']}")
    b.add(TEXT, f"Rating: {product['Rating']}")
    subs = SUB_PAGES if show_attrs else SUB_PAGES[:3]
    for sub in subs:
        b.add(BUTTON, sub)
    b.add(BUTTON, "Buy Now")
    keywords_url = "+".join(keywords)
    url = f"{BASE_URL}/item_page/{session_id}/{product['asin']}/{keywords_url}/{page}/{options_json(options)}"
    context = {
        "instruction_text": _shown(instruction_text),
        "product": product,
        "options": dict(options),
        "sub_pages": [(sub, _SUB_PAGE_DIV[sub]) for sub in subs],
    }
    return b.page("item", url, context)


def sub_page(session_id, instruction_text, keywords, page, product, options, sub: str) -> Page:
    b = _Builder()
    b.instruction(instruction_text)
    b.add(BUTTON, "Back to Search")
    b.add(BUTTON, "< Prev")
    context = {"instruction_text": _shown(instruction_text), "product": product, "sub": sub}
    if sub == "Description":
        b.add(TEXT, product["Description"])
    elif sub == "Features":
        for bullet in product["BulletPoints"]:
            b.add(TEXT, f" {bullet}")
    elif sub == "Reviews":
        reviews = []
        for review in product.get("Reviews") or []:  # always empty with WebShop's data
            title, score, body = review.get("title", ""), review.get("score", ""), review.get("body", "")
            b.add(TEXT, f'"{title}"')
            b.add(TEXT, score)
            b.add(TEXT, body)
            stars = int(score) if isinstance(score, int | float) else 0
            reviews.append({"title": _shown(title), "score": _shown(score), "body": _shown(body),
                            "stars": max(0, min(5, stars))})  # fmt: skip
        context["reviews"] = reviews
    elif sub == "Attributes":
        for attribute in product["Attributes"]:
            b.add(TEXT, f" {attribute}")
        facts = [(key, product.get(key)) for key in ("category", "query", "product_category")]
        for _, value in facts:
            b.add(TEXT, value)
        context["facts"] = [(key, _shown(value)) for key, value in facts]
    # The original puts the options dict's repr in this URL.
    url = (
        f"{BASE_URL}/item_sub_page/{session_id}/{product['asin']}/{'+'.join(keywords)}/{page}/{sub}/{options}"
    )
    return b.page("sub", url, context)


def _tojson(obj) -> str:
    """Flask's `tojson` filter: sorted keys, ASCII, and <, >, &, ' escaped."""
    text = json.dumps(obj, sort_keys=True)
    return (
        text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026").replace("'", "\\u0027")
    )


def done_page(session_id, asin, options, reward) -> Page:
    """The original passes only asin, options and reward; every other field renders as 'None' or nothing."""
    b = _Builder()
    b.add(TEXT, "Thank you for shopping with us!")
    b.add(TEXT, "Your code: ")
    b.add(PRE, "None")  # mturk_code
    b.add(TEXT, " (Paste it in your MTurk interface.)")
    b.add(TEXT, "Purchased")
    purchased = [("asin", asin), ("options", _tojson(options)), ("attrs", "None"), ("category", "None"),
                 ("query", "None"), ("product category", "None")]  # fmt: skip
    for label, value in purchased:
        b.add(TEXT, label)
        b.add(PRE, value)
    b.add(TEXT, "Target")
    target = (
        "asin",
        "options",
        "attrs",
        "price upper",
        "instuction text",
        "category",
        "product category",
        "query",
    )
    for label in target:
        b.add(TEXT, label)  # the goal is not passed to the template: its fields are empty
    b.add(TEXT, "Goal ")
    b.add(PRE, "None")
    b.add(TEXT, "Reward")
    b.add(TEXT, "Your score (min 0.0, max 1.0)")
    b.add(PRE, reward)
    b.add(TEXT, "Reward Details ")
    b.add(PRE, "None")
    context = {"asin": _shown(asin), "options_json": _tojson(options), "reward": _shown(reward)}
    return b.page("done", f"{BASE_URL}/done/{session_id}/{asin}/{options}", context)


# ---------------------------------------------------------------------------------------------------------
# Observations.


def to_text_rich(page: Page, visited_asins: set[str]) -> str:
    observation = ""
    for node in page.nodes:
        t = node.text
        if t == "\n":
            continue
        if node.kind == BUTTON:
            processed = f"[button] {t} [button_]"
        elif node.kind == LABEL:
            if f'"{t}"' in page.url:  # the original's test: the quoted value occurs in the URL
                processed = f"  [clicked button] {t} [clicked button_]"
                observation = f"You have clicked {t}.\n" + observation
            else:
                processed = f"  [button] {t} [button_]"
        elif node.kind == LINK:
            state = "clicked button" if t in visited_asins else "button"
            processed = f"\n[{state}] {t} [{state}_]"
        else:
            processed = t
        observation += processed + "\n"
    return observation


def to_text(page: Page) -> str:
    return " [SEP] ".join(node.text.strip() for node in page.nodes if node.text != "\n")


@cache
def _templates() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.PackageLoader("gendgrl.envs.webshop", "templates"),
        autoescape=True,
        undefined=jinja2.StrictUndefined,  # a missing value is a bug here, not an empty string
    )
    env.filters["query"] = lambda params: urlencode({k: v for k, v in params.items() if v is not None})
    return env


def _main_image(product: dict) -> str:
    return product.get("MainImage") or ""


def to_html(
    page: Page,
    *,
    action_url: str = "",
    step: int | None = None,
    interactive: bool = True,
    highlight: str | None = None,
    query: str | None = None,
    banner: str | markupsafe.Markup = "",
    static_url: str = "/static/",
    image_url: Callable[[dict], str] = _main_image,
) -> str:
    """The page as HTML with the original templates' structure.

    Defaults give the environment's observation: forms post to the current URL (``action_url=""``). The web
    app passes its own `action_url`, the `step` number it expects back (a stale or replayed form is
    refused), `banner` (its own HTML above the page), and `image_url`; a replay renders
    ``interactive=False`` with the next action's control marked (`highlight`: a clickable's text; `query`:
    the search typed in).
    """
    context = {
        **page.context,
        "kind": page.kind,
        "action_url": action_url,
        "step": step,
        "interactive": interactive,
        "highlight": None if highlight is None else highlight.lower(),
        "query": query,
        "banner": markupsafe.Markup(banner) if banner else "",
        "static_url": static_url,
        "image": lambda item: image_url(item.get("product", item)),
    }
    return _templates().get_template(page.template).render(context)
