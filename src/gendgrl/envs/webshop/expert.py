"""A scripted WebShop expert that knows the goal (its product, options and title), with noise knobs.

It stands in for the human demonstrations (not obtainable here). Without noise it searches, pages through the
results until the goal's product shows up (re-searching by the product's title if it never does), opens it,
selects the goal's options (the value most similar to each, by the reward's own fuzzy matcher) and buys, so
it succeeds on every goal whose product the search can reach. The knobs make it human-like:

    bad_query      P(an imperfect query: the product noun dropped, attributes kept; if the product is not in
                   the first `max_pages` pages it buys the closest title there instead of searching again)
    distractor     P(buying the most similar *other* product on the page instead)
    wrong_option   P(per goal option) of selecting another value of that option
    skip_option    P(per goal option) of not selecting it at all
    browse         P(looking at Description / Features and back before buying)
    random_click   P(per step) of a random valid click that is not 'buy now' (wandering)
    max_pages      results pages it looks through before re-searching

`ExpertNoise.human()` is calibrated on the generated 5,000-product catalogue to the paper's human data
(mean return 7.54 on the x10 scale): on the first 1,000 training goals it scores 75.3, success 42.2%
(generator version 2, spaCy tagger; benchmarks/bench_webshop_learning.py measures it).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from gendgrl.envs.webshop.demonstrator import Demonstrator
from gendgrl.envs.webshop.env import WebShopEnv
from gendgrl.envs.webshop.queries import rule_query
from gendgrl.envs.webshop.reward import token_set_ratio


@dataclass(frozen=True)
class ExpertNoise:
    bad_query: float = 0.0
    distractor: float = 0.0
    wrong_option: float = 0.0
    skip_option: float = 0.0
    browse: float = 0.0
    random_click: float = 0.0
    max_pages: int = 5

    def __post_init__(self):
        for name, value in asdict(self).items():
            if name != "max_pages" and not 0.0 <= value <= 1.0:
                raise ValueError(f"expert noise {name}={value} must be a probability in [0, 1]")
        if self.max_pages < 1:
            raise ValueError(f"expert noise max_pages={self.max_pages} must be >= 1")

    @classmethod
    def human(cls) -> ExpertNoise:
        """Noise calibrated to the paper's human train split (mean return 7.54: a score of about 75)."""
        return cls(bad_query=0.3, distractor=0.32, wrong_option=0.25, skip_option=0.12, browse=0.3,
                   random_click=0.05)  # fmt: skip


class ScriptedExpert(Demonstrator):
    """`decide(env) -> action`, a Decider for `rollout.run_episode`; one instance per episode stream."""

    def __init__(self, noise: ExpertNoise | None = None, seed: int = 0):
        super().__init__(noise or ExpertNoise(), seed)

    def new_plan(self, env: WebShopEnv) -> dict:
        return {"goal": env.goal_index, "searches": 0, "pages": 0, "chosen": None, "browsed": False,
                "options_done": False, "back": [], "bad_query": False}  # fmt: skip

    def _search(self, env: WebShopEnv) -> str:
        goal, plan = env.goal, self._plan
        plan["searches"] += 1
        plan["pages"] = 0
        if plan["searches"] > 1:  # the first query did not reach the product: search its title
            return f"search[{goal['name'].lower()}]"
        query = rule_query(goal["instruction_text"])
        if self.rng.random() < self.noise.bad_query:
            nouns = set(goal["query"].split())
            kept = [w for w in query.split() if w not in nouns]
            query = " ".join(kept) or query
            plan["bad_query"] = True  # a person who mistyped settles for the closest result
        return f"search[{query}]"

    def _results(self, env: WebShopEnv, valid: list[str]) -> str:
        goal, plan = env.goal, self._plan
        plan["pages"] += 1
        items = {
            a: env.shop.catalogue.by_asin[self._asin(env, a)] for a in valid if a.startswith("click[item - ")
        }
        target = next((a for a, p in items.items() if p["asin"] == goal["asin"]), None)
        if target is not None and self.rng.random() < self.noise.distractor:
            others = [a for a in items if a != target]
            if others:
                return max(others, key=lambda a: token_set_ratio(items[a]["Title"], goal["name"]))
        if target is not None:
            return target
        if plan["pages"] < self.noise.max_pages and "click[next >]" in valid and items:
            return "click[next >]"
        if plan["searches"] < 2 and not plan["bad_query"]:
            return "click[back to search]"
        if items:  # the title search did not find it either: the closest title
            return max(items, key=lambda a: token_set_ratio(items[a]["Title"], goal["name"]))
        return "click[back to search]" if plan["searches"] < 3 else valid[0]

    def _asin(self, env: WebShopEnv, action: str) -> str:
        name = action[len("click[item - ") : -1]
        return env.shop.catalogue.by_lower_asin[env._name_to_asin[name]]

    def _item(self, env: WebShopEnv, valid: list[str]) -> str:
        plan = self._plan
        if not plan["options_done"]:
            plan["options_done"] = True
            plan["back"] = self._option_clicks(env)
        while plan["back"]:
            click = plan["back"].pop(0)
            if click in valid:
                return click
        if not plan["browsed"] and self.rng.random() < self.noise.browse:
            plan["browsed"] = True
            sub = self.rng.choice(
                [a for a in ("click[description]", "click[features]") if a in valid] or [None]
            )
            if sub:
                return sub
        return "click[buy now]"

    def _option_clicks(self, env: WebShopEnv) -> list[str]:
        """One click per goal option: the product's most similar value (noise: another value, or none)."""
        product = env.shop.catalogue.by_asin[env._session.asin]
        values = [(name, v) for name, vs in product["options"].items() for v in vs]
        clicks = []
        for wanted in env.goal["goal_options"]:
            if not values or self.rng.random() < self.noise.skip_option:
                continue
            # the value itself, else the most similar; ties ('white' and 'gold | white' both score 100
            # against 'gold | white') go to the value closest in length
            name, best = max(values, key=lambda nv: (nv[1] == wanted, token_set_ratio(nv[1], wanted),
                                                     -abs(len(nv[1]) - len(wanted))))  # fmt: skip
            if self.rng.random() < self.noise.wrong_option:
                others = [v for n, v in values if n == name and v != best]
                best = self.rng.choice(others) if others else best
            clicks.append(f"click[{best}]")
        return clicks


def recording_env(shop, split=None, seed: int = 0) -> WebShopEnv:
    """The baseline's view (x10 rewards, 100 steps, item-name clicks) without the >20-action reduction: the
    full action lists are recorded and reduced when a DataModule loads them (the original's get_data)."""
    return WebShopEnv.baseline(shop, split=split, reduce_actions=False, seed=seed)
