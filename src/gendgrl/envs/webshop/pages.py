"""Pages as the original renders them, and their three observation strings.

The original renders Jinja templates to HTML and reads observations back with BeautifulSoup. Here each page is
built as the sequence of visible text nodes that parse yields, each tagged with what the original's
`convert_html_to_text` looks at (a button, an option label, a product link, or plain text), so that:

* ``text_rich`` = per node ``[button] t [button_]`` / ``  [button] t [button_]`` (option) /
  ``\\n[button] ASIN [button_]`` (product), ``[clicked button] ...`` when selected or visited, plain text as
  is, each followed by a newline; every selected option also prepends ``You have clicked t.\\n``;
* ``text`` = the stripped node texts joined by ``' [SEP] '``;
* ``html`` = a page with the same elements (ids, classes, buttons, radio inputs) whose visible text nodes are
  these nodes; it is not byte-identical to the original's templates (no CSS links or scripts).

Node texts follow BeautifulSoup's rule for whitespace-only strings: they collapse to '\\n' (dropped) if they
contain a newline, else to ' ' (kept), outside <pre>.
"""

from __future__ import annotations

import html as _html
import json
from dataclasses import dataclass, field

BASE_URL = "http://127.0.0.1:3000"
BUTTON, LABEL, LINK, TEXT, PRE = "button", "label", "link", "text", "pre"
SUB_PAGES = ("Description", "Features", "Reviews", "Attributes")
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
    html_body: list[str] = field(default_factory=list)


def _node(kind: str, text, option: str | None = None) -> Node | None:
    text = "" if text is None else str(text)
    if text == "":
        return None
    if kind != PRE and text.strip(_ASCII_SPACES) == "":
        text = "\n" if "\n" in text else " "
    return Node(kind, text, option)


class _Builder:
    """Collects nodes, the HTML that shows them, and the clickables in the original's order."""

    def __init__(self):
        self.nodes: list[Node] = []
        self.html: list[str] = []
        self.buttons: dict[str, Clickable] = {}
        self.radios: dict[str, Clickable] = {}

    def add(self, kind: str, text, tag: str = "p", option: str | None = None, attrs: str = ""):
        node = _node(kind, text, option)
        if node is not None:
            self.nodes.append(node)
        escaped = _html.escape("" if text is None else str(text), quote=False)
        if kind == BUTTON:
            self.html.append(f'<button type="submit" class="btn btn-primary">{escaped}</button>')
            self.buttons[str(text).lower()] = Clickable("button")
        elif kind == LINK:
            self.html.append(f'<h4 class="product-asin"><a class="product-link">{escaped}</a></h4>')
            self.buttons[str(text).lower()] = Clickable("link")
        elif kind == LABEL:
            value = _html.escape(str(text), quote=True)
            self.html.append(f'<input type="radio" name="{_html.escape(option)}" value="{value}">'
                             f"<label>{escaped}</label>")  # fmt: skip
            self.radios[str(text)] = Clickable("radio", option)
        elif kind == PRE:
            self.html.append(f"<{tag}{attrs}><pre>{escaped}</pre></{tag}>")
        else:
            self.html.append(f"<{tag}{attrs}>{escaped}</{tag}>")

    def instruction(self, text: str, label: str = "Instruction:"):
        self.add(TEXT, label, "h4")
        self.add(TEXT, text, "h4", attrs=' id="instruction-text"')

    def page(self, kind: str, url: str, has_search_bar: bool = False) -> Page:
        clickables = {**self.buttons, **self.radios}  # radio values come last, as in the original
        return Page(kind, url, self.nodes, clickables, has_search_bar, self.html)


def options_json(options: dict) -> str:
    return json.dumps(options)


def search_page(session_id: str, instruction_text: str) -> Page:
    b = _Builder()
    b.add(TEXT, "WebShop", "h2")
    b.instruction(instruction_text, "Instruction: ")
    b.html.append('<input id="search_input" type="text" name="search_query" placeholder="Search...">')
    b.add(BUTTON, "Search")
    return b.page("search", f"{BASE_URL}/{session_id}", has_search_bar=True)


