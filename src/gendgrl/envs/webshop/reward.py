"""WebShop's reward, term by term as in the original `engine/goal.py`.

    reward = (n_att + n_opt + r_price) / (|attributes| + |goal_options| + 1) * r_type

Products and goals are plain dicts with the original's field names: a product has ``query``,
``product_category``, ``name``, ``Attributes``, ``Title``, ``BulletPoints``, ``Description``; a goal has
``query``, ``product_category``, ``name``, ``attributes``, ``goal_options`` (a list, or a dict for synthetic
goals) and ``price_upper``.
"""

from __future__ import annotations

from rapidfuzz import fuzz
from rapidfuzz.utils import default_process

from gendgrl.envs.webshop.normalize import normalize_color
from gendgrl.envs.webshop.tagger import DEFAULT_TAGGER, Tagger, get_tagger

FUZZ_THRESHOLD = 85  # a fuzzy match needs token_set_ratio > 85
_LATIN1 = {i: None for i in range(128, 256)}  # thefuzz's force_ascii drops exactly these code points


def token_set_ratio(s1, s2) -> int:
    """thefuzz 0.22's `fuzz.token_set_ratio` (the original's scorer), computed with rapidfuzz.

    thefuzz stringifies its inputs (synthetic goals pass tuples), drops code points 128-255, lower-cases and
    turns non-alphanumerics into spaces (rapidfuzz's default_process), then *rounds* the score: the
    threshold applies to the rounded integer.
    """
    if s1 is None or s2 is None:
        return 0
    a = default_process(str(s1).translate(_LATIN1))
    b = default_process(str(s2).translate(_LATIN1))
    return int(round(fuzz.token_set_ratio(a, b)))


def get_type_reward(purchased_product: dict, goal: dict, tagger: str | Tagger | None = None) -> dict:
    """Whether the purchased product is the same kind of thing: query, category and noun overlap of names."""
    tagger = get_tagger(tagger or DEFAULT_TAGGER)
    query_match = purchased_product["query"] == goal["query"]

    purchased_category = [x.strip() for x in purchased_product["product_category"].split("›")]
    goal_category = [x.strip() for x in goal["product_category"].split("›")]
    category_match = len(set(purchased_category) & set(goal_category)) >= 2

    purchased_nouns = tagger.nouns(purchased_product["name"])
    desired_nouns = tagger.nouns(goal["name"])
    if len(desired_nouns) == 0:
        title_score = 0.2
    else:  # a list: duplicates count in the denominator
        title_score = len(set(purchased_nouns) & set(desired_nouns)) / len(desired_nouns)

    r_type = 1.0
    if not (query_match or category_match or title_score > 0.2):
        r_type = 0.5
    if title_score < 0.1:
        r_type = 0.1
    if title_score == 0.0:
        r_type = 0.0
    return dict(
        r_type=r_type,
        query_match=query_match,
        category_match=category_match,
        title_score=title_score,
        tagger=tagger.name,
    )


def get_attribute_reward(purchased_product: dict, goal: dict) -> tuple[float, int]:
    """Goal attributes among the product's attributes (fuzzy), else in its title/features/description."""
    goal_attrs = goal["attributes"]
    num_attr_matches = 0
    for g_attr in goal_attrs:
        if any(
            token_set_ratio(p_attr, g_attr) > FUZZ_THRESHOLD for p_attr in purchased_product["Attributes"]
        ):
            num_attr_matches += 1
        elif (
            g_attr in purchased_product["Title"].lower()
            # a str BulletPoints is joined character by character, as in the original
            or g_attr in " ".join(purchased_product["BulletPoints"]).lower()
            or g_attr in purchased_product["Description"].lower()
        ):
            num_attr_matches += 1
    return num_attr_matches / len(goal_attrs), num_attr_matches


def get_option_reward(purchased_options, goal_options) -> tuple[float | None, int]:
    """Goal options matched (fuzzy, after colour normalization) by a selected option; None if none asked."""
    purchased_options = [normalize_color(o) for o in purchased_options]
    goal_options = [normalize_color(o) for o in goal_options]
    num_option_matches = 0
    for g_option in goal_options:
        if any(token_set_ratio(p_option, g_option) > FUZZ_THRESHOLD for p_option in purchased_options):
            num_option_matches += 1
    r_option = num_option_matches / len(goal_options) if len(goal_options) > 0 else None
    return r_option, num_option_matches


def get_reward(
    product: dict,
    goal: dict,
    price: float,
    options: dict,
    verbose: bool = False,
    tagger: str | Tagger | None = None,
):
    """The original's `get_reward`: a float in [0, 1], or (reward, info) with `verbose=True`.

    `options` is the session's {option name: selected value}; `price` the product's (sampled) price.
    """
    r_type = get_type_reward(product, goal, tagger)
    r_price = (price <= goal["price_upper"]) if goal["price_upper"] > 0 else None
    r_att, num_attr_matches = get_attribute_reward(product, goal)
    goal_options = goal["goal_options"]
    r_option, num_option_matches = get_option_reward(
        list(options.values()), goal_options.items() if isinstance(goal_options, dict) else goal_options
    )

    denominator = len(goal["attributes"]) + len(goal_options) + 1
    total_reward = (num_attr_matches + num_option_matches + (r_price or 0)) / denominator
    total_reward *= r_type["r_type"]
    if not verbose:
        return total_reward
    info = {
        "r_type": r_type["r_type"],
        "r_att": r_att,
        "w_att": len(goal["attributes"]) / denominator,
        "query_match": r_type["query_match"],
        "category_match": r_type["category_match"],
        "title_score": r_type["title_score"],
        "tagger": r_type["tagger"],
    }
    if r_option is not None:
        info["r_option"] = r_option
        info["w_option"] = len(goal_options) / denominator
    if r_price is not None:
        info["r_price"] = r_price
        info["w_price"] = 1 / denominator
    return total_reward, info
