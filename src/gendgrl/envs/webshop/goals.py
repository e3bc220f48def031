"""Goals (instructions with their target) as the original builds them, and goal-range splits.

The original samples product prices (`random.uniform` over a price range) and each goal's price limit
(`random.sample` of the next price steps) from Python's global, unseeded generator, then shuffles the goals
with `random.seed(233)`. Here both come from one seeded generator (`price_seed`), consumed in the original's
order (all product prices first, then goals in product order), and are recorded in `GoalSet.record()`. The
shuffle is the original's: Random(233).shuffle gives the same permutation as random.seed(233); random.shuffle.
"""

from __future__ import annotations

import itertools
import random
from collections import defaultdict
from dataclasses import dataclass

PRICE_RANGE = [10.0 * i for i in range(1, 100)]
GOAL_SHUFFLE_SEED = 233
PAPER_NUM_GOALS = 12087  # human goals of the full catalogue (baseline_models/data/human_goals.json)
PAPER_SPLIT_STOPS = {
    "test": 500,
    "validation": 1500,
}  # train is [1500, N); gen_dgrl evaluates train [1500, 2000)


def sample_product_prices(products: list[dict], rng: random.Random) -> dict[str, float]:
    """The price used by the reward: the single price, a uniform draw inside a range, 100.0 when missing."""
    prices = {}
    for p in products:
        pricing = p["pricing"]
        if not pricing:
            prices[p["asin"]] = 100.0
        elif len(pricing) == 1:
            prices[p["asin"]] = pricing[0]
        else:
            prices[p["asin"]] = rng.uniform(*pricing[:2])
    return prices


def _price_limit(price: float, rng: random.Random) -> tuple[float, str]:
    price_range = [p for p in PRICE_RANGE if p > price][:4]
    if len(price_range) >= 2:
        _, price_upper = sorted(rng.sample(price_range, 2))
        return price_upper, f", and price lower than {price_upper:.2f} dollars"
    return 1000000, ""


def get_human_goals(products: list[dict], prices: dict[str, float], rng: random.Random) -> list[dict]:
    goals = []
    for item in products:
        for ins in item.get("instructions") or []:
            attributes = ins.get("instruction_attributes") or []
            if len(attributes) == 0:  # the original skips (and counts) these
                continue
            price_upper, price_text = _price_limit(prices[item["asin"]], rng)
            goals.append({
                "asin": item["asin"],
                "category": item["category"],
                "query": item["query"],
                "name": item["name"],
                "product_category": item["product_category"],
                "instruction_text": ins["instruction"].strip(".") + price_text,
                "attributes": attributes,
                "price_upper": price_upper,
                "goal_options": ins.get("instruction_options") or [],
                "weight": 1,
            })  # fmt: skip
    return goals


def get_synthetic_goals(products: list[dict], prices: dict[str, float], rng: random.Random) -> list[dict]:
    """One goal per combination of option values of each product with a synthetic instruction."""
    goals, count_attributes = [], defaultdict(int)
    for product in products:
        if product.get("instruction_text") is None or not product.get("instruction_attributes"):
            continue
        attributes = product["instruction_attributes"]
        price_upper, price_text = _price_limit(prices[product["asin"]], rng)
        names = sorted(product["options"])
        for combination in itertools.product(*(product["options"][n] for n in names)):
            goal_options = dict(zip(names, combination))
            option_text = ", and ".join(f"{k}: {v}" for k, v in goal_options.items())
            option_text = " with " + option_text if option_text else ""
            goals.append({
                "asin": product["asin"],
                "category": product["category"],
                "query": product["query"],
                "name": product["Title"],
                "product_category": product["product_category"],
                "instruction_text": f"{product['instruction_text']}{option_text}{price_text}",
                "attributes": attributes,
                "price_upper": price_upper,
                "goal_options": goal_options,
            })  # fmt: skip
            for att in attributes:
                count_attributes[att] += 1
    for goal in goals:
        goal["weight"] = sum(1.0 / count_attributes[a] for a in goal["attributes"]) / len(goal["attributes"])
    return goals


@dataclass(frozen=True)
class GoalSplit:
    """A context: the goal indices [start, stop) of one split."""

    name: str
    start: int
    stop: int

    def __post_init__(self):
        if not 0 <= self.start <= self.stop:
            raise ValueError(
                f"goal split {self.name!r} needs 0 <= start <= stop, got [{self.start}, {self.stop})"
            )

    def __contains__(self, index: int) -> bool:
        return self.start <= index < self.stop

    def __len__(self) -> int:
        return self.stop - self.start

    def indices(self) -> range:
        return range(self.start, self.stop)


def default_splits(num_goals: int, stops: dict[str, int] | None = None) -> dict[str, GoalSplit]:
    """test [0,500), validation [500,1500), train [1500,N), and train_eval [1500,2000) (gen_dgrl's eval).

    With fewer goals than the paper's 12,087 the boundaries shrink proportionally (each split keeps at least
    one goal when there are at least three). `stops={'test': a, 'validation': b}` sets them explicitly.
    """
    if stops is None:
        if num_goals >= PAPER_NUM_GOALS:
            test_stop, val_stop, eval_size = 500, 1500, 500
        else:
            scale = num_goals / PAPER_NUM_GOALS
            test_stop = max(1, round(500 * scale)) if num_goals >= 3 else 0
            val_stop = max(test_stop + 1, round(1500 * scale)) if num_goals >= 3 else 0
            eval_size = max(1, round(500 * scale))
    else:
        test_stop, val_stop = stops["test"], stops["validation"]
        eval_size = stops.get("train_eval", 500)
    if not 0 <= test_stop <= val_stop <= num_goals:
        raise ValueError(f"split stops test={test_stop}, validation={val_stop} do not fit {num_goals} goals")
    return {
        "test": GoalSplit("test", 0, test_stop),
        "validation": GoalSplit("validation", test_stop, val_stop),
        "train": GoalSplit("train", val_stop, num_goals),
        "train_eval": GoalSplit("train_eval", val_stop, min(num_goals, val_stop + eval_size)),
    }


@dataclass
class GoalSet:
    goals: list[dict]  # shuffled; index = goal index
    human_goals: bool
    price_seed: int
    product_prices: dict[str, float]

    def __len__(self) -> int:
        return len(self.goals)

    def __getitem__(self, index: int) -> dict:
        if not isinstance(index, int) or not 0 <= index < len(self.goals):
            raise IndexError(
                f"goal index {index!r} out of range: this catalogue has goals 0..{len(self.goals) - 1}"
            )
        return self.goals[index]

    def splits(self, stops: dict[str, int] | None = None) -> dict[str, GoalSplit]:
        return default_splits(len(self.goals), stops)

    def record(self) -> dict:
        """What was sampled, so a run can be checked or replayed: seed, each goal's target price and limit."""
        return {
            "human_goals": self.human_goals,
            "price_seed": self.price_seed,
            "shuffle_seed": GOAL_SHUFFLE_SEED,
            "goals": [
                {"asin": g["asin"], "price": self.product_prices[g["asin"]], "price_upper": g["price_upper"],
                 "instruction_text": g["instruction_text"]}
                for g in self.goals
            ],
        }  # fmt: skip


def build_goals(products: list[dict], human_goals: bool = True, price_seed: int = 0) -> GoalSet:
    rng = random.Random(price_seed)
    prices = sample_product_prices(products, rng)
    goals = (get_human_goals if human_goals else get_synthetic_goals)(products, prices, rng)
    random.Random(GOAL_SHUFFLE_SEED).shuffle(goals)
    return GoalSet(goals, human_goals, price_seed, prices)