def results_page(session_id, instruction_text, keywords, page, products, total) -> Page:
    b = _Builder()
    b.instruction(instruction_text)
    b.add(BUTTON, "Back to Search")
    b.add(TEXT, f"Page {page} (Total results: {total})", "h3")
    if page > 1:
        b.add(BUTTON, "< Prev")
    b.add(BUTTON, "Next >")  # always shown, even past the last page
    for p in products:
        b.add(LINK, p["asin"])
        b.add(TEXT, p["Title"], "h4")
        b.add(TEXT, p["Price"], "h5")
    url = f"{BASE_URL}/search_results/{session_id}/{'+'.join(keywords)}/{page}"
    return b.page("results", url)


def item_page(session_id, instruction_text, keywords, page, product, options, show_attrs) -> Page:
    b = _Builder()
    b.instruction(instruction_text)
    b.add(BUTTON, "Back to Search")
    b.add(BUTTON, "< Prev")
    for option_name, values in product["options"].items():
        b.add(TEXT, option_name, "h4")
        for value in values:
            b.add(LABEL, value, option=option_name)
    b.add(TEXT, product["Title"], "h2")
    b.add(TEXT, f"Price: {product['Price']}", "h4")
    b.add(TEXT, f"Rating: {product['Rating']}", "h4")
    for sub in SUB_PAGES if show_attrs else SUB_PAGES[:3]:
        b.add(BUTTON, sub)
    b.add(BUTTON, "Buy Now")
    keywords_url = "+".join(keywords)
    url = f"{BASE_URL}/item_page/{session_id}/{product['asin']}/{keywords_url}/{page}/{options_json(options)}"
    return b.page("item", url)


def sub_page(session_id, instruction_text, keywords, page, product, options, sub: str) -> Page:
    b = _Builder()
    b.instruction(instruction_text)
    b.add(BUTTON, "Back to Search")
    b.add(BUTTON, "< Prev")
    if sub == "Description":
        b.add(TEXT, product["Description"])
    elif sub == "Features":
        for bullet in product["BulletPoints"]:
            b.add(TEXT, f" {bullet}", "li")
    elif sub == "Reviews":
        for review in product.get("Reviews") or []:  # always empty with WebShop's data
            b.add(TEXT, f'"{review.get("title", "")}"', "h4")
            b.add(TEXT, review.get("score", ""), "span")
            b.add(TEXT, review.get("body", ""))
    elif sub == "Attributes":
        for attribute in product["Attributes"]:
            b.add(TEXT, f" {attribute}", "li")
        for key in ("category", "query", "product_category"):
            b.add(TEXT, product.get(key), "h5")
    # The original puts the options dict's repr in this URL.
    url = (
        f"{BASE_URL}/item_sub_page/{session_id}/{product['asin']}/{'+'.join(keywords)}/{page}/{sub}/{options}"
    )
    return b.page("sub", url)


def _tojson(obj) -> str:
    """Flask's `tojson` filter: sorted keys, ASCII, and <, >, &, ' escaped."""
    text = json.dumps(obj, sort_keys=True)
    return (
        text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026").replace("'", "\\u0027")
    )


def done_page(session_id, asin, options, reward) -> Page:
    """The original passes only asin, options and reward; every other field renders as 'None' or nothing."""
    b = _Builder()
    b.add(TEXT, "Thank you for shopping with us!", "h1")
    b.add(TEXT, "Your code: ", "h3")
    b.add(PRE, "None")  # mturk_code
    b.add(TEXT, " (Paste it in your MTurk interface.)")
    b.add(TEXT, "Purchased", "h2")
    purchased = [("asin", asin), ("options", _tojson(options)), ("attrs", "None"), ("category", "None"),
                 ("query", "None"), ("product category", "None")]  # fmt: skip
    for label, value in purchased:
        b.add(TEXT, label, "h4")
        b.add(PRE, value)
    b.add(TEXT, "Target", "h2")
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
        b.add(TEXT, label, "h4")  # the goal is not passed to the template: its fields are empty
    b.add(TEXT, "Goal ", "h4")
    b.add(PRE, "None")
    b.add(TEXT, "Reward", "h2")
    b.add(TEXT, "Your score (min 0.0, max 1.0)", "h3")
    b.add(PRE, reward)
    b.add(TEXT, "Reward Details ", "h4")
    b.add(PRE, "None")
    return b.page("done", f"{BASE_URL}/done/{session_id}/{asin}/{options}")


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


def to_html(page: Page) -> str:
    body = "\n".join(page.html_body)
    head = '<head>\n<link rel="icon" href="data:,">\n</head>'
    return f"<!DOCTYPE html>\n<html>\n{head}\n<body>\n{body}\n</body>\n</html>"
