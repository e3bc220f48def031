"""A demonstrator that acts on what the page shows, as a human does: the default source of generated demos.

The scripted expert (gendgrl.envs.webshop.expert) knows the target product and pages with `next >` until it
appears, so its labels depend on what a policy cannot see. This demonstrator reads only the instruction and
the page: it searches the instruction, scores every *visible* result (title against the instruction, shown
price against the instruction's price limit), opens the best one when it matches well enough, else pages on
(`next >`, at most `max_pages` pages, then the best of the last page), selects on the item page the option
values the instruction names, and buys. Its noise knobs make it human-like:

    bad_query      P(an imperfect query: only the words before the first ',' of the instruction's rule query)
    misread        P(opening another visible result than the best-matching one: the runner-up)
    wrong_option   P(per option it selects) of another value of that option
    skip_option    P(per option it would select) of not selecting it
    browse         P(looking at Description / Features and back before buying)
    random_click   P(per step) of a random valid click that is not 'buy now' (wandering)
    threshold      the match score (0-100) a visible result needs to be opened rather than paged past
    max_pages      results pages it looks through before settling for the best of the page

`ReaderNoise.human()` is calibrated to the paper's human score (82.1 on the paper's shop) on the generated
5,000-product catalogue: docs/webshop_learning.md gives the measured score.

    reader = PageReader(ReaderNoise.human(), seed=0)
    result = run_episode(recording_env(shop), goal_index, reader.decide, record=True)
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass

from rapidfuzz import fuzz
from rapidfuzz.utils import default_process

from gendgrl.envs.webshop.demonstrator import Demonstrator
from gendgrl.envs.webshop.env import PRODUCT_WINDOW, WebShopEnv
from gendgrl.envs.webshop.queries import rule_query

_PRICE = re.compile(r"\$?\s*(\d+(?:,\d{3})*(?:\.\d+)?)")
_PRICE_LIMIT = re.compile(r"price lower than\s+\$?(\d+(?:\.\d+)?)")


@dataclass(frozen=True)
class ReaderNoise:
    bad_query: float = 0.0
    misread: float = 0.0
    wrong_option: float = 0.0
    skip_option: float = 0.0
    browse: float = 0.0
    random_click: float = 0.0
    threshold: float = 60.0
    max_pages: int = 3

    def __post_init__(self):
        for name, value in asdict(self).items():
            if name not in ("max_pages", "threshold") and not 0.0 <= value <= 1.0:
                raise ValueError(f"reader noise {name}={value} must be a probability in [0, 1]")
        if not 0.0 <= self.threshold <= 100.0:
            raise ValueError(f"reader noise threshold={self.threshold} must be a match score in [0, 100]")
        if self.max_pages < 1:
            raise ValueError(f"reader noise max_pages={self.max_pages} must be >= 1")

    @classmethod
    def human(cls) -> ReaderNoise:
        """Noise at which the reader's score on training goals is near the paper's human 82.1."""
        return cls(bad_query=0.05, misread=0.05, wrong_option=0.05, skip_option=0.05, browse=0.3,
                   random_click=0.02)  # fmt: skip


def shown_price(text: str) -> float | None:
    """The lowest price a result shows ('$12.99', '$133.99 to $205.99'); None when it shows none."""
    prices = [float(p.replace(",", "")) for p in _PRICE.findall(text or "")]
    return min(prices) if prices else None


def price_limit(instruction: str) -> float | None:
    """The instruction's 'price lower than X dollars', or None."""
    m = _PRICE_LIMIT.search(instruction.lower())
    return float(m.group(1)) if m else None


def wanted_text(instruction: str) -> str:
    """The instruction without its price clause: what a title is compared with."""
    return instruction.lower().split(", and price lower than")[0]


def match_score(title: str, price: float | None, instruction: str) -> float:
    """How well a visible result matches the instruction (0-100): the title's fuzzy match with what the
    instruction asks for, halved when the shown price is over the limit (a person skips those)."""
    score = fuzz.token_set_ratio(title, wanted_text(instruction), processor=default_process)
    limit = price_limit(instruction)
    if limit is not None and price is not None and price > limit:
        score *= 0.5
    return float(score)


def ranked_results(page_products: list[dict], instruction: str) -> list[tuple[float, dict]]:
    """The visible results, best match first (ties keep the page's order)."""
    scored = [(match_score(p["Title"], shown_price(p["Price"]), instruction), p) for p in page_products]
    return sorted(scored, key=lambda sp: -sp[0])


def _words(text: str) -> str:
    return " ".join(default_process(text).split())


def option_choice(values: list[str], instruction: str) -> str | None:
    """The value of one option that the instruction names as whole words ('vanilla/almond' names
    'vanilla | almond'; 'looking' does not name 'king'), the longest if several; None if it names none."""
    text = f" {_words(instruction)} "
    named = [v for v in values if _words(v) and f" {_words(v)} " in text]
    return max(named, key=len, default=None)


class PageReader(Demonstrator):
    """`decide(env) -> action`, a Decider for `rollout.run_episode`; reads only the instruction and page."""

    def __init__(self, noise: ReaderNoise | None = None, seed: int = 0):
        super().__init__(noise or ReaderNoise(), seed)

    def new_plan(self, env: WebShopEnv) -> dict:
        return {"pages": 0, "options": None, "browsed": False}

    def _search(self, env: WebShopEnv) -> str:
        self._plan["pages"] = 0
        query = rule_query(env.page.context["instruction_text"])
        if self.rng.random() < self.noise.bad_query:
            query = query.split(",")[0].split()[0] if query.split() else query
        return f"search[{query}]"

    def _results(self, env: WebShopEnv, valid: list[str]) -> str:
        self._plan["pages"] += 1
        context = env.page.context
        ranked = ranked_results(context["products"], context["instruction_text"])
        if not ranked:  # no result at all: search again (a random click, say, paged past the last one)
            return "click[< prev]" if "click[< prev]" in valid else "click[back to search]"
        good_enough = ranked[0][0] >= self.noise.threshold
        shown_all = context["page"] * PRODUCT_WINDOW >= context["total"]  # `next >` shows an empty page
        last_page = self._plan["pages"] >= self.noise.max_pages or shown_all or "click[next >]" not in valid
        if not good_enough and not last_page:
            return "click[next >]"
        choice = ranked[0][1]
        if len(ranked) > 1 and self.rng.random() < self.noise.misread:
            choice = ranked[1][1]
        return self._product_click(env, choice, valid)

    def _product_click(self, env: WebShopEnv, product: dict, valid: list[str]) -> str:
        by_title = f"click[item - {product['Title'].lower()}]"
        if by_title in valid:
            return by_title
        return f"click[{product['asin'].lower()}]"  # the env accepts the asin form on every page

    def _item(self, env: WebShopEnv, valid: list[str]) -> str:
        plan = self._plan
        if plan["options"] is None:
            plan["options"] = self._option_clicks(env)
        while plan["options"]:
            click = plan["options"].pop(0)
            if click in valid:
                return click
        if not plan["browsed"] and self.rng.random() < self.noise.browse:
            plan["browsed"] = True
            subs = [a for a in ("click[description]", "click[features]") if a in valid]
            if subs:
                return self.rng.choice(subs)
        return "click[buy now]"

    def _option_clicks(self, env: WebShopEnv) -> list[str]:
        """One click per option the instruction names (noise: another value, or none)."""
        context = env.page.context
        clicks = []
        for values in context["product"]["options"].values():
            value = option_choice(values, context["instruction_text"])
            if value is None or self.rng.random() < self.noise.skip_option:
                continue
            if self.rng.random() < self.noise.wrong_option and len(values) > 1:
                value = self.rng.choice([v for v in values if v != value])
            clicks.append(f"click[{value}]")
        return clicks


# ----- how predictable a dataset's labels are from the page ----------------------------------------------
def _instruction_of(state: str) -> str:
    """The instruction a text_rich page shows (the line after 'Instruction:')."""
    lines = state.split("\n")
    for i, line in enumerate(lines[:-1]):
        if line.strip().lower().startswith("instruction:"):
            rest = line.split(":", 1)[1].strip()
            return rest or lines[i + 1].strip()
    return ""


def page_matcher_choice(state: str, offered: list[str]) -> str | None:
    """A simple page-only matcher: the visible product whose title best matches the instruction (no
    price, no threshold, never `next >`); None when the page offers no product."""
    wanted = wanted_text(_instruction_of(state))
    products = [a for a in offered if a.startswith("click[item - ")]
    scores = [fuzz.token_set_ratio(a[len("click[item - ") : -1], wanted, processor=default_process)
              for a in products]  # fmt: skip
    return products[max(range(len(products)), key=scores.__getitem__)] if products else None


def label_statistics(episodes) -> dict:
    """What a page-only policy can learn from these demonstrations: on results pages, the share of
    `next >` labels and how often the label is the page-only matcher's product; on option steps, how often
    the instruction names the selected value. Episodes: gendgrl.data.webshop_episodes.WebShopEpisode."""
    from gendgrl.data.webshop_episodes import step_kind

    results = nexts = products = agree = agree_products = options = named = 0
    for e in episodes:
        for i in e.choice_steps():
            offered, label = e.available_actions[i], e.available_actions[i][e.action_idxs[i]]
            kind = step_kind(label)
            if kind == "option":
                options += 1
                value = label[len("click[") : -1]
                named += option_choice([value], _instruction_of(e.states[i])) is not None
            if "click[next >]" not in offered or "click[buy now]" in offered:
                continue  # not a results page
            results += 1
            nexts += kind == "next"
            products += kind == "product"
            hit = page_matcher_choice(e.states[i], offered) == label
            agree += hit
            agree_products += hit and kind == "product"

    def share(n: int, d: int) -> float | None:
        return round(n / d, 4) if d else None

    return {
        "results_page_steps": results,
        "next_share": share(nexts, results),
        "product_share": share(products, results),
        "page_matcher_agreement": share(agree, results),
        "page_matcher_agreement_on_products": share(agree_products, products),
        "option_steps": options,
        "option_named_share": share(named, options),
    }
